"""ISO 8608 road profiles: generation (in Rust), CSV export and import."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import numpy.typing as npt

from mrd import _core
from mrd.config import ConfigError
from mrd.io import atomic_open, read_text

#: The ISO 8608 classes.
ROAD_CLASSES = "ABCDEFGH"


def road_profile(
    road_class: str, speed_mps: float, duration_s: float, seed: int, sample_period_s: float = 1e-3
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Times (s) and heights (m) of a seeded random road of ``road_class`` at ``speed_mps``."""
    if not isinstance(road_class, str):
        raise ConfigError(f"road class: expected a letter A-H, got {road_class!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**64:
        raise ConfigError(f"seed: expected an integer in 0..2^64, got {seed!r}")
    try:
        z = _core.road_profile(road_class.upper(), speed_mps, duration_s, sample_period_s, seed)
    except ValueError as e:
        raise ConfigError(str(e)) from e
    t = np.arange(z.size, dtype=np.float64) * sample_period_s
    return t, z


def write_road_csv(path: str | Path, t_s: npt.NDArray[np.float64], z_m: npt.NDArray[np.float64]) -> None:
    """Write ``t_s,z_m`` rows atomically."""
    with atomic_open(path) as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["t_s", "z_m"])
        for t, z in zip(t_s.tolist(), z_m.tolist(), strict=True):
            w.writerow([f"{t:.6f}", repr(z)])


def read_road_csv(path: str | Path) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Read a ``t_s,z_m`` CSV; errors name the file, line and column."""
    path = Path(path)
    ts: list[float] = []
    zs: list[float] = []
    reader = csv.reader(read_text(path, "road file").splitlines())
    header = next(reader, None)
    if header is None or [h.strip() for h in header[:2]] != ["t_s", "z_m"]:
        raise ConfigError(f"{path}:1: expected the header 't_s,z_m', got {header!r}")
    for lineno, row in enumerate(reader, start=2):
        if len(row) < 2:
            raise ConfigError(f"{path}:{lineno}: expected 2 columns, got {len(row)}")
        for col, text in zip(("t_s", "z_m"), row[:2], strict=True):
            try:
                value = float(text)
            except ValueError:
                raise ConfigError(f"{path}:{lineno}: column {col}: not a number: {text!r}") from None
            if not np.isfinite(value):
                raise ConfigError(f"{path}:{lineno}: column {col}: not finite: {text!r}")
            (ts if col == "t_s" else zs).append(value)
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
    end = t_s[0] + duration_s
    if t_s[-1] < end - 1e-9:
        raise ConfigError(f"road profile covers {t_s[-1] - t_s[0]:.3f} s, but {duration_s:.3f} s are needed")
    grid = t_s[0] + np.arange(round(duration_s / period_s) + 1) * period_s
    out: npt.NDArray[np.float64] = np.interp(grid, t_s, z_m)
    return out
