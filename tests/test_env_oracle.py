"""The Rust env against the NumPy oracle (tests/numpy_oracle.py) over a short horizon."""

from __future__ import annotations

import numpy as np
import pytest
from mrd import _core, default_config, road_profile
from numpy_oracle import NumpyQuarterCarBatch


@pytest.mark.parametrize(
    ("observation", "form", "scaling", "lag_s"),
    [
        ("paper", "absolute", "fixed", 0.0),
        ("paper+current+wheel_acc", "squared", "fixed", 0.0),
        ("paper+current+wheel_acc", "squared", "road_class", 0.0),
        # The coil's lag, with the coil's current observed: 12 ms against 1 ms periods.
        ("paper+current+wheel_acc+coil_current", "squared", "fixed", 0.012),
    ],
)
def test_rust_env_matches_numpy_oracle(observation: str, form: str, scaling: str, lag_s: float) -> None:
    n, horizon = 8, 400
    cfg = default_config()
    cfg["damper"]["current_lag_s"] = lag_s
    cfg["env"].update(
        episode_duration_s=1.0, warmup_s=0.1, randomization=0.2, road_classes="BCD", observation=observation
    )
    cfg["reward"]["form"] = form
    cfg["reward"]["scaling"] = scaling
    batch = _core.EnvBatch(cfg, n, 17)
    setups = batch.setups()
    period = cfg["sim"]["control_period_s"]
    steps = round(cfg["env"]["warmup_s"] / period) + horizon
    roads = np.array(
        [road_profile(s["road_class"], cfg["road"]["speed_mps"], steps * period, s["road_seed"])[1] for s in setups]
    )
    keys = ("sprung_mass_kg", "unsprung_mass_kg", "suspension_stiffness_npm", "tire_stiffness_npm")
    cars = {k: np.array([s[k] for s in setups]) for k in keys}
    classes = [s["road_class"] for s in setups]
    assert set(classes) == set("BCD"), "the batch should hold every class"
    oracle = NumpyQuarterCarBatch(cfg, cars, roads, road_classes=classes)
    obs = oracle.reset()
    # Both sides evaluate the same operations in the same order, so in practice they agree to
    # the bit; the tolerances allow one float32 ulp (observations) and 1e-12 elsewhere.
    np.testing.assert_allclose(obs, batch.observations, rtol=1.2e-7, atol=1e-12)
    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(horizon):
        acts = rng.integers(0, 7, size=n)
        batch.step(acts)
        obs, reward, terms = oracle.step(acts)
        np.testing.assert_allclose(obs, batch.observations, rtol=1.2e-7, atol=1e-12)
        np.testing.assert_allclose(terms, batch.terms, rtol=1e-12, atol=1e-12)
        worst = max(worst, float(np.max(np.abs(reward - batch.rewards))))
    assert worst < 1e-11
    assert not batch.truncated.any()
