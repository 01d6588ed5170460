"""The MR damper alone: hysteresis loops under sinusoidal motion and derived quantities."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mrd import _core
from mrd.config import Config, default_config
from mrd.errors import ConfigError


@dataclass
class HysteresisLoop:
    """One steady-state cycle at one current."""

    current_a: float
    displacement_m: npt.NDArray[np.float64]
    velocity_mps: npt.NDArray[np.float64]
    force_n: npt.NDArray[np.float64]


def damper_summary(config: Config | None = None) -> dict[str, float]:
    """``z_u``, ``c_eq`` and ``F_y`` at 0 A and at the maximum current."""
    return dict(_core.damper_summary(default_config() if config is None else config))


def hysteresis_loops(
    currents_a: list[float],
    amplitude_m: float,
    frequency_hz: float,
    config: Config | None = None,
    cycles: int = 3,
    samples_per_cycle: int = 2000,
) -> list[HysteresisLoop]:
    """Force under ``x = amplitude sin(2 pi f t)`` at each current; the last cycle is returned."""
    if not (np.isfinite(amplitude_m) and amplitude_m > 0):
        raise ConfigError(f"amplitude: must be > 0 m, got {amplitude_m}")
    if not (np.isfinite(frequency_hz) and frequency_hz > 0):
        raise ConfigError(f"frequency: must be > 0 Hz, got {frequency_hz}")
    if not (isinstance(cycles, int) and cycles >= 1 and isinstance(samples_per_cycle, int) and samples_per_cycle >= 8):
        raise ConfigError(f"cycles >= 1 and samples_per_cycle >= 8 are needed, got {cycles}, {samples_per_cycle}")
    cfg = default_config() if config is None else config
    dt = 1.0 / (frequency_hz * samples_per_cycle)
    t = np.arange(cycles * samples_per_cycle + 1) * dt
    w = 2 * np.pi * frequency_hz
    x = amplitude_m * np.sin(w * t)
    v = amplitude_m * w * np.cos(w * t)
    loops = []
    for current in currents_a:
        try:
            f = _core.damper_force(cfg, float(current), v, dt)
        except (ValueError, RuntimeError) as e:
            raise ConfigError(str(e)) from e
        last = slice(-samples_per_cycle - 1, None)
        loops.append(HysteresisLoop(float(current), x[last], v[last], f[last]))
    return loops
