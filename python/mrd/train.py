"""PPO training of the current-choosing agent (``mrd train``), MODEL.md §4 and §7.

Agent A trains on the nominal plant, Agent B with m_s, m_u, k_s, k_t drawn within ±20 % per
episode. stable-baselines3 PPO runs on the Rust vector env with the paper's network and PPO
settings: separate actor and critic 4 → 64 → 64 → 64 (ReLU), softmax over the current levels,
gradient clipping 1, clip 0.2, gamma 0.99, GAE lambda 0.95, minibatch 256 (Adam at 1e-4, not
the paper's 5e-4). Before PPO the actor is warm-started by imitation of a causal law
(``mrd.imitation``). ``[train] recipe`` chooses how much of each: "imitation" (the default)
is the best configuration found, a long DAgger fit of ``lqr-rollout`` and one PPO update;
"ppo" is 200 000 PPO steps after a short warm start from the tuned clipped LQR.

A run stopped at any point (Ctrl-C, a crash) resumes from its last checkpoint and ends with
exactly the model an uninterrupted run with the same seed ends with.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import random
import shutil
import signal
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mrd import _core
from mrd.config import Config, default_config, merge, read_toml, to_toml, validate
from mrd.constraints import (
    CONSTRAINT_FILE,
    CONSTRAINT_KINDS,
    CONSTRAINT_PLOT,
    ConstraintState,
    PassiveLagrangian,
    passive_references,
)
from mrd.errors import ConfigError
from mrd.imitation import COST_TEACHERS, WARM_START_LABELS, check_teacher_draws
from mrd.io import atomic_open, atomic_save, atomic_write_text
from mrd.normalization import NORMALIZATION_KINDS, STATS_FILE, ObservationStats, fold_into_policy, measure

#: Attribute of the PPO model that carries the resume state inside ``checkpoint.zip``.
RESUME_ATTR = "_mrd_resume"
#: Version of that state's layout.
RESUME_FORMAT = 1
#: Episode columns of ``episodes.csv`` taken from the env's episode summary.
EPISODE_KEYS = (
    "return",
    "length",
    "rms_body_acc_mps2",
    "rms_suspension_deflection_m",
    "rms_dynamic_tire_load_n",
    "mean_current_a",
)


#: Files of a training run in its directory (``tb/`` aside).
RUN_FILES = (
    "config.toml",
    "checkpoint.zip",
    "model.zip",
    "episodes.csv",
    "training_curve.png",
    "warm_start.json",
    STATS_FILE,
    CONSTRAINT_FILE,
    CONSTRAINT_PLOT,
)
#: The run files every finished run has (``warm_start.json`` only a warm-started one,
#: ``observation_normalization.json`` only one with ``observation_normalization = "rollout"``,
#: ``constraint.csv`` and ``constraint.png`` only one with ``constraint = "passive"``).
FINISHED_RUN_FILES = RUN_FILES[:5]
#: Most envs of one batch (``num_envs``).
MAX_NUM_ENVS = 1024
#: Most decisions of one rollout (``num_envs * n_steps``): the rollout buffer's size.
MAX_ROLLOUT = 1 << 21
#: Most training steps of one run.
MAX_TIMESTEPS = 10**10


class TrainingInterrupted(Exception):
    """Ctrl-C or SIGTERM during training; ``checkpoint`` holds the state after the last
    completed update (step ``timesteps``), which a ``--resume`` continues from bit-identically.
    ``signum`` is the signal received (``SIGINT`` for a plain ``KeyboardInterrupt``)."""

    def __init__(self, checkpoint: Path, timesteps: int | None = None, signum: int = signal.SIGINT) -> None:
        at = f" at step {timesteps}" if timesteps is not None else ""
        super().__init__(f"interrupted; resume from {checkpoint}{at}")
        self.checkpoint = checkpoint
        self.timesteps = timesteps
        self.signum = signum


class _Stop(Exception):
    """Raised between two updates, after the checkpoint, when a stop signal was received."""


#: Parameter randomisation of each agent (MODEL.md §4).
AGENT_RANDOMIZATION = {"A": 0.0, "B": 0.2}


#: The :class:`TrainConfig` fields that are stable-baselines3 ``PPO`` arguments of the same name.
PPO_SETTINGS = (
    "learning_rate",
    "n_steps",
    "batch_size",
    "n_epochs",
    "gamma",
    "gae_lambda",
    "clip_range",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
)


@dataclass
class TrainConfig:
    """PPO settings. Fields marked (paper) come from the paper; the others are chosen."""

    agent: str = "A"
    """Which agent: "A" (nominal plant) or "B" (±20 % randomisation)."""
    recipe: str = "imitation"
    """How the agent is trained (chosen; issue 11, docs/results.md). "imitation" (the default,
    the best configuration found: no causal baseline dominates it on B, C or D) fits the actor
    by DAgger to the causal "lqr-rollout" law with the ``[control]`` gains as they are (200 000
    decisions, 20 passes over the labels per round), then runs one PPO update (4 096 steps): PPO
    for longer walks back to its reward's trade-off. "ppo" is the paper's PPO: 200 000 steps after
    a warm start of a tenth as many decisions from the clipped LQR tuned for the run's reward. A
    recipe sets the defaults of ``timesteps``, ``warm_start``, ``warm_start_decisions``,
    ``warm_start_epochs`` and ``warm_start_tune`` (``RECIPE_KEYS``); a key given in ``[train]`` or
    on the command line wins, and the run's config.toml records every one."""
    timesteps: int = 4096
    """Steps of PPO after the warm start (one step is one control period, ``control_period_s``);
    the default is the recipe's: 4 096 (one update) for "imitation", 200 000 for "ppo"."""
    seed: int = 1
    """Seed of the env batch and of torch/NumPy."""
    num_envs: int = 16
    """Envs stepped together in Rust (chosen)."""
    n_steps: int = 256
    """Rollout length per env between updates (chosen): 16 x 256 = 4096 decisions per update.
    At 2e6 decisions (agent A, C/D body acc. x passive, seeds 101-103): 512 gave 0.849/0.810,
    256 0.801/0.794, 128 0.804/0.792; 512 with 10 epochs 0.800/0.788 at 2/3 of the speed."""
    batch_size: int = 256
    """Minibatch size (paper)."""
    n_epochs: int = 5
    """Passes over each rollout (chosen)."""
    learning_rate: float = 1e-4
    """Adam learning rate of actor and critic (chosen; the paper's 5e-4 led the warm-started
    actor away from its teacher's front, docs/results.md)."""
    gamma: float = 0.99
    """Discount (paper)."""
    gae_lambda: float = 0.95
    """GAE λ (paper)."""
    clip_range: float = 0.2
    """PPO clip (paper)."""
    ent_coef: float = 0.01
    """Entropy weight (chosen: the MATLAB toolbox default the paper's layer names suggest)."""
    reward_scale: float = 1.0
    """Factor on the rewards PPO sees (chosen). The episode returns reported stay the paper's."""
    vf_coef: float = 0.5
    """Value-loss weight (chosen, SB3 default)."""
    max_grad_norm: float = 1.0
    """Gradient clipping (paper)."""
    hidden_sizes: list[int] = field(default_factory=lambda: [64, 64, 64])
    """Hidden layers of both the actor and the (separate) critic (paper)."""
    control_period_s: float = 0.005
    """Decision (control) period of the agent, s (chosen): 200 Hz, within an MR damper's
    ~10 ms response. The plant is integrated at the default 0.5 ms step
    (``_core.substeps_for_period``); the run's config.toml records ``[sim]`` accordingly, and
    ``mrd evaluate`` runs the agent and every baseline at this period. With gamma = 0.99 per
    decision PPO looks 0.5 s ahead; at 1 ms (0.1 s) it did not learn to damp the body. The
    seeded road is sampled at this period, so another period drives another road from the same
    seed (docs/model.md, Road)."""
    torch_threads: int = 1
    """Torch threads: one, so the Rust env keeps the second core of the 2-core machine."""
    checkpoint_every: int = 1
    """Steps between atomic checkpoints, which are taken between an update and the next rollout:
    1 (the default) saves after every update, so SIGKILL or a power cut loses at most one
    update (``num_envs * n_steps`` steps); a larger value saves after the first update that
    reaches it. SIGINT and SIGTERM always save the last completed update."""
    warm_start: str = "lqr-rollout"
    """Teacher of an imitation warm start before PPO (chosen; ``mrd.imitation``): a full-state
    law of ``_core.teacher_names()`` ("lqr-rollout", the clipped LQR improved by stochastic
    rollout: about 3 ms per label; "lqr-clipped"; "linear-clipped"; "skyhook-passive"), or "" for none (PPO from
    scratch, as in the paper); the default is the recipe's. A resumed run does not redo it."""
    warm_start_decisions: int = 200_000
    """Decisions the warm start takes (half DAgger, half the critic's rollout), on top of
    ``timesteps``: 0 takes a tenth of ``timesteps``; the default is the recipe's. The critic's
    rollout takes at least 1 000 decisions per env; ``warm_start.json`` records them all."""
    warm_start_rounds: int = 4
    """DAgger rounds of the warm start."""
    warm_start_epochs: int = 20
    """Passes over the labels after each DAgger round (the critic gets four times as many); the
    default is the recipe's."""
    warm_start_departure_weight: float = 3.0
    """Weight, in the actor's fit, of a label where the "lqr-rollout" teacher departs from its
    base law's level, against 1 for one where it keeps it (chosen; ``mrd.imitation``): 3 moved
    the student from the clipped LQR's front to below it on all three metrics, 1, 2 and 6 less so
    (docs/results.md, nineteenth round). 1 weighs every label alike; a teacher without a base
    law, such as "lqr-clipped", has no such labels."""
    warm_start_labels: str = "levels"
    """What the warm start's labels are (``mrd.imitation``): "levels" (the default), the level
    nearest to the teacher's current at each state, fitted by cross-entropy (weighted by
    ``warm_start_departure_weight``); "costs" (``lqr-rollout`` only), the teacher's estimate of
    every level's cost at the state, on the road futures of its screen and second look, fitted
    as soft targets ``softmax(-regret / warm_start_cost_temperature)`` (a level's regret: its
    cost above the cheapest level's, relative to that cost). Costs tell the student how much
    each level matters where its observation cannot tell the teacher's states apart; they take
    about 2.4 times the teacher's work per label. Under a 10 ms coil lag they brought the
    student no closer to its teacher (docs/results.md, twenty-second round)."""
    warm_start_cost_temperature: float = 0.0003
    """Temperature of ``warm_start_labels = "costs"``, in relative regret. One period's current
    moves the cost of the teacher's 0.25 s horizon by a fraction of a percent (the next levels
    are typically 0.01-0.5 % costlier than the cheapest), so at 0.0003 a level 0.03 % costlier
    keeps e⁻¹ of the cheapest one's share (chosen; 0.001 measured alike, docs/results.md,
    twenty-second round)."""
    warm_start_teacher_draws: int = 1
    """Independent draws of the teacher's road futures behind each label (``lqr-rollout`` with
    ``warm_start_labels = "levels"`` only; ``mrd.imitation.draws_labels``): the label is the
    level nearest to the mean current of this many copies of the teacher, each with its own
    ``[control] rollout_seed`` (the config's + 0, 1, ...). The teacher picks by 8 + 16 sampled
    futures, so under a 10 ms coil lag another draw keeps its level at only 30 % of the states
    where it departs from the clipped LQR; the mean of 3 draws drives the car as well as one
    draw and is a steadier function of the state. Each draw costs a whole teacher's work; 1
    (the default) is the teacher's own level (docs/results.md, twenty-third round). With a coil
    lag, 3 draws on a third of the labels (``warm_start_decisions = 66667``, the same work as one
    draw) gave students with less of all three metrics than one draw; without a lag they were
    no better (twenty-fourth round)."""
    warm_start_tune: bool = False
    """Tune the teacher's gains for the run's reward first (``mrd.tuning``, road seeds 101-102 of
    C and D); false keeps the config's ``[control]`` gains. The default is the recipe's."""
    observation_normalization: str = "none"
    """"none" (the default): PPO sees the env's observations, divided by fixed physical scales.
    "rollout": their mean and standard deviation on a rollout of the policy training starts
    from (the warm-start teacher with the config's gains, else random levels; 1 000 decisions
    per env) are measured first and PPO sees ``(obs - mean) / std`` with these fixed
    statistics, which are folded into the first layer of actor and critic at the end, so
    ``model.zip`` takes the env's observations (``mrd.normalization``)."""
    constraint: str = "none"
    """"none" (the default): PPO maximises the ``[reward]`` as it is. "passive": a Lagrangian
    (``mrd.constraints``) holds the RMS suspension deflection and RMS dynamic tire load on each
    training road class at ``constraint_ratio`` x the passive car's, by weighing K2 and K3 with
    per-class multipliers adapted after every rollout (they start at 1, the ``[reward]`` as it
    is; the three penalties are divided by (1 + m_x + m_t) / 3, so the rewards keep their
    scale); ``constraint.csv`` records them."""
    constraint_ratio: float | list[float] = 0.97
    """Ratio to passive (linear c_s) that ``constraint = "passive"`` holds deflection and tire
    load at, on each class: one number for both, or [deflection, tire load]. Below 1 leaves a
    margin for roads other than the training ones; above 1 lets a comfort agent spend up to that
    much of each (for example the levels of the comfort-tuned clipped LQR)."""
    constraint_lr: float = 0.5
    """Dual step of ``constraint = "passive"``: a multiplier changes by a factor
    exp(constraint_lr (ratio / constraint_ratio - 1)) per rollout."""

    def validate(self) -> TrainConfig:
        if not isinstance(self.agent, str) or self.agent not in AGENT_RANDOMIZATION:
            raise ConfigError(f"[train] agent: expected 'A' or 'B', got {self.agent!r}")
        check_recipe(self.recipe, "[train] recipe")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2**32:
            raise ConfigError(f"[train] seed: expected an integer in 0..2^32, got {self.seed!r}")
        if (
            isinstance(self.ent_coef, bool)
            or not isinstance(self.ent_coef, int | float)
            or not (0 <= self.ent_coef and np.isfinite(self.ent_coef))
        ):
            raise ConfigError(f"[train] ent_coef: expected a number >= 0, got {self.ent_coef!r}")
        v = self.warm_start_decisions
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ConfigError(f"[train] warm_start_decisions: expected an integer >= 0, got {v!r}")
        if not isinstance(self.warm_start_tune, bool):
            raise ConfigError(f"[train] warm_start_tune: expected true or false, got {self.warm_start_tune!r}")
        if self.warm_start_labels not in WARM_START_LABELS:
            raise ConfigError(
                f"[train] warm_start_labels: expected one of {WARM_START_LABELS}, got {self.warm_start_labels!r}"
            )
        if self.warm_start_labels == "costs" and self.warm_start not in COST_TEACHERS:
            raise ConfigError(
                f'[train] warm_start_labels = "costs": only {COST_TEACHERS} estimate every level\'s cost, '
                f"not warm_start = {self.warm_start!r}"
            )
        check_teacher_draws(self.warm_start_teacher_draws, self.warm_start, self.warm_start_labels)
        if self.observation_normalization not in NORMALIZATION_KINDS:
            raise ConfigError(
                f"[train] observation_normalization: expected one of {NORMALIZATION_KINDS}, "
                f"got {self.observation_normalization!r}"
            )
        if self.constraint not in CONSTRAINT_KINDS:
            raise ConfigError(f"[train] constraint: expected one of {CONSTRAINT_KINDS}, got {self.constraint!r}")
        ratio = self.constraint_ratio
        ratios = ratio if isinstance(ratio, list) and len(ratio) == 2 else [ratio]
        if any(isinstance(r, bool) or not (isinstance(r, int | float) and 0 < r <= 2) for r in ratios):
            raise ConfigError(
                f"[train] constraint_ratio: expected a number in (0, 2] or two of them "
                f"[deflection, tire load], got {ratio!r}"
            )
        teachers = ("", *_core.teacher_names())
        if not isinstance(self.warm_start, str) or self.warm_start not in teachers:
            raise ConfigError(f"[train] warm_start: expected one of {teachers}, got {self.warm_start!r}")
        for name in (
            "timesteps",
            "num_envs",
            "n_steps",
            "batch_size",
            "n_epochs",
            "torch_threads",
            "checkpoint_every",
            "warm_start_rounds",
            "warm_start_epochs",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"[train] {name}: expected a positive integer, got {v!r}")
        for name in (
            "learning_rate",
            "gamma",
            "gae_lambda",
            "clip_range",
            "max_grad_norm",
            "reward_scale",
            "control_period_s",
            "vf_coef",
            "constraint_lr",
            "warm_start_departure_weight",
            "warm_start_cost_temperature",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, int | float) and 0 < v and np.isfinite(v)):
                raise ConfigError(f"[train] {name}: expected a positive number, got {v!r}")
        if self.num_envs > MAX_NUM_ENVS:
            raise ConfigError(f"[train] num_envs: at most {MAX_NUM_ENVS} envs per batch, got {self.num_envs}")
        if self.num_envs * self.n_steps > MAX_ROLLOUT:
            raise ConfigError(
                f"[train] num_envs x n_steps: a rollout holds at most {MAX_ROLLOUT} decisions, "
                f"got {self.num_envs} x {self.n_steps} = {self.num_envs * self.n_steps}"
            )
        if self.timesteps > MAX_TIMESTEPS:
            raise ConfigError(f"[train] timesteps: at most {MAX_TIMESTEPS:.0e}, got {self.timesteps}")
        if self.control_period_s > 0.1:
            raise ConfigError(f"[train] control_period_s: expected at most 0.1 s, got {self.control_period_s!r}")
        if not (self.gamma <= 1 and self.gae_lambda <= 1):
            raise ConfigError("[train] gamma and gae_lambda must be <= 1")
        if (
            not isinstance(self.hidden_sizes, list)
            or not 1 <= len(self.hidden_sizes) <= 16
            or any(isinstance(h, bool) or not isinstance(h, int) or not 1 <= h <= 4096 for h in self.hidden_sizes)
        ):
            raise ConfigError(
                f"[train] hidden_sizes: expected 1 to 16 layer widths in 1..=4096, got {self.hidden_sizes!r}"
            )
        return self


#: The ``[train]`` keys whose defaults a recipe sets.
RECIPE_KEYS = ("timesteps", "warm_start", "warm_start_decisions", "warm_start_epochs", "warm_start_tune")
#: The defaults each ``[train] recipe`` sets (``recipe`` documents them): "imitation"'s are the
#: :class:`TrainConfig` fields' defaults; "ppo" is the seventh round's PPO agent
#: (docs/results.md), the one ``mrd reproduce`` trains as agent_a and agent_b.
RECIPES: dict[str, dict[str, Any]] = {
    "imitation": {f.name: f.default for f in dataclasses.fields(TrainConfig) if f.name in RECIPE_KEYS},
    "ppo": {
        "timesteps": 200_000,
        "warm_start": "lqr-clipped",
        "warm_start_decisions": 0,
        "warm_start_epochs": 5,
        "warm_start_tune": True,
    },
}


def check_recipe(recipe: object, where: str) -> str:
    """``recipe`` if it names one of :data:`RECIPES`, else a ConfigError naming ``where``."""
    if not isinstance(recipe, str) or recipe not in RECIPES:
        raise ConfigError(f"{where}: expected one of {', '.join(map(repr, RECIPES))}, got {recipe!r}")
    return recipe


def field_docs(cls: type = TrainConfig) -> dict[str, str]:
    """The documentation of each field of the dataclass ``cls`` (by default :class:`TrainConfig`):
    the string literal that follows the field in the class body, with its indentation removed.
    ``mrd train`` builds its options' help from it. Empty when the source is not available."""
    import ast
    import inspect
    import textwrap

    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    node = ast.parse(source).body[0]
    if not isinstance(node, ast.ClassDef):
        return {}
    docs: dict[str, str] = {}
    for stmt, after in zip(node.body, node.body[1:], strict=False):
        if (
            isinstance(stmt, ast.AnnAssign)
            and isinstance(stmt.target, ast.Name)
            and isinstance(after, ast.Expr)
            and isinstance(after.value, ast.Constant)
            and isinstance(after.value.value, str)
        ):
            docs[stmt.target.id] = inspect.cleandoc(after.value.value)
    return docs


def load_train_config(path: str | Path | None, **overrides: Any) -> tuple[TrainConfig, Config]:
    """A run's settings: ``[train]`` plus every physics section, from a TOML file (or the
    defaults) with keyword overrides of ``[train]`` keys."""
    if path is None:
        return train_config_from_data(None, "config", **overrides)
    data = read_toml(path)
    return train_config_from_data(data, str(path), **overrides)


def train_config_from_data(data: dict[str, Any] | None, source: str, **overrides: Any) -> tuple[TrainConfig, Config]:
    """:func:`load_train_config` of already-parsed TOML ``data`` (``None``: the defaults);
    ``source`` names it in error messages."""
    env_cfg = default_config()
    file_sim: dict[str, Any] = {}
    train_fields = {f.name for f in dataclasses.fields(TrainConfig)}
    values: dict[str, Any] = {}
    path = source
    if data is not None:
        data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
        train = data.pop("train", {})
        if not isinstance(train, dict):
            raise ConfigError(f"{path}: [train] must be a table")
        file_sim = dict(data.get("sim", {}))
        unknown = set(train) - train_fields
        if unknown:
            raise ConfigError(f"{path}: [train] unknown key(s) {', '.join(sorted(unknown))}")
        values.update(train)
        if "control_period_s" not in train and "control_period_s" in file_sim:
            # [sim] alone (a file written before [train] had the key) sets the agent's period.
            values["control_period_s"] = file_sim["control_period_s"]
        env_cfg = merge(env_cfg, data, str(path))
    values.update({k: v for k, v in overrides.items() if v is not None})
    # The recipe's defaults fill the keys it sets that neither the file nor an override gives.
    recipe = check_recipe(values.get("recipe", TrainConfig.recipe), f"{path}: [train] recipe")
    for key, value in RECIPES[recipe].items():
        values.setdefault(key, value)
    tc = TrainConfig(**values).validate()
    env_cfg["env"]["randomization"] = AGENT_RANDOMIZATION[tc.agent]
    period = float(tc.control_period_s)
    implied = {"control_period_s": period, "substeps": _core.substeps_for_period(period)}
    for key, value in implied.items():
        if key in file_sim and file_sim[key] != value:
            raise ConfigError(
                f"{path}: [sim] {key} = {file_sim[key]!r} disagrees with [train] control_period_s = {period!r} "
                f"(which implies {key} = {value!r}); set the agent's period with [train] control_period_s only"
            )
    env_cfg["sim"].update(implied)
    validate(env_cfg, path)
    return tc, env_cfg


def run_toml(tc: TrainConfig, env_cfg: Config) -> str:
    """``config.toml`` of a run: ``[train]`` and every physics section."""
    lines = ["[train]"]
    for f in dataclasses.fields(tc):
        v = getattr(tc, f.name)
        if isinstance(v, bool):
            lines.append(f"{f.name} = {'true' if v else 'false'}")
        else:
            lines.append(f"{f.name} = {v!r}" if not isinstance(v, str) else f'{f.name} = "{v}"')
    return "\n".join(lines) + "\n\n" + to_toml(env_cfg)


def _rows_to_csv(path: Path, rows: list[dict[str, Any]], fieldnames: list[str] | None = None) -> None:
    """``rows`` as a CSV file, written atomically: the columns ``fieldnames`` (other keys are
    left out, and the header is written even without rows), else the keys of the first row
    (and an empty file without rows)."""
    with atomic_open(path) as f:
        keys = fieldnames if fieldnames is not None else list(rows[0]) if rows else None
        if keys is not None:
            w = csv.DictWriter(f, fieldnames=keys, lineterminator="\n", extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)


def plot_training_curve(rows: list[dict[str, Any]], path: Path, agent: str) -> None:
    """Paper Figure 7: episode return against episodes, with a moving average."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    if rows:
        ret = np.array([r["return"] for r in rows])
        ax.plot(np.arange(1, ret.size + 1), ret, lw=0.6, alpha=0.5, label="episode return")
        k = max(1, min(50, ret.size // 5))
        ax.plot(np.arange(k, ret.size + 1), np.convolve(ret, np.ones(k) / k, "valid"), lw=1.5, label=f"mean of {k}")
        ax.legend()
    ax.set_xlabel("episode")
    ax.set_ylabel("return")
    ax.set_title(f"PPO training, agent {agent}")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=120))
    plt.close(fig)


#: Called after every checkpoint with the steps trained and the episode rows so far.
OnCheckpoint = Callable[[int, list[dict[str, Any]]], None]


def holds_run(out_dir: str | Path) -> list[str]:
    """The run files (:data:`RUN_FILES`, ``tb/``) already in ``out_dir``."""
    out = Path(out_dir)
    return [n for n in (*RUN_FILES, "tb") if (out / n).exists() or (out / n).is_symlink()]


class _StopRequest:
    """SIGINT / SIGTERM handlers for the duration of a run: the first signal asks the run to
    stop after the current update (it then saves that update and raises
    :class:`TrainingInterrupted`); a second SIGINT or SIGTERM interrupts at once, keeping the
    last checkpoint. Installed only in the main thread (a run in a worker thread, such as a
    Ray Tune trial, keeps its host's handling)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.signum: int | None = None

    def _handle(self, signum: int, _frame: object) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum

    @contextlib.contextmanager
    def installed(self, enabled: bool) -> Iterator[None]:
        if not enabled or threading.current_thread() is not threading.main_thread():
            yield
            return
        previous = {s: signal.getsignal(s) for s in self.SIGNALS}
        for s in self.SIGNALS:
            signal.signal(s, self._handle)
        try:
            yield
        finally:
            for s, h in previous.items():
                signal.signal(s, h)


def train(
    out_dir: str | Path,
    tc: TrainConfig,
    env_cfg: Config,
    resume: bool = False,
    progress: bool = True,
    force: bool = False,
    handle_signals: bool = True,
    on_checkpoint: OnCheckpoint | None = None,
) -> Path:
    """Train and write ``model.zip``, ``checkpoint.zip``, ``config.toml``, ``tb/``,
    ``episodes.csv`` and ``training_curve.png`` into ``out_dir``; returns the model path.

    Checkpoints are written between an update and the next rollout (where the model, the
    optimiser, the env batch and the random generators decide all that follows), every
    ``checkpoint_every`` steps (default: every update) and at the end; they carry the Rust env
    state and the torch, NumPy and Python random states, so ``resume=True`` continues
    bit-identically to an uninterrupted run. ``on_checkpoint(step, episode_rows)`` is called after
    each (``mrd sweep`` reports progress to Ray there); it does not change the run.

    A directory that already holds a run (:func:`holds_run`) is refused unless ``resume`` (which
    continues it) or ``force`` (which deletes its run files first). With ``handle_signals`` (and
    in the main thread), SIGINT and SIGTERM let the current update finish, save it, and raise
    :class:`TrainingInterrupted`; so does a plain ``KeyboardInterrupt``, keeping the last
    checkpoint. A run refused before it wrote anything leaves no directory behind."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: exists and is not a directory")
    existing = holds_run(out)
    if resume and force:
        raise ConfigError("train: resume and force exclude each other")
    if not resume and existing:
        if not force:
            raise ConfigError(
                f"{out}: already holds a run ({', '.join(existing)}); `mrd train --resume {out}` continues it, "
                "--force replaces it"
            )
        for name in existing:
            target = out / name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            else:
                target.unlink()
    created = not out.exists()
    stop = _StopRequest()
    try:
        with stop.installed(handle_signals):
            return _train(out, tc, env_cfg, resume, progress, stop, on_checkpoint)
    except BaseException:
        if created and out.is_dir() and not any(out.iterdir()):
            with contextlib.suppress(OSError):
                out.rmdir()
        raise


def _load_checkpoint(checkpoint: Path, env: Any) -> Any:
    from stable_baselines3 import PPO

    from mrd.io import MAX_MODEL_BYTES, check_size

    if not checkpoint.exists():
        raise ConfigError(f"{checkpoint}: no checkpoint to resume from")
    check_size(checkpoint, "checkpoint", MAX_MODEL_BYTES)
    try:
        # force_reset=False keeps the saved last observation, so no env reset intervenes.
        return PPO.load(checkpoint, env=env, device="cpu", force_reset=False)
    except Exception as e:  # SB3 raises many kinds (zip, pickle, key, value errors)
        raise ConfigError(
            f"{checkpoint}: not a readable checkpoint ({type(e).__name__}: {e}); "
            "start a new run with --force, or restore the file"
        ) from e


def _train(
    out: Path,
    tc: TrainConfig,
    env_cfg: Config,
    resume: bool,
    progress: bool,
    stop: _StopRequest,
    on_checkpoint: OnCheckpoint | None,
) -> Path:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    from mrd.sb3 import ConstrainedRewards, NormalizedObservations, RustVecEnv

    checkpoint = out / "checkpoint.zip"
    if resume and not checkpoint.exists():
        raise ConfigError(f"{checkpoint}: no checkpoint to resume from")
    torch.set_num_threads(tc.torch_threads)
    raw_env = RustVecEnv(tc.num_envs, config=env_cfg, seed=tc.seed, reward_scale=tc.reward_scale)
    env: Any = raw_env
    stats: ObservationStats | None = None
    if tc.observation_normalization == "rollout":
        n_obs = int(raw_env.observation_space.shape[0])  # type: ignore[index]
        if resume:
            stats = ObservationStats.read(out / STATS_FILE, n_obs)
        else:
            out.mkdir(parents=True, exist_ok=True)
            stats = measure(raw_env, tc.warm_start, tc.seed)
            atomic_write_text(out / STATS_FILE, json.dumps(stats.as_dict(), indent=2) + "\n")
        env = NormalizedObservations(raw_env, stats)
    lagrangian: PassiveLagrangian | None = None
    if tc.constraint == "passive":
        lagrangian = PassiveLagrangian(passive_references(env_cfg), tc.constraint_ratio, tc.constraint_lr)
        env = ConstrainedRewards(env, lagrangian, tc.reward_scale)
    rows: list[dict[str, Any]] = []
    constraint_rows: list[dict[str, Any]] = []
    if resume:
        model = _load_checkpoint(checkpoint, env)
    else:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "config.toml", run_toml(tc, env_cfg))
        model = PPO(
            "MlpPolicy",
            env,
            **{name: getattr(tc, name) for name in PPO_SETTINGS},
            policy_kwargs={
                "net_arch": {"pi": list(tc.hidden_sizes), "vf": list(tc.hidden_sizes)},
                "activation_fn": torch.nn.ReLU,
            },
            tensorboard_log=str(out / "tb"),
            seed=tc.seed,
            device="cpu",
            verbose=0,
        )

    if not resume and tc.warm_start:
        from mrd.imitation import warm_start

        report = warm_start(
            model,
            env,
            tc.warm_start,
            tc.warm_start_decisions or tc.timesteps // 10,
            tc.warm_start_rounds,
            tc.warm_start_epochs,
            tc.seed,
            progress,
            tune=env_cfg if tc.warm_start_tune else None,
            departure_weight=float(tc.warm_start_departure_weight),
            cost_temperature=float(tc.warm_start_cost_temperature) if tc.warm_start_labels == "costs" else None,
            teacher_draws=int(tc.warm_start_teacher_draws),
        )
        atomic_write_text(out / "warm_start.json", json.dumps(report.as_dict(), indent=2) + "\n")

    def resume_state() -> dict[str, Any]:
        return {
            "format": RESUME_FORMAT,
            "num_timesteps": model.num_timesteps,
            "env_state": env.get_state(),
            "torch_rng": torch.get_rng_state().numpy().tobytes(),
            "numpy_rng": np.random.get_state(),
            "python_rng": random.getstate(),
            "episodes": [dict(r) for r in rows],
            "constraint": None
            if lagrangian is None
            else {"state": lagrangian.state().as_dict(), "rows": [dict(r) for r in constraint_rows]},
        }

    def save_checkpoint() -> None:
        # Only called between a PPO update and the next rollout, where the model, the
        # optimiser, the env batch and the random generators decide all that follows.
        setattr(model, RESUME_ATTR, resume_state())
        atomic_save(checkpoint, lambda tmp: model.save(tmp))
        setattr(model, RESUME_ATTR, None)
        _rows_to_csv(out / "episodes.csv", rows, ["episode", "timesteps", *EPISODE_KEYS])
        if lagrangian is not None:
            _rows_to_csv(out / CONSTRAINT_FILE, constraint_rows)
        if on_checkpoint is not None:
            on_checkpoint(model.num_timesteps, rows)

    if resume:
        state = getattr(model, RESUME_ATTR, None)
        if not isinstance(state, dict) or state.get("format") != RESUME_FORMAT:
            raise ConfigError(f"{checkpoint}: holds no resume state of format {RESUME_FORMAT}")
        keys = ("num_timesteps", "env_state", "torch_rng", "numpy_rng", "python_rng", "episodes")
        missing = [k for k in keys if k not in state]
        if missing or not isinstance(state["episodes"], list):
            raise ConfigError(f"{checkpoint}: damaged resume state (missing {', '.join(missing) or 'episodes'})")
        if state["num_timesteps"] != model.num_timesteps:
            raise ConfigError(
                f"{checkpoint}: resume state is for step {state['num_timesteps']}, not {model.num_timesteps}"
            )
        saved = {k: getattr(model, k) for k in ("n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "ent_coef")}
        wanted = {k: getattr(tc, k) for k in saved}
        if saved != wanted or model.n_envs != tc.num_envs:
            raise ConfigError(
                f"{checkpoint}: was trained with {saved} on {model.n_envs} envs, but {out / 'config.toml'} now says "
                f"{wanted} on {tc.num_envs} envs; a resumed run keeps its settings (start a new run instead)"
            )
        try:
            env.set_state(state["env_state"])
            torch.set_rng_state(torch.from_numpy(np.frombuffer(state["torch_rng"], dtype=np.uint8).copy()))
            np.random.set_state(state["numpy_rng"])
            random.setstate(state["python_rng"])
            rows = [dict(r) for r in state["episodes"]]
            if lagrangian is not None:
                saved_constraint = state.get("constraint")
                if not isinstance(saved_constraint, dict):
                    raise ConfigError(f"{checkpoint}: holds no constraint state, but [train] constraint = 'passive'")
                lagrangian.load_state(ConstraintState.from_dict(saved_constraint["state"], lagrangian.classes))
                constraint_rows = [dict(r) for r in saved_constraint["rows"]]
        except ConfigError:
            raise
        except Exception as e:  # a state of the right format but damaged contents
            raise ConfigError(f"{checkpoint}: damaged resume state ({type(e).__name__}: {e})") from e
        setattr(model, RESUME_ATTR, None)
        atomic_write_text(out / "config.toml", run_toml(tc, env_cfg))  # records a longer --timesteps

    class Progress(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.bar = tqdm(
                total=tc.timesteps, initial=model.num_timesteps, unit="step", disable=not progress, mininterval=0.5
            )
            self.last_saved: int | None = model.num_timesteps if resume else None

        def _on_rollout_start(self) -> None:
            # Between an update and the next rollout: the only place the state is consistent.
            due = self.last_saved is None or self.num_timesteps - self.last_saved >= tc.checkpoint_every
            if due or (stop.signum is not None and self.last_saved != self.num_timesteps):
                save_checkpoint()
                self.last_saved = self.num_timesteps
            if stop.signum is not None:
                raise _Stop

        def _on_rollout_end(self) -> None:
            if lagrangian is not None:
                lagrangian.update()
                constraint_rows.append(lagrangian.row(self.num_timesteps))
                ratios = lagrangian.ratios()
                if not np.isnan(ratios).all():
                    self.bar.set_postfix(worst_ratio=f"{np.nanmax(ratios):.3f}", refresh=False)

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", []):
                summary = info.get("episode_summary")
                if summary is not None:
                    row = {k: summary[k] for k in EPISODE_KEYS}
                    rows.append({"episode": len(rows) + 1, "timesteps": self.num_timesteps, **row})
            self.bar.update(self.num_timesteps - self.bar.n)
            if rows and self.n_calls % 64 == 0:
                self.bar.set_postfix(reward=f"{np.mean([r['return'] for r in rows[-10:]]):.0f}", refresh=False)
            return True

    callback = Progress()
    try:
        model.learn(
            total_timesteps=max(0, tc.timesteps - model.num_timesteps),
            callback=callback,
            reset_num_timesteps=not resume,
            tb_log_name=f"agent_{tc.agent}",
        )
    except _Stop:
        callback.bar.close()
        raise TrainingInterrupted(checkpoint, callback.last_saved, stop.signum or signal.SIGINT) from None
    except KeyboardInterrupt:
        callback.bar.close()
        if not checkpoint.exists() or callback.last_saved is None:
            raise
        raise TrainingInterrupted(checkpoint, callback.last_saved, stop.signum or signal.SIGINT) from None
    callback.bar.close()
    save_checkpoint()
    if stats is not None:
        # model.zip takes the env's own observations: the normalisation moves into the weights.
        fold_into_policy(model.policy, stats)
        model.observation_space = model.policy.observation_space = raw_env.observation_space
    atomic_save(out / "model.zip", lambda tmp: model.save(tmp))
    plot_training_curve(rows, out / "training_curve.png", tc.agent)
    if lagrangian is not None:
        from mrd.plotting import plot_constraint

        plot_constraint(constraint_rows, lagrangian.classes, lagrangian.targets.tolist(), out / CONSTRAINT_PLOT)
    return out / "model.zip"
