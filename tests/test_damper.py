"""The MR damper model seen from Python: derived quantities and loops."""

from __future__ import annotations

import numpy as np
import pytest
from mrd import damper_summary, default_config, hysteresis_loops


def test_summary_matches_closed_forms() -> None:
    cfg = default_config()
    d = cfg["damper"]
    s = damper_summary(cfg)
    zu = np.sqrt(d["a_hysteresis"] / (d["beta_per_m2"] + d["gamma_per_m2"]))
    assert s["yield_hysteresis_m"] == pytest.approx(zu, rel=1e-12)
    c0, c1 = d["c0_a_nspm"], d["c1_a_nspm"]
    assert s["equivalent_damping_min_nspm"] == pytest.approx(c0 * c1 / (c0 + c1), rel=1e-12)
    i = d["max_current_a"]
    c0, c1 = c0 + d["c0_b_nspm_per_a"] * i, c1 + d["c1_b_nspm_per_a"] * i
    alpha = d["alpha_a_npm"] + d["alpha_b_npm_per_a"] * i
    assert s["yield_force_max_n"] == pytest.approx(c1 * alpha * zu / (c0 + c1), rel=1e-12)


def test_post_yield_force_matches_ceq_and_fy() -> None:
    """On the upper branch of a slow large loop, F ≈ c_eq ẋ + F_y (MODEL.md §2)."""
    cfg = default_config()
    s = damper_summary(cfg)
    (loop,) = hysteresis_loops([3.0], amplitude_m=0.05, frequency_hz=0.5, config=cfg)
    v = loop.velocity_mps
    upper = v > 0.1
    ceq = s["equivalent_damping_max_nspm"]
    want = ceq * v[upper] + s["yield_force_max_n"]
    assert np.max(np.abs(loop.force_n[upper] / want - 1)) < 0.02


def test_loops_are_odd_and_grow_with_current() -> None:
    loops = hysteresis_loops([0.0, 1.5, 3.0], amplitude_m=0.02, frequency_hz=1.5)
    peaks = [np.max(np.abs(lp.force_n)) for lp in loops]
    assert peaks[0] < peaks[1] < peaks[2]
    for lp in loops:
        assert np.max(lp.force_n) == pytest.approx(-np.min(lp.force_n), rel=0.02)


def test_bad_loop_arguments() -> None:
    from mrd import ConfigError

    with pytest.raises(ConfigError, match="current_a"):
        hysteresis_loops([4.0], 0.02, 1.5)
    with pytest.raises(ConfigError, match="amplitude"):
        hysteresis_loops([1.0], -0.02, 1.5)
