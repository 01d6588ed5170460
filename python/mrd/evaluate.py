"""``mrd evaluate``: trained agents against passive and the tuned Skyhook laws (paper Tables 4
and 5, Figures 8 to 11) and the robustness study over perturbed plants.

Every controller runs on the same seeded road realisations: road seed ``s`` of class ``R``
is the road ``mrd simulate --road R --seed s`` sees, for the baselines (simulated by
:func:`mrd.simulate.simulate`) and for the agents (stepped in Rust by ``_core.ClosedLoop``,
with torch choosing the action at every control period). Metrics are taken after
``[sim] warmup_s``.
"""

from __future__ import annotations

import math
import os
import re
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from mrd import _core
from mrd.config import Config, default_config
from mrd.errors import ConfigError
from mrd.io import atomic_open
from mrd.simulate import RMS_METRICS, SimulationResult, simulate

#: Every observable, in the order of ``ClosedLoop.observations()`` (defined in ``mrd-core``).
OBSERVATION_NAMES: tuple[str, ...] = tuple(_core.observation_names())
#: ``[env] observation`` kinds and their component counts.
OBSERVATION_KINDS: dict[str, int] = dict(_core.observation_kinds())

Predict = Callable[[npt.NDArray[np.float32]], npt.NDArray[np.int64]]

#: Skyhook laws compared (``mrd simulate`` controller name -> name in the tables); the best
#: of them per road is also reported as ``skyhook``.
SKYHOOK_LAWS = {"skyhook-onoff": "skyhook-onoff", "skyhook": "skyhook-continuous", "skyhook-ideal": "skyhook-ideal"}
#: Laws of the Pareto comparison (issue 11) that have gains, each tuned per objective of
#: :data:`mrd.tuning.OBJECTIVES` by :func:`mrd.tuning.tune_baselines` (``law@comfort``,
#: ``law@reward``, ``law@all-better`` where the law has gains better than passive on deflection
#: and tire load): through the MR damper
#: (the causal competitors) and on the ideal variable damper (references).
PARETO_TUNED_LAWS = (
    "skyhook",
    "groundhook",
    "hybrid",
    "skyhook-passive",
    "sh-add",
    "lqr-clipped",
    "linear-clipped",
    "skyhook-ideal",
    "groundhook-ideal",
    "hybrid-ideal",
    "skyhook-passive-ideal",
    "sh-add-ideal",
    "lqr-clipped-ideal",
    "linear-clipped-ideal",
)
#: Laws without gains in the comparison besides the tables' on-off Skyhook: its ideal variant
#: and the MR damper at 0 A (the passive reference of many MR papers) and at the largest current.
PARETO_FIXED_LAWS = ("skyhook-onoff-ideal", "mrd-min", "mrd-max")
#: What each entry of the comparison is: ``passive`` (the linear c_s), ``mr`` (a causal law
#: through the MR damper: the competitors), ``front`` (a point of the tuning's causal front,
#: :data:`FRONT_TAG`: competitors too, counted but not listed one by one), ``ideal`` (the
#: ideal-damper reference), ``agent``.
KINDS = ("passive", "mr", "front", "ideal", "agent")
#: Name of the ``k``-th point of the tuning's causal front: ``<law>@front<k>`` (k from 1, lowest
#: body acc on the tuning roads first; :meth:`mrd.tuning.BaselineTuning.causal_front`).
FRONT_TAG = "@front"
#: Bound weightings run by default (a front from comfort to handling).
BOUND_WEIGHTINGS = ("comfort", "comfort-weighted", "balanced", "handling")


#: Name prefix of the ``lqr-rollout`` laws in an evaluation (``lqr-rollout@<objective>``).
ROLLOUT_PREFIX = "lqr-rollout@"
#: Name prefix of the tuned ``linear-clipped`` laws through the MR damper in an evaluation.
LINEAR_PREFIX = "linear-clipped@"


@dataclass
class Baseline:
    """A baseline of the comparison: the ``simulate`` controller and its config (tuned gains)."""

    controller: str
    config: Config
    kind: str


def law_kind(controller: str) -> str:
    """``ideal`` for the ideal-damper variants, ``passive`` for the linear damper, else ``mr``."""
    if controller == "passive":
        return "passive"
    return "ideal" if controller.endswith("-ideal") else "mr"


def rollout_config(baselines: dict[str, Baseline], objective: str) -> Config:
    """The config of ``lqr-rollout@<objective>``: the tuned ``lqr-clipped@<objective>``'s (the
    rollout's cost and, by default, its base law), with the gain of the tuned
    ``linear-clipped@<objective>`` where there is one, for a config whose ``[control]
    rollout_base_law`` is ``linear-clipped``."""
    cfg = {sec: dict(v) for sec, v in baselines[f"lqr-clipped@{objective}"].config.items()}
    linear = baselines.get(f"linear-clipped@{objective}")
    if linear is None and cfg["control"]["rollout_base_law"] == "linear-clipped":
        raise ConfigError(
            f'[control] rollout_base_law = "linear-clipped": lqr-rollout@{objective} needs a tuned '
            f"linear-clipped@{objective} to start from, and the baselines have none"
        )
    if linear is not None:
        from mrd.tuning import LINEAR_GAIN_KEYS

        cfg["control"].update({k: linear.config["control"][k] for k in LINEAR_GAIN_KEYS})
    return cfg


def pareto_baselines(tuning: Any, config: Config, causal_front: bool = True) -> dict[str, Baseline]:
    """The tuned laws (``law@objective`` for each objective of ``tuning``, a
    :class:`mrd.tuning.BaselineTuning`) and the fixed ones, each with its config; with
    ``causal_front``, also every point of the tuning's causal front (``law@front<k>``, kind
    ``front``), so the comparison's causal side is a curve, not three points per law."""
    out = {law: Baseline(law, config, law_kind(law)) for law in PARETO_FIXED_LAWS}
    for objective in tuning.best:
        for law in PARETO_TUNED_LAWS:
            if law in tuning.best[objective]:
                out[f"{law}@{objective}"] = Baseline(law, tuning.config_for(law, objective, config), law_kind(law))
    if causal_front:
        for k, (law, gains) in enumerate(tuning.causal_front(), 1):
            cfg = {sec: dict(v) for sec, v in config.items()}
            cfg["control"].update(gains)
            # A front point a tuned law already runs is left out (its number is skipped).
            if not any(b.controller == law and b.config == cfg for b in out.values()):
                out[f"{law}{FRONT_TAG}{k}"] = Baseline(law, cfg, "front")
    return out


def robust_baselines(baselines: dict[str, Baseline]) -> dict[str, Baseline]:
    """The baselines of the robustness study: every causal MR law tuned for comfort (each
    one's best comfort point; ideal references and fixed currents left out)."""
    return {n: b for n, b in baselines.items() if b.kind == "mr" and n.endswith("@comfort")}


#: Laws designed from the car model (their gain is solved from ``[car]``): the robustness study
#: also runs them re-designed for each perturbed plant, as a reference.
MODEL_BASED_LAWS = ("lqr-clipped", "lqr-clipped-ideal")

#: Plant parameters the robustness study perturbs, with their config keys.
PERTURBED = (
    ("car", "sprung_mass_kg"),
    ("car", "unsprung_mass_kg"),
    ("car", "suspension_stiffness_npm"),
    ("car", "tire_stiffness_npm"),
)
#: Columns of the closed-loop log (docs/weights-format.md).
LOG_COLUMNS = ("run", "time_s", *OBSERVATION_NAMES, "action", "current_a", "force_n")
#: Signals of ``ClosedLoop.last_step()``, in its column order.
STEP_SIGNALS = (
    "body_acc_mps2",
    "suspension_deflection_m",
    "dynamic_tire_load_n",
    "damper_force_n",
    "current_a",
    "body_acc_period_mean_mps2",
    "suspension_deflection_period_mean_m",
    "dynamic_tire_load_period_mean_n",
)


@dataclass
class PolicyRuns:
    """What :func:`run_policy` measured: metrics per road and seed, and the recorded runs."""

    metrics: dict[str, list[dict[str, float]]]
    #: ``(road, seed) -> {signal: array}`` of the recorded runs (``t_s``, the raw
    #: observation, ``action`` and :data:`STEP_SIGNALS`), after the warm-up.
    histories: dict[tuple[str, int], dict[str, npt.NDArray[Any]]] = field(default_factory=dict)


def run_policy(
    predict: Predict,
    roads: Sequence[str],
    seeds: Sequence[int],
    duration_s: float,
    config: Config | None = None,
    progress: bool = False,
    record: Sequence[tuple[str, int]] = (),
    car_scales: Sequence[Sequence[float]] | None = None,
    desc: str = "evaluating",
) -> PolicyRuns:
    """Run the policy ``predict`` (every scaled observable, shape ``(K, 7)`` in the order of
    :data:`OBSERVATION_NAMES`, to action indices of shape ``(K,)``) on one closed loop per
    (road, seed) pair for ``duration_s`` after ``[sim] warmup_s``. ``record`` lists the pairs
    whose time histories are kept; ``car_scales`` (one ``[m_s, m_u, k_s, k_t]`` multiplier row
    per seed) perturbs the plant of each seed's runs. A ``predict`` with an ``n_actions``
    attribute (:class:`TorchPolicy`, :class:`mrd.onnx_policy.OnnxPolicy`) must have as many
    actions as the config has current levels: a 7-action agent on a 16-level table would
    otherwise command the wrong currents without an error."""
    cfg = default_config() if config is None else config
    n_levels = len(cfg["env"]["current_levels_a"])
    n_actions = getattr(predict, "n_actions", None)
    if n_actions is not None and n_actions != n_levels:
        raise ConfigError(
            f"policy: the model has {n_actions} actions, [env] current_levels_a has {n_levels} levels; "
            "run it with the config it was trained with (its run's config.toml)"
        )
    pairs = [(r, s) for r in roads for s in seeds]
    scales = None
    if car_scales is not None:
        if len(car_scales) != len(seeds):
            raise ConfigError(f"car_scales: expected {len(seeds)} rows (one per seed), got {len(car_scales)}")
        scales = [list(map(float, car_scales[seeds.index(s)])) for _, s in pairs]
    loop = _core.ClosedLoop(cfg, [r for r, _ in pairs], [s for _, s in pairs], scales)
    period = float(cfg["sim"]["control_period_s"])
    steps = math.floor(duration_s / period + 0.5)  # half away from zero, as the Rust side counts
    if steps < 1:
        raise ConfigError(f"duration_s: {duration_s} s is shorter than one control period")
    rec_idx = [pairs.index(p) for p in record if p in pairs]
    n_rec = len(rec_idx)
    meas = np.empty((steps, n_rec, len(OBSERVATION_NAMES))) if n_rec else None
    acts = np.empty((steps, n_rec), dtype=np.int64) if n_rec else None
    sig = np.empty((steps, n_rec, len(STEP_SIGNALS))) if n_rec else None
    warm = loop.warmup_steps
    raw = getattr(predict, "raw_observation", False)  # an exported ONNX actor scales the raw reading itself
    for k in tqdm(range(warm + steps), desc=desc, unit="step", disable=not progress, mininterval=0.5):
        obs = loop.measurements().astype(np.float32) if raw else loop.observations()
        actions = np.asarray(predict(obs), dtype=np.int64).reshape(len(pairs))
        j = k - warm
        if n_rec and j >= 0:
            meas[j] = loop.measurements()[rec_idx]  # type: ignore[index]
            acts[j] = actions[rec_idx]  # type: ignore[index]
        try:
            loop.step(actions)
        except ValueError as e:  # an action outside the level table
            raise ConfigError(f"policy: {e} (the model's action count does not match [env] current_levels_a)") from e
        if n_rec and j >= 0:
            sig[j] = loop.last_step()[rec_idx]  # type: ignore[index]
    out = PolicyRuns({r: [] for r in roads})
    for (road, _), metrics in zip(pairs, loop.metrics(), strict=True):
        out.metrics[road].append(metrics)
    if n_rec:
        t = (warm + np.arange(steps)) * period
        for i, p in enumerate(pairs[j] for j in rec_idx):
            h: dict[str, npt.NDArray[Any]] = {"t_s": t}
            for c, name in enumerate(OBSERVATION_NAMES):
                h[f"obs_{name}"] = meas[:, i, c].copy()  # type: ignore[index]
            h["action"] = acts[:, i].copy()  # type: ignore[index]
            for c, name in enumerate(STEP_SIGNALS):
                h[name] = sig[:, i, c].copy()  # type: ignore[index]
            out.histories[p] = h
    return out


def model_levels(model_path: str | Path) -> list[float] | None:
    """``[env] current_levels_a`` of the training run next to ``model_path`` (its
    ``config.toml``), or None when there is none."""
    from mrd.config import read_toml

    cfg = Path(model_path).parent / "config.toml"
    if not cfg.is_file():
        return None
    env = read_toml(cfg).get("env", {})
    levels = env.get("current_levels_a") if isinstance(env, dict) else None
    return [float(x) for x in levels] if isinstance(levels, list) else None


def run_physics(model_path: str | Path) -> Config | None:
    """The physics a model was trained with: its run's ``config.toml`` (nominal plant, no
    randomisation), or None when the model has no run directory."""
    cfg_file = Path(model_path).parent / "config.toml"
    if not cfg_file.is_file():
        return None
    from mrd.train import load_train_config

    _, cfg = load_train_config(cfg_file)
    cfg["env"]["randomization"] = 0.0
    return cfg


def evaluation_config(models: Sequence[str | Path], config: Config | None = None) -> Config:
    """The config an evaluation runs agents and baselines with: ``config`` when given, else the
    first model's training physics (so an agent trained at a 5 ms period is compared with
    baselines at 5 ms), else the defaults. Every model must have been trained at its control
    period and with its current levels."""
    runs = [(m, run_physics(m)) for m in models]
    base = config if config is not None else next((c for _, c in runs if c is not None), None)
    base = default_config() if base is None else base
    for m, c in runs:
        if c is None:
            continue
        for key in ("control_period_s", "substeps"):
            if c["sim"][key] != base["sim"][key]:
                raise ConfigError(
                    f"{m}: trained with [sim] {key} = {c['sim'][key]!r}, the evaluation uses {base['sim'][key]!r}; "
                    "evaluate models of one control period together (or pass a matching --config)"
                )
        check_levels(m, base)
    return base


def check_levels(model_path: str | Path, config: Config) -> None:
    """Refuse to evaluate a model whose training run used another current-level table than
    ``config`` (its actions would command the wrong currents)."""
    trained = model_levels(model_path)
    here = [float(x) for x in config["env"]["current_levels_a"]]
    if trained is not None and trained != here:
        raise ConfigError(
            f"{model_path}: trained with [env] current_levels_a = {trained}, the evaluation config has {here}; "
            "pass --config with the same levels"
        )


def torch_predictor(model_path: str | Path, n_levels: int | None = None) -> Predict:
    """The greedy policy of a stable-baselines3 PPO model: the first index of the largest
    logit of its actor (what ``model.predict(obs, deterministic=True)`` picks, and what the
    exported controller computes). ``n_levels``, when given, must be its action count."""
    from stable_baselines3 import PPO

    from mrd.io import MAX_MODEL_BYTES, check_size

    path = Path(model_path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such model file")
    check_size(path, "model", MAX_MODEL_BYTES)
    try:
        model = PPO.load(path, device="cpu")
    except Exception as e:  # SB3 raises many types for a file that is not its zip
        raise ConfigError(f"{path}: not a stable-baselines3 PPO model ({e})") from e
    policy = model.policy
    shape = tuple(model.observation_space.shape or ())
    if len(shape) != 1 or shape[0] not in OBSERVATION_KINDS.values():
        known = ", ".join(f"{k} ({n})" for k, n in OBSERVATION_KINDS.items())
        raise ConfigError(f"{path}: model observes shape {shape}; the env's observation kinds are {known}")
    n_inputs = int(shape[0])
    n_actions = getattr(model.action_space, "n", None)
    if n_levels is not None and n_actions != n_levels:
        raise ConfigError(f"{path}: the model has {n_actions} actions, the config {n_levels} current levels")
    policy.set_training_mode(False)
    return TorchPolicy(policy, n_inputs, int(n_actions) if n_actions is not None else None)


#: Intra-op threads of torch while a :class:`TorchPolicy` decides. The actor is a few 64-wide
#: layers on at most a few hundred observations: a second thread only adds its
#: synchronisation, and on a busy machine each layer then waits for a core (a batch of 15
#: took 27 times longer on 2 threads than on 1 beside another busy process;
#: `mrd bench policy`, docs/benchmarks.md). The actions are the same on any count.
POLICY_THREADS = 1


class TorchPolicy:
    """The greedy policy of a loaded stable-baselines3 actor (see :func:`torch_predictor`).
    ``n_actions`` is its action count, which :func:`run_policy` checks against the config's
    current-level table. Each call runs on ``threads`` torch intra-op threads (default
    :data:`POLICY_THREADS`) and then gives torch back its own count."""

    def __init__(self, policy: Any, n_inputs: int, n_actions: int | None, threads: int = POLICY_THREADS) -> None:
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"threads: expected an integer >= 1, got {threads!r}")
        self._policy = policy
        self.n_inputs = n_inputs
        self.n_actions = n_actions
        self.threads = threads

    def on_threads(self, threads: int) -> TorchPolicy:
        """The same actor deciding on ``threads`` torch intra-op threads."""
        return TorchPolicy(self._policy, self.n_inputs, self.n_actions, threads)

    def __call__(self, obs: npt.NDArray[np.float32]) -> npt.NDArray[np.int64]:
        import torch

        policy = self._policy
        before = torch.get_num_threads()
        if before != self.threads:
            torch.set_num_threads(self.threads)
        try:
            with torch.no_grad():
                x = torch.as_tensor(obs[:, : self.n_inputs], dtype=torch.float32)
                features = policy.extract_features(x, policy.pi_features_extractor)
                assert isinstance(features, torch.Tensor)  # one shared (Flatten) extractor
                logits = policy.action_net(policy.mlp_extractor.forward_actor(features))
                out: npt.NDArray[np.int64] = logits.argmax(dim=1).numpy().astype(np.int64)
                return out
        finally:
            if before != self.threads:
                torch.set_num_threads(before)


def agent_predictor(model_path: str | Path, config: Config) -> Predict:
    """The policy of ``model_path``: an exported ``actor.onnx`` under onnxruntime (core
    install), else a stable-baselines3 ``model.zip`` (needs ``mrd[train]``)."""
    from mrd.onnx_policy import OnnxPolicy, is_onnx

    if is_onnx(model_path):
        return OnnxPolicy(model_path, config)
    from mrd.extras import require_extra

    require_extra(
        "train", f"evaluating {model_path} (a stable-baselines3 model; an exported actor.onnx needs no extra)"
    )
    return torch_predictor(model_path, len(config["env"]["current_levels_a"]))


def constant_predictor(action: int) -> Predict:
    """A policy that always picks ``action`` (for checks against ``simulate``)."""

    def predict(obs: npt.NDArray[np.float32]) -> npt.NDArray[np.int64]:
        return np.full(obs.shape[0], action, dtype=np.int64)

    return predict


def agent_name(model_path: str | Path, index: int) -> str:
    """``agent_a`` / ``agent_b`` from the run's ``config.toml`` next to the model, else
    ``agent_<index+1>``."""
    cfg = Path(model_path).parent / "config.toml"
    if cfg.is_file():
        from mrd.config import read_toml

        try:
            train = read_toml(cfg).get("train", {})
        except ConfigError:
            train = {}
        agent = train.get("agent") if isinstance(train, dict) else None
        if isinstance(agent, str) and re.fullmatch(r"[A-Za-z0-9_]{1,16}", agent):
            return f"agent_{agent.lower()}"
    return f"agent_{index + 1}"


#: Comfort metrics whose change against passive Table 5 reports (besides the RMS values).
CHANGE_METRICS = ("rms_weighted_body_acc_mps2", "vdv_body_mps175", "mtvv_body_mps2")


def _entry(per_seed: list[dict[str, float]], passive: list[dict[str, float]] | None) -> dict[str, Any]:
    """One controller on one road: means (top level), spread and change against passive (the
    RMS values, and the comfort values of :data:`CHANGE_METRICS` when every run has them)."""
    keys = [k for k in per_seed[0] if all(k in m for m in per_seed)]
    e: dict[str, Any] = {k: float(np.mean([m[k] for m in per_seed])) for k in keys}
    changed = [
        *RMS_METRICS,
        *(k for k in CHANGE_METRICS if k in keys and (passive is None or all(k in m for m in passive))),
    ]
    e["std"] = {k: float(np.std([m[k] for m in per_seed])) for k in changed}
    if passive is not None:
        e["change_vs_passive_pct"] = {k: float(100 * (e[k] / np.mean([m[k] for m in passive]) - 1)) for k in changed}
        # Spread of the per-seed ratio (common roads make it tighter than the raw spread).
        e["change_vs_passive_pct_std"] = {
            k: float(np.std([100 * (a[k] / b[k] - 1) for a, b in zip(per_seed, passive, strict=True)])) for k in changed
        }
    e["per_seed"] = per_seed
    return e


def _with_gain(cfg: Config, law: str, gains: dict[str, float]) -> Config:
    if law not in gains:
        return cfg
    c = {k: dict(v) for k, v in cfg.items()}
    c["control"]["skyhook_nspm"] = gains[law]
    return c


@dataclass
class Evaluation:
    """Everything ``mrd evaluate`` measured."""

    roads: str
    seeds: list[int]
    duration_s: float
    config: Config
    skyhook_gains_nspm: dict[str, float]
    #: ``{road: {controller: per-seed metrics}}`` for passive, the Skyhook laws and the agents.
    per_seed: dict[str, dict[str, list[dict[str, float]]]]
    agents: dict[str, str]
    #: Recorded runs for the figures: ``{controller: {road: SimulationResult}}``.
    histories: dict[str, dict[str, SimulationResult]] = field(default_factory=dict)
    robustness: dict[str, Any] | None = None
    #: Kind (:data:`KINDS`) of every controller of ``per_seed``.
    kinds: dict[str, str] = field(default_factory=dict)
    #: ``{road: {weighting: per-seed metrics}}`` of the preview-optimal bound.
    bound: dict[str, dict[str, list[dict[str, float]]]] = field(default_factory=dict)
    #: The tuned baselines' gains (``{name: [control] overrides}``).
    baseline_gains: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: CPU seconds of the bound per ``road/weighting`` (all seeds together).
    bound_cpu_s: dict[str, float] = field(default_factory=dict)
    #: ``{road: {controller: Spectra}}`` of the first seed (``evaluate(frequency=True)``).
    spectra: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: The means over training seeds (:func:`add_seed_mean`): ``{name: {"agent", "members":
    #: {member: model path}, "runs": {member: {road: per-seed metrics}}}}``.
    seed_means: dict[str, dict[str, Any]] = field(default_factory=dict)

    def table(self) -> dict[str, Any]:
        """The JSON object: ``{"roads": {road: {controller: {...}}}, ...}``; ``skyhook`` is the
        law with the lowest mean body-acceleration RMS on that road."""
        roads: dict[str, Any] = {}
        for road, per in self.per_seed.items():
            passive = per["passive"]
            # Tables 4-5 keep the paper's set (passive, Skyhook, agents); "pareto" has every law.
            entries = {
                c: _entry(v, None if c == "passive" else passive)
                for c, v in per.items()
                if c not in self.baseline_gains and not c.startswith(("mpc-causal[", ROLLOUT_PREFIX))
            }
            best = min(SKYHOOK_LAWS.values(), key=lambda law: entries[law]["rms_body_acc_mps2"])
            ordered = {"passive": entries["passive"], "skyhook": {**entries[best], "law": best}}
            ordered.update({c: e for c, e in entries.items() if c != "passive"})
            roads[road] = ordered
        out: dict[str, Any] = {
            "roads": roads,
            "seeds": self.seeds,
            "duration_s": self.duration_s,
            "speed_mps": self.config["road"]["speed_mps"],
            "control_period_s": self.config["sim"]["control_period_s"],
            "passive_damping_nspm": self.config["car"]["passive_damping_nspm"],
            "skyhook_gains_nspm": self.skyhook_gains_nspm,
            "agents": self.agents,
        }
        if self.robustness is not None:
            out["robustness"] = self.robustness
        if self.kinds:
            from mrd.pareto import pareto_road
            from mrd.simulate import causal_floor

            def floor(deflection_ratio: float, tire_load_ratio: float) -> float:
                return causal_floor(deflection_ratio, tire_load_ratio, config=self.config).body_acc_ratio

            out["pareto"] = {
                road: pareto_road(per, self.kinds, self.bound.get(road, {}), floor)
                for road, per in self.per_seed.items()
            }
            out["baseline_gains"] = self.baseline_gains
            out["bound_cpu_s"] = self.bound_cpu_s
        if self.seed_means:
            out["seed_means"] = {name: self._seed_mean_json(name) for name in self.seed_means}
        if self.spectra:
            from mrd.frequency import frequency_json

            out["frequency"] = {road: frequency_json(per) for road, per in self.spectra.items()}
        return out

    def _seed_mean_json(self, name: str) -> dict[str, Any]:
        """One mean over training seeds: its members, and per road each member's mean ratios to
        passive, their mean with its 95 % CI over the members (the spread between training
        seeds, which the road seeds' CI of the mean controller does not show) and the worst."""
        from mrd.pareto import METRICS, mean_ci95, means, ratio_stats

        group = self.seed_means[name]
        roads: dict[str, Any] = {}
        for road in self.roads:
            passive = self.per_seed[road]["passive"]
            per_member = {
                m: dict(zip(METRICS, means(ratio_stats(runs[road], passive)), strict=True))
                for m, runs in group["runs"].items()
            }
            over = {k: mean_ci95([r[k] for r in per_member.values()]) for k in METRICS}
            roads[road] = {
                "per_member": per_member,
                "over_members": {k: {"mean": m, "ci95": h} for k, (m, h) in over.items()},
                "worst": {k: max(r[k] for r in per_member.values()) for k in METRICS},
            }
        return {"agent": group["agent"], "n_seeds": len(group["members"]), "members": group["members"], "roads": roads}


def seed_mean_name(agent: str, n_seeds: int) -> str:
    """The controller name of ``agent``'s mean over ``n_seeds`` training seeds."""
    return f"{agent}-mean{n_seeds}"


def _mean_run(runs: Sequence[dict[str, float]]) -> dict[str, float]:
    """The mean of several runs' metrics, key by key (the keys every run has)."""
    keys = [k for k in runs[0] if all(k in r for r in runs)]
    return {k: float(np.mean([r[k] for r in runs])) for k in keys}


def add_seed_mean(ev: Evaluation, agent: str, replicas: dict[str, str | Path], progress: bool = True) -> str:
    """Add to ``ev`` the mean of the evaluated agent ``agent`` and its ``replicas`` (by name:
    the same training at other seeds) as one more agent, :func:`seed_mean_name`; returns its
    name. Each replica drives ``ev``'s roads and seeds; on each road seed the mean's metrics
    are the means over the agents' runs, so its ratios to passive and their CIs come out as
    any controller's. The members and their own ratios are in ``table()["seed_means"]``."""
    if agent not in ev.agents:
        raise ConfigError(f"seed mean: {agent!r} is not an evaluated agent (evaluated: {', '.join(ev.agents)})")
    members = {agent: ev.agents[agent]}
    runs = {agent: {road: ev.per_seed[road][agent] for road in ev.roads}}
    for name, path in replicas.items():
        if name in members or name in ev.agents or name in ev.per_seed[ev.roads[0]]:
            raise ConfigError(f"seed mean of {agent}: replica name {name!r} is taken")
        check_levels(path, ev.config)
        predict = agent_predictor(path, ev.config)
        r = run_policy(predict, list(ev.roads), ev.seeds, ev.duration_s, ev.config, progress, desc=name)
        members[name] = str(path)
        runs[name] = r.metrics
    mean = seed_mean_name(agent, len(members))
    for road in ev.roads:
        per = [runs[m][road] for m in members]
        ev.per_seed[road][mean] = [_mean_run([p[i] for p in per]) for i in range(len(ev.seeds))]
    if ev.kinds:
        ev.kinds[mean] = "agent"
    ev.seed_means[mean] = {"agent": agent, "members": members, "runs": runs}
    return mean


J = TypeVar("J")
R = TypeVar("R")


def worker_threads(n_jobs: int) -> int:
    """Threads for ``n_jobs`` independent Rust runs: one per core (``os.cpu_count``), at most
    one per job."""
    return max(1, min(n_jobs, os.cpu_count() or 1))


def map_on_cores(run: Callable[[J], R], jobs: Sequence[J], desc: str, progress: bool) -> list[tuple[J, R]]:
    """``(job, run(job))`` for every job, in the jobs' order, with the runs spread over
    :func:`worker_threads` threads (each run is physics in Rust, which releases the GIL), so
    the results are the same whatever the thread count; a progress bar counts them."""
    with ThreadPoolExecutor(max_workers=worker_threads(len(jobs))) as pool:
        done = pool.map(run, jobs)
        return list(tqdm(zip(jobs, done, strict=True), total=len(jobs), desc=desc, unit="run", disable=not progress))


def evaluate(
    models: Sequence[str | Path],
    roads: str = "BCD",
    seeds: Sequence[int] = (1, 2, 3, 4, 5),
    duration_s: float = 100.0,
    config: Config | None = None,
    skyhook_gains_nspm: dict[str, float] | None = None,
    progress: bool = True,
    history_road: str = "C",
    log_out: str | Path | None = None,
    baselines: dict[str, Baseline] | None = None,
    bound_weightings: Sequence[str] = (),
    names: Sequence[str] | None = None,
    frequency: bool = False,
    mpc_weightings: Sequence[str] = (),
    rollout_objectives: Sequence[str] = (),
) -> Evaluation:
    """Table 4/5 data: passive, every Skyhook law (with ``skyhook_gains_nspm``, e.g. from
    :func:`mrd.tuning.tune_skyhook`) and each model on ``roads`` x ``seeds``, with
    :func:`evaluation_config` of ``models`` and ``config``. The first seed on ``history_road``
    is recorded for the figures; ``log_out`` writes the closed-loop log of the last model on
    the first seed of every road. ``baselines`` (see :func:`pareto_baselines`) adds the Pareto
    comparison of issue 11, and ``bound_weightings`` the preview-optimal bound on every road and
    seed; ``table()["pareto"]`` then holds both. ``mpc_weightings`` adds, as causal laws through
    the MR damper, the bound's search without the road ahead (``mpc-causal[<weighting>]``,
    :func:`mrd.simulate.preview_bound` with ``causal``). ``rollout_objectives`` adds, for each
    objective ``O`` of the tuned baselines, ``lqr-rollout@O``: the tuned ``lqr-clipped@O``
    improved by one step of stochastic rollout (:func:`mrd.simulate.rollout_law`), another
    causal law through the MR damper (its runs share the machine's cores). ``names`` overrides
    :func:`agent_name`.
    ``frequency`` records the first seed of every road for passive, the Skyhook laws and the
    agents and adds their frequency analysis (:mod:`mrd.frequency`, ``table()["frequency"]``)."""
    if frequency:
        from mrd.frequency import check_duration

        check_duration(duration_s)
    if mpc_weightings and baselines is None:
        raise ConfigError("mpc_weightings: the causal MPC is reported in the Pareto evaluation; give baselines")
    if rollout_objectives:
        if baselines is None:
            raise ConfigError("rollout_objectives: lqr-rollout is reported in the Pareto evaluation; give baselines")
        tuned = sorted(n.split("@", 1)[1] for n in baselines if n.startswith("lqr-clipped@"))
        for o in rollout_objectives:
            if o not in tuned:
                raise ConfigError(
                    f"rollout_objectives: no tuned lqr-clipped@{o} to improve; tuned: {', '.join(tuned) or 'none'}"
                )
    cfg = evaluation_config(models, config)
    gains = dict(skyhook_gains_nspm or {})
    seeds = list(seeds)
    if not seeds:
        raise ConfigError("seeds: give at least one road seed")
    per_seed: dict[str, dict[str, list[dict[str, float]]]] = {r: {} for r in roads}
    ev = Evaluation(roads, seeds, duration_s, cfg, gains, per_seed, {})
    table_laws = {"passive": "passive", **SKYHOOK_LAWS}
    jobs = [(r, c) for r in roads for c in table_laws]
    for road, ctrl in tqdm(jobs, desc="baselines", unit="road", disable=not progress):
        c = _with_gain(cfg, ctrl, gains)
        name = table_laws[ctrl]
        per_seed[road][name] = []
        for s in seeds:
            rec = (road == history_road or frequency) and s == seeds[0]
            r = simulate(ctrl, road_class=road, duration_s=duration_s, seed=s, config=c, record=rec)
            per_seed[road][name].append(r.metrics)
            if rec:
                r.controller = name
                ev.histories.setdefault(name, {})[road] = r
    if baselines is not None:
        ev.kinds = {"passive": "passive", **{v: law_kind(k) for k, v in SKYHOOK_LAWS.items()}}
        ev.kinds.update({name: b.kind for name, b in baselines.items()})
        base_jobs = [(r, n) for r in roads for n in baselines]

        def baseline_run(job: tuple[str, str]) -> list[dict[str, float]]:
            road, name = job
            b = baselines[name]
            return [
                simulate(b.controller, road_class=road, duration_s=duration_s, seed=s, config=b.config).metrics
                for s in seeds
            ]

        for (road, name), ms in map_on_cores(baseline_run, base_jobs, "Pareto baselines", progress):
            per_seed[road][name] = ms
        ev.baseline_gains = {
            name: {k: v for k, v in b.config["control"].items() if cfg["control"].get(k) != v}
            for name, b in baselines.items()
        }
    if bound_weightings:
        from mrd.simulate import preview_bound

        bound_jobs = [(r, w, s) for r in roads for w in bound_weightings for s in seeds]

        def bound_run(job: tuple[str, str, int]) -> tuple[dict[str, float], float]:
            road, w, s = job
            # The CPU time of this thread alone (the search runs on it): one core's share,
            # whatever else runs beside it.
            t0 = time.thread_time()
            m = preview_bound(w, road_class=road, duration_s=duration_s, seed=s, config=cfg).metrics
            return m, time.thread_time() - t0

        for (road, w, _), (m, cpu_s) in map_on_cores(bound_run, bound_jobs, "preview bound", progress):
            ev.bound_cpu_s[f"{road}/{w}"] = ev.bound_cpu_s.get(f"{road}/{w}", 0.0) + cpu_s
            ev.bound.setdefault(road, {}).setdefault(w, []).append(m)
    if mpc_weightings:
        from mrd.simulate import preview_bound

        mpc_jobs = [(r, w, s) for r in roads for w in mpc_weightings for s in seeds]

        def mpc_run(job: tuple[str, str, int]) -> dict[str, float]:
            road, w, s = job
            return preview_bound(w, causal=True, road_class=road, duration_s=duration_s, seed=s, config=cfg).metrics

        for (road, w, _), m in map_on_cores(mpc_run, mpc_jobs, "causal MPC", progress):
            name = f"mpc-causal[{w}]"
            per_seed[road].setdefault(name, []).append(m)
            if ev.kinds:
                ev.kinds[name] = "mr"
    if rollout_objectives and baselines is not None:
        from mrd.simulate import rollout_law

        rollout_jobs = [(r, o, s) for r in roads for o in rollout_objectives for s in seeds]

        def rollout_run(job: tuple[str, str, int]) -> dict[str, float]:
            road, o, s = job
            return rollout_law(
                road_class=road, duration_s=duration_s, seed=s, config=rollout_config(baselines, o)
            ).metrics

        for (road, o, _), m in map_on_cores(rollout_run, rollout_jobs, "lqr-rollout", progress):
            name = f"{ROLLOUT_PREFIX}{o}"
            per_seed[road].setdefault(name, []).append(m)
            ev.kinds[name] = "mr"
    if names is not None and len(names) != len(models):
        raise ConfigError(f"names: expected {len(models)} agent names, got {len(names)}")
    for i, path in enumerate(models):
        name = agent_name(path, i) if names is None else names[i]
        if name in ev.agents:
            name = f"{name}_{i + 1}"
        ev.agents[name] = str(path)
        if ev.kinds:
            ev.kinds[name] = "agent"
        check_levels(path, cfg)
        predict = agent_predictor(path, cfg)
        record = [(history_road, seeds[0])]
        if frequency or (log_out is not None and i == len(models) - 1):
            record += [(r, seeds[0]) for r in roads if r != history_road]
        runs = run_policy(predict, list(roads), seeds, duration_s, cfg, progress, record, desc=name)
        for road in roads:
            per_seed[road][name] = runs.metrics[road]
        for road in roads if frequency else [history_road]:
            h = runs.histories.get((road, seeds[0]))
            if h is not None:
                ev.histories.setdefault(name, {})[road] = _as_result(name, road, seeds[0], h, cfg)
        if log_out is not None and i == len(models) - 1:
            write_log(log_out, name, runs.histories)
    if frequency:
        from mrd.frequency import analyse

        for road in roads:
            ev.spectra[road] = analyse({c: per[road] for c, per in ev.histories.items() if road in per})
    return ev


def _as_result(name: str, road: str, seed: int, h: dict[str, npt.NDArray[Any]], cfg: Config) -> SimulationResult:
    """A recorded agent run in the shape of a baseline's, for the shared plots and the frequency
    analysis (with the road it drove, regenerated from its seed)."""
    from mrd.frequency import seeded_road_m

    period = float(cfg["sim"]["control_period_s"])
    history = {k: h[k] for k in ("t_s", *STEP_SIGNALS)}
    history["t_s"] = h["t_s"] + period  # end of each step, as simulate
    first = round(float(h["t_s"][0]) / period) if h["t_s"].size else 0
    history["road_m"] = seeded_road_m(cfg, road, seed, first, int(h["t_s"].size))
    return SimulationResult(name, road, float(cfg["road"]["speed_mps"]), float(h["t_s"].size), seed, cfg, {}, history)


def write_log(path: str | Path, controller: str, histories: dict[tuple[str, int], dict[str, npt.NDArray[Any]]]) -> int:
    """The closed-loop log of docs/weights-format.md (17 significant digits, so the runner
    recovers each observation exactly); returns the number of rows."""
    rows = 0
    with atomic_open(Path(path)) as f:
        f.write(f"# mrd closed-loop log v1: {controller}; observation before each decision, then its action\n")
        f.write(",".join(LOG_COLUMNS) + "\n")
        for (road, seed), h in histories.items():
            run = f"{controller}/{road}/{seed}"
            cols = [h["t_s"], *(h[f"obs_{name}"] for name in OBSERVATION_NAMES)]
            for k in range(h["t_s"].size):
                f.write(
                    f"{run},"
                    + ",".join(f"{c[k]:.17g}" for c in cols)
                    + f",{int(h['action'][k])},{h['current_a'][k]:.17g},{h['damper_force_n'][k]:.17g}\n"
                )
            rows += h["t_s"].size
    return rows


def draw_plants(n: int, half_width: float = 0.2, seed: int = 1) -> npt.NDArray[np.float64]:
    """``n`` rows of ``[m_s, m_u, k_s, k_t]`` multipliers drawn uniformly within
    ``1 ± half_width`` (a NumPy generator seeded with ``seed``)."""
    if n < 1:
        raise ConfigError(f"robustness: expected a positive number of plants, got {n}")
    rng = np.random.default_rng(seed)
    return rng.uniform(1 - half_width, 1 + half_width, size=(n, len(PERTURBED)))


def robustness(
    ev: Evaluation,
    models: Sequence[str | Path],
    n_plants: int,
    road: str = "C",
    duration_s: float = 30.0,
    seed: int = 1,
    progress: bool = True,
    baselines: dict[str, Baseline] | None = None,
) -> dict[str, Any]:
    """The agents, the best Skyhook law of ``ev`` and ``baselines`` on the same ``n_plants``
    plants within ±20 % (each on its own road seed), with passive for reference: per-plant
    metrics, the mean and the worst case, and, paired per plant, how often each agent beats
    Skyhook and each baseline in body acceleration (``paired``, with the causal baseline of
    lowest mean body acceleration as ``best_causal``).

    Every controller meets a plant it was not designed for: the agents and the laws keep the
    nominal ``[car]`` of their config, and only the simulated plant is perturbed
    (``car_scales``). A model-based law (``lqr-clipped``: its gain is solved from the car) is
    also run re-designed for each plant, as ``NAME+plant`` of kind ``oracle``: what knowing the
    plant would be worth, not a baseline (``best_causal`` is never one of them)."""
    cfg = ev.config
    scales = draw_plants(n_plants, 0.2, seed)
    plant_seeds = [1000 + k for k in range(n_plants)]
    best = ev.table()["roads"].get(road, {}).get("skyhook", {}).get("law", "skyhook-continuous")
    law = {v: k for k, v in SKYHOOK_LAWS.items()}[best]
    per: dict[str, list[dict[str, float]]] = {"passive": [], "skyhook": []}
    chosen = dict(baselines or {})
    oracles = {
        f"{name}+plant": Baseline(b.controller, b.config, "oracle")
        for name, b in chosen.items()
        if b.controller in MODEL_BASED_LAWS
    }
    per.update({name: [] for name in [*chosen, *oracles]})

    def perturbed(base: Config, k: int) -> Config:
        c = {s: dict(v) for s, v in base.items()}
        for (sec, key), f in zip(PERTURBED, scales[k], strict=True):
            c[sec][key] = float(base[sec][key]) * float(f)
        return c

    for k in tqdm(range(n_plants), desc=f"plants (baselines, {best})", unit="plant", disable=not progress):
        f = [float(x) for x in scales[k]]

        def run(controller: str, config: Config, k: int = k, f: list[float] = f) -> dict[str, float]:
            return simulate(
                controller, road_class=road, duration_s=duration_s, seed=plant_seeds[k], config=config, car_scales=f
            ).metrics

        per["passive"].append(run("passive", cfg))
        per["skyhook"].append(run(law, _with_gain(cfg, law, ev.skyhook_gains_nspm)))
        for name, b in chosen.items():
            per[name].append(run(b.controller, b.config))
        for name, b in oracles.items():
            # The law solved for this plant: its config's [car] is the plant itself.
            m = simulate(
                b.controller, road_class=road, duration_s=duration_s, seed=plant_seeds[k], config=perturbed(b.config, k)
            )
            per[name].append(m.metrics)
    for name, path in zip(ev.agents, models, strict=True):
        runs = run_policy(
            agent_predictor(path, cfg),
            [road],
            plant_seeds,
            duration_s,
            cfg,
            progress,
            car_scales=scales.tolist(),
            desc=name,
        )
        per[name] = runs.metrics[road]
    acc = "rms_body_acc_mps2"
    result: dict[str, Any] = {
        "road": road,
        "duration_s": duration_s,
        "n_plants": n_plants,
        "half_width": 0.2,
        "parameters": [key for _, key in PERTURBED],
        "scales": scales.tolist(),
        "seeds": plant_seeds,
        "skyhook_law": best,
        "controllers": {},
        "kinds": {
            "passive": "passive",
            "skyhook": law_kind(law),
            **{n: b.kind for n, b in chosen.items()},
            **{n: b.kind for n, b in oracles.items()},
            **{n: "agent" for n in ev.agents},
        },
    }
    for name, ms in per.items():
        entry: dict[str, Any] = {
            k: {"mean": float(np.mean([m[k] for m in ms])), "std": float(np.std([m[k] for m in ms]))}
            for k in RMS_METRICS
        }
        entry["worst"] = {k: float(np.max([m[k] for m in ms])) for k in RMS_METRICS}
        entry["per_plant"] = [{k: m[k] for k in RMS_METRICS} for m in ms]
        if name in ev.agents:
            wins = [m[acc] < s[acc] for m, s in zip(ms, per["skyhook"], strict=True)]
            entry["beats_skyhook_fraction"] = float(np.mean(wins))
        result["controllers"][name] = entry
    causal = [n for n, b in chosen.items() if b.kind == "mr"]
    if causal:
        best_causal = min(causal, key=lambda n: float(np.mean([m[acc] for m in per[n]])))
        result["best_causal"] = best_causal
        result["paired"] = {
            a: {
                b: float(np.mean([x[acc] < y[acc] for x, y in zip(per[a], per[b], strict=True)]))
                for b in [*causal, *oracles, "skyhook", "passive"]
            }
            for a in ev.agents
        }
    ev.robustness = result
    return result


def _quality_cells(e: dict[str, Any]) -> list[str]:
    """Table 4's comfort and margin cells of entry ``e`` ("—" where a run lacked them)."""
    from mrd.ride_quality import comfort_band

    def cell(k: str, fmt: str, scale: float = 1.0) -> str:
        return format(e[k] * scale, fmt) if k in e else "—"

    a_w = cell("rms_weighted_body_acc_mps2", ".3f")
    if "rms_weighted_body_acc_mps2" in e:
        a_w += f" ({comfort_band(e['rms_weighted_body_acc_mps2'])})"
    return [
        a_w,
        cell("vdv_body_mps175", ".3g"),
        cell("mtvv_body_mps2", ".3f"),
        cell("crest_factor_body", ".2f"),
        cell("lift_off_probability", ".2f", 100.0),
        cell("tire_load_p99_over_static", ".3f"),
        cell("deflection_within_80pct_fraction", ".1f", 100.0),
    ]


#: Table 4's comfort and margin column heads (ISO 2631-1:1997 and the road-holding margins).
QUALITY_HEADS = (
    "a_w [m/s²] (ISO 2631-1 Annex C)",
    "VDV [m/s^1.75]",
    "MTVV [m/s²]",
    "crest factor",
    "lift-off [% of time]",
    "p99 of abs(F_t)/F_static",
    "deflection within 80 % of working space [% of time]",
)


def tables_text(table: dict[str, Any]) -> str:
    """Table 4 (RMS values, mean ± std over seeds, with the ISO 2631-1 comfort values and the
    road-holding margins, means over seeds) and Table 5 (% change against passive, with a_w,
    VDV and MTVV)."""
    scale = {"rms_body_acc_mps2": 1.0, "rms_suspension_deflection_m": 1e3, "rms_dynamic_tire_load_n": 1.0}
    head = "| road | controller | RMS body acc. [m/s²] | RMS deflection [mm] | RMS dyn. tire load [N] |"
    head4 = head + " " + " | ".join(QUALITY_HEADS) + " |"
    lines = [
        "Table 4: RMS over the recorded time (mean ± std over road seeds); ISO 2631-1 comfort and road-holding "
        "margins (means over road seeds; — where the runs were too short)",
        "",
        head4,
        "| --- | --- |" + " ---: |" * (3 + len(QUALITY_HEADS)),
    ]
    missing = False
    for road, per in table["roads"].items():
        for c, e in per.items():
            label = f"{c} ({e['law']})" if "law" in e else c
            cells = [f"{e[k] * s:.4g} ± {e['std'][k] * s:.2g}" for k, s in scale.items()]
            missing |= "rms_weighted_body_acc_mps2" not in e
            lines.append(f"| {road} | {label} | " + " | ".join(cells + _quality_cells(e)) + " |")
    if missing:
        from mrd.ride_quality import LIMITS

        lines += [
            "",
            f"— : the ISO 2631-1 comfort metrics need at least {LIMITS['min_comfort_duration_s']:g} s of recorded "
            "time per run (two periods of the 0.4 Hz band limit of W_k); these runs recorded "
            f"{table['duration_s']:g} s.",
        ]
    lines += ["", "Table 5: change against passive, % (mean over seeds ± std of the per-seed change)", ""]
    comfort_heads = {"rms_weighted_body_acc_mps2": "a_w", "vdv_body_mps175": "VDV", "mtvv_body_mps2": "MTVV"}
    lines += [
        head.replace(" [m/s²]", "").replace(" [mm]", "").replace(" [N]", "")
        + " "
        + " | ".join(comfort_heads.values())
        + " |",
        "| --- | --- |" + " ---: |" * (3 + len(comfort_heads)),
    ]
    for road, per in table["roads"].items():
        for c, e in per.items():
            if c == "passive":
                continue
            label = f"{c} ({e['law']})" if "law" in e else c
            ch, sd = e["change_vs_passive_pct"], e["change_vs_passive_pct_std"]
            cells = [f"{ch[k]:+.1f} ± {sd[k]:.1f}" if k in ch else "—" for k in (*scale, *comfort_heads)]
            lines.append(f"| {road} | {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def pareto_text(table: dict[str, Any]) -> str:
    """The Pareto comparison of ``table["pareto"]``: per road, every controller's three ratios
    to passive (mean ± 95 % CI over road seeds) and its body-acc ratio to the MR damper at 0 A,
    the bound's points, which causal laws dominate each agent, and the paper's D-road claim
    against the bound."""
    from mrd.pareto import METRICS, PAPER_CLAIM_D

    pareto = table.get("pareto")
    if not pareto:
        return ""

    def cell(st: dict[str, float]) -> str:
        h = st["ci95"]
        return f"{st['mean']:.3f}" + ("" if math.isnan(h) else f" ± {h:.3f}")

    lines = [
        "Pareto comparison: RMS ratios to passive (linear c_s = "
        f"{table.get('passive_damping_nspm', 'c_s')} N·s/m), mean ± 95 % CI over road seeds; lower is better. "
        "`mr` laws are causal controllers through the MR damper (the competitors), `ideal` their "
        "ideal-damper references, `bound` the non-causal preview-optimal bound (it knows the road ahead).",
        "",
    ]
    for road, p in pareto.items():
        lines += [
            f"Class {road}",
            "",
            "| controller | kind | body acc | deflection | tire load | body acc vs MR 0 A | dominated by |",
            "| --- | --- | ---: | ---: | ---: | ---: | --- |",
        ]
        order = sorted(p["controllers"].items(), key=lambda kv: (kv[1]["kind"] != "agent", kv[1]["kind"], kv[0]))
        n_front = sum(e["kind"] == "front" for e in p["controllers"].values())
        for name, e in order:
            if e["kind"] == "front":
                continue
            dom = ", ".join(p["dominated_by"].get(name, [])) if e["kind"] == "agent" else ""
            mr0 = cell(e["vs_mr_0a"][METRICS[0]]) if "vs_mr_0a" in e else "—"
            cells = " | ".join(cell(e["vs_passive"][k]) for k in METRICS)
            lines.append(
                f"| {name} | {e['kind']} | {cells} | {mr0} | {dom or ('none' if e['kind'] == 'agent' else '')} |"
            )
        for w, e in p["bound"].items():
            mr0 = cell(e["vs_mr_0a"][METRICS[0]]) if "vs_mr_0a" in e else "—"
            cells = " | ".join(cell(e["vs_passive"][k]) for k in METRICS)
            lines.append(f"| preview-optimal[{w}] | bound | {cells} | {mr0} | |")
        lines.append("")
        if n_front:
            lines.append(
                f"- Not listed: {n_front} points of the tuning's causal front (`<law>{FRONT_TAG}<k>`, gains in "
                "results.json `baseline_gains`). They are causal laws through the MR damper too, and count in "
                '"dominated by" and in the gap below.'
            )
        for a, g in p["gap_to_bound"].items():
            if not math.isfinite(g["causal_body_acc"]):
                lines.append(
                    f"- {a}: no causal law (nor passive) has deflection and tire load at or below the agent's, "
                    "so there is no gap to the bound to measure."
                )
                continue
            frac = "n/a" if g["fraction"] is None else f"{100 * g['fraction']:.0f} %"
            bound = "" if g["bound"] is None else f" [{g['bound']}] ({g['bound_body_acc']:.3f})"
            floor = ""
            if g.get("causal_floor") is not None:
                half = g.get("half_gap_body_acc")
                floor = (
                    f" Half the gap needs {half:.3f}; no causal controller goes below {g['causal_floor']:.3f} there."
                    if half is not None
                    else f" No causal controller goes below {g['causal_floor']:.3f} there."
                )
            lines.append(
                f"- {a}: closes {frac} of the body-acc gap between {g['causal']} ({g['causal_body_acc']:.3f}) and "
                f"the bound{bound} at no worse deflection and tire load"
                + ("" if g["bound"] is not None else " (no bound point is that good on both)")
                + "."
                + floor
            )
        cf = p.get("causal_floor")
        if cf:
            pairs = ", ".join(f"[{w}] {e['body_acc_ratio']:.3f} vs {e['floor']:.3f}" for w, e in cf["bound"].items())
            lines.append(
                "- The causal floor (`mrd.simulate.causal_floor`): the least body acc any causal controller, "
                "even an active one with the whole state, can have at a given deflection and tire load. The "
                f"preview bound against it at the bound's own deflection and tire load: {pairs}"
                + (". Where the bound is lower, that is what seeing the road ahead is worth." if pairs else ".")
            )
            if cf["below"]:
                lines.append(
                    f"- **Below the causal floor by more than their CI: {', '.join(cf['below'])}.** No controller "
                    "that cannot see the road ahead can be: a fault in the model or the measurement."
                )
        if road == "D":
            claim = PAPER_CLAIM_D["body_acc_ratio"]
            for ref, label in (("vs_passive", "the linear passive c_s"), ("vs_mr_0a", "the MR damper at 0 A")):
                r = p["bound_at_no_worse_deflection_and_tire_load"].get(ref)
                if ref not in next(iter(p["controllers"].values())):
                    continue
                verdict = (
                    "no bound point keeps deflection and tire load at or below the reference"
                    if r is None
                    else f"the bound reaches {r['body_acc_ratio']:.3f} ([{r['weighting']}]), so the claim is "
                    + ("reachable" if r["body_acc_ratio"] <= claim else "**beyond even full-preview control**")
                )
                cfloor = (cf or {}).get("at_no_worse_deflection_and_tire_load", {}).get(ref)
                if cfloor is not None:
                    verdict += (
                        f"; no causal controller, even an active one, goes below {cfloor:.3f} there, so a causal "
                        "controller " + ("could reach it" if cfloor <= claim else "**cannot reach it**")
                    )
                lines.append(
                    f"- Paper (D road): body acc {claim:.3f} x passive with deflection and tire load better. "
                    f"Against {label}: {verdict}."
                )
        lines.append("")
    return "\n".join(lines)
