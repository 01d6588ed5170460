"""Pareto dominance, confidence intervals and the gap-to-bound measure of mrd.pareto."""

from __future__ import annotations

import math

import pytest
from mrd.pareto import dominated_by, dominates, front, gap_closed, mean_ci95, ratio_stats


def test_dominance_needs_no_worse_everywhere_and_better_somewhere() -> None:
    assert dominates((0.8, 1.0, 1.0), (0.9, 1.0, 1.0))
    assert not dominates((0.9, 1.0, 1.0), (0.9, 1.0, 1.0))  # equal is not dominating
    assert not dominates((0.8, 1.1, 0.9), (0.9, 1.0, 1.0))  # a trade-off
    pts = {"a": (0.8, 1.0, 1.0), "b": (0.9, 1.0, 1.0), "c": (1.0, 0.7, 1.2)}
    assert front(pts) == ["a", "c"]
    assert dominated_by(pts, pts) == {"a": [], "b": ["a"], "c": []}


def test_ratio_stats_pair_runs_by_seed_and_give_a_t_interval() -> None:
    ref = [{"rms_body_acc_mps2": 2.0, "rms_suspension_deflection_m": 1.0, "rms_dynamic_tire_load_n": 4.0}] * 3
    run = [
        {"rms_body_acc_mps2": 1.0 * f, "rms_suspension_deflection_m": 1.0, "rms_dynamic_tire_load_n": 4.0}
        for f in (0.9, 1.0, 1.1)
    ]
    s = ratio_stats(run, ref)
    assert s["rms_body_acc_mps2"]["mean"] == pytest.approx(0.5)
    assert s["rms_body_acc_mps2"]["ci95"] == pytest.approx(4.303 * 0.05 / math.sqrt(3))
    assert s["rms_dynamic_tire_load_n"] == {"mean": 1.0, "ci95": 0.0}
    assert math.isnan(mean_ci95([1.0])[1])
    with pytest.raises(ValueError, match="reference"):
        ratio_stats(run, ref[:2])


def test_gap_closed_compares_at_no_worse_deflection_and_tire_load() -> None:
    causal = {"lqr": (0.80, 0.95, 0.95), "sky": (0.70, 1.2, 1.3)}
    bound = {"b1": (0.60, 0.9, 0.9), "b2": (0.50, 1.5, 1.5)}
    g = gap_closed((0.70, 1.0, 1.0), causal, bound)
    assert (g["causal"], g["bound"]) == ("lqr", "b1")  # sky and b2 pay more deflection than the agent
    assert g["fraction"] == pytest.approx(0.5)
    assert gap_closed((0.70, 0.5, 0.5), causal, bound)["fraction"] is None  # no bound point that good


def run(acc: float, dfl: float, tire: float) -> dict[str, float]:
    """One road seed's RMS metrics."""
    return {"rms_body_acc_mps2": acc, "rms_suspension_deflection_m": dfl, "rms_dynamic_tire_load_n": tire}


def test_causal_front_points_count_in_dominance_and_the_gap() -> None:
    from mrd.pareto import pareto_road

    per_seed = {
        "passive": [run(1.0, 1.0, 1.0)],
        "lqr-clipped@comfort": [run(0.75, 1.05, 1.35)],
        "lqr-clipped@front3": [run(0.70, 0.95, 1.20)],  # dominates the agent
        "lqr-clipped-ideal@front1": [run(0.60, 0.90, 1.00)],  # an ideal reference never competes
        "agent_a": [run(0.72, 1.00, 1.30)],
    }
    kinds = {
        "passive": "passive",
        "lqr-clipped@comfort": "mr",
        "lqr-clipped@front3": "front",
        "lqr-clipped-ideal@front1": "ideal",
        "agent_a": "agent",
    }
    bound = {"comfort": [run(0.60, 0.80, 1.00)]}
    p = pareto_road(per_seed, kinds, bound)
    assert p["dominated_by"]["agent_a"] == ["lqr-clipped@front3"]
    assert p["controllers"]["lqr-clipped@front3"]["kind"] == "front"
    g = p["gap_to_bound"]["agent_a"]
    assert g["causal"] == "lqr-clipped@front3"  # the front point, not the tuned law, is the reference
    assert g["fraction"] == pytest.approx((0.70 - 0.72) / (0.70 - 0.60))
    assert "lqr-clipped@front3" in p["front"] and "agent_a" not in p["front"]


def test_causal_floor_flags_what_no_non_anticipating_controller_can_reach() -> None:
    from mrd.pareto import pareto_road

    per_seed = {
        "passive": [run(1.0, 1.0, 1.0), run(1.0, 1.0, 1.0)],
        "lqr-clipped@comfort": [run(0.75, 1.05, 1.35), run(0.77, 1.05, 1.35)],
        "agent_a": [run(0.40, 1.00, 1.00), run(0.42, 1.00, 1.00)],  # far below any floor
        "mrd-min": [run(1.1, 1.8, 1.6), run(1.1, 1.8, 1.6)],
    }
    kinds = {"passive": "passive", "lqr-clipped@comfort": "mr", "agent_a": "agent", "mrd-min": "mr"}
    bound = {"comfort": [run(0.30, 0.80, 1.00), run(0.30, 0.80, 1.00)]}
    asked: list[tuple[float, float]] = []

    def floor(deflection: float, tire_load: float) -> float:
        asked.append((deflection, tire_load))
        return 0.6 * deflection**-0.5 * tire_load**-0.25  # a made-up floor, lower where looser

    p = pareto_road(per_seed, kinds, bound, floor)
    cf = p["causal_floor"]
    assert cf["below"] == ["agent_a"]  # the bound may lie below; a causal controller may not
    assert cf["bound"]["comfort"]["floor"] == pytest.approx(floor(0.80, 1.00))
    assert cf["at_no_worse_deflection_and_tire_load"]["vs_passive"] == pytest.approx(0.6)
    assert cf["at_no_worse_deflection_and_tire_load"]["vs_mr_0a"] == pytest.approx(floor(1.8, 1.6) / 1.1)
    g = p["gap_to_bound"]["lqr-clipped@comfort"] if "lqr-clipped@comfort" in p["gap_to_bound"] else None
    assert g is None  # only agents have a gap
    ga = p["gap_to_bound"]["agent_a"]
    assert ga["causal_floor"] == pytest.approx(cf["controllers"]["agent_a"])
    assert "passive" not in cf["controllers"]
    assert (1.0, 1.0) in asked
    # Without a floor the section is absent and the gap entries are as before.
    assert "causal_floor" not in pareto_road(per_seed, kinds, bound)
