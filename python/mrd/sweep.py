"""``mrd sweep``: many PPO runs (configs x seeds) on Ray Tune, each trained by the same code as
``mrd train`` and evaluated by the same code as ``mrd evaluate``.

A sweep is a :class:`SweepSpec`: a base config (every section ``mrd train`` accepts), the points
to try (a grid, or configs drawn at random from distributions), the seeds each point is trained
with, the agent, the budget and the objective. Every (point, seed) pair is one Ray Tune trial:

1. it trains with :func:`mrd.train.train`, reporting progress to Tune after every checkpoint
   (so ASHA can stop weak trials early) with the run's ``checkpoint.zip`` as a Tune
   ``Checkpoint``; a restored trial continues from it bit-identically;
2. it evaluates the final model on held-out road seeds with :func:`mrd.evaluate.evaluate` and
   reports each RMS metric as a ratio to passive.

Ray runs locally by default (this machine's cores, no dashboard); ``address`` joins a cluster.
Results land in ``out``: Tune's experiment (``out/tune``), ``results.csv``/``results.json``
(one row per trial), ``summary.md`` (per point, mean ± 95 % CI over seeds, ranked),
``pareto.png``, ``seeds_boxplot.png`` and ``best_config.toml`` (accepted by
``mrd train --config``).
"""

from __future__ import annotations

import copy
import csv
import itertools
import json
import math
import os
import re
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from mrd.config import default_config
from mrd.errors import ConfigError, check_seed
from mrd.io import atomic_open, atomic_write_text, json_ready
from mrd.pareto import mean_ci95
from mrd.simulate import RMS_METRICS

#: Sections whose keys a sweep may vary.
SWEEPABLE_SECTIONS = ("train", "reward", "env", "control")
#: ``[train]`` keys a sweep sets itself (``agent``, ``seeds``, ``timesteps`` of ``[sweep]``).
RESERVED_KEYS = ("train.agent", "train.seed")
#: Objective name -> (result column, Tune mode).
OBJECTIVES = {
    "body_acc": ("body_acc_ratio", "min"),
    "deflection": ("deflection_ratio", "min"),
    "tire_load": ("tire_load_ratio", "min"),
    "mean_ratio": ("mean_ratio", "min"),
    "return": ("episode_return_mean", "max"),
}
#: Short names of the three RMS metrics in result columns.
RATIO_NAMES = dict(zip(RMS_METRICS, ("body_acc", "deflection", "tire_load"), strict=True))
#: Distributions of a random search: name -> number of parameters.
DISTRIBUTIONS = ("uniform", "loguniform", "randint", "choice")
#: Files of a training run that make up a Tune checkpoint (enough to resume it).
CHECKPOINT_FILES = ("checkpoint.zip", "config.toml", "episodes.csv")
#: Where the Tune experiment lives inside ``out``.
EXPERIMENT = "tune"
#: Trials whose episode returns are averaged for ``episode_return_mean``.
RETURN_WINDOW = 20


def parse_seeds(text: str | Sequence[int], where: str = "seeds") -> list[int]:
    """``"1-5"``, ``"1,3,7"``, ``"1-3,9"`` or a list of integers -> distinct seeds in order."""
    out: list[int] = []
    if isinstance(text, str):
        for part in text.split(","):
            part = part.strip()
            if not part:
                continue
            m = re.fullmatch(r"(\d+)\s*-\s*(\d+)", part)
            try:
                if m:
                    lo, hi = int(m[1]), int(m[2])
                    if hi < lo or hi - lo > 10_000:
                        raise ValueError
                    out.extend(range(lo, hi + 1))
                else:
                    out.append(int(part))
            except ValueError:
                raise ConfigError(f"{where}: expected seeds such as 1-5 or 1,3,7, got {text!r}") from None
    else:
        for s in text:
            if isinstance(s, bool) or not isinstance(s, int):
                raise ConfigError(f"{where}: expected integer seeds, got {s!r}")
            out.append(s)
    if not out:
        raise ConfigError(f"{where}: give at least one seed")
    for s in out:
        check_seed(s, f"{where}: seed")
    if len(set(out)) != len(out):
        raise ConfigError(f"{where}: seeds repeat in {text!r}")
    return out


def _scalar(text: str) -> Any:
    """A ``--set`` value: JSON (numbers, quoted strings, lists) or a bare string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_set(items: Sequence[str]) -> dict[str, list[Any]]:
    """``--set section.key=v1,v2`` options -> grid axes. A value list that starts with ``[``
    is one JSON list of values (``train.hidden_sizes=[[64,64],[128,128]]``)."""
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, sep, rhs = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected section.key=value[,value...]")
        rhs = rhs.strip()
        if rhs.startswith("["):
            try:
                values = json.loads(rhs)
            except json.JSONDecodeError as e:
                raise ConfigError(f"--set {key}: not a JSON list of values: {e}") from None
        else:
            values = [_scalar(v.strip()) for v in rhs.split(",") if v.strip()]
        grid[key] = values
    return grid


def read_sweep_file(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """A sweep file's ``[sweep]`` table (with ``[sweep.grid]`` / ``[sweep.random]``) and its
    other sections, the base config."""
    from mrd.config import read_toml

    data = read_toml(path)
    sweep = data.pop("sweep", None)
    if not isinstance(sweep, dict):
        raise ConfigError(f"{path}: no [sweep] table (see `mrd sweep --help`)")
    return sweep, data


@dataclass
class SweepSpec:
    """What a sweep runs. Keys of ``grid`` and ``random`` are ``section.key`` names of
    :data:`SWEEPABLE_SECTIONS`; ``base`` holds the other TOML sections (the run config every
    trial starts from)."""

    agent: str = "A"
    """Agent trained in every trial: "A" (nominal plant) or "B" (±20 % randomisation)."""
    seeds: list[int] = field(default_factory=lambda: [1])
    """Training seeds; every point is trained once per seed."""
    timesteps: int | None = None
    """Env steps per trial (PPO's, after any warm start). None: each trial's ``[train]``
    ``timesteps`` (of the base or the point), else its recipe's (``mrd.train.RECIPES``: 4 096,
    one PPO update, for the default "imitation"; 200 000 for "ppo")."""
    objective: str = "body_acc"
    """What ranks the points (a key of :data:`OBJECTIVES`)."""
    search: str = "grid"
    """"grid": every combination of ``grid``; "random": ``num_samples`` draws of ``random``
    (and of ``grid``'s axes, uniformly)."""
    num_samples: int = 4
    """Points drawn by a random search."""
    search_seed: int = 0
    """Seed of the random search's draws."""
    grid: dict[str, list[Any]] = field(default_factory=dict)
    """Grid axes: ``section.key`` -> values."""
    random: dict[str, dict[str, list[Any]]] = field(default_factory=dict)
    """Random-search distributions: ``section.key`` -> ``{"uniform" | "loguniform" |
    "randint": [lo, hi]}`` or ``{"choice": [values]}``."""
    early_stopping: bool = False
    """Stop trials whose training return falls behind (ASHA on ``episode_return_mean``)."""
    grace_steps: int | None = None
    """Steps before ASHA may stop a trial (default: a quarter of ``timesteps``)."""
    report_every: int | None = None
    """Steps between progress reports and checkpoints (default: a tenth of ``timesteps``)."""
    cpus_per_trial: float = 1.0
    """CPUs Ray reserves for each trial."""
    max_concurrent: int | None = None
    """Trials running at once (default: as many as the CPUs allow)."""
    eval_roads: str = "CD"
    """ISO 8608 classes of the evaluation."""
    eval_seeds: list[int] = field(default_factory=lambda: [201, 202, 203])
    """Road seeds of the evaluation, held out from ``mrd evaluate``'s 1..N and the baselines'
    tuning seeds 101-102."""
    eval_duration_s: float = 30.0
    """Recorded seconds per evaluation run."""
    base: dict[str, Any] = field(default_factory=dict)
    """The run config every trial starts from (TOML sections)."""

    # -- construction -------------------------------------------------------------------

    @classmethod
    def from_dict(cls, sweep: dict[str, Any], base: dict[str, Any], source: str) -> SweepSpec:
        """``[sweep]`` table and base sections, checked key by key."""
        known = {f.name for f in fields(cls)} - {"base"}
        unknown = set(sweep) - known
        if unknown:
            raise ConfigError(
                f"{source}: [sweep] unknown key(s) {', '.join(sorted(unknown))} (known: {', '.join(sorted(known))})"
            )
        values = dict(sweep)
        if "seeds" in values:
            values["seeds"] = parse_seeds(values["seeds"], f"{source}: [sweep] seeds")
        if "eval_seeds" in values:
            values["eval_seeds"] = parse_seeds(values["eval_seeds"], f"{source}: [sweep] eval_seeds")
        return cls(**values, base=base).validate(source)

    def to_json(self) -> dict[str, Any]:
        """Everything, as JSON (``out/sweep.json``; ``--resume`` reads it back)."""
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> SweepSpec:
        """Inverse of :meth:`to_json`."""
        return cls(**data)

    # -- checks -------------------------------------------------------------------------

    def validate(self, source: str = "sweep") -> SweepSpec:
        """Checks every field and builds every trial's config once, so a bad key or value is
        refused before any trial starts."""

        def bad(msg: str) -> ConfigError:
            return ConfigError(f"{source}: {msg}")

        if self.agent not in ("A", "B"):
            raise bad(f"agent: expected 'A' or 'B', got {self.agent!r}")
        self.seeds = parse_seeds(self.seeds, f"{source}: seeds")
        self.eval_seeds = parse_seeds(self.eval_seeds, f"{source}: eval_seeds")
        for name in ("timesteps", "num_samples"):
            v = getattr(self, name)
            if (v is not None or name != "timesteps") and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
                raise bad(f"{name}: expected a positive integer, got {v!r}")
        for name in ("grace_steps", "report_every", "max_concurrent"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
                raise bad(f"{name}: expected a positive integer, got {v!r}")
        if isinstance(self.search_seed, bool) or not isinstance(self.search_seed, int) or self.search_seed < 0:
            raise bad(f"search_seed: expected a non-negative integer, got {self.search_seed!r}")
        if self.objective not in OBJECTIVES:
            raise bad(f"objective: expected one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        if self.search not in ("grid", "random"):
            raise bad(f"search: expected 'grid' or 'random', got {self.search!r}")
        if not isinstance(self.early_stopping, bool):
            raise bad(f"early_stopping: expected true or false, got {self.early_stopping!r}")
        c = self.cpus_per_trial
        if isinstance(c, bool) or not isinstance(c, int | float) or not 0 < c <= 1024:
            raise bad(f"cpus_per_trial: expected a positive number, got {c!r}")
        self.cpus_per_trial = float(c)
        roads = self.eval_roads.upper().replace(",", "") if isinstance(self.eval_roads, str) else ""
        if not roads or any(r not in "ABCDEFGH" for r in roads) or len(set(roads)) != len(roads):
            raise bad(f"eval_roads: expected distinct ISO 8608 classes such as CD, got {self.eval_roads!r}")
        self.eval_roads = roads
        d = self.eval_duration_s
        if isinstance(d, bool) or not isinstance(d, int | float) or not 0 < d <= 3600:
            raise bad(f"eval_duration_s: expected 0 < seconds <= 3600, got {d!r}")
        self.eval_duration_s = float(d)
        if not isinstance(self.grid, dict) or not isinstance(self.random, dict):
            raise bad("grid and random must be tables of section.key = values")
        for key, values in self.grid.items():
            self._check_key(key, source)
            if not isinstance(values, list):
                raise bad(f"grid {key}: expected a list of values, got {values!r}")
            if not values:
                raise bad(f"grid {key}: empty list of values (an empty grid runs nothing)")
        for key, dist in self.random.items():
            self._check_key(key, source)
            if key in self.grid:
                raise bad(f"{key}: given both as a grid axis and as a distribution")
            if not isinstance(dist, dict) or len(dist) != 1 or next(iter(dist)) not in DISTRIBUTIONS:
                raise bad(f"random {key}: expected one of {{{' | '.join(DISTRIBUTIONS)} = [...]}}, got {dist!r}")
            kind, args = next(iter(dist.items()))
            if not isinstance(args, list) or not args:
                raise bad(f"random {key}: {kind} needs a list, got {args!r}")
            if kind != "choice":
                if len(args) != 2 or any(isinstance(a, bool) or not isinstance(a, int | float) for a in args):
                    raise bad(f"random {key}: {kind} needs [low, high] numbers, got {args!r}")
                lo, hi = args
                if not lo < hi or (kind == "loguniform" and lo <= 0):
                    raise bad(f"random {key}: {kind} needs 0 < low < high (low < high for uniform), got {args!r}")
                if kind == "randint" and not (isinstance(lo, int) and isinstance(hi, int)):
                    raise bad(f"random {key}: randint needs integer bounds, got {args!r}")
        if self.random and self.search != "random":
            raise bad("random distributions need search = 'random'")
        if not isinstance(self.base, dict):
            raise bad("the base config must be TOML sections")
        if "sweep" in self.base:
            raise bad("[sweep] inside the base config")
        # Every point, with the first seed: a bad value fails here, naming the point.
        for point in self.points():
            try:
                self.trial_config(point, self.seeds[0])
            except ConfigError as e:
                raise bad(f"point {_describe(point)}: {e}") from None
        return self

    def _check_key(self, key: str, source: str) -> None:
        from mrd.train import TrainConfig

        section, dot, name = key.partition(".")
        if not dot or section not in SWEEPABLE_SECTIONS:
            raise ConfigError(
                f"{source}: {key!r}: expected section.key with section one of {', '.join(SWEEPABLE_SECTIONS)}"
            )
        if key in RESERVED_KEYS:
            raise ConfigError(f"{source}: {key}: set by the sweep itself (use agent and seeds)")
        known = [f.name for f in fields(TrainConfig)] if section == "train" else list(default_config()[section])
        if name not in known:
            raise ConfigError(f"{source}: {key}: unknown key (known in [{section}]: {', '.join(known)})")

    # -- points and trials --------------------------------------------------------------

    def points(self) -> list[dict[str, Any]]:
        """The configs to try, each ``{section.key: value}`` plus ``"point"``, its index."""
        if self.search == "grid":
            keys = list(self.grid)
            combos = itertools.product(*(self.grid[k] for k in keys))
            pts = [dict(zip(keys, combo, strict=True)) for combo in combos]
        else:
            rng = np.random.default_rng(self.search_seed)
            pts = []
            for _ in range(self.num_samples):
                p: dict[str, Any] = {}
                for key, values in self.grid.items():
                    p[key] = values[int(rng.integers(len(values)))]
                for key, dist in self.random.items():
                    kind, args = next(iter(dist.items()))
                    if kind == "uniform":
                        p[key] = float(rng.uniform(args[0], args[1]))
                    elif kind == "loguniform":
                        p[key] = float(math.exp(rng.uniform(math.log(args[0]), math.log(args[1]))))
                    elif kind == "randint":
                        p[key] = int(rng.integers(args[0], args[1] + 1))
                    else:
                        p[key] = args[int(rng.integers(len(args)))]
                pts.append(p)
        return [{"point": i, **p} for i, p in enumerate(pts)]

    def trial_data(self, point: dict[str, Any], seed: int) -> dict[str, Any]:
        """The TOML data of one trial's run config: ``base`` with the point's values, the
        agent, the seed and the budget."""
        data = copy.deepcopy(self.base)
        for key, value in point.items():
            if key == "point":
                continue
            section, _, name = key.partition(".")
            table = data.setdefault(section, {})
            if not isinstance(table, dict):
                raise ConfigError(f"[{section}] must be a table")
            table[name] = copy.deepcopy(value)
        train = data.setdefault("train", {})
        if not isinstance(train, dict):
            raise ConfigError("[train] must be a table")
        train.update({"agent": self.agent, "seed": seed})
        if "train.timesteps" not in point and self.timesteps is not None:
            train["timesteps"] = self.timesteps
        train["checkpoint_every"] = self.report_steps(self._resolved_timesteps(train))
        return data

    def _resolved_timesteps(self, train: dict[str, Any]) -> int:
        """The ``timesteps`` a trial's ``[train]`` table ``train`` trains for: its own, else
        its recipe's (checked as ``mrd train`` checks it)."""
        from mrd.train import RECIPES, TrainConfig, check_recipe

        if "timesteps" in train:
            v = train["timesteps"]
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"[train] timesteps: expected a positive integer, got {v!r}")
            return v
        recipe = check_recipe(train.get("recipe", TrainConfig.recipe), "[train] recipe")
        return int(RECIPES[recipe]["timesteps"])

    def trial_steps(self) -> int:
        """The most steps any trial trains for (the horizon of early stopping)."""
        return max(self._resolved_timesteps(self.trial_data(p, self.seeds[0])["train"]) for p in self.points())

    def trial_config(self, point: dict[str, Any], seed: int) -> tuple[Any, Any]:
        """``(TrainConfig, physics config)`` of one trial, checked like ``mrd train``'s."""
        from mrd.train import train_config_from_data

        return train_config_from_data(self.trial_data(point, seed), "trial config")

    def report_steps(self, timesteps: int) -> int:
        """Steps between a trial's progress reports (and Tune checkpoints)."""
        return self.report_every or max(1, timesteps // 10)


def _describe(point: dict[str, Any]) -> str:
    items = [f"{k}={v!r}" for k, v in point.items() if k != "point"]
    return f"#{point.get('point', '?')}" + (f" ({', '.join(items)})" if items else "")


# -- one trial ----------------------------------------------------------------------------


def evaluate_model(model: str | Path, roads: str, seeds: Sequence[int], duration_s: float) -> dict[str, float]:
    """The trial's evaluation, with ``mrd evaluate``'s code: the model and passive on the same
    roads (the model's training physics), each RMS metric as a ratio to passive per road and
    averaged over roads."""
    from mrd.evaluate import evaluate

    ev = evaluate([model], roads=roads, seeds=list(seeds), duration_s=duration_s, progress=False)
    table = ev.table()["roads"]
    agent = next(iter(ev.agents))
    out: dict[str, float] = {}
    for metric, short in RATIO_NAMES.items():
        per_road = []
        for road in roads:
            ratio = table[road][agent][metric] / table[road]["passive"][metric]
            out[f"{short}_ratio_{road}"] = float(ratio)
            per_road.append(ratio)
        out[f"{short}_ratio"] = float(np.mean(per_road))
    out["mean_ratio"] = float(np.mean([out[f"{s}_ratio"] for s in RATIO_NAMES.values()]))
    return out


def _return_mean(rows: list[dict[str, Any]]) -> float:
    return float(np.mean([r["return"] for r in rows[-RETURN_WINDOW:]])) if rows else math.nan


#: Progress callback of :func:`train_and_evaluate`: the metrics so far and a directory holding
#: what a resumed trial needs (the run's :data:`CHECKPOINT_FILES` and ``progress.json``).
ReportProgress = Callable[[dict[str, Any], Path], None]


def train_and_evaluate(
    spec: SweepSpec,
    point: dict[str, Any],
    seed: int,
    run_dir: Path,
    resume: bool = False,
    report_progress: ReportProgress | None = None,
) -> dict[str, Any]:
    """One trial's work, with or without Ray: train ``point`` with ``seed`` into ``run_dir``
    (continuing its checkpoint when ``resume``), calling ``report_progress`` after every
    checkpoint, then evaluate; returns the final metrics."""
    from mrd.train import train

    tc, env_cfg = spec.trial_config(point, seed)
    run_dir.mkdir(parents=True, exist_ok=True)
    progress_file = run_dir / "progress.json"
    first = json.loads(progress_file.read_text())["timesteps"] if resume and progress_file.is_file() else 0
    t0 = time.perf_counter()
    last_rows: list[list[dict[str, Any]]] = [[]]

    def on_checkpoint(steps: int, rows: list[dict[str, Any]]) -> None:
        last_rows[0] = rows
        atomic_write_text(progress_file, json.dumps({"timesteps": steps}))
        if report_progress is None or steps == first:
            return
        metrics: dict[str, Any] = {"timesteps": steps, "steps_per_s": (steps - first) / (time.perf_counter() - t0)}
        if rows:  # ASHA compares returns; before the first episode there is none
            metrics["episode_return_mean"] = _return_mean(rows)
        with tempfile.TemporaryDirectory(prefix="mrd-ckpt-") as stage:
            for name in (*CHECKPOINT_FILES, progress_file.name):
                if (run_dir / name).is_file():
                    shutil.copy2(run_dir / name, Path(stage) / name)
            report_progress(metrics, Path(stage))

    # Tune stops a trial through its own channel; the run keeps the host's signal handling.
    train(run_dir, tc, env_cfg, resume=resume, progress=False, handle_signals=False, on_checkpoint=on_checkpoint)
    train_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    metrics = evaluate_model(run_dir / "model.zip", spec.eval_roads, spec.eval_seeds, spec.eval_duration_s)
    return {
        "timesteps": tc.timesteps,
        "episode_return_mean": _return_mean(last_rows[0]),
        "steps_per_s": (tc.timesteps - first) / train_s,
        "train_s": train_s,
        "eval_s": time.perf_counter() - t1,
        "evaluated": True,
        **metrics,
    }


def run_trial(config: dict[str, Any], sweep: dict[str, Any]) -> None:
    """The Tune trainable: :func:`train_and_evaluate` one (point, seed) in the trial's
    directory, restoring Tune's last checkpoint if there is one; progress and the final
    metrics go to ``tune.report``."""
    from ray import tune

    spec = SweepSpec.from_json(sweep)
    trial_dir = Path(tune.get_context().get_trial_dir())
    run_dir = trial_dir / "run"
    run_dir.mkdir(parents=True, exist_ok=True)
    restored = tune.get_checkpoint()
    if restored is not None:
        with restored.as_directory() as d:
            for saved in Path(d).iterdir():
                shutil.copy2(saved, run_dir / saved.name)
    resume = restored is not None and (run_dir / "checkpoint.zip").is_file()
    if not resume and run_dir.exists():
        shutil.rmtree(run_dir)  # a start before the first checkpoint left this scratch run
    with open(trial_dir / "starts.txt", "a", encoding="utf-8") as f:
        f.write(f"{time.time():.3f} {'resumed' if resume else 'fresh'}\n")

    def report(metrics: dict[str, Any], files: Path) -> None:
        tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(str(files)))

    tune.report(train_and_evaluate(spec, config["point"], int(config["seed"]), run_dir, resume, report))


# -- running on Ray -----------------------------------------------------------------------


def require_ray() -> Any:
    """The ``ray`` module, or a clear error naming the extra to install."""
    # No usage reports, no boxed experiment banner, no warnings about frequent checkpoints
    # (a trial checkpoints at each progress report on purpose).
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    os.environ.setdefault("TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S", "0")
    # A report before a trial's first finished episode has no return for ASHA to compare; the
    # scheduler passes over it (Tune's strict check would fail the trial instead).
    os.environ.setdefault("TUNE_DISABLE_STRICT_METRIC_CHECKING", "1")
    from mrd.extras import require_extra

    require_extra("sweep", "mrd sweep")
    import ray

    return ray


def init_ray(address: str | None = None, num_cpus: int | None = None) -> None:
    """Start Ray on this machine (its cores, no dashboard) or join the cluster at
    ``address`` (``auto``, ``HOST:PORT`` or ``ray://HOST:10001``); a cluster that cannot be
    reached is a :class:`ConfigError`."""
    ray = require_ray()
    if ray.is_initialized():
        return
    if address is not None and address != "auto":
        _check_reachable(address)
    try:
        if address is None:
            ray.init(
                num_cpus=num_cpus or os.cpu_count() or 1,
                include_dashboard=False,
                log_to_driver=False,
                configure_logging=False,
            )
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
    except Exception as e:  # Ray raises ConnectionError, RuntimeError, its own errors...
        where = "a local Ray instance" if address is None else f"the Ray cluster at --address {address}"
        raise ConfigError(f"cannot start or reach {where}: {type(e).__name__}: {e}") from None


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fail fast on a cluster address nothing listens at (Ray itself retries for a minute)."""
    import socket

    m = re.fullmatch(r"(?:ray://)?\[?([^\[\]]+?)\]?:(\d{1,5})", address.strip())
    if m is None:
        raise ConfigError(f"--address {address!r}: expected auto, HOST:PORT or ray://HOST:PORT")
    host, port = m[1], int(m[2])
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as e:
        reason = e.strerror or type(e).__name__
        raise ConfigError(
            f"cannot reach the Ray cluster at --address {address}: nothing answers at {host}:{port} ({reason}); "
            "start one with `ray start --head` (docs/sweeps.md)"
        ) from None


@dataclass
class SweepOutcome:
    """What :func:`run_sweep` ended with."""

    rows: list[dict[str, Any]]
    interrupted: bool
    out: Path


#: A Tune trainable taking the trial's ``{"point", "seed"}`` and the spec's JSON.
Trainable = Callable[[dict[str, Any], dict[str, Any]], None]


def _trainable(spec: SweepSpec, trainable: Trainable) -> Any:
    from ray import tune

    return tune.with_resources(tune.with_parameters(trainable, sweep=spec.to_json()), {"cpu": spec.cpus_per_trial})


def _dirname(trial: Any) -> str:
    cfg = trial.config
    return f"point{cfg['point']['point']:03d}_seed{cfg['seed']}"


#: Whether the running sweep draws its progress bar (read by the bar when it first draws, so a
#: restored experiment's pickled callback follows the resuming command's ``--quiet``).
_SHOW_PROGRESS = [True]


def _progress_callback(total: int) -> Any:
    """A Tune callback drawing a tqdm bar over finished trials. Tune pickles it with the
    experiment, so the bar itself is made on the first step and left out of the pickle."""
    from ray.tune import Callback
    from tqdm import tqdm

    class Bar(Callback):
        def __init__(self) -> None:
            self.total = total
            self.bar: Any = None

        def __getstate__(self) -> dict[str, Any]:
            return {"total": self.total, "bar": None}

        def on_step_begin(self, iteration: int, trials: list[Any], **info: Any) -> None:
            if self.bar is None:
                done = sum(t.status in ("TERMINATED", "ERROR") for t in trials)
                hide = not _SHOW_PROGRESS[0]
                self.bar = tqdm(total=self.total, initial=done, unit="trial", desc="sweep", disable=hide)

        def on_trial_result(
            self, iteration: int, trials: list[Any], trial: Any, result: dict[Any, Any], **info: Any
        ) -> None:
            if self.bar is not None and "timesteps" in result:
                self.bar.set_postfix_str(f"{_dirname(trial)} at {result['timesteps']} steps", refresh=False)

        def on_trial_complete(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
            if self.bar is not None:
                self.bar.update(1)

        def on_trial_error(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
            if self.bar is not None:
                self.bar.update(1)

        def on_experiment_end(self, trials: list[Any], **info: Any) -> None:
            if self.bar is not None:
                self.bar.close()
                self.bar = None

    return Bar()


def _tuner(spec: SweepSpec, out: Path, restore: bool, trainable: Trainable, retry_errored: bool = False) -> Any:
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler

    n_trials = len(spec.points()) * len(spec.seeds)
    callbacks = [_progress_callback(n_trials)]
    if restore:
        return tune.Tuner.restore(
            str(out / EXPERIMENT),
            trainable=_trainable(spec, trainable),
            resume_unfinished=True,
            resume_errored=retry_errored,
        )
    scheduler = None
    if spec.early_stopping:
        max_t = spec.trial_steps()
        scheduler = ASHAScheduler(
            metric="episode_return_mean",
            mode="max",
            time_attr="timesteps",
            max_t=max_t,
            # ASHA would stop a trial at max_t, cutting off the evaluation that follows it.
            stop_last_trials=False,
            grace_period=spec.grace_steps or max(1, max_t // 4),
            reduction_factor=2,
        )
    return tune.Tuner(
        _trainable(spec, trainable),
        param_space={"point": tune.grid_search(spec.points()), "seed": tune.grid_search(spec.seeds)},
        tune_config=tune.TuneConfig(
            scheduler=scheduler,
            max_concurrent_trials=spec.max_concurrent,
            # One worker process runs trial after trial (no new interpreter and torch import
            # per trial); every trial seeds everything itself, so results do not change.
            reuse_actors=True,
            trial_dirname_creator=_dirname,
            trial_name_creator=_dirname,
        ),
        run_config=tune.RunConfig(
            name=EXPERIMENT,
            storage_path=str(out.resolve()),
            failure_config=tune.FailureConfig(max_failures=0),
            # Tune forces an experiment snapshot every `num_to_keep` checkpoints of a trial; 4
            # keeps that to every fourth report (`mrd bench sweep`: Ray's overhead per trial).
            checkpoint_config=tune.CheckpointConfig(num_to_keep=4),
            # A trial runs in a working directory of the node it runs on; its training run
            # (model.zip, episodes.csv, tb/) is copied to storage when it ends (the Tune
            # checkpoints carry what a resume needs).
            sync_config=tune.SyncConfig(sync_artifacts=True, sync_artifacts_on_checkpoint=False),
            verbose=0,
            callbacks=callbacks,
        ),
    )


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    address: str | None = None,
    num_cpus: int | None = None,
    resume: bool = False,
    progress: bool = True,
    trainable: Trainable = run_trial,
    retry_errored: bool = False,
) -> SweepOutcome:
    """Run (or, with ``resume``, continue) the sweep into ``out`` and write its results.
    Ray is started (or the cluster joined) before anything is written; a trial that fails
    is reported with its error and the others go on. With ``resume`` and ``retry_errored``,
    failed trials run again from their last checkpoint."""
    require_ray()
    out = Path(out)
    if resume and not (out / EXPERIMENT).is_dir():
        raise ConfigError(f"{out}: no sweep to resume (no {out / EXPERIMENT})")
    init_ray(address, num_cpus)
    if not resume:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "sweep.json", json.dumps(spec.to_json(), indent=2) + "\n")
    _SHOW_PROGRESS[0] = progress
    grid = _tuner(spec, out, resume, trainable, retry_errored).fit()
    rows = result_rows(spec, grid)
    write_results(spec, rows, out)
    return SweepOutcome(rows, any(r["status"] == "unfinished" for r in rows), out)


def load_spec(out: str | Path) -> SweepSpec:
    """The spec of the sweep in ``out`` (its ``sweep.json``)."""
    path = Path(out) / "sweep.json"
    try:
        return SweepSpec.from_json(json.loads(path.read_text(encoding="utf-8"))).validate(str(path))
    except OSError as e:
        raise ConfigError(f"{path}: cannot read the sweep's spec: {e.strerror}") from e
    except (ValueError, TypeError) as e:
        raise ConfigError(f"{path}: not a sweep spec ({e})") from e


# -- results ------------------------------------------------------------------------------


def result_rows(spec: SweepSpec, grid: Any) -> list[dict[str, Any]]:
    """One row per trial of Tune's ``ResultGrid``: the point's values, the seed, the status
    (``done``, ``stopped early``, ``error``, ``unfinished``) and the last metrics."""
    keys = sorted({k for p in spec.points() for k in p if k != "point"})
    metric_cols = _metric_columns(spec)
    rows = []
    points = {p["point"]: p for p in spec.points()}
    # The trial states Tune saved (what a restore continues from): TERMINATED without our
    # evaluation means the scheduler stopped the trial; after Ctrl-C the others are PENDING,
    # RUNNING or PAUSED there, whatever the in-memory objects say.
    states = _saved_states(Path(str(grid.experiment_path)))
    for result in grid:
        m = result.metrics or {}
        # A trial created but not yet started has no config in its result; its directory
        # name (see _dirname) says which (point, seed) it is.
        named = re.fullmatch(r"point(\d+)_seed(\d+)", Path(str(result.path)).name)
        if named is None or int(named[1]) not in points:
            continue
        point, seed = points[int(named[1])], int(named[2])
        if result.error is not None:
            status = "error"
        elif m.get("evaluated"):
            status = "done"
        elif spec.early_stopping and states.get(str(m.get("trial_id"))) == "TERMINATED":
            status = "stopped early"
        else:
            status = "unfinished"
        row: dict[str, Any] = {
            "trial": f"point{point['point']:03d}_seed{seed}",
            "point": point["point"],
            "seed": seed,
            **{k: point.get(k) for k in keys},
            "status": status,
            "error": _error_text(result.error),
        }
        row.update({c: m.get(c) for c in metric_cols})
        rows.append(row)
    # Trials Tune had not created yet when it was interrupted.
    seen = {(r["point"], r["seed"]) for r in rows}
    for point in spec.points():
        for seed in spec.seeds:
            if (point["point"], seed) not in seen:
                row = {"trial": f"point{point['point']:03d}_seed{seed}", "point": point["point"], "seed": seed}
                row.update({k: point.get(k) for k in keys})
                row.update({"status": "unfinished", "error": "", **{c: None for c in metric_cols}})
                rows.append(row)
    rows.sort(key=lambda r: (r["point"], spec.seeds.index(r["seed"]) if r["seed"] in spec.seeds else 0))
    return rows


def _saved_states(experiment: Path) -> dict[str, str]:
    """``{trial_id: status}`` from the newest experiment state Tune wrote in ``experiment``."""
    files = sorted(experiment.glob("experiment_state-*.json"))
    if not files:
        return {}
    try:
        data = json.loads(files[-1].read_text(encoding="utf-8"))
        trials = [json.loads(t[0]) for t in data["trial_data"]]
        return {str(t["trial_id"]): str(t["status"]) for t in trials}
    except (OSError, ValueError, KeyError, TypeError, IndexError):
        return {}


def _error_text(error: Any) -> str:
    if error is None:
        return ""
    text = str(error).strip().splitlines()
    # Tune wraps the trial's exception; its last line names it.
    return text[-1][:500] if text else type(error).__name__


def _metric_columns(spec: SweepSpec) -> list[str]:
    cols = [f"{s}_ratio" for s in RATIO_NAMES.values()] + ["mean_ratio"]
    cols += [f"{s}_ratio_{r}" for s in RATIO_NAMES.values() for r in spec.eval_roads]
    return [*cols, "episode_return_mean", "steps_per_s", "timesteps", "train_s", "eval_s"]


def summarize(spec: SweepSpec, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per point: mean and 95 % CI half-width over its finished seeds of every ratio and the
    return, ranked by the objective (best first; points with no finished seed last)."""
    column, mode = OBJECTIVES[spec.objective]
    keys = sorted({k for p in spec.points() for k in p if k != "point"})
    out = []
    for point in spec.points():
        done = [r for r in rows if r["point"] == point["point"] and r["status"] == "done"]
        entry: dict[str, Any] = {"point": point["point"], **{k: point.get(k) for k in keys}, "seeds_done": len(done)}
        for c in [*(f"{s}_ratio" for s in RATIO_NAMES.values()), "mean_ratio", "episode_return_mean"]:
            entry[c], entry[f"{c}_ci95"] = mean_ci95([r[c] for r in done if r[c] is not None])
        out.append(entry)
    sign = 1.0 if mode == "min" else -1.0
    out.sort(key=lambda e: (e["seeds_done"] == 0, sign * e[column] if e["seeds_done"] else 0.0, e["point"]))
    return out


def summary_markdown(spec: SweepSpec, rows: list[dict[str, Any]], ranked: list[dict[str, Any]]) -> str:
    """``summary.md``: the sweep's setting, the ranked points and the failed trials."""
    column, mode = OBJECTIVES[spec.objective]
    keys = sorted({k for p in spec.points() for k in p if k != "point"})
    steps = spec.timesteps if spec.timesteps is not None else "its recipe's"
    lines = [
        "# Sweep summary",
        "",
        f"Agent {spec.agent}, {steps} steps per trial, seeds {', '.join(map(str, spec.seeds))}; "
        f"evaluated on classes {spec.eval_roads}, road seeds {', '.join(map(str, spec.eval_seeds))}, "
        f"{spec.eval_duration_s:g} s each. Ratios are to the linear passive damper on the same roads; "
        f"mean ± 95 % CI (Student t) over seeds. Ranked by {column} ({mode}).",
        "",
        "| rank | point | "
        + " | ".join(keys)
        + (" | " if keys else "")
        + "seeds | body acc | deflection | tire load | return |",
        "| ---: | ---: | "
        + " | ".join("---" for _ in keys)
        + (" | " if keys else "")
        + "---: | ---: | ---: | ---: | ---: |",
    ]

    def cell(e: dict[str, Any], c: str, fmt: str) -> str:
        v, h = e[c], e[f"{c}_ci95"]
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return "—"
        return f"{v:{fmt}}" + ("" if math.isnan(h) else f" ± {h:{fmt}}")

    for rank, e in enumerate(ranked, 1):
        vals = " | ".join(str(e[k]) for k in keys)
        lines.append(
            f"| {rank} | {e['point']} | {vals}{' | ' if keys else ''}{e['seeds_done']}/{len(spec.seeds)} | "
            f"{cell(e, 'body_acc_ratio', '.3f')} | {cell(e, 'deflection_ratio', '.3f')} | "
            f"{cell(e, 'tire_load_ratio', '.3f')} | {cell(e, 'episode_return_mean', '.1f')} |"
        )
    bad = [r for r in rows if r["status"] != "done"]
    if bad:
        lines += ["", "Trials without a result:", ""]
        lines += [f"- {r['trial']}: {r['status']}" + (f" ({r['error']})" if r["error"] else "") for r in bad]
    return "\n".join(lines) + "\n"


def write_results(spec: SweepSpec, rows: list[dict[str, Any]], out: Path) -> None:
    """``results.csv``, ``results.json``, ``summary.md``, the plots and ``best_config.toml``."""
    from mrd.train import run_toml

    ranked = summarize(spec, rows)
    with atomic_open(out / "results.csv") as f:
        cols = list(rows[0]) if rows else ["trial"]
        w = csv.DictWriter(f, fieldnames=cols, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: _csv_value(v) for k, v in r.items()})
    payload = {"spec": spec.to_json(), "trials": rows, "summary": ranked}
    atomic_write_text(out / "results.json", json.dumps(json_ready(payload), indent=2) + "\n")
    atomic_write_text(out / "summary.md", summary_markdown(spec, rows, ranked))
    done = [r for r in rows if r["status"] == "done"]
    if done:
        from mrd.plotting import plot_sweep

        plot_sweep(spec, done, out)
    if ranked and ranked[0]["seeds_done"]:
        best = next(p for p in spec.points() if p["point"] == ranked[0]["point"])
        tc, env_cfg = spec.trial_config(best, spec.seeds[0])
        head = f"# Best point of the sweep in {out} ({_describe(best)}), ranked by {spec.objective}.\n"
        atomic_write_text(out / "best_config.toml", head + run_toml(tc, env_cfg))


def _csv_value(v: Any) -> Any:
    return json.dumps(v) if isinstance(v, list | dict) else ("" if v is None else v)
