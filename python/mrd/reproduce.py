"""``mrd reproduce``: the pipeline's main job, end to end.

identification (MRFO on the shipped rig data) -> Skyhook tuning -> baseline comparison ->
PPO Agent A (nominal plant) and Agent B (±20 % randomisation) -> evaluation (Tables 4-5,
Figures 7-11, robustness) -> export of Agent B (ONNX, f32, int8 and integer-only weights, C99) -> replay of its
evaluation log through ``policy-runner`` -> ``report.md`` and ``results.json``.

The budget sets the training length and the evaluation size (:data:`BUDGETS`)."""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from mrd.config import Config, default_config
from mrd.errors import ConfigError
from mrd.frequency import MIN_DURATION_S as FREQUENCY_MIN_DURATION_S
from mrd.frequency import plot_frequency
from mrd.io import atomic_write_text, json_ready
from mrd.plotting import plot_comparison, plot_histories, plot_skyhook_tuning
from mrd.runner import replay
from mrd.simulate import CONTROLLERS, RMS_METRICS, SimulationResult, simulate
from mrd.tuning import SEARCH_EVALUATIONS, tune_skyhook

#: Controllers in the comparison (``constant`` is a user tool, not a baseline).
BASELINES = [c for c in CONTROLLERS if c != "constant"]


def compare(
    roads: str = "BCD",
    duration_s: float = 120.0,
    seed: int = 1,
    config: Config | None = None,
    controllers: list[str] | None = None,
    progress: bool = True,
    skyhook_gains_nspm: dict[str, float] | None = None,
) -> dict[str, dict[str, SimulationResult]]:
    """Every baseline on every road, all on the same road realisation per class (same seed).
    ``skyhook_gains_nspm`` gives a tuned ``c_sky`` per Skyhook law."""
    cfg = default_config() if config is None else config
    names = BASELINES if controllers is None else controllers
    jobs = [(r, c) for r in roads for c in names]
    out: dict[str, dict[str, SimulationResult]] = {r: {} for r in roads}
    for road, ctrl in tqdm(jobs, desc="simulating", unit="run", disable=not progress):
        c = cfg
        if skyhook_gains_nspm and ctrl in skyhook_gains_nspm:
            c = {k: dict(v) for k, v in cfg.items()}
            c["control"]["skyhook_nspm"] = skyhook_gains_nspm[ctrl]
        out[road][ctrl] = simulate(ctrl, road_class=road, duration_s=duration_s, seed=seed, config=c, record=True)
    return out


def metrics_table(runs: dict[str, dict[str, SimulationResult]]) -> dict[str, dict[str, dict[str, float]]]:
    """``{road: {controller: metrics}}``."""
    return {road: {c: r.metrics for c, r in per.items()} for road, per in runs.items()}


def markdown_table(table: dict[str, dict[str, dict[str, float]]]) -> str:
    """The comparison as a Markdown table with % change against passive."""
    lines = [
        "| road | controller | RMS body acc. [m/s²] | Δ | RMS deflection [mm] | Δ | RMS dyn. tire load [N] | Δ |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for road, per in table.items():
        ref = per["passive"]
        for ctrl, m in per.items():
            cells = []
            for key, scale in zip(RMS_METRICS, (1.0, 1e3, 1.0), strict=True):
                delta = 100 * (m[key] / ref[key] - 1)
                cells += [f"{m[key] * scale:.4g}", "—" if ctrl == "passive" else f"{delta:+.1f} %"]
            lines.append(f"| {road} | {ctrl} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: The identified damper, written by the identification stage and used by every later one.
DAMPER_FILE = "damper.toml"


def _identification(out: Path, cfg: Config, progress: bool) -> dict[str, Any]:
    """Identify the damper from the shipped rig data (the documented default run), check it
    against the project's default damper, and draw Figure 3."""
    from mrd.identify import PARAMETER_NAMES, identify, read_rig_csv, write_damper_toml
    from mrd.plotting import plot_identification
    from mrd.rigdata import SHIPPED_FILE, shipped_rig_csv

    with shipped_rig_csv(SHIPPED_FILE) as path:
        tests = read_rig_csv(path)
    with tqdm(total=66, desc="identifying damper (MRFO)", unit="it", disable=not progress) as bar:
        result = identify(tests, "mrfo", 4000, 1, 30, cfg, progress=lambda _i, _b: bar.update(1))
    fitted = {k: dict(v) for k, v in cfg.items()}
    fitted["damper"].update(result.params)
    plot_identification(tests, fitted, out / "identification.png")
    same = all(cfg["damper"][k] == result.params[k] for k in PARAMETER_NAMES)
    # The fit as a file: what `mrd train --config damper.toml` (or any --config) reads.
    write_damper_toml(out / DAMPER_FILE, result, cfg, f"mrd/data/{SHIPPED_FILE}")
    return {**result.to_json(), "data": SHIPPED_FILE, "equals_default_damper": same, "file": DAMPER_FILE}


@dataclass(frozen=True)
class Budget:
    """How much work ``mrd reproduce`` does."""

    name: str
    #: Env steps per agent (one step = one 1 ms control period).
    timesteps: int
    eval_seeds: int
    eval_duration_s: float
    robustness_plants: int
    robustness_duration_s: float
    baseline_duration_s: float
    #: ``[train]`` overrides (tests use tiny networks and rollouts).
    train_overrides: dict[str, Any] = field(default_factory=dict)
    #: Weightings of the preview-optimal bound in the Pareto comparison.
    bound_weightings: tuple[str, ...] = ("comfort", "comfort-weighted", "balanced", "handling")
    #: Objectives ``O`` whose tuned clipped LQR is also run improved by stochastic rollout
    #: (``lqr-rollout@O``, a causal baseline of the Pareto comparison: the strongest causal law
    #: of this project at comfort, docs/results.md, ninth round). It costs about 0.67 CPU s per
    #: second of road, split over the cores.
    rollout_objectives: tuple[str, ...] = ("comfort",)
    #: Training seeds of each agent of :data:`SEEDED_AGENTS` (its own seed and the next ones):
    #: the targets' best agent is the mean over them, at least :data:`MIN_TARGET_SEEDS`.
    agent_seeds: int = 5
    #: Closed-loop runs per objective of the tuning's gain searches (``linear-clipped``,
    #: :data:`mrd.tuning.SEARCH_EVALUATIONS`).
    search_evaluations: int = SEARCH_EVALUATIONS


#: ``quick`` (2 000 episodes per PPO agent; about 1 h 50 min on the 2-core target with its 14 agents, docs/results.md);
#: ``paper`` trains 5 000 episodes per PPO agent, as the paper.
BUDGETS = {
    "quick": Budget("quick", 2_000_000, 5, 100.0, 50, 30.0, 120.0),
    # 5 000 episodes of 5 s at the agents' 5 ms period.
    "paper": Budget("paper", 5_000_000, 5, 100.0, 100, 60.0, 120.0),
    "smoke": Budget(
        "smoke",
        2048,
        1,
        1.0,
        2,
        0.5,
        2.0,
        {"num_envs": 4, "n_steps": 128, "batch_size": 128, "n_epochs": 1, "checkpoint_every": 1024},
        ("comfort",),
        agent_seeds=2,
        search_evaluations=8,
    ),
}

#: The second trained weighting (issue 11): Agent A with reward scales that weigh deflection and
#: tire load more (overrides by section; K1..K3 and C stay the paper's), trained as
#: ``agent_a2``. See docs/results.md for the sweep behind it.
SECOND_WEIGHTING: dict[str, dict[str, Any]] = {
    "train": {"recipe": "ppo"},
    "reward": {"deflection_scale_m": 0.04, "tire_load_scale_n": 600.0},
}
#: The paper's PPO agent (``[train] recipe = "ppo"``: the budget's ``timesteps`` of PPO after a
#: warm start from the tuned clipped LQR), trained as ``agent_a`` and ``agent_b``.
PPO: dict[str, dict[str, Any]] = {"train": {"recipe": "ppo"}}
#: The imitation agent (issue 11, docs/results.md, ninth and tenth rounds), ``mrd train``'s
#: default recipe: Agent A's actor fitted by DAgger to the causal ``lqr-rollout`` law at the
#: ``[control]`` defaults (the comfort-weighted clipped LQR improved by one step of stochastic
#: rollout), 20 passes over the labels per round, then one PPO update. PPO for longer walks back
#: to its reward's trade-off (ninth round), so this agent is the imitation's, not PPO's. Trained
#: as ``agent_a_imitation``.
IMITATION: dict[str, dict[str, Any]] = {"train": {"recipe": "imitation"}}


#: The second weighting of the imitation recipe (issue 11, docs/results.md, eleventh round):
#: the same DAgger from ``lqr-rollout``, with the teacher's clipped LQR weighted for road holding
#: (``[control]`` w_x 0.1, w_t 0.8, w_u 0.01 against w_a 1; the defaults are the comfort weights),
#: without the terminal charge: at these weights it gives 0.1-0.2 points more tire load, the
#: metric this weighting's target is short on (docs/results.md, nineteenth round). Trained as
#: ``agent_a2_imitation``.
SECOND_WEIGHTING_IMITATION: dict[str, dict[str, Any]] = {
    **IMITATION,
    "control": {
        "lqr_deflection_weight": 0.1,
        "lqr_tire_load_weight": 0.8,
        "lqr_force_weight": 0.01,
        "rollout_terminal_weight": 0.0,
    },
}


@dataclass(frozen=True)
class AgentRun:
    """One agent ``mrd reproduce`` trains."""

    #: "A" (nominal plant) or "B" (±20 % randomisation).
    agent: str
    #: Config overrides by section, such as ``{"reward": {...}}`` (not ``[damper]``).
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: None: the budget's ``timesteps`` (of PPO, with the "ppo" recipe). An int ``k``: a warm start of a tenth of the
    #: budget's ``timesteps`` decisions, then ``k`` PPO updates (``num_envs * n_steps`` steps
    #: each, at most the budget's ``timesteps``).
    ppo_updates: int | None = None


#: The agents ``mrd reproduce`` trains, by directory. Agent B is last: its evaluation log is
#: the one replayed through the runner. ``agent_b_imitation`` is the imitation recipe on Agent
#: B's randomised plants (the teacher's rollouts see each env's own plant; the student only its
#: observation).
AGENTS: dict[str, AgentRun] = {
    "agent_a": AgentRun("A", PPO),
    "agent_a2": AgentRun("A", SECOND_WEIGHTING),
    "agent_a_imitation": AgentRun("A", IMITATION, ppo_updates=1),
    "agent_a2_imitation": AgentRun("A", SECOND_WEIGHTING_IMITATION, ppo_updates=1),
    "agent_b_imitation": AgentRun("B", IMITATION, ppo_updates=1),
    "agent_b": AgentRun("B", PPO),
}
#: The agents trained at the budget's ``agent_seeds`` seeds, and evaluated as their mean
#: (``<name>-mean<n>``, :func:`mrd.evaluate.add_seed_mean`): ``mrd train``'s default recipe on
#: the nominal plant, and the paper's PPO there (dominated by no causal law on C and D as a
#: single seed, docs/results.md, eighteenth round). The extra seeds train into ``<name>_seed<k>/``.
SEEDED_AGENTS = ("agent_a_imitation", "agent_a")
#: Training seeds a mean needs to decide the targets on the best agent (issue 11: "mean of
#: >= 5 seeds"); a smaller budget reports them as n/a.
MIN_TARGET_SEEDS = 5
#: The single-seed agents the targets on the best agent also report (the second weighting has
#: its own row); only the means over seeds decide them.
BEST_AGENT_CANDIDATES = ("agent_a", "agent_a_imitation", "agent_b", "agent_b_imitation")
#: The agents the second-weighting target is measured on, each in its own row.
SECOND_WEIGHTING_AGENTS = ("agent_a2", "agent_a2_imitation")
#: The (Agent A, Agent B) pairs of one training recipe that the robustness targets compare: the
#: paper's PPO, and the imitation.
ROBUST_PAIRS = (("agent_a", "agent_b"), ("agent_a_imitation", "agent_b_imitation"))


def replica_dir(agent: str, seed: int) -> str:
    """The directory of ``agent`` trained at another ``seed`` (for the mean over seeds)."""
    return f"{agent}_seed{seed}"


def _settings(run_config: str) -> list[str]:
    """The lines of a run's config.toml that decide its result (``checkpoint_every`` only
    decides how often it is saved: a run saved every 50 000 steps is the same run)."""
    return [line for line in run_config.splitlines() if not line.startswith("checkpoint_every =")]


def _train_agent(
    out: Path,
    run: AgentRun,
    budget: Budget,
    seed: int,
    progress: bool,
    damper: dict[str, float],
) -> dict[str, Any]:
    """Train one agent into ``out`` (reusing a finished run of the same settings) on the
    ``[damper]`` ``damper`` (the identified one), with the run's config overrides by section
    (``[train]`` keys of the budget win)."""
    from mrd.train import run_toml, train, train_config_from_data

    sections = {name: dict(table) for name, table in run.overrides.items()}
    if "damper" in sections:
        raise ValueError("agent overrides: [damper] is the identified damper's")
    data = {**sections, "damper": dict(damper)}
    timesteps: dict[str, int] = {"timesteps": budget.timesteps}
    if run.ppo_updates is not None:
        # The warm start gets a tenth of the budget (at quick the recipe's 200 000), PPO only its updates.
        tc0, _ = train_config_from_data(data, f"agent {out.name}", agent=run.agent, **budget.train_overrides)
        per_update = tc0.num_envs * tc0.n_steps
        timesteps = {
            "timesteps": min(budget.timesteps, run.ppo_updates * per_update),
            "warm_start_decisions": budget.timesteps // 10,
        }
    tc, env_cfg = train_config_from_data(
        data,
        f"agent {out.name}",
        agent=run.agent,
        seed=seed,
        **timesteps,
        **budget.train_overrides,
    )
    model = out / "model.zip"
    same = (out / "config.toml").is_file() and _settings(
        (out / "config.toml").read_text(encoding="utf-8")
    ) == _settings(run_toml(tc, env_cfg))
    setup = {
        # The plant the agent is trained on is the identified damper (checked, not assumed).
        "damper_is_identified": all(env_cfg["damper"][k] == v for k, v in damper.items()),
        "observation": env_cfg["env"]["observation"],
        "reward_form": env_cfg["reward"]["form"],
        "reward_scaling": env_cfg["reward"]["scaling"],
        "road_classes": env_cfg["env"]["road_classes"],
        "recipe": tc.recipe,
        "warm_start": tc.warm_start,
    }
    if model.exists() and same:
        return {
            "dir": out.name,
            "timesteps": tc.timesteps,
            "reused": True,
            "wall_s": None,
            "steps_per_s": None,
            **setup,
            "warm_start_report": _warm_start_report(out),
        }
    # An interrupted run of the same settings continues from its checkpoint (bit-identically);
    # anything else in the directory is another run and is moved aside, not deleted.
    resume = same and (out / "checkpoint.zip").is_file()
    if out.exists() and not resume:
        aside = out.with_name(f"{out.name}.old-{time.strftime('%Y%m%d-%H%M%S')}")
        out.rename(aside)
    t0 = time.perf_counter()
    train(out, tc, env_cfg, resume=resume, progress=progress)
    wall = time.perf_counter() - t0
    return {
        "dir": out.name,
        "timesteps": tc.timesteps,
        "reused": False,
        "wall_s": wall,
        "steps_per_s": tc.timesteps / wall,
        **setup,
        "warm_start_report": _warm_start_report(out),
    }


def _warm_start_report(run: Path) -> dict[str, Any] | None:
    """The run's ``warm_start.json`` (None for a run trained from scratch)."""
    path = run / "warm_start.json"
    if not path.is_file():
        return None
    report: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return report


def reproduce(
    out_dir: str | Path = "report",
    budget: str | Budget = "quick",
    seed: int = 1,
    progress: bool = True,
    runner: str | Path | None = None,
) -> dict[str, Any]:
    """Run the whole pipeline at ``budget`` and write ``report.md``, ``results.json`` and the
    figures into ``out_dir``; returns the ``results.json`` object. The replay runs through the
    ``policy-runner`` binary ``runner``, else the one on ``PATH``, else the same Rust code in
    process (:mod:`mrd.runner`)."""
    from mrd.evaluate import (
        add_seed_mean,
        evaluate,
        evaluation_config,
        pareto_baselines,
        pareto_text,
        robust_baselines,
        robustness,
        tables_text,
    )
    from mrd.plotting import plot_evaluation_figures, plot_pareto, plot_robustness
    from mrd.tuning import tune_baselines

    b = BUDGETS[budget] if isinstance(budget, str) else budget
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    cfg = default_config()
    ident = _identification(out, cfg, progress)
    # The identified damper is the plant of every later stage: the baselines and their tuning
    # here, the agents' training (their config.toml), and through it the evaluation, the
    # robustness study and the export.
    cfg["damper"].update(ident["params"])
    # Tune on other road realisations than the comparison's (seeds offset by 100).
    tuning = tune_skyhook("CD", seeds=(seed + 100, seed + 101), config=cfg, progress=progress)
    plot_skyhook_tuning(tuning, out / "skyhook_tuning.png")
    runs = compare(
        "BCD",
        duration_s=b.baseline_duration_s,
        seed=seed,
        config=cfg,
        progress=progress,
        skyhook_gains_nspm=tuning.best_gain_nspm,
    )
    table = metrics_table(runs)
    plot_comparison(table, out / "baselines_vs_passive.png")
    for road in runs:
        shown = [runs[road][c] for c in ("passive", "mrd-max", "skyhook", "skyhook-onoff")]
        plot_histories(shown, out / f"histories_{road}.png", window_s=3.0)

    training = {name: _train_agent(out / name, run, b, seed, progress, cfg["damper"]) for name, run in AGENTS.items()}
    for name in AGENTS:
        shutil.copyfile(out / name / "training_curve.png", out / f"fig7_training_{name}.png")
    # The same training at the next seeds, for the targets' mean over seeds.
    replicas = {
        name: {
            d: _train_agent(out / d, AGENTS[name], b, seed + k, progress, cfg["damper"])
            for k in range(1, b.agent_seeds)
            for d in [replica_dir(name, seed + k)]
        }
        for name in SEEDED_AGENTS
    }
    models = [out / name / "model.zip" for name in AGENTS]
    log = out / "agent_b_eval_log.csv"
    # Agents and baselines are compared at the agents' control period (Agent A's physics; the
    # second weighting differs in [train], [control] and [reward] only, none of them physics),
    # with every law re-tuned there.
    ev_cfg = evaluation_config(models[:1])
    tune_seeds = (seed + 100, seed + 101)
    ev_tuning = tune_skyhook("CD", seeds=tune_seeds, config=ev_cfg, progress=progress)
    base_tuning = tune_baselines(
        seeds=tune_seeds, config=ev_cfg, progress=progress, search_evaluations=b.search_evaluations
    )
    baselines = pareto_baselines(base_tuning, ev_cfg)
    ev = evaluate(
        models,
        roads="BCD",
        seeds=list(range(1, b.eval_seeds + 1)),
        duration_s=b.eval_duration_s,
        config=ev_cfg,
        skyhook_gains_nspm=ev_tuning.best_gain_nspm,
        progress=progress,
        log_out=log,
        baselines=baselines,
        bound_weightings=b.bound_weightings,
        rollout_objectives=b.rollout_objectives,
        names=list(AGENTS),
        frequency=b.eval_duration_s >= FREQUENCY_MIN_DURATION_S,
    )
    for name, reps in replicas.items():
        add_seed_mean(ev, name, {d: out / d / "model.zip" for d in reps}, progress)
    robustness(
        ev,
        models,
        b.robustness_plants,
        "C",
        b.robustness_duration_s,
        progress=progress,
        baselines=robust_baselines(baselines),
    )
    figures = plot_evaluation_figures(ev.histories, "C", out)
    assert ev.robustness is not None
    plot_robustness(ev.robustness, out / "robustness_boxplots.png")
    evaluation = ev.table()
    evaluation["skyhook_tuning"] = ev_tuning.to_json()
    evaluation["baseline_tuning"] = base_tuning.to_json()
    plot_comparison(evaluation["roads"], out / "table5_change_vs_passive.png")
    plot_pareto(evaluation["pareto"], out / "pareto.png", f"{b.eval_seeds} road seeds x {b.eval_duration_s:g} s")
    frequency_figures = [
        p.name
        for road, per in ev.spectra.items()
        for p in plot_frequency(per, road, float(ev_cfg["road"]["speed_mps"]), 1, out)
    ]

    deployment: dict[str, Any] = {}
    try:
        from mrd.export import export_all
    except ImportError as e:  # onnx missing from a hand-made environment
        deployment["skipped"] = f"export unavailable: {e}"
    else:
        # A failure here is reported in results.json and report.md, not allowed to lose them.
        exp_dir = out / "export_agent_b"
        try:
            # f32 and int8 (v1), and the integer-only v2 file with its generated C (issue 15).
            deployment["export"] = export_all(out / "agent_b" / "model.zip", exp_dir, c_dir=exp_dir / "c")
            deployment["replay_f32"] = replay(exp_dir / "weights.bin", log, out / "agent_b_runner_actions.csv", runner)
            deployment["replay_int8"] = replay(
                exp_dir / "weights-int8.bin", log, out / "agent_b_runner_actions_int8.csv", runner
            )
            deployment["replay_int8q"] = replay(
                exp_dir / "weights-int8q.bin", log, out / "agent_b_runner_actions_int8q.csv", runner
            )
        except (RuntimeError, ConfigError, OSError) as e:
            deployment["error"] = str(e)

    results = {
        "budget": asdict(b),
        "identification": ident,
        "skyhook_tuning": tuning.to_json(),
        "baselines": {
            "duration_s": b.baseline_duration_s,
            "seed": seed,
            "speed_mps": cfg["road"]["speed_mps"],
            "roads": table,
        },
        "training": training,
        "training_replicas": {d: t for reps in replicas.values() for d, t in reps.items()},
        "evaluation": evaluation,
        "control_targets": control_targets(evaluation),
        "deployment": deployment,
        "config": cfg,
        "wall_s": time.perf_counter() - t_start,
    }
    results = dict(json_ready(results))  # NaN (a CI over one seed) as null: strict JSON
    atomic_write_text(out / "results.json", json.dumps(results, indent=2, allow_nan=False) + "\n")
    report = _report(
        results,
        cfg,
        tables_text(evaluation),
        [f.name for f in figures],
        pareto_text(evaluation),
        frequency_markdown(evaluation, frequency_figures),
    )
    atomic_write_text(out / "report.md", report)
    return results


def _targets(ev: dict[str, Any]) -> list[str]:
    """The issue's targets, measured."""
    lines = ["| target | measured | met |", "| --- | --- | --- |"]
    roads = ev["roads"]
    acc = "rms_body_acc_mps2"

    def row(name: str, value: str, ok: bool) -> None:
        lines.append(f"| {name} | {value} | {'yes' if ok else '**no**'} |")

    if "D" in roads:
        d = roads["D"]
        for agent in ("agent_a", "agent_b"):
            if agent in d:
                rp = d[agent][acc] / d["passive"][acc]
                rs = d[agent][acc] / d["skyhook"][acc]
                row(f"D: {agent} body acc ≤ 0.502 x passive", f"{rp:.3f} x", rp <= 0.502)
                row(f"D: {agent} body acc ≤ 0.776 x best Skyhook ({d['skyhook']['law']})", f"{rs:.3f} x", rs <= 0.776)
    for road in ("B", "C"):
        if road in roads and "agent_a" in roads[road]:
            r = roads[road]
            better = r["agent_a"][acc] < min(r["passive"][acc], r["skyhook"][acc])
            row(f"{road}: agent_a body acc below passive and Skyhook", f"{r['agent_a'][acc]:.3f} m/s²", better)
    for road, r in roads.items():
        if "agent_a" in r:
            for k in ("rms_suspension_deflection_m", "rms_dynamic_tire_load_n"):
                ratio = r["agent_a"][k] / r["passive"][k]
                row(f"{road}: agent_a {k} ≤ passive", f"{ratio:.3f} x", ratio <= 1.0)
    if "C" in roads and "agent_b" in roads["C"]:
        for road, r in roads.items():
            if "agent_b" in r:
                diff = r["agent_b"][acc] / r["agent_a"][acc] - 1
                row(f"{road}: agent_b within 5 % of agent_a (body acc)", f"{100 * diff:+.1f} %", abs(diff) <= 0.05)
    rob = ev.get("robustness")
    if rob:
        c = rob["controllers"]
        if "agent_a" in c and "agent_b" in c:
            a, b = c["agent_a"][acc]["mean"], c["agent_b"][acc]["mean"]
            row("±20 % plants: agent_b mean body acc below agent_a", f"{b:.3f} vs {a:.3f} m/s²", b < a)
            w = c["agent_b"]["beats_skyhook_fraction"]
            row("±20 % plants: agent_b beats Skyhook on ≥ 95 %", f"{100 * w:.0f} %", w >= 0.95)
    return lines


def best_all_better(controllers: dict[str, dict[str, Any]]) -> tuple[str, float] | None:
    """The causal MR law (a kind of :data:`mrd.pareto.CAUSAL_KINDS`) of one road's Pareto block
    with the lowest body-acc ratio among those below passive on all three metrics (means over
    seeds), and that ratio; None when there is none."""
    from mrd.pareto import CAUSAL_KINDS, best_body_acc_within, means

    pts = {n: means(e["vs_passive"]) for n, e in controllers.items() if e.get("kind") in CAUSAL_KINDS}
    below = math.nextafter(1.0, 0.0)  # "below passive" is a ratio < 1; the helper takes <= limits
    found = best_body_acc_within(pts, below, below)
    return found if found is not None and found[1] < 1 else None


def reachable_all_better(pareto: dict[str, Any]) -> str:
    """What the causal laws reach on the second-weighting target, road by road: the most
    comfortable one better than passive on all three (its body acc change)."""
    parts = []
    for road, p in pareto.items():
        found = best_all_better(p["controllers"])
        parts.append(f"{road}: none" if found is None else f"{road}: {found[0]} {100 * (found[1] - 1):+.1f} %")
    return " (the most comfortable causal law better than passive on all three: " + "; ".join(parts) + ")"


def control_targets(ev: dict[str, Any]) -> list[dict[str, Any]]:
    """Issue 11's targets, measured on ``ev`` (the evaluation table with its ``pareto`` block
    and robustness): one ``{"target", "measured", "met"}`` per line."""
    from mrd.evaluate import LINEAR_PREFIX, ROLLOUT_PREFIX
    from mrd.pareto import METRICS, means

    out: list[dict[str, Any]] = []

    def row(target: str, measured: str, met: bool | None) -> None:
        out.append({"target": target, "measured": measured, "met": met})

    pareto = ev.get("pareto", {})
    # The means over >= MIN_TARGET_SEEDS training seeds decide the targets on the best agent;
    # the single-seed agents are reported beside them. Without such a mean the rows are n/a.
    seed_means = ev.get("seed_means", {})
    deciding = [m for m, g in seed_means.items() if g["n_seeds"] >= MIN_TARGET_SEEDS]
    singles = [a for a in BEST_AGENT_CANDIDATES if any(a in p["controllers"] for p in pareto.values())]
    shown = [*seed_means, *singles]
    best_agent = f"the best agent (mean of >= {MIN_TARGET_SEEDS} training seeds)"

    def verdict(met: bool) -> bool | None:
        return met if deciding else None

    for road in ("B", "C", "D"):
        p = pareto.get(road)
        if p is None:
            continue
        free = [a for a in deciding if a in p["dominated_by"] and not p["dominated_by"][a]]
        doms = "; ".join(f"{a} by {', '.join(p['dominated_by'][a]) or 'none'}" for a in shown if a in p["dominated_by"])
        row(f"{road}: {best_agent} is dominated by no causal baseline through the MR damper", doms, verdict(bool(free)))
    for road in ("C", "D"):
        p = pareto.get(road)
        if p is None:
            continue
        pts = {n: means(e["vs_passive"]) for n, e in p["controllers"].items()}
        lqr = [n for n in pts if n.startswith("lqr-clipped@")]
        if not lqr:
            continue
        best = min(lqr, key=lambda n: pts[n][0])

        def margin(n: str, best: str = best, pts: dict[str, Any] = pts) -> float | None:
            """``n``'s body-acc margin below ``best``, where it is no worse on the other two."""
            p_n, p_b = pts[n], pts[best]
            return p_b[0] - p_n[0] if p_n[1] <= p_b[1] and p_n[2] <= p_b[2] else None

        margins = {a: margin(a) for a in shown if a in pts}

        def said(a: str, m: float | None, best: str = best) -> str:
            if m is None:
                return f"{a}: worse deflection or tire load than {best}"
            return f"{a}: body acc {100 * abs(m):.1f} points {'below' if m >= 0 else 'above'} {best}"

        decided = [m for a, m in margins.items() if a in deciding and m is not None]
        # What a causal law reaches on the same comparison: the rollout laws (full plant state,
        # an exact model, sampled road futures) and the clipped linear laws with a searched
        # gain are the strongest of this project.
        reference = [said(n, margin(n)) for n in sorted(pts) if n.startswith((ROLLOUT_PREFIX, LINEAR_PREFIX))]
        row(
            f"{road}: {best_agent} has >= 3 points lower body acc than the best clipped LQR at no worse "
            "deflection and tire load",
            "; ".join(said(a, m) for a, m in margins.items())
            + f" ({best}: {' / '.join(f'{v:.3f}' for v in pts[best])} x passive)"
            + (f" [causal reference, the strongest causal laws: {', '.join(reference)}]" if reference else ""),
            verdict(bool(decided) and max(decided) >= 0.03),
        )
        fracs = {a: p["gap_to_bound"][a]["fraction"] for a in shown if a in p["gap_to_bound"]}
        known = [f for a, f in fracs.items() if a in deciding and f is not None]

        def gap_said(a: str, f: float | None, p: dict[str, Any] = p) -> str:
            if f is None:
                return f"{a}: n/a"
            g = p["gap_to_bound"][a]
            reach = (
                f" (half needs {g['half_gap_body_acc']:.3f}; causal floor {g['causal_floor']:.3f})"
                if a in deciding and g.get("causal_floor") is not None and g.get("half_gap_body_acc") is not None
                else ""
            )
            return f"{a}: {100 * f:.0f} %{reach}"

        row(
            f"{road}: {best_agent} closes >= 50 % of the body-acc gap between the best causal baseline and the bound",
            "; ".join(gap_said(a, f) for a, f in fracs.items()) or "n/a",
            verdict(bool(known) and max(known) >= 0.5),
        )
    for agent in SECOND_WEIGHTING_AGENTS:
        second = [
            (road, means(p["controllers"][agent]["vs_passive"]))
            for road, p in pareto.items()
            if agent in p["controllers"]
        ]
        if second:
            row(
                f"a second weighting ({agent}) better than passive on all three metrics, "
                "body acc <= -10 % (every road)",
                "; ".join(f"{r}: " + " / ".join(f"{100 * (v - 1):+.1f} %" for v in m) for r, m in second)
                + reachable_all_better(pareto),
                all(m[0] <= 0.90 and m[1] < 1 and m[2] < 1 for _, m in second),
            )
    rob = ev.get("robustness") or {}
    c = rob.get("controllers", {})
    acc = METRICS[0]
    for name_a, name_b in ROBUST_PAIRS:
        if name_a not in c or name_b not in c:
            continue
        a, b = c[name_a], c[name_b]
        row(
            f"{rob['n_plants']} plants: {name_b} mean body acc <= {name_a}'s",
            f"{b[acc]['mean']:.3f} vs {a[acc]['mean']:.3f} m/s²",
            b[acc]["mean"] <= a[acc]["mean"],
        )
        row(
            f"{rob['n_plants']} plants: {name_b} worst case better than {name_a}'s",
            f"{b['worst'][acc]:.3f} vs {a['worst'][acc]:.3f} m/s²",
            b["worst"][acc] < a["worst"][acc],
        )
        if "paired" in rob:
            best = rob["best_causal"]
            w = rob["paired"][name_b][best]
            row(
                f"{rob['n_plants']} plants: {name_b} beats the best causal baseline ({best}) on >= 90 %, paired",
                f"{100 * w:.0f} %",
                w >= 0.9,
            )
    cpu = ev.get("bound_cpu_s", {})
    if cpu:
        worst = max(cpu.items(), key=lambda kv: kv[1])
        size = f"{len(ev['seeds'])} seeds x {ev['duration_s']:g} s"
        row(
            f"the preview bound on {size} of one road and weighting takes <= 60 s on one core",
            f"{worst[1]:.1f} s at most ({worst[0]})",
            worst[1] <= 60.0 if len(ev["seeds"]) >= 5 else None,
        )
    return out


def seed_means_markdown(evaluation: dict[str, Any]) -> list[str]:
    """The report's lines on each mean over training seeds: what it is, and per road each
    seed's ratios to passive with their spread."""
    from mrd.pareto import METRICS

    lines: list[str] = []
    for name, g in evaluation.get("seed_means", {}).items():
        lines += [
            f"`{name}` is the mean of {g['n_seeds']} trainings of `{g['agent']}` at consecutive seeds "
            f"({', '.join(f'`{m}`' for m in g['members'])}): on each road seed, the mean of their RMS values. "
            f"It decides the targets on the best agent (they ask for a mean of >= {MIN_TARGET_SEEDS} seeds). "
            "Each seed on its own, ratios to passive (body acc / deflection / tire load):",
            "",
            "| road | " + " | ".join(g["members"]) + " | mean ± 95 % CI over seeds | worst |",
            "| --- |" + " ---: |" * (len(g["members"]) + 2),
        ]
        for road, r in g["roads"].items():
            cells = [" / ".join(f"{r['per_member'][m][k]:.3f}" for k in METRICS) for m in g["members"]]
            over = " / ".join(
                f"{v['mean']:.3f}"
                + ("" if v["ci95"] is None or not math.isfinite(v["ci95"]) else f" ± {v['ci95']:.3f}")
                for v in (r["over_members"][k] for k in METRICS)
            )
            worst = " / ".join(f"{r['worst'][k]:.3f}" for k in METRICS)
            lines.append(f"| {road} | " + " | ".join(cells) + f" | {over} | {worst} |")
        lines.append("")
    return lines


def targets_markdown(rows: list[dict[str, Any]]) -> list[str]:
    """The targets as a markdown table with met / missed."""
    lines = ["| target | measured | met |", "| --- | --- | --- |"]
    verdict = {True: "met", False: "**missed**", None: "n/a (budget too small)"}
    lines += [f"| {r['target']} | {r['measured']} | {verdict[r['met']]} |" for r in rows]
    return lines


def frequency_markdown(evaluation: dict[str, Any], figures: list[str]) -> list[str]:
    """The report's frequency-response section: band tables and figures, or why there are none."""
    from mrd.frequency import band_table_text

    lines = ["## Frequency responses (issue 14)", ""]
    freq = evaluation.get("frequency")
    if not freq:
        return [
            *lines,
            f"Not computed: the frequency analysis needs at least {FREQUENCY_MIN_DURATION_S:g} s per run; this "
            f"budget records {evaluation['duration_s']:g} s.",
            "",
        ]
    lines += [
        "Road seed 1 of each class, every controller of Tables 4-5: Welch PSDs, H1 transmissibilities from the "
        "road velocity, and the change of each output's RMS per third-octave band against passive "
        "(`results.json` → `evaluation.frequency` has all three outputs).",
        "",
    ]
    for road, f in freq.items():
        lines += [band_table_text(f, road), ""]
    lines += [f"![{f}]({f})" for f in figures]
    return [*lines, ""]


def training_line(agent: str, t: dict[str, Any]) -> str:
    """The report's line on one trained agent (``t``: its entry of results.json ``training``)."""
    if t["reused"]:  # trained by an earlier run: its time is not this run's
        speed = "reused"
    else:
        # An imitation's wall time is mostly its teacher's labels, so a PPO step rate would mislead.
        rate = "" if t.get("recipe") == "imitation" else f", {t['steps_per_s']:.0f} env-steps/s"
        speed = f"{t['wall_s']:.0f} s in all{rate}"
    line = (
        f"- Agent {agent}: {t['timesteps']} steps ({speed}); observation `{t.get('observation')}`, "
        f"reward form `{t.get('reward_form')}`, scaling `{t.get('reward_scaling')}`, "
        f"training roads {t.get('road_classes')}"
    )
    ws = t.get("warm_start_report")
    if ws:
        gains = ", ".join(f"{k} {v:g}" for k, v in ws.get("teacher_gains", {}).items()) or "the [control] gains"
        line += (
            f"; warm start from `{ws['teacher']}` ({gains}): {ws['decisions']} decisions, the actor "
            f"agrees with its teacher on {100 * ws['student_agreement']:.1f} % of the states it visits"
        )
    return line + "."


def _report(
    results: dict[str, Any],
    cfg: Config,
    tables: str,
    figures: list[str],
    pareto: str = "",
    frequency: Sequence[str] = (),
) -> str:
    ident = results["identification"]
    tuning = results["skyhook_tuning"]
    ev = results["evaluation"]
    b = results["budget"]
    # Every trained agent: the six, then the seeded agents' other seeds.
    trained = {**results["training"], **results.get("training_replicas", {})}
    train_lines = [training_line(a, t) for a, t in trained.items()]
    dep = results["deployment"]
    dep_lines: list[str] = []
    if "export" in dep:
        w = dep["export"]["weights"]
        dep_lines.append(
            "Agent B exported to `export_agent_b/` (ONNX, f32 and int8 weights, the integer-only v2 file "
            "`weights-int8q.bin` and its C in `export_agent_b/c/`): "
            + ", ".join(f"{k} {v['bytes']} bytes" for k, v in w.items() if isinstance(v, dict) and "bytes" in v)
            + "."
        )
        for k in ("replay_f32", "replay_int8", "replay_int8q"):
            if k in dep:
                dep_lines.append(f"- `policy-runner` {k}: `{json.dumps(dep[k])}`")
        q = w.get("int8q", {}).get("vs_f32")
        if q:
            # The target is on closed-loop states (what the controller meets); the export's
            # uniform random states, far outside them, are a stress test reported beside it.
            policy = q["by_source"].get("closed_loop_policy", q["argmax_agreement"])
            ok = policy >= 0.99
            dep_lines.append(
                f"- integer-only (v2) vs f32 argmax on the export's closed-loop states of the policy: "
                f"{100 * policy:.2f} % (target 99 %{'' if ok else ', **missed**'}); on all {q['states']} check "
                f"states, uniform random ones included: {100 * q['argmax_agreement']:.2f} %"
            )
        if "error" in dep:
            dep_lines.append(f"- **failed**: {dep['error']}")
    else:
        dep_lines.append(f"Not completed: {dep.get('skipped') or dep.get('error')}")
    for k, label in (("replay_f32", "f32"), ("replay_int8", "int8"), ("replay_int8q", "integer-only")):
        r = dep.get(k, {})
        if "agreement_fraction" in r:
            need = 1.0 if label == "f32" else 0.99
            ok = r["agreement_fraction"] >= need
            dep_lines.append(
                f"- runner {label} replay of the evaluation log: {r['agreements']} of {r['compared']} decisions agree "
                f"({100 * r['agreement_fraction']:.3f} %; target {100 * need:.0f} %{'' if ok else ', **missed**'})"
            )
    rob = ev.get("robustness", {})
    robust_lines = []
    for a, wins in rob.get("paired", {}).items():
        c = rob["controllers"][a]
        robust_lines.append(
            f"- {a}: mean body acc. {c['rms_body_acc_mps2']['mean']:.3f} m/s², "
            f"worst {c['worst']['rms_body_acc_mps2']:.3f}; "
            "lower than, paired per plant: " + ", ".join(f"{b} {100 * w:.0f} %" for b, w in wins.items())
        )
    if robust_lines:
        oracle = [n for n, k in rob.get("kinds", {}).items() if k == "oracle"]
        note = (
            f" Every controller keeps its nominal design; {', '.join(f'`{n}`' for n in oracle)} is the same law "
            "re-designed for each plant (the plant known), a reference, not a baseline."
            if oracle
            else ""
        )
        robust_lines = [f"Best causal baseline over the plants: `{rob['best_causal']}`.{note}", "", *robust_lines, ""]
    return "\n".join(
        [
            "# MR-damper suspension: identification, PPO control and deployment",
            "",
            f"Budget `{b['name']}`: {b['timesteps']} env steps per agent; evaluation on {b['eval_seeds']} road seeds "
            f"x {b['eval_duration_s']:g} s per class; {b['robustness_plants']} perturbed plants. "
            f"Wall time {results['wall_s'] / 60:.1f} min.",
            "",
            "## Damper identification",
            "",
            f"MRFO ({ident['evaluations']} evaluations, seed {ident['seed']}) on the synthetic rig data "
            f"`mrd/data/{ident['data']}` (shipped, synthetic): RMS force error {ident['fitness_kn'] * 1e3:.1f} N = "
            f"{100 * ident['relative_fitness']:.2f} % of the largest measured force "
            f"({ident['max_force_kn'] * 1e3:.0f} N; paper: 0.241 kN, about 4 %). The identified parameters "
            + ("are" if ident["equals_default_damper"] else "are **not**")
            + " the project's default damper.",
            "",
            f"**Damper used:** the identified one, written to `{ident.get('file', DAMPER_FILE)}`, is the plant "
            "of every later stage: the baselines and their tuning, the training of "
            + ", ".join(
                f"{name} ({'its' if t.get('damper_is_identified') else '**not** its'} config.toml holds it)"
                for name, t in trained.items()
            )
            + ", and through the agents' config the evaluation, the robustness study and the export.",
            "",
            "![identified model vs rig data](identification.png)",
            "",
            "## Skyhook tuning and baselines (default 1 ms control period)",
            "",
            "c_sky sweep on other road realisations (classes C and D): "
            + ", ".join(f"`{law}` c_sky = {g:g} N·s/m" for law, g in tuning["best_gain_nspm"].items())
            + ".",
            "",
            "![Skyhook gain sweep](skyhook_tuning.png)",
            "",
            markdown_table(results["baselines"]["roads"]),
            "",
            "![baselines against passive](baselines_vs_passive.png)",
            "",
            *[f"![time histories, class {r}](histories_{r}.png)" for r in results["baselines"]["roads"]],
            "",
            "## PPO training (Figure 7)",
            "",
            *train_lines,
            "",
            *[f"![training {name}](fig7_training_{name}.png)" for name in results["training"]],
            "",
            "## Evaluation on the nominal plant (Tables 4 and 5)",
            "",
            f"Common roads: seeds 1..{b['eval_seeds']} per class, {cfg['road']['speed_mps']:g} m/s, "
            f"control period {ev['control_period_s'] * 1e3:g} ms (the agents' period) for every controller; "
            "Skyhook re-tuned at that period: "
            + ", ".join(f"`{law}` c_sky = {g:g} N·s/m" for law, g in ev["skyhook_gains_nspm"].items())
            + ". `skyhook` is the best tuned Skyhook law per road.",
            "",
            tables,
            "",
            "![change against passive](table5_change_vs_passive.png)",
            "",
            *[f"![{f}]({f})" for f in figures],
            "",
            *frequency,
            "## Pareto comparison and the preview-optimal bound (issue 11)",
            "",
            "`agent_a2` is Agent A trained with the second weighting "
            + ", ".join(f"`[{section}]` {table}" for section, table in SECOND_WEIGHTING.items())
            + ". `agent_a_imitation` is Agent A's actor fitted by DAgger to the causal `lqr-rollout` "
            "law, then one PPO update: an imitation, not PPO's own result; `agent_b_imitation` the same "
            "on Agent B's randomised plants, and `agent_a2_imitation` the same with the teacher weighted "
            "for road holding ("
            + ", ".join(f"`{k}` {v:g}" for k, v in SECOND_WEIGHTING_IMITATION["control"].items())
            + "). Every law is "
            "tuned on road seeds "
            + ", ".join(map(str, ev.get("baseline_tuning", {}).get("seeds", [])))
            + " of classes C and D, once for comfort and once for the training reward.",
            "",
            pareto,
            "",
            *seed_means_markdown(ev),
            "![Pareto plane](pareto.png)",
            "",
            "Issue 11's targets:",
            "",
            *targets_markdown(results["control_targets"]),
            "",
            "## Robustness (±20 % on m_s, m_u, k_s, k_t)",
            "",
            *robust_lines,
            *[
                f"- {n}: body acc. {e['rms_body_acc_mps2']['mean']:.3f} ± {e['rms_body_acc_mps2']['std']:.3f} m/s²"
                + (
                    f", beats Skyhook on {100 * e['beats_skyhook_fraction']:.0f} % of plants"
                    if "beats_skyhook_fraction" in e
                    else ""
                )
                for n, e in rob.get("controllers", {}).items()
            ],
            "",
            "![robustness](robustness_boxplots.png)",
            "",
            "## Targets of issue 5 (the paper's claims)",
            "",
            *_targets(ev),
            "",
            "## Deployment",
            "",
            *dep_lines,
            "",
            "Every number here is in `results.json`.",
            "",
        ]
    )
