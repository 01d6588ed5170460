"""`mrd reproduce`: the main job writes its report and every number, run from the installed
wheel in an empty directory (no source checkout, no policy-runner binary on PATH)."""

from __future__ import annotations

import json
import os
import subprocess
import tomllib

from conftest import ROOT, make_venv
from mrd.reproduce import AGENTS, BASELINES, BUDGETS, ROBUST_PAIRS, SECOND_WEIGHTING_IMITATION, SEEDED_AGENTS
from mrd.train import AGENT_RANDOMIZATION


def test_installed_wheel_reproduces_from_an_empty_directory(tmp_path, wheel) -> None:
    assert "smoke" in BUDGETS
    bindir = make_venv(tmp_path / "venv", wheel)
    where = subprocess.run(
        [str(bindir / "python"), "-c", "import mrd, mrd._core; print(mrd.__file__); print(mrd._core.__file__)"],
        capture_output=True,
        text=True,
        check=True,
        cwd=tmp_path,
    ).stdout.split()
    assert all(str(tmp_path / "venv") in w and str(ROOT) not in w for w in where), where
    work = tmp_path / "empty"
    work.mkdir()
    # PATH without any policy-runner: the replay runs the built-in runner (mrd._core).
    env = {**os.environ, "PATH": f"{bindir}:/usr/bin:/bin"}
    env.pop("PYTHONPATH", None)
    proc = subprocess.run(
        [str(bindir / "mrd"), "reproduce", "--budget", "smoke", "--seed", "3", "--out", "out", "--quiet"],
        capture_output=True,
        text=True,
        cwd=work,
        env=env,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    tmp_path = work / "out"
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["deployment"]["replay_f32"]["runner"] == "built-in (mrd._core.policy_runner)"
    assert on_disk["deployment"]["replay_int8"]["rows"] == on_disk["deployment"]["replay_f32"]["rows"] > 0
    assert {"identification", "skyhook_tuning", "baselines", "training", "evaluation", "deployment"} <= set(on_disk)
    assert set(on_disk["training"]) == set(AGENTS)
    # The imitation agents: a warm start of a tenth of the budget from lqr-rollout, one PPO update.
    imitations = [name for name, run in AGENTS.items() if run.ppo_updates is not None]
    assert {"agent_a_imitation", "agent_b_imitation", "agent_a2_imitation"} <= set(imitations)
    for name in imitations:
        imitation = on_disk["training"][name]
        assert imitation["warm_start"] == "lqr-rollout" and imitation["timesteps"] == 4 * 128
        assert imitation["warm_start_report"]["teacher"] == "lqr-rollout"
        assert imitation["warm_start_report"]["decisions"] >= on_disk["budget"]["timesteps"] // 10
    # The others are the paper's PPO (`[train] recipe = "ppo"`), not `mrd train`'s default recipe.
    for name in AGENTS:
        assert on_disk["training"][name]["recipe"] == ("imitation" if name in imitations else "ppo"), name
    assert on_disk["training"]["agent_b"]["warm_start"] == "lqr-clipped"
    assert on_disk["training"]["agent_b"]["timesteps"] == on_disk["budget"]["timesteps"]

    # Agent B's imitation trains on the randomised plants, as Agent B does.
    def randomization(name: str) -> float:
        return float(tomllib.loads((tmp_path / name / "config.toml").read_text())["env"]["randomization"])

    assert randomization("agent_b_imitation") == randomization("agent_b") == AGENT_RANDOMIZATION["B"] > 0
    assert randomization("agent_a_imitation") == 0
    # The imitation's second weighting: its teacher's LQR weights are the run's [control].
    control = tomllib.loads((tmp_path / "agent_a2_imitation" / "config.toml").read_text())["control"]
    assert all(control[k] == v for k, v in SECOND_WEIGHTING_IMITATION["control"].items())
    ident = on_disk["identification"]
    assert ident["equals_default_damper"] is True
    # The pipeline is connected: the identified damper is written and every agent trains on it.
    written = tomllib.loads((tmp_path / ident["file"]).read_text())["damper"]
    assert all(written[k] == v for k, v in ident["params"].items())
    for name in AGENTS:
        assert on_disk["training"][name]["damper_is_identified"] is True
        run_damper = tomllib.loads((tmp_path / name / "config.toml").read_text())["damper"]
        assert all(run_damper[k] == v for k, v in ident["params"].items())
    assert ident["relative_fitness"] <= 0.04
    assert set(on_disk["skyhook_tuning"]["best_gain_nspm"]) == {"skyhook", "skyhook-ideal"}
    assert "skyhook_tuning.png" in (tmp_path / "report.md").read_text()
    roads = on_disk["baselines"]["roads"]
    assert set(roads) == {"B", "C", "D"}
    assert all(set(per) == set(BASELINES) for per in roads.values())
    report = (tmp_path / "report.md").read_text()
    for name in ("identification.png", "baselines_vs_passive.png", "histories_C.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
        assert name in report
    ev = on_disk["evaluation"]
    # agent_a_imitation and the PPO agent_a train at the budget's next seeds too (smoke: one
    # more), with the same settings but the seed; each mean is evaluated as one more agent.
    n_seeds = BUDGETS["smoke"].agent_seeds
    assert n_seeds == 2 and SEEDED_AGENTS == ("agent_a_imitation", "agent_a")
    assert set(on_disk["training_replicas"]) == {"agent_a_imitation_seed4", "agent_a_seed4"}

    def train_table(name: str) -> dict:
        return dict(tomllib.loads((tmp_path / name / "config.toml").read_text())["train"])

    for name in SEEDED_AGENTS:
        replica, original = train_table(f"{name}_seed4"), train_table(name)
        assert replica.pop("seed") == 4 and original.pop("seed") == 3 and replica == original
        assert on_disk["training_replicas"][f"{name}_seed4"]["damper_is_identified"] is True
        assert f"{name}_seed4" in (tmp_path / "report.md").read_text()
    mean_names = {f"{name}-mean2" for name in SEEDED_AGENTS}
    assert set(ev["seed_means"]) == mean_names
    assert set(ev["seed_means"]["agent_a-mean2"]["members"]) == {"agent_a", "agent_a_seed4"}
    mean_name = "agent_a_imitation-mean2"
    assert set(ev["seed_means"][mean_name]["members"]) == {"agent_a_imitation", "agent_a_imitation_seed4"}
    for road in "BCD":
        per = ev["roads"][road]
        assert {
            "passive",
            "skyhook",
            "skyhook-continuous",
            "skyhook-ideal",
            *AGENTS,
        } <= set(per)
        pareto = ev["pareto"][road]
        assert {
            "lqr-clipped@comfort",
            "lqr-rollout@comfort",
            "sh-add@reward",
            "skyhook-passive-ideal@comfort",
            "mrd-min",
        } <= set(pareto["controllers"])
        # The rollout law and the clipped linear law with a searched gain are causal baselines:
        # the first target weighs them; the latter's ideal variant is a reference.
        assert pareto["controllers"]["lqr-rollout@comfort"]["kind"] == "mr"
        assert pareto["controllers"]["linear-clipped@comfort"]["kind"] == "mr"
        assert pareto["controllers"]["linear-clipped-ideal@comfort"]["kind"] == "ideal"
        assert set(pareto["bound"]) == {"comfort"} and set(pareto["dominated_by"]) == {*AGENTS, *mean_names}
        # The mean over seeds is an agent of the comparison: its ratios are the mean of its members'.
        assert pareto["controllers"][mean_name]["kind"] == "agent"
        members = ev["seed_means"][mean_name]["roads"][road]["per_member"]
        for k, v in pareto["controllers"][mean_name]["vs_passive"].items():
            assert abs(v["mean"] - sum(m[k] for m in members.values()) / len(members)) < 1e-12
        assert members["agent_a_imitation"] == {
            k: v["mean"] for k, v in pareto["controllers"]["agent_a_imitation"]["vs_passive"].items()
        }
        assert per["skyhook"]["law"] in ("skyhook-onoff", "skyhook-continuous", "skyhook-ideal")
        assert "rms_body_acc_mps2" in per["agent_b"] and "change_vs_passive_pct" in per["agent_b"]
    rob = ev["robustness"]
    assert rob["n_plants"] == 2
    # Every law keeps its nominal design; the LQR re-designed per plant is a reference only.
    assert rob["kinds"]["lqr-clipped@comfort"] == "mr" and rob["kinds"]["lqr-clipped@comfort+plant"] == "oracle"
    assert rob["kinds"][rob["best_causal"]] == "mr" and rob["kinds"]["linear-clipped@comfort"] == "mr"
    assert "lqr-clipped@comfort+plant" in rob["paired"]["agent_b"]
    targets = {t["target"] for t in on_disk["control_targets"]}
    # The robustness targets compare each recipe's Agent B with its own Agent A.
    for name_a, name_b in ROBUST_PAIRS:
        assert f"2 plants: {name_b} mean body acc <= {name_a}'s" in targets
        assert f"2 plants: {name_b} worst case better than {name_a}'s" in targets
    assert any("dominated by no causal baseline" in t for t in targets) and any("bound" in t for t in targets)
    # Two seeds are fewer than the targets' five: the rows on the best agent are n/a, not met.
    best_rows = [t for t in on_disk["control_targets"] if "the best agent (mean of >= 5" in t["target"]]
    assert len(best_rows) == 3 + 2 * 2 and all(t["met"] is None for t in best_rows)
    assert "Issue 11's targets" in report and "pareto.png" in report
    for name in ("fig7_training_agent_a.png", "fig8_responses_C.png", "fig11_agents_C.png", "robustness_boxplots.png"):
        assert name in report and (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "agent_b_eval_log.csv").stat().st_size > 0
    assert on_disk["deployment"]["export"]["weights"]
    # Agent B is exported and its own evaluation log replayed: every f32 decision agrees.
    assert on_disk["deployment"]["replay_f32"]["agreement_fraction"] == 1.0
    # The integer-only file and its C are part of the deployment, and the runner replays it.
    dep = on_disk["deployment"]
    assert dep["export"]["weights"]["int8q"]["format_version"] == 2
    assert dep["replay_int8q"]["rows"] == dep["replay_f32"]["rows"]
    assert 0.0 < dep["replay_int8q"]["agreement_fraction"] <= 1.0
    for name in ("mrd_policy.h", "mrd_policy.c"):
        assert (tmp_path / "export_agent_b" / "c" / name).stat().st_size > 0
    assert "Damper used" in report and "integer-only" in report


def test_a_reused_agent_has_no_time_and_an_imitation_no_step_rate() -> None:
    from mrd.reproduce import training_line

    base = {"timesteps": 4096, "observation": "paper", "reward_form": "squared", "reward_scaling": "fixed"}
    # A reused agent (mrd reproduce run again into the same OUT) has no time of this run.
    reused = training_line("agent_a", {**base, "recipe": "ppo", "reused": True, "wall_s": None, "steps_per_s": None})
    assert "(reused)" in reused and "env-steps/s" not in reused
    fresh = training_line("agent_a", {**base, "recipe": "ppo", "reused": False, "wall_s": 61.4, "steps_per_s": 9876.0})
    assert "61 s in all, 9876 env-steps/s" in fresh
    report = {"teacher": "lqr-rollout", "teacher_gains": {}, "decisions": 1000, "student_agreement": 0.8}
    imitation = training_line(
        "agent_a_imitation",
        {
            **base,
            "recipe": "imitation",
            "reused": False,
            "wall_s": 30.0,
            "steps_per_s": 5.0,
            "warm_start_report": report,
        },
    )
    assert "30 s in all)" in imitation and "env-steps/s" not in imitation
    assert "from `lqr-rollout` (the [control] gains): 1000 decisions" in imitation and "80.0 %" in imitation
