"""The Pareto evaluation of issue 11: tuned laws through the MR damper and on the ideal damper,
both passive references, the preview-optimal bound, dominance, and the targets table."""

from __future__ import annotations

import json
import math

import pytest
from mrd.evaluate import evaluate, pareto_baselines, pareto_text
from mrd.io import json_ready
from mrd.pareto import METRICS, dominates, means
from mrd.tuning import tune_baselines

pytest.importorskip("stable_baselines3")

AGENT = "tests/data/agent_regression/model.zip"


@pytest.fixture(scope="module")
def table():
    from mrd.evaluate import evaluation_config

    cfg = evaluation_config([AGENT])
    grids = {
        "lqr-clipped": {"lqr_deflection_weight": (0.1, 1.0)},
        "skyhook-passive": {"skyhook_nspm": (2000.0, 4000.0), "passive_part_nspm": (300.0,)},
        "skyhook-passive-ideal": {"skyhook_nspm": (4000.0,), "passive_part_nspm": (300.0,)},
    }
    tuning = tune_baselines(config=cfg, duration_s=3.0, grids=grids, progress=False)
    ev = evaluate(
        [AGENT],
        roads="D",
        seeds=[1, 2, 3],
        duration_s=3.0,
        config=cfg,
        progress=False,
        baselines=pareto_baselines(tuning, cfg),
        bound_weightings=("comfort", "balanced"),
        mpc_weightings=("comfort",),
    )
    return ev.table()


def test_every_controller_has_both_references_and_a_kind(table) -> None:
    p = table["pareto"]["D"]
    c = p["controllers"]
    assert c["passive"]["kind"] == "passive" and c["agent_a"]["kind"] == "agent"
    assert c["lqr-clipped@comfort"]["kind"] == "mr" and c["skyhook-passive-ideal@reward"]["kind"] == "ideal"
    for e in c.values():
        for ref in ("vs_passive", "vs_mr_0a"):
            assert set(e[ref]) == set(METRICS)
    assert c["passive"]["vs_passive"]["rms_body_acc_mps2"] == {"mean": 1.0, "ci95": 0.0}
    assert c["mrd-min"]["vs_mr_0a"]["rms_body_acc_mps2"]["mean"] == 1.0
    # The tables of the paper keep their set; the Pareto block has every law.
    assert "lqr-clipped@comfort" not in table["roads"]["D"]
    assert "lqr-clipped@comfort" in table["baseline_gains"]


def test_the_causal_mpc_is_a_causal_law_the_bound_beats(table) -> None:
    p = table["pareto"]["D"]
    mpc = p["controllers"]["mpc-causal[comfort]"]
    assert mpc["kind"] == "mr"
    assert "mpc-causal[comfort]" not in table["roads"]["D"]
    bound = p["bound"]["comfort"]["vs_passive"]["rms_body_acc_mps2"]["mean"]
    assert bound < mpc["vs_passive"]["rms_body_acc_mps2"]["mean"]


def test_dominance_follows_the_means(table) -> None:
    p = table["pareto"]["D"]
    pts = {n: means(e["vs_passive"]) for n, e in p["controllers"].items()}
    causal = [n for n, e in p["controllers"].items() if e["kind"] == "mr"]
    want = [n for n in causal if dominates(pts[n], pts["agent_a"])]
    assert p["dominated_by"]["agent_a"] == want
    assert all(not dominates(pts[m], pts[n]) for n in p["front"] for m in p["front"] if m != n)


def test_the_bound_beats_every_causal_law_at_comfort(table) -> None:
    p = table["pareto"]["D"]
    bound = p["bound"]["comfort"]["vs_passive"]["rms_body_acc_mps2"]["mean"]
    causal = [e["vs_passive"]["rms_body_acc_mps2"]["mean"] for e in p["controllers"].values() if e["kind"] == "mr"]
    assert bound < min(causal)
    assert table["bound_cpu_s"]["D/comfort"] > 0


def test_text_and_json(table) -> None:
    text = pareto_text(table)
    assert "preview-optimal[balanced]" in text and "Paper (D road)" in text
    json.loads(json.dumps(json_ready(table), allow_nan=False))


def entry(kind: str, acc: float, dfl: float, tire: float) -> dict:
    """A Pareto entry with these mean ratios to passive (no CI)."""
    values = dict(zip(METRICS, (acc, dfl, tire), strict=True))
    return {"kind": kind, "vs_passive": {k: {"mean": v, "ci95": math.nan} for k, v in values.items()}}


def test_targets_say_met_and_missed() -> None:
    from mrd.reproduce import control_targets

    controllers = {
        "passive": entry("passive", 1, 1, 1),
        "lqr-clipped@comfort": entry("mr", 0.75, 1.05, 1.35),
        "agent_a": entry("agent", 0.70, 1.0, 1.3),
        "agent_b": entry("agent", 0.80, 1.1, 1.4),
        "agent_a2": entry("agent", 0.88, 0.95, 0.97),
    }
    p = {
        "controllers": controllers,
        "dominated_by": {"agent_a": [], "agent_b": ["lqr-clipped@comfort"], "agent_a2": []},
        "gap_to_bound": {"agent_a": {"fraction": 0.4}, "agent_b": {"fraction": None}},
    }
    rows = control_targets({"pareto": {"D": p}, "seeds": [1], "duration_s": 1.0})
    got = {r["target"]: r["met"] for r in rows}
    assert got["D: the best agent is dominated by no causal baseline through the MR damper"] is True
    lqr = next(r for r in rows if "clipped LQR" in r["target"])
    assert lqr["met"] is True and "5.0 points below" in lqr["measured"]
    assert next(r for r in rows if "50 %" in r["target"])["met"] is False
    assert next(r for r in rows if "second weighting" in r["target"])["met"] is True  # -12 / -5 / -3 %
    controllers["agent_a2"] = entry("agent", 0.95, 0.9, 0.9)  # better on all three, but only -5 %
    rows = control_targets({"pareto": {"D": p}, "seeds": [1], "duration_s": 1.0})
    second = next(r for r in rows if "second weighting" in r["target"])
    assert second["met"] is False and "better than passive on all three: D: none" in second["measured"]
    # The row names the most comfortable causal MR law below passive on all three metrics;
    # an ideal-damper law or a law above passive on one metric does not count.
    controllers["lqr-clipped@all-better"] = entry("mr", 0.92, 0.85, 0.99)
    controllers["sh-add@all-better"] = entry("mr", 0.94, 0.80, 0.95)
    controllers["lqr-clipped@reward"] = entry("mr", 0.86, 0.90, 1.09)
    controllers["lqr-clipped-ideal@all-better"] = entry("ideal", 0.85, 0.85, 0.99)
    rows = control_targets({"pareto": {"D": p}, "seeds": [1], "duration_s": 1.0})
    second = next(r for r in rows if "second weighting" in r["target"])
    assert "D: lqr-clipped@all-better -8.0 %" in second["measured"]


def test_the_imitation_agent_is_a_best_agent_candidate() -> None:
    from mrd.reproduce import control_targets

    controllers = {
        "passive": entry("passive", 1, 1, 1),
        "lqr-clipped@comfort": entry("mr", 0.75, 1.05, 1.35),
        "lqr-rollout@comfort": entry("mr", 0.72, 0.99, 1.33),
        "agent_a": entry("agent", 0.74, 1.04, 1.34),
        "agent_a_imitation": entry("agent", 0.715, 1.02, 1.34),
        "agent_b": entry("agent", 0.80, 1.1, 1.4),
    }
    dominated = {
        "agent_a": ["lqr-rollout@comfort"],
        "agent_a_imitation": [],
        "agent_b": ["lqr-clipped@comfort", "lqr-rollout@comfort"],
    }
    p = {"controllers": controllers, "dominated_by": dominated, "gap_to_bound": {}}
    rows = control_targets({"pareto": {"D": p}, "seeds": [1], "duration_s": 1.0})
    first = next(r for r in rows if "dominated by no causal baseline" in r["target"])
    assert first["met"] is True and "agent_a_imitation by none" in first["measured"]
    lqr = next(r for r in rows if "clipped LQR" in r["target"])
    assert lqr["met"] is True and "3.5 points below lqr-clipped@comfort" in lqr["measured"]
    dominated["agent_a_imitation"] = ["lqr-rollout@comfort"]
    rows = control_targets({"pareto": {"D": p}, "seeds": [1], "duration_s": 1.0})
    assert next(r for r in rows if "dominated by no causal baseline" in r["target"])["met"] is False


def robust_entry(mean: float, worst: float) -> dict:
    """A robustness-study entry with this mean and worst body acc, m/s²."""
    return {"rms_body_acc_mps2": {"mean": mean, "std": 0.0}, "worst": {"rms_body_acc_mps2": worst}}


def test_robustness_targets_compare_each_recipes_agent_b_with_its_agent_a() -> None:
    from mrd.reproduce import control_targets

    rob = {
        "n_plants": 50,
        "controllers": {
            "agent_a": robust_entry(1.063, 1.297),
            "agent_b": robust_entry(1.069, 1.296),
            "agent_a_imitation": robust_entry(1.025, 1.253),
            "agent_b_imitation": robust_entry(1.019, 1.235),
        },
        "best_causal": "lqr-clipped@comfort",
        "paired": {"agent_b": {"lqr-clipped@comfort": 0.32}, "agent_b_imitation": {"lqr-clipped@comfort": 0.96}},
    }
    got = {r["target"]: (r["met"], r["measured"]) for r in control_targets({"robustness": rob})}
    assert got["50 plants: agent_b mean body acc <= agent_a's"] == (False, "1.069 vs 1.063 m/s²")
    assert got["50 plants: agent_b worst case better than agent_a's"][0] is True
    assert got["50 plants: agent_b beats the best causal baseline (lqr-clipped@comfort) on >= 90 %, paired"] == (
        False,
        "32 %",
    )
    imitation = [v for k, v in got.items() if "agent_b_imitation" in k]
    assert len(imitation) == 3 and all(met for met, _ in imitation)
    # A pair is reported only when both of its agents ran.
    del rob["controllers"]["agent_a_imitation"]
    assert not any("agent_b_imitation" in r["target"] for r in control_targets({"robustness": rob}))


def test_each_second_weighting_agent_has_its_own_row() -> None:
    from mrd.reproduce import control_targets

    controllers = {
        "passive": entry("passive", 1, 1, 1),
        "agent_a2": entry("agent", 0.97, 0.88, 0.98),
        "agent_a2_imitation": entry("agent", 0.88, 0.85, 0.95),
    }
    p = {"controllers": controllers, "dominated_by": {}, "gap_to_bound": {}}
    rows = {r["target"]: r for r in control_targets({"pareto": {"B": p}}) if "second weighting" in r["target"]}
    assert len(rows) == 2
    ppo = next(r for t, r in rows.items() if "(agent_a2)" in t)
    imitation = next(r for t, r in rows.items() if "(agent_a2_imitation)" in t)
    assert ppo["met"] is False and "B: -3.0 % / -12.0 % / -2.0 %" in ppo["measured"]
    assert imitation["met"] is True and "B: -12.0 % / -15.0 % / -5.0 %" in imitation["measured"]
    # Tire load at passive is not below it: missed.
    controllers["agent_a2_imitation"] = entry("agent", 0.88, 0.85, 1.0)
    rows = {r["target"]: r for r in control_targets({"pareto": {"B": p}}) if "(agent_a2_imitation)" in r["target"]}
    assert next(iter(rows.values()))["met"] is False
