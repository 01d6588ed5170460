"""Type stub of the native module built from ``crates/mrd-py`` (checked by ``mypy.stubtest``)."""

from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = [
    "__version__",
    "controllers",
    "damper_force",
    "damper_summary",
    "default_config",
    "iso_psd_m3",
    "road_profile",
    "simulate",
]

__version__: str

def default_config() -> dict[str, dict[str, Any]]:
    """Every default parameter, by section."""

def simulate(
    config: dict[str, dict[str, Any]],
    controller: str,
    duration_s: float,
    seed: int,
    record: bool = False,
    road_samples_m: npt.NDArray[np.float64] | None = None,
) -> dict[str, Any]:
    """One closed-loop run: ``{"metrics": {...}}`` plus ``"history"`` arrays when recorded."""

def controllers() -> list[tuple[str, str]]:
    """(name, description) of every baseline controller."""

def road_profile(
    road_class_letter: str, speed_mps: float, duration_s: float, sample_period_s: float, seed: int
) -> npt.NDArray[np.float64]:
    """Road heights (m) of a seeded ISO 8608 road, one per sample period."""

def iso_psd_m3(road_class_letter: str, n_cpm: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """One-sided ISO 8608 displacement PSD at spatial frequencies ``n_cpm``."""

def damper_force(
    config: dict[str, dict[str, Any]],
    current_a: float,
    velocity_mps: npt.NDArray[np.float64],
    sample_period_s: float,
    substeps: int = 4,
) -> npt.NDArray[np.float64]:
    """Force (N) of the MR damper under prescribed relative velocity samples."""

def damper_summary(config: dict[str, dict[str, Any]]) -> dict[str, float]:
    """``z_u``, ``c_eq`` and ``F_y`` at 0 A and at the maximum current."""
