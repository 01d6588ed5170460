"""Integrator accuracy against an independent tiny-step RK4 reference, and robustness."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mrd import default_config, simulate
from mrd.simulate import RMS_METRICS


def _sampled(controller: str, duration_s: float, seed: int, cfg: dict) -> dict[str, float]:
    """RMS of the end-of-period samples: the states at the control instants, what the
    integrator's accuracy is about (the metrics average over each scheme's own substeps)."""
    h = simulate(controller, road_class="D", duration_s=duration_s, seed=seed, config=cfg, record=True).history
    return {m: float(np.sqrt(np.mean(h[m.removeprefix("rms_")] ** 2))) for m in RMS_METRICS}


def _config(integrator: str, substeps: int) -> dict:
    cfg = default_config()
    cfg["sim"].update(integrator=integrator, substeps=substeps)
    return cfg


@pytest.mark.parametrize("controller", ["skyhook-onoff", "skyhook", "hybrid"])
def test_default_step_within_half_percent_of_reference(controller: str) -> None:
    """D road, MR damper with a current that changes every control period."""
    duration = 20.0
    ref = _sampled(controller, duration, 3, _config("rk4", 1000))
    fine = _sampled(controller, duration, 3, _config("rk4", 2000))
    default = _sampled(controller, duration, 3, default_config())
    current = simulate(controller, road_class="D", duration_s=duration, seed=3).metrics["mean_current_a"]
    assert current > 0.2  # the current really varies
    for m in RMS_METRICS:
        # The reference itself has converged far below the tolerance...
        assert fine[m] == pytest.approx(ref[m], rel=1e-4), m
        # ...and the default step is within 0.5 % of it.
        assert default[m] == pytest.approx(ref[m], rel=5e-3), m


def test_split_scheme_converges_with_substeps() -> None:
    acc = "rms_body_acc_mps2"
    ref = _sampled("skyhook-onoff", 10.0, 4, _config("rk4", 1000))[acc]
    errs = []
    for sub in (1, 4, 16):
        r = _sampled("skyhook-onoff", 10.0, 4, _config("split", sub))[acc]
        errs.append(abs(r / ref - 1))
    assert errs[2] < errs[0]
    assert errs[2] < 5e-4


@pytest.mark.parametrize("controller", ["skyhook-onoff", "skyhook", "hybrid"])
def test_metrics_over_the_period_converge_at_second_order(controller: str) -> None:
    """The metrics themselves (over the whole period: the trapezoid rule over its start, at the
    new current, and its substep ends) against the RK4 reference, on a D road with a current that
    changes every period. The default step is within 0.3 %, and the body-acc error falls at
    least 3-fold per halving of the substep: second order, like the integrator. (The rectangle
    rule over the substep ends alone was first order, 2-fold, and 0.6 % off at the default.)"""
    metrics = ("rms_body_acc_mps2", "rms_suspension_deflection_m", "rms_dynamic_tire_load_n")

    def run(cfg: dict) -> dict[str, float]:
        return simulate(controller, road_class="D", duration_s=10.0, seed=4, config=cfg).metrics

    ref = run(_config("rk4", 1000))
    default = run(default_config())
    for m in metrics:
        assert default[m] == pytest.approx(ref[m], rel=3e-3), m
    acc = "rms_body_acc_mps2"
    errs = [abs(run(_config("split", sub))[acc] / ref[acc] - 1) for sub in (2, 4, 8)]
    assert errs[0] > 3 * errs[1] > 9 * errs[2], errs


def test_explicit_rk4_at_the_default_step_is_not_usable() -> None:
    """Why the split scheme exists: explicit RK4 at 0.5 ms diverges with the stiff damper."""
    with pytest.raises(RuntimeError, match="non-finite"):
        simulate("mrd-max", road_class="D", duration_s=5.0, seed=1, config=_config("rk4", 2))


@pytest.mark.parametrize("controller", ["skyhook-onoff", "mrd-max", "groundhook"])
def test_one_hour_on_h_road_at_40_mps_stays_finite(controller: str) -> None:
    r = simulate(controller, road_class="H", speed_mps=40.0, duration_s=3600.0, seed=8)
    for v in r.metrics.values():
        assert math.isfinite(v)
    assert r.metrics["samples"] == 3_600_000
    assert r.metrics["rms_body_acc_mps2"] > 1.0


def test_determinism_bit_identical() -> None:
    a = simulate("skyhook", road_class="C", duration_s=5.0, seed=21)
    b = simulate("skyhook", road_class="C", duration_s=5.0, seed=21)
    c = simulate("skyhook", road_class="C", duration_s=5.0, seed=22)
    assert a.metrics == b.metrics
    assert a.metrics != c.metrics
