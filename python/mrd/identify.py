"""Identification of the MR damper model from rig data (MODEL.md §2, §6): ``mrd identify``.

Rig CSV format, one row per sample, several tests per file (rows of a test contiguous):

    test_id,t_s,displacement_m,current_a,force_n[,velocity_mps]

``velocity_mps`` is optional; without it the velocity is the central difference of the
displacement. Each test runs at one current. The objective is the pooled RMS force error
(paper eq. 3) of the model replayed from rest along each test's velocity, computed in Rust
(``mrd_core::identify::fit``) and evaluated in parallel.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mrd import _core
from mrd.config import Config, default_config
from mrd.errors import ConfigError
from mrd.io import MAX_RIG_BYTES, atomic_write_text, csv_number, read_text

#: Names of the identified vector θ, in order.
PARAMETER_NAMES: tuple[str, ...] = tuple(_core.identified_parameter_names())

#: Search box of each parameter (chosen wide around the values MODEL.md §2 suggests), declared
#: in Rust with the parameter itself (``mrd_core::identify::fit``).
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = dict(zip(PARAMETER_NAMES, _core.identification_bounds(), strict=True))

REQUIRED_COLUMNS = ("test_id", "t_s", "displacement_m", "current_a", "force_n")


@dataclass
class RigTest:
    """One test of a rig file."""

    test_id: str
    current_a: float
    time_s: npt.NDArray[np.float64]
    displacement_m: npt.NDArray[np.float64]
    velocity_mps: npt.NDArray[np.float64]
    force_n: npt.NDArray[np.float64]
    first_line: int = 0


@dataclass
class IdentificationResult:
    """What ``mrd identify --json`` prints."""

    algorithm: str
    fitness_kn: float
    max_force_kn: float
    relative_fitness: float
    evaluations: int
    seconds: float
    params: dict[str, float]
    seed: int
    history_kn: list[float] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {
            "algorithm": self.algorithm,
            "fitness_kn": self.fitness_kn,
            "max_force_kn": self.max_force_kn,
            "relative_fitness": self.relative_fitness,
            "evaluations": self.evaluations,
            "seconds": self.seconds,
            "seed": self.seed,
            "params": self.params,
        }


def read_rig_csv(path: str | Path) -> list[RigTest]:
    """Parse a rig file (at most ``MAX_RIG_BYTES``; a UTF-8 byte-order mark is allowed); every
    problem is reported with the file, line and column."""
    path = Path(path)
    reader = csv.reader(read_text(path, "rig data", MAX_RIG_BYTES).splitlines())
    header = next(reader, None)
    if header is None:
        raise ConfigError(f"{path}: empty file")
    header = [h.strip() for h in header]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise ConfigError(f"{path}:1: missing column(s) {', '.join(missing)} (header: {','.join(header)})")
    numeric = [c for c in (*REQUIRED_COLUMNS[1:], "velocity_mps") if c in header]
    index = {c: header.index(c) for c in (*REQUIRED_COLUMNS, *numeric)}
    rows: dict[str, dict[str, list[float]]] = {}
    first_line: dict[str, int] = {}
    order: list[str] = []
    for lineno, row in enumerate(reader, start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise ConfigError(f"{path}:{lineno}: expected {len(header)} columns, got {len(row)}")
        tid = row[index["test_id"]].strip()
        if not tid:
            raise ConfigError(f"{path}:{lineno}: column test_id: empty")
        if tid not in rows:
            rows[tid] = {c: [] for c in numeric}
            first_line[tid] = lineno
            order.append(tid)
        elif order[-1] != tid:
            raise ConfigError(f"{path}:{lineno}: column test_id: rows of test {tid!r} are not contiguous")
        for c in numeric:
            value = csv_number(path, lineno, c, row[index[c]])
            values = rows[tid][c]
            if c == "t_s" and values and value <= values[-1]:
                raise ConfigError(
                    f"{path}:{lineno}: column t_s: time does not increase within test {tid!r} "
                    f"({values[-1]} then {value})"
                )
            if c == "current_a" and values and value != values[0]:
                raise ConfigError(
                    f"{path}:{lineno}: column current_a: changes within test {tid!r} ({values[0]} then {value})"
                )
            values.append(value)
    if not order:
        raise ConfigError(f"{path}: no data rows")
    tests = []
    for tid in order:
        r = {c: np.asarray(v) for c, v in rows[tid].items()}
        if r["t_s"].size < 3:
            raise ConfigError(f"{path}:{first_line[tid]}: test {tid!r} has fewer than 3 samples")
        velocity = r["velocity_mps"] if "velocity_mps" in r else np.gradient(r["displacement_m"], r["t_s"])
        tests.append(
            RigTest(
                tid, float(r["current_a"][0]), r["t_s"], r["displacement_m"], velocity, r["force_n"], first_line[tid]
            )
        )
    return tests


def _tuples(tests: list[RigTest]) -> list[tuple[float, Any, Any, Any]]:
    return [(t.current_a, t.time_s, t.velocity_mps, t.force_n) for t in tests]


def fitness_n(thetas: npt.NDArray[np.float64], tests: list[RigTest], config: Config | None = None) -> np.ndarray:
    """Pooled RMS force error (N) of each row of ``thetas``."""
    cfg = default_config() if config is None else config
    return _core.rig_fitness(cfg, _tuples(tests), np.ascontiguousarray(np.atleast_2d(thetas), dtype=np.float64))


def check_identify_args(algorithm: str, budget: int, population: int, num_threads: int | None) -> None:
    """Refuse bad optimiser settings (:class:`ConfigError`); cheap, so callers check them before
    reading the rig data."""
    if algorithm not in ("mrfo", "de"):
        raise ConfigError(f"algorithm: expected mrfo or de, got {algorithm!r}")
    if isinstance(population, bool) or not isinstance(population, int) or not 2 <= population <= 100_000:
        raise ConfigError(f"population: expected an integer in 2..=100000, got {population!r}")
    if isinstance(budget, bool) or not isinstance(budget, int) or not 3 * population <= budget <= 10**8:
        raise ConfigError(
            f"budget: expected {3 * population}..=1e8 evaluations (3 x population at least), got {budget!r}"
        )
    if num_threads is not None and not 1 <= num_threads <= 256:
        raise ConfigError(f"threads: expected 1..=256, got {num_threads!r}")


def identify(
    tests: list[RigTest],
    algorithm: str = "mrfo",
    budget: int = 4_000,
    seed: int = 1,
    population: int = 30,
    config: Config | None = None,
    bounds: dict[str, tuple[float, float]] | None = None,
    num_threads: int | None = None,
    progress: Callable[[int, float], None] | None = None,
) -> IdentificationResult:
    """Fit θ with ``algorithm`` (``mrfo`` or ``de``) on at most ``budget`` evaluations."""
    cfg = default_config() if config is None else config
    box = bounds or DEFAULT_BOUNDS
    lower = [float(box[n][0]) for n in PARAMETER_NAMES]
    upper = [float(box[n][1]) for n in PARAMETER_NAMES]
    check_identify_args(algorithm, budget, population, num_threads)
    max_current = float(cfg["damper"]["max_current_a"])
    for t in tests:
        if not 0.0 <= t.current_a <= max_current:
            raise ConfigError(
                f"test {t.test_id!r} (line {t.first_line}): current {t.current_a} A is outside "
                f"0..{max_current:g} A ([damper] max_current_a)"
            )
    max_force = max(float(np.max(np.abs(t.force_n))) for t in tests)
    if max_force == 0.0:
        raise ConfigError("rig data: every measured force is zero")
    t0 = time.perf_counter()
    try:
        if algorithm == "mrfo":
            iterations = (budget - population) // (2 * population)
            out = _core.mrfo_identify(
                cfg, _tuples(tests), lower, upper, population, iterations, seed, num_threads, progress
            )
            theta, best, evaluations, history = out["theta"], out["fitness_n"], out["evaluations"], out["history"]
        elif algorithm == "de":
            theta, best, evaluations, history = _differential_evolution(
                tests, cfg, lower, upper, budget, population, seed, num_threads, progress
            )
        else:
            raise ConfigError(f"algorithm: expected 'mrfo' or 'de', got {algorithm!r}")
    except ConfigError:
        raise
    except ValueError as e:
        raise ConfigError(str(e)) from e
    if not np.isfinite(best):
        raise ConfigError("identification found no valid damper inside the search box (every fitness was infinite)")
    seconds = time.perf_counter() - t0
    return IdentificationResult(
        algorithm=algorithm,
        fitness_kn=best / 1e3,
        max_force_kn=max_force / 1e3,
        relative_fitness=best / max_force,
        evaluations=int(evaluations),
        seconds=seconds,
        params=dict(zip(PARAMETER_NAMES, map(float, theta), strict=True)),
        seed=seed,
        history_kn=[h / 1e3 for h in history],
    )


def _differential_evolution(
    tests: list[RigTest],
    cfg: Config,
    lower: list[float],
    upper: list[float],
    budget: int,
    population: int,
    seed: int,
    num_threads: int | None,
    progress: Callable[[int, float], None] | None,
) -> tuple[list[float], float, int, list[float]]:
    """scipy's differential evolution on the same objective, population and budget."""
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc

    tuples = _tuples(tests)
    evaluations = 0

    def objective(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        nonlocal evaluations
        rows = np.ascontiguousarray(np.atleast_2d(x.T), dtype=np.float64)
        evaluations += rows.shape[0]
        values: npt.NDArray[np.float64] = _core.rig_fitness(cfg, tuples, rows, num_threads)
        return np.where(np.isfinite(values), values, 1e12)

    history: list[float] = []

    def callback(intermediate_result: Any) -> None:
        history.append(float(intermediate_result.fun))
        if progress is not None:
            progress(len(history), float(intermediate_result.fun))

    lo, hi = np.asarray(lower), np.asarray(upper)
    init = qmc.scale(qmc.LatinHypercube(d=lo.size, seed=seed).random(population), lo, hi)
    result = differential_evolution(
        objective,
        list(zip(lower, upper, strict=True)),
        init=init,
        maxiter=max(1, budget // population - 1),
        seed=seed,
        polish=False,
        vectorized=True,
        updating="deferred",
        tol=0.0,
        atol=0.0,
        callback=callback,
    )
    return list(map(float, result.x)), float(result.fun), evaluations, history


def damper_toml(result: IdentificationResult, config: Config, source: str) -> str:
    """The ``[damper]`` section that ``--config`` of every command reads, with provenance."""
    d = dict(config["damper"])
    d.update(result.params)
    lines = [
        f"# Identified by `mrd identify` ({result.algorithm}, seed {result.seed}, {result.evaluations} evaluations)",
        f"# from {source}: RMS force error {result.fitness_kn * 1e3:.1f} N = "
        f"{100 * result.relative_fitness:.2f} % of the largest measured force ({result.max_force_kn * 1e3:.0f} N).",
        "[damper]",
    ]
    lines += [f"{k} = {float(v)!r}" for k, v in d.items()]
    return "\n".join(lines) + "\n"


def write_damper_toml(path: str | Path, result: IdentificationResult, config: Config, source: str) -> None:
    atomic_write_text(path, damper_toml(result, config, source))


def model_forces(tests: list[RigTest], config: Config) -> list[npt.NDArray[np.float64]]:
    """The model's force along each test (for plots)."""
    return [_core.model_force(config, t.current_a, t.time_s, t.velocity_mps) for t in tests]
