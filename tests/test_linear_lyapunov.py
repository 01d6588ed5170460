"""The simulated linear passive car against its stationary covariance (MODEL.md §3)."""

from __future__ import annotations

import numpy as np
import pytest
from linear_oracle import stationary_rms
from mrd import default_config, simulate
from mrd.simulate import RMS_METRICS

# Long runs so that the sampling error of an RMS estimate (≈ 1 %) stays well inside 3 %.
DURATION_S = 1500.0
SEEDS = (11, 12)


def test_oracle_reproduces_model_check_values() -> None:
    ref = stationary_rms("C")
    assert ref["rms_body_acc_mps2"] == pytest.approx(1.400, abs=5e-4)
    assert ref["rms_suspension_deflection_m"] == pytest.approx(10.87e-3, abs=5e-6)
    assert ref["rms_dynamic_tire_load_n"] == pytest.approx(783.6, abs=0.05)
    # RMS scales with sqrt(G_q(n0)): B is half of C, D double.
    assert stationary_rms("B")["rms_body_acc_mps2"] == pytest.approx(0.7, abs=3e-4)


def _simulated_rms(road: str, config: dict) -> dict[str, float]:
    sq = {m: 0.0 for m in RMS_METRICS}
    for seed in SEEDS:
        r = simulate("passive", road_class=road, duration_s=DURATION_S, seed=seed, config=config)
        for m in RMS_METRICS:
            sq[m] += r.metrics[m] ** 2 / len(SEEDS)
    return {m: float(np.sqrt(v)) for m, v in sq.items()}


@pytest.mark.parametrize("road", ["B", "C", "D"])
def test_passive_matches_lyapunov_default_car(road: str) -> None:
    sim = _simulated_rms(road, default_config())
    ref = stationary_rms(road)
    for m in RMS_METRICS:
        assert sim[m] == pytest.approx(ref[m], rel=0.03), m


def test_passive_matches_lyapunov_other_car_and_speed() -> None:
    cfg = default_config()
    cfg["car"].update(
        sprung_mass_kg=450.0,
        unsprung_mass_kg=55.0,
        suspension_stiffness_npm=30_000.0,
        tire_stiffness_npm=250_000.0,
        passive_damping_nspm=2_200.0,
    )
    cfg["road"]["speed_mps"] = 30.0
    sim = _simulated_rms("C", cfg)
    ref = stationary_rms("C", 30.0, 450.0, 55.0, 30_000.0, 250_000.0, 2_200.0)
    for m in RMS_METRICS:
        assert sim[m] == pytest.approx(ref[m], rel=0.03), m
    # The other car really is different: its RMS differs from the default car's by > 3 %.
    default = stationary_rms("C")
    assert abs(ref["rms_body_acc_mps2"] / default["rms_body_acc_mps2"] - 1) > 0.03
