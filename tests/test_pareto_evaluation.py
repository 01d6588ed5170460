"""The Pareto evaluation of issue 11: tuned laws through the MR damper and on the ideal damper,
both passive references, the preview-optimal bound, dominance, and the targets table."""

from __future__ import annotations

import json
import math

import pytest
from mrd.evaluate import evaluate, pareto_baselines, pareto_text
from mrd.io import json_ready
from mrd.pareto import CAUSAL_KINDS, METRICS, dominates, means
from mrd.tuning import tune_baselines

pytest.importorskip("stable_baselines3")

AGENT = "tests/data/agent_regression/model.zip"


@pytest.fixture(scope="module")
def tuned():
    """The evaluation config, a small baseline sweep, and the Pareto baselines from it."""
    from mrd.evaluate import evaluation_config

    cfg = evaluation_config([AGENT])
    grids = {
        "lqr-clipped": {"lqr_deflection_weight": (0.03, 0.1, 0.3, 1.0), "lqr_tire_load_weight": (0.0, 1.0)},
        "skyhook-passive": {"skyhook_nspm": (2000.0, 4000.0), "passive_part_nspm": (300.0,)},
        "skyhook-passive-ideal": {"skyhook_nspm": (4000.0,), "passive_part_nspm": (300.0,)},
    }
    tuning = tune_baselines(config=cfg, duration_s=3.0, grids=grids, progress=False)
    return cfg, tuning, pareto_baselines(tuning, cfg)


@pytest.fixture(scope="module")
def table(tuned):
    cfg, _, baselines = tuned
    ev = evaluate(
        [AGENT],
        roads="D",
        seeds=[1, 2, 3],
        duration_s=3.0,
        config=cfg,
        progress=False,
        baselines=baselines,
        bound_weightings=("comfort", "balanced"),
        mpc_weightings=("comfort",),
    )
    return ev.table()


def test_the_causal_front_joins_the_competitors_once(tuned, table) -> None:
    from mrd.evaluate import FRONT_TAG

    cfg, tuning, baselines = tuned
    points = tuning.causal_front()
    front = {n: b for n, b in baselines.items() if b.kind == "front"}
    assert front  # the sweep's 8 LQR points are not all tuned ones
    for k, (law, gains) in enumerate(points, 1):
        name = f"{law}{FRONT_TAG}{k}"
        tuned_twin = [
            n
            for n, b in baselines.items()
            if b.kind == "mr" and b.controller == law and all(b.config["control"][g] == v for g, v in gains.items())
        ]
        # Each front point runs once: as its own entry, or as the tuned law with its gains.
        assert (name in front) != bool(tuned_twin), name
        if name in front:
            assert front[name].controller == law and front[name].config["control"] == {**cfg["control"], **gains}
    c = table["pareto"]["D"]["controllers"]
    assert {n for n, e in c.items() if e["kind"] == "front"} == set(front)
    assert not set(front) & set(table["roads"]["D"])  # not in the paper's tables
    text = pareto_text(table)
    assert f"| {next(iter(front))} |" not in text and f"Not listed: {len(front)} points" in text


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
    causal = [n for n, e in p["controllers"].items() if e["kind"] in CAUSAL_KINDS]
    want = [n for n in causal if dominates(pts[n], pts["agent_a"])]
    assert p["dominated_by"]["agent_a"] == want
    assert all(not dominates(pts[m], pts[n]) for n in p["front"] for m in p["front"] if m != n)


def test_the_bound_beats_every_causal_law_at_comfort(table) -> None:
    p = table["pareto"]["D"]
    bound = p["bound"]["comfort"]["vs_passive"]["rms_body_acc_mps2"]["mean"]
    causal = [
        e["vs_passive"]["rms_body_acc_mps2"]["mean"] for e in p["controllers"].values() if e["kind"] in CAUSAL_KINDS
    ]
    assert bound < min(causal)
    assert table["bound_cpu_s"]["D/comfort"] > 0


def test_no_controller_that_cannot_see_the_road_ahead_lies_below_the_causal_floor(table) -> None:
    from mrd.pareto import PAPER_CLAIM_D

    p = table["pareto"]["D"]
    cf = p["causal_floor"]
    assert cf["below"] == []
    for name, e in p["controllers"].items():
        if e["kind"] in (*CAUSAL_KINDS, "ideal", "agent"):
            assert e["vs_passive"]["rms_body_acc_mps2"]["mean"] >= cf["controllers"][name], name
    # The paper's claim lies below the floor: no causal controller of this car reaches it.
    assert cf["at_no_worse_deflection_and_tire_load"]["vs_passive"] > PAPER_CLAIM_D["body_acc_ratio"]
    assert "causal floor" in pareto_text(table) and "**cannot reach it**" in pareto_text(table)


def test_text_and_json(table) -> None:
    text = pareto_text(table)
    assert "preview-optimal[balanced]" in text and "Paper (D road)" in text
    json.loads(json.dumps(json_ready(table), allow_nan=False))


def entry(kind: str, acc: float, dfl: float, tire: float) -> dict:
    """A Pareto entry with these mean ratios to passive (no CI)."""
    values = dict(zip(METRICS, (acc, dfl, tire), strict=True))
    return {"kind": kind, "vs_passive": {k: {"mean": v, "ci95": math.nan} for k, v in values.items()}}


#: The target rows on the best agent, by their start.
DOMINANCE = "D: the best agent (mean of >= 5 training seeds) is dominated by no causal baseline"
MARGIN = "D: the best agent (mean of >= 5 training seeds) has >= 3 points lower body acc"
GAP = "D: the best agent (mean of >= 5 training seeds) closes >= 50 %"


def seed_mean(n_seeds: int, name: str = "agent_a_imitation") -> dict:
    """An evaluation's ``seed_means`` with one mean of ``n_seeds`` trainings of ``name``."""
    return {f"{name}-mean{n_seeds}": {"agent": name, "n_seeds": n_seeds}}


def target(rows: list[dict], start: str) -> dict:
    return next(r for r in rows if r["target"].startswith(start))


def test_targets_say_met_and_missed() -> None:
    from mrd.reproduce import control_targets

    controllers = {
        "passive": entry("passive", 1, 1, 1),
        "lqr-clipped@comfort": entry("mr", 0.75, 1.05, 1.35),
        "agent_a_imitation-mean5": entry("agent", 0.70, 1.0, 1.3),
        "agent_b": entry("agent", 0.80, 1.1, 1.4),
        "agent_a2": entry("agent", 0.88, 0.95, 0.97),
    }
    p = {
        "controllers": controllers,
        "dominated_by": {"agent_a_imitation-mean5": [], "agent_b": ["lqr-clipped@comfort"], "agent_a2": []},
        "gap_to_bound": {"agent_a_imitation-mean5": {"fraction": 0.4}, "agent_b": {"fraction": None}},
    }
    ev = {"pareto": {"D": p}, "seeds": [1], "duration_s": 1.0, "seed_means": seed_mean(5)}
    rows = control_targets(ev)
    assert target(rows, DOMINANCE)["met"] is True
    lqr = target(rows, MARGIN)
    assert lqr["met"] is True and "agent_a_imitation-mean5: body acc 5.0 points below" in lqr["measured"]
    assert "causal reference" not in lqr["measured"]  # no lqr-rollout@ controller here
    assert "agent_b: worse deflection or tire load than lqr-clipped@comfort" in lqr["measured"]
    gap = target(rows, GAP)
    assert gap["met"] is False and "agent_a_imitation-mean5: 40 %" in gap["measured"]
    assert next(r for r in rows if "second weighting" in r["target"])["met"] is True  # -12 / -5 / -3 %
    controllers["agent_a2"] = entry("agent", 0.95, 0.9, 0.9)  # better on all three, but only -5 %
    rows = control_targets(ev)
    second = next(r for r in rows if "second weighting" in r["target"])
    assert second["met"] is False and "better than passive on all three: D: none" in second["measured"]
    # The row names the most comfortable causal MR law below passive on all three metrics;
    # an ideal-damper law or a law above passive on one metric does not count.
    controllers["lqr-clipped@all-better"] = entry("mr", 0.92, 0.85, 0.99)
    controllers["sh-add@all-better"] = entry("mr", 0.94, 0.80, 0.95)
    controllers["lqr-clipped@reward"] = entry("mr", 0.86, 0.90, 1.09)
    controllers["lqr-clipped-ideal@all-better"] = entry("ideal", 0.85, 0.85, 0.99)
    rows = control_targets(ev)
    second = next(r for r in rows if "second weighting" in r["target"])
    assert "D: lqr-clipped@all-better -8.0 %" in second["measured"]


def test_only_a_mean_over_five_seeds_decides_the_best_agent_targets() -> None:
    from mrd.reproduce import control_targets

    controllers = {
        "passive": entry("passive", 1, 1, 1),
        "lqr-clipped@comfort": entry("mr", 0.75, 1.05, 1.35),
        "lqr-rollout@comfort": entry("mr", 0.72, 0.99, 1.33),
        "agent_a": entry("agent", 0.74, 1.04, 1.34),
        "agent_a_imitation": entry("agent", 0.70, 1.02, 1.34),
        "agent_a_imitation-mean5": entry("agent", 0.715, 1.02, 1.34),
        "agent_b": entry("agent", 0.80, 1.1, 1.4),
    }
    dominated = {
        "agent_a": ["lqr-rollout@comfort"],
        "agent_a_imitation": [],
        "agent_a_imitation-mean5": [],
        "agent_b": ["lqr-clipped@comfort", "lqr-rollout@comfort"],
    }
    gaps = {"agent_a_imitation": {"fraction": 0.7}, "agent_a_imitation-mean5": {"fraction": 0.45}}
    p = {"controllers": controllers, "dominated_by": dominated, "gap_to_bound": gaps}
    ev = {"pareto": {"D": p}, "seeds": [1], "duration_s": 1.0, "seed_means": seed_mean(5)}
    rows = control_targets(ev)
    first = target(rows, DOMINANCE)
    assert first["met"] is True and "agent_a_imitation-mean5 by none" in first["measured"]
    # The single seeds are reported, but do not decide: the single agent_a_imitation closes 70 %.
    assert "agent_a by lqr-rollout@comfort" in first["measured"]
    lqr = target(rows, MARGIN)
    assert (
        lqr["met"] is True
        and "agent_a_imitation-mean5: body acc 3.5 points below lqr-clipped@comfort" in lqr["measured"]
    )
    # The row says what the strongest causal law reaches on the same comparison.
    reference = "[causal reference, the strongest causal laws: lqr-rollout@comfort: body acc 3.0 points below"
    assert reference in lqr["measured"]
    controllers["lqr-rollout@comfort"] = entry("mr", 0.72, 0.99, 1.36)
    assert "laws: lqr-rollout@comfort: worse deflection or tire load" in target(control_targets(ev), MARGIN)["measured"]
    controllers["lqr-rollout@comfort"] = entry("mr", 0.76, 0.99, 1.33)
    assert "laws: lqr-rollout@comfort: body acc 1.0 points above" in target(control_targets(ev), MARGIN)["measured"]
    controllers["lqr-rollout@comfort"] = entry("mr", 0.72, 0.99, 1.33)
    # The clipped linear laws with a searched gain are named there too; their ideal variant not.
    controllers["linear-clipped@comfort"] = entry("mr", 0.74, 1.0, 1.34)
    controllers["linear-clipped-ideal@comfort"] = entry("ideal", 0.70, 1.0, 1.34)
    both = target(control_targets(ev), MARGIN)["measured"]
    assert "laws: linear-clipped@comfort: body acc 1.0 points below lqr-clipped@comfort, lqr-rollout@comfort" in both
    assert "linear-clipped-ideal" not in both
    assert target(rows, GAP)["met"] is False and "agent_a_imitation: 70 %" in target(rows, GAP)["measured"]
    controllers["agent_a_imitation-mean5"] = entry("agent", 0.73, 1.02, 1.34)  # 2 points: missed
    assert target(control_targets(ev), MARGIN)["met"] is False
    dominated["agent_a_imitation-mean5"] = ["lqr-rollout@comfort"]
    assert target(control_targets(ev), DOMINANCE)["met"] is False
    # A mean over fewer than five seeds, or none, decides nothing: the rows are n/a.
    dominated["agent_a_imitation-mean5"] = []
    for few in ({"seed_means": seed_mean(4)}, {}):
        p4 = {**p, "dominated_by": {**dominated, "agent_a_imitation-mean4": []}}
        rows = control_targets({"pareto": {"D": p4}, "seeds": [1], "duration_s": 1.0, **few})
        assert {target(rows, t)["met"] for t in (DOMINANCE, MARGIN, GAP)} == {None}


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


def test_a_seed_mean_averages_its_members_run_by_run_and_refuses_unknown_names() -> None:
    from mrd.config import default_config
    from mrd.errors import ConfigError
    from mrd.evaluate import SKYHOOK_LAWS, Evaluation, add_seed_mean

    def run(acc: float, dfl: float, tire: float) -> dict[str, float]:
        return dict(zip(METRICS, (acc, dfl, tire), strict=True))

    per_seed = {
        "C": {
            "passive": [run(1.0, 0.01, 400.0), run(2.0, 0.02, 800.0)],
            "agent_a": [run(0.5, 0.01, 500.0), run(1.5, 0.03, 700.0)],
        }
    }
    per_seed["C"].update({law: per_seed["C"]["passive"] for law in SKYHOOK_LAWS.values()})
    ev = Evaluation("C", [1, 2], 1.0, default_config(), {}, per_seed, {"agent_a": "runs/a/model.zip"})
    ev.kinds = {"passive": "passive", "agent_a": "agent", **{law: "mr" for law in SKYHOOK_LAWS.values()}}
    with pytest.raises(ConfigError, match="'agent_x' is not an evaluated agent"):
        add_seed_mean(ev, "agent_x", {})
    with pytest.raises(ConfigError, match="replica name 'passive' is taken"):
        add_seed_mean(ev, "agent_a", {"passive": "runs/a/model.zip"})
    # A mean of one member is that member, run by run; its JSON gives the member's ratios.
    name = add_seed_mean(ev, "agent_a", {})
    assert name == "agent_a-mean1" and ev.per_seed["C"][name] == per_seed["C"]["agent_a"] and ev.kinds[name] == "agent"
    out = ev.table()
    group = out["seed_means"][name]
    assert group["n_seeds"] == 1 and group["members"] == {"agent_a": "runs/a/model.zip"}
    ratios = group["roads"]["C"]["per_member"]["agent_a"]
    assert ratios == pytest.approx(dict(zip(METRICS, (0.625, 1.25, 1.0625), strict=True)))
    assert group["roads"]["C"]["worst"] == ratios and math.isnan(
        group["roads"]["C"]["over_members"][METRICS[0]]["ci95"]
    )
    assert (
        out["pareto"]["C"]["controllers"][name]["vs_passive"]
        == out["pareto"]["C"]["controllers"]["agent_a"]["vs_passive"]
    )


def test_runs_on_the_cores_come_back_in_the_jobs_order() -> None:
    import time

    from mrd.evaluate import map_on_cores

    def slow_first(k: int) -> int:
        time.sleep(0.02 * (4 - k))  # the first job ends last
        return k * k

    assert map_on_cores(slow_first, [0, 1, 2, 3], "test", progress=False) == [(k, k * k) for k in range(4)]


def test_the_runs_on_the_cores_are_the_same_on_one_thread_as_on_several(tuned, monkeypatch) -> None:
    import mrd.evaluate
    from mrd.simulate import preview_bound

    cfg, _, baselines = tuned
    evs = {}
    for threads in (1, 3):
        monkeypatch.setattr(mrd.evaluate, "worker_threads", lambda n, t=threads: min(n, t))
        evs[threads] = evaluate(
            [],
            roads="CD",
            seeds=[1, 2],
            duration_s=2.0,
            config=cfg,
            progress=False,
            baselines=baselines,
            bound_weightings=("comfort", "balanced"),
            mpc_weightings=("comfort",),
        )
    one, several = evs[1], evs[3]
    # The baselines, the causal MPC and the bound, road by road in the same order, bit for bit.
    assert several.bound == one.bound
    assert [list(several.per_seed[r]) for r in "CD"] == [list(one.per_seed[r]) for r in "CD"]
    assert several.per_seed == one.per_seed and several.kinds == one.kinds
    # Each road's seeds in order, as the bound run alone gives them.
    direct = [preview_bound("balanced", road_class="D", duration_s=2.0, seed=s, config=cfg).metrics for s in (1, 2)]
    assert several.bound["D"]["balanced"] == direct
    # The CPU time is each run's own thread's, near what it is on one thread (the process's
    # would count the other threads' runs too).
    for key, cpu_s in several.bound_cpu_s.items():
        assert 0 < cpu_s < 1.5 * one.bound_cpu_s[key] + 0.05, key
