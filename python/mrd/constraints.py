"""Constrained training (``[train] constraint = "passive"``): a Lagrangian on deflection and
tire load per road class.

PPO maximises a weighted sum of three penalties, so a weighting fixes where on the front the
agent lands, not whether it ends below passive in deflection and tire load. Here the weights
of those two terms become Lagrange multipliers, one pair per road class, adapted during
training so that the agent's RMS suspension deflection and RMS dynamic tire load on each class
stay at ``constraint_ratio`` x the passive car's (one ratio for both, or one each; passive is
the linear ``c_s``, as in the evaluation's ratios); body acceleration's weight stays 1:

    r = C - (K1 p(a/ā) + m_x[class] K2 p(x/x̄) + m_t[class] K3 p(F/F̄)) / n,
    n = (1 + m_x[class] + m_t[class]) / 3

The env's reward terms come from Rust (``EnvBatch.terms``); this only reweights them, so with
every multiplier at 1 the rewards are the env's to the bit. After each rollout a multiplier
grows by ``exp(constraint_lr (ratio / target - 1))`` when its metric's ratio to passive (a
moving mean square over the class's recent training episodes) is above the target, and shrinks
by the same rule when it is below: a multiplicative dual-ascent step, which keeps it positive.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from mrd.config import Config
from mrd.errors import ConfigError

#: The constraint kinds of ``[train] constraint``.
CONSTRAINT_KINDS = ("none", "passive")
#: The run file with the multipliers and ratios after every rollout.
CONSTRAINT_FILE = "constraint.csv"
#: The run's plot of that file.
CONSTRAINT_PLOT = "constraint.png"
#: The two constrained metrics, as episode-summary keys, in the order of the multiplier columns.
CONSTRAINED_METRICS = ("rms_suspension_deflection_m", "rms_dynamic_tire_load_n")
#: Bounds of a multiplier (relative to the config's K2 or K3).
MULTIPLIER_RANGE = (1e-3, 1e3)
#: Weight of the newest episode in a class's moving mean squares.
EPISODE_WEIGHT = 0.05
#: Road seeds and seconds of the passive runs that give the references (the tuning seeds, not
#: the evaluation's).
REFERENCE_SEEDS = (101, 102)
REFERENCE_DURATION_S = 60.0


def passive_references(config: Config) -> dict[str, tuple[float, float]]:
    """Per road class of ``[env] road_classes``: the passive car's RMS suspension deflection (m)
    and RMS dynamic tire load (N), over :data:`REFERENCE_SEEDS` x :data:`REFERENCE_DURATION_S`
    (root of the mean of the runs' mean squares)."""
    from mrd.simulate import simulate

    out: dict[str, tuple[float, float]] = {}
    for road in str(config["env"]["road_classes"]):
        ms = np.zeros(2)
        for seed in REFERENCE_SEEDS:
            m = simulate("passive", road_class=road, duration_s=REFERENCE_DURATION_S, seed=seed, config=config).metrics
            ms += np.array([m[k] ** 2 for k in CONSTRAINED_METRICS])
        rms = np.sqrt(ms / len(REFERENCE_SEEDS))
        out[road] = (float(rms[0]), float(rms[1]))
    return out


@dataclass
class ConstraintState:
    """What decides the multipliers' future: per class, the multipliers and the moving mean
    squares (``nan`` before the class's first episode). Saved in the training checkpoint."""

    multipliers: dict[str, list[float]]
    mean_squares: dict[str, list[float]]
    updates: int = 0

    def as_dict(self) -> dict[str, Any]:
        return {"multipliers": self.multipliers, "mean_squares": self.mean_squares, "updates": self.updates}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], classes: Sequence[str]) -> ConstraintState:
        try:
            mult = {c: [float(v) for v in data["multipliers"][c]] for c in classes}
            ms = {c: [float(v) for v in data["mean_squares"][c]] for c in classes}
            updates = int(data["updates"])
        except (KeyError, TypeError, ValueError) as e:
            raise ConfigError(f"constraint state: damaged ({type(e).__name__}: {e})") from e
        if any(len(v) != 2 for v in (*mult.values(), *ms.values())):
            raise ConfigError("constraint state: expected two values per class")
        return cls(mult, ms, updates)


class PassiveLagrangian:
    """The per-class multipliers of ``constraint = "passive"`` (module docstring).

    ``references`` maps each training road class to the passive car's (RMS deflection m, RMS
    tire load N); ``target_ratio`` is the ratio to passive both are held at, or a pair
    (deflection, tire load); ``lr`` the dual
    step. :meth:`observe` takes a finished episode's summary, :meth:`update` (after every
    rollout) moves the multipliers, :meth:`weigh` gives the rewards of a step."""

    def __init__(
        self, references: Mapping[str, tuple[float, float]], target_ratio: float | Sequence[float], lr: float
    ) -> None:
        if not references:
            raise ConfigError("constraint: no road class to constrain")
        for road, ref in references.items():
            if len(ref) != 2 or not all(np.isfinite(v) and v > 0 for v in ref):
                raise ConfigError(f"constraint: passive references of class {road} must be two positive numbers")
        targets = np.broadcast_to(np.asarray(target_ratio, dtype=np.float64), (2,)).copy()
        if not (np.isfinite(targets).all() and (targets > 0).all() and np.isfinite(lr) and lr > 0):
            raise ConfigError(f"constraint: expected positive ratios and step, got {target_ratio!r} and {lr!r}")
        self.classes = tuple(references)
        self.references = np.array([references[c] for c in self.classes], dtype=np.float64)
        self.targets = targets
        self.lr = float(lr)
        self.multipliers = np.ones((len(self.classes), 2))
        self.mean_squares = np.full((len(self.classes), 2), np.nan)
        self.updates = 0

    def class_index(self, road: str, what: str) -> int:
        """The row of class ``road``; ``what`` names where it came from in the error."""
        if road not in self.classes:
            raise ConfigError(f"constraint: {what} is on class {road}, which has no passive reference")
        return self.classes.index(road)

    def weigh(self, terms: npt.NDArray[np.float64], class_rows: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
        """The rewards of ``terms`` (``(n, 4)``, ``EnvBatch.terms``) for envs on the classes of
        rows ``class_rows``: the env's own sum, ((C + body) + deflection) + tire load, with the
        three penalties weighed by (1, m_x, m_t) / n, n = (1 + m_x + m_t) / 3. The normaliser n
        keeps the penalties' scale that of the env's reward however large a multiplier grows
        (without it, multipliers in the hundreds made the returns too large for the critic to
        follow and the policy stopped responding, docs/results.md); with multipliers of 1 it is
        1 and the rewards are the env's to the bit."""
        m = self.multipliers[class_rows]
        n = (1.0 + m[:, 0] + m[:, 1]) / 3.0
        out: npt.NDArray[np.float64] = ((terms[:, 0] + terms[:, 1] / n) + (m[:, 0] / n) * terms[:, 2]) + (
            m[:, 1] / n
        ) * terms[:, 3]
        return out

    def observe(self, summary: Mapping[str, Any]) -> None:
        """Folds a finished episode (an ``episode_summary``) into its class's mean squares."""
        k = self.class_index(str(summary["setup"]["road_class"]), "an episode")
        sq = np.array([float(summary[key]) ** 2 for key in CONSTRAINED_METRICS])
        old = self.mean_squares[k]
        self.mean_squares[k] = np.where(np.isnan(old), sq, (1 - EPISODE_WEIGHT) * old + EPISODE_WEIGHT * sq)

    def ratios(self) -> npt.NDArray[np.float64]:
        """``(classes, 2)``: the moving RMS deflection and tire load over passive's (``nan``
        for a class not seen yet)."""
        out: npt.NDArray[np.float64] = np.sqrt(self.mean_squares) / self.references
        return out

    def update(self) -> None:
        """One dual step on every multiplier whose class has been seen."""
        r = self.ratios()
        level = np.where(np.isnan(r), self.targets, r)
        step = np.exp(self.lr * (level / self.targets - 1.0))
        self.multipliers = np.clip(self.multipliers * step, *MULTIPLIER_RANGE)
        self.updates += 1

    def row(self, timesteps: int) -> dict[str, float | int]:
        """A ``constraint.csv`` row: per class, both ratios and both multipliers."""
        out: dict[str, float | int] = {"update": self.updates, "timesteps": timesteps}
        r = self.ratios()
        for k, c in enumerate(self.classes):
            out[f"{c}_deflection_ratio"] = float(r[k, 0])
            out[f"{c}_tire_load_ratio"] = float(r[k, 1])
            out[f"{c}_deflection_multiplier"] = float(self.multipliers[k, 0])
            out[f"{c}_tire_load_multiplier"] = float(self.multipliers[k, 1])
        return out

    def state(self) -> ConstraintState:
        return ConstraintState(
            {c: [float(v) for v in self.multipliers[k]] for k, c in enumerate(self.classes)},
            {c: [float(v) for v in self.mean_squares[k]] for k, c in enumerate(self.classes)},
            self.updates,
        )

    def load_state(self, state: ConstraintState) -> None:
        """Restores :meth:`state`."""
        self.multipliers = np.array([state.multipliers[c] for c in self.classes], dtype=np.float64)
        self.mean_squares = np.array([state.mean_squares[c] for c in self.classes], dtype=np.float64)
        self.updates = state.updates
