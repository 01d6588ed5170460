"""ISO 8608 road profiles: generation (in Rust), CSV export and import."""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

import numpy as np
import numpy.typing as npt

from mrd import _core
from mrd.errors import ConfigError, check_seed
from mrd.io import MAX_ROAD_BYTES, atomic_open, csv_number, read_text

#: The ISO 8608 classes.
ROAD_CLASSES = "ABCDEFGH"


#: Samples generated and written per chunk by :func:`road_chunks` / ``mrd road``.
CHUNK_SAMPLES = 1 << 16
#: Most samples of one profile (the Rust generator's limit).
MAX_SAMPLES = 10**9
#: Most samples of a measured profile resampled for a run (:func:`resample`): 160 MB, 5.5 h
#: at 1 ms.
MAX_RESAMPLED = 20_000_000


def _check_road_args(road_class: object, seed: object) -> None:
    if not isinstance(road_class, str):
        raise ConfigError(f"road class: expected a letter A-H, got {road_class!r}")
    check_seed(seed)


def road_profile(
    road_class: str, speed_mps: float, duration_s: float, seed: int, sample_period_s: float = 1e-3
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Times (s) and heights (m) of a seeded random road of ``road_class`` at ``speed_mps``."""
    _check_road_args(road_class, seed)
    try:
        z = _core.road_profile(road_class.upper(), speed_mps, duration_s, sample_period_s, seed)
    except ValueError as e:
        raise ConfigError(str(e)) from e
    t = np.arange(z.size, dtype=np.float64) * sample_period_s
    return t, z


def sample_count(duration_s: float, sample_period_s: float) -> int:
    """Samples of a profile of ``duration_s`` (both ends included), as the Rust generator counts
    them; :class:`ConfigError` beyond :data:`MAX_SAMPLES` or below two."""
    if not (math.isfinite(sample_period_s) and sample_period_s > 0):
        raise ConfigError(f"sample_period_s: must be finite and > 0, got {sample_period_s!r}")
    if not (math.isfinite(duration_s) and duration_s >= 0) or duration_s / sample_period_s > MAX_SAMPLES:
        raise ConfigError(f"duration_s: must be finite, >= 0 and at most 1e9 samples, got {duration_s!r}")
    n = round(duration_s / sample_period_s) + 1
    if n < 2:
        raise ConfigError(f"duration_s: {duration_s!r} s is shorter than one sample period ({sample_period_s!r} s)")
    return n


def road_chunks(
    road_class: str,
    speed_mps: float,
    duration_s: float,
    seed: int,
    sample_period_s: float = 1e-3,
    chunk: int = CHUNK_SAMPLES,
) -> Iterator[tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]:
    """The samples of :func:`road_profile` (bit for bit), ``chunk`` at a time: memory stays that
    of one chunk whatever the duration. The arguments are checked before the first chunk."""
    _check_road_args(road_class, seed)
    n = sample_count(duration_s, sample_period_s)
    try:
        gen = _core.RoadGenerator(road_class.upper(), speed_mps, sample_period_s, seed)
    except ValueError as e:
        raise ConfigError(str(e)) from e

    def chunks() -> Iterator[tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]:
        k = 0
        while k < n:
            m = min(chunk, n - k)
            z = gen.next(m)
            yield np.arange(k, k + m, dtype=np.float64) * sample_period_s, z
            k += m

    return chunks()


def _csv_rows(t_s: npt.NDArray[np.float64], z_m: npt.NDArray[np.float64]) -> str:
    # repr: the shortest text that reads back to the same float (full precision, so a
    # sub-microsecond sample period keeps increasing times).
    return "".join(f"{t!r},{z!r}\n" for t, z in zip(t_s.tolist(), z_m.tolist(), strict=True))


def write_road_csv(path: str | Path, t_s: npt.NDArray[np.float64], z_m: npt.NDArray[np.float64]) -> None:
    """Write ``t_s,z_m`` rows atomically."""
    with atomic_open(path) as f:
        f.write("t_s,z_m\n")
        f.write(_csv_rows(t_s, z_m))


def write_road_chunks(
    f: IO[str], chunks: Iterable[tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]], keep: int = 0
) -> tuple[int, float, npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Write the header and every chunk to ``f``; returns the sample count, the standard
    deviation of the heights and the first ``keep`` samples (times, heights)."""
    f.write("t_s,z_m\n")
    n, mean, m2 = 0, 0.0, 0.0
    kept_t: list[npt.NDArray[np.float64]] = []
    kept_z: list[npt.NDArray[np.float64]] = []
    held = 0
    for t, z in chunks:
        f.write(_csv_rows(t, z))
        # Chan et al.'s pairwise update of the mean and the sum of squared deviations.
        m, cm = z.size, float(z.mean())
        cm2 = float(((z - cm) ** 2).sum())
        delta = cm - mean
        total = n + m
        mean += delta * m / total
        m2 += cm2 + delta * delta * n * m / total
        n = total
        if held < keep:
            take = min(keep - held, m)
            kept_t.append(t[:take].copy())
            kept_z.append(z[:take].copy())
            held += take
    empty = np.zeros(0)
    t_kept = np.concatenate(kept_t) if kept_t else empty
    z_kept = np.concatenate(kept_z) if kept_z else empty
    return n, math.sqrt(m2 / n) if n else 0.0, t_kept, z_kept


def read_road_csv(path: str | Path) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Read a ``t_s,z_m`` CSV (at most ``MAX_ROAD_BYTES``; a UTF-8 byte-order mark is allowed);
    errors name the file, line and column."""
    path = Path(path)
    ts: list[float] = []
    zs: list[float] = []
    reader = csv.reader(read_text(path, "road file", MAX_ROAD_BYTES).splitlines())
    header = next(reader, None)
    if header is None or [h.strip() for h in header[:2]] != ["t_s", "z_m"]:
        raise ConfigError(f"{path}:1: expected the header 't_s,z_m', got {header!r}")
    for lineno, row in enumerate(reader, start=2):
        if len(row) < 2:
            raise ConfigError(f"{path}:{lineno}: expected 2 columns, got {len(row)}")
        for col, text in zip(("t_s", "z_m"), row[:2], strict=True):
            (ts if col == "t_s" else zs).append(csv_number(path, lineno, col, text))
        if len(ts) > 1 and ts[-1] <= ts[-2]:
            raise ConfigError(f"{path}:{lineno}: column t_s: time does not increase ({ts[-2]} then {ts[-1]})")
    if len(ts) < 2:
        raise ConfigError(f"{path}: needs at least two samples")
    return np.asarray(ts), np.asarray(zs)


def resample(
    t_s: npt.NDArray[np.float64], z_m: npt.NDArray[np.float64], period_s: float, duration_s: float
) -> npt.NDArray[np.float64]:
    """The profile at ``0, period_s, 2 period_s, ...`` (linear interpolation; the profile must
    cover ``duration_s``)."""
    if not (np.isfinite(duration_s) and duration_s > 0 and np.isfinite(period_s) and period_s > 0):
        raise ConfigError(f"duration {duration_s} s and period {period_s} s must be positive and finite")
    count = round(duration_s / period_s) + 1
    if count > MAX_RESAMPLED:
        raise ConfigError(
            f"duration {duration_s:g} s at {period_s:g} s per sample is {count} samples, "
            f"more than the {MAX_RESAMPLED} a replayed profile may have"
        )
    end = t_s[0] + duration_s
    if t_s[-1] < end - 1e-9:
        raise ConfigError(f"road profile covers {t_s[-1] - t_s[0]:.3f} s, but {duration_s:.3f} s are needed")
    grid = t_s[0] + np.arange(count) * period_s
    out: npt.NDArray[np.float64] = np.interp(grid, t_s, z_m)
    return out
