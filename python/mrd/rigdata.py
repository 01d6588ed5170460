"""Synthetic MR-damper test-rig data: what the shipped ``mrd/data/mr_damper_rig.csv`` is made of,
and where the installed package keeps it (:func:`shipped_rig_csv`).

The shipped data set is **synthetic**. Each test drives a *richer* damper than the one the
project identifies — Spencer's full phenomenological model with the series stiffness ``k0`` and
the accumulator stiffness ``k1`` and preload that the simplified model omits (simulated in Rust,
``mrd_core::identify::rig``, explicit RK4 at 2 µs) — with a sinusoidal displacement at one
constant current, after 0.5 s of unrecorded motion. The recorded signals then get what a real
rig adds: Gaussian sensor noise on force and displacement and ADC quantisation. Velocity is
*not* recorded; :mod:`mrd.identify` derives it from the displacement, as a user would.
"""

from __future__ import annotations

import csv
import importlib.resources
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mrd import _core
from mrd.config import Config, default_config
from mrd.io import atomic_open

#: The shipped rig data sets (package data of ``mrd``, under ``mrd/data/``): the one the
#: pipeline identifies the damper from, and a second damper on a noisier rig.
SHIPPED_FILE = "mr_damper_rig.csv"
SECOND_FILE = "mr_damper_rig_second.csv"


@contextmanager
def shipped_rig_csv(name: str = SHIPPED_FILE) -> Iterator[Path]:
    """A file path of the shipped rig data set ``name`` (package data, read through
    :mod:`importlib.resources`, so it works from an installed wheel as from a checkout)."""
    if name not in (SHIPPED_FILE, SECOND_FILE):
        raise ValueError(f"{name!r} is not a shipped rig data set ({SHIPPED_FILE}, {SECOND_FILE})")
    with importlib.resources.as_file(importlib.resources.files("mrd").joinpath("data", name)) as path:
        yield path


@dataclass(frozen=True)
class TrueDamper:
    """Parameters of the "true" damper and of the rig's sensors."""

    name: str
    core: dict[str, float]
    k0_npm: float
    k1_npm: float
    x0_m: float
    force_noise_n: float
    force_lsb_n: float
    displacement_noise_m: float
    displacement_lsb_m: float


#: The two dampers side by side, ``key: (shipped, second)``: the core parameters (the
#: ``[damper]`` keys of the identified model) ...
_CORE: dict[str, tuple[float, float]] = {
    "alpha_a_npm": (12_000.0, 20_000.0),
    "alpha_b_npm_per_a": (42_000.0, 30_000.0),
    "c0_a_nspm": (420.0, 300.0),
    "c0_b_nspm_per_a": (480.0, 600.0),
    "c1_a_nspm": (7_000.0, 5_000.0),
    "c1_b_nspm_per_a": (9_000.0, 12_000.0),
    "beta_per_m2": (2.5e6, 1.5e6),
    "gamma_per_m2": (4.0e6, 5.0e6),
    "a_hysteresis": (280.0, 350.0),
}
#: ... and the other fields of :class:`TrueDamper`: the stiffnesses and preload the model omits,
#: and the rig's sensors (the second rig is noisier).
_RIG: dict[str, tuple[float, float]] = {
    "k0_npm": (800.0, 1_500.0),
    "k1_npm": (400.0, 600.0),
    "x0_m": (-0.05, -0.04),
    "force_noise_n": (10.0, 20.0),
    "force_lsb_n": (10_000.0 / 2**16, 10_000.0 / 2**14),
    "displacement_noise_m": (2e-6, 5e-6),
    "displacement_lsb_m": (1e-6, 2e-6),
}


def _true_damper(name: str, column: int) -> TrueDamper:
    """Column ``column`` of :data:`_CORE` and :data:`_RIG` as a :class:`TrueDamper`."""
    core = {key: values[column] for key, values in _CORE.items()}
    return TrueDamper(name, core, **{key: values[column] for key, values in _RIG.items()})


#: The damper behind ``mrd/data/mr_damper_rig.csv``.
SHIPPED = _true_damper("shipped", 0)
#: A second, different damper and noisier rig (``mrd/data/mr_damper_rig_second.csv``).
SECOND = _true_damper("second", 1)


@dataclass(frozen=True)
class TestMatrix:
    """Amplitudes x frequencies x currents, each test ``cycles`` periods long."""

    amplitudes_m: tuple[float, ...] = (0.005, 0.01, 0.02)
    frequencies_hz: tuple[float, ...] = (0.5, 1.5, 3.0)
    currents_a: tuple[float, ...] = (0.0, 0.75, 1.5, 2.25, 3.0)
    cycles: float = 2.0
    sample_rate_hz: float = 500.0


def generate(path: str | Path, damper: TrueDamper = SHIPPED, matrix: TestMatrix | None = None, seed: int = 2026) -> int:
    """Write the rig CSV for ``damper`` over ``matrix``; returns the number of tests."""
    matrix = matrix or TestMatrix()
    cfg: Config = default_config()
    cfg["damper"].update(damper.core)
    rng = np.random.default_rng(seed)
    test_id = 0
    with atomic_open(path) as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["test_id", "t_s", "displacement_m", "current_a", "force_n"])
        for amplitude in matrix.amplitudes_m:
            for frequency in matrix.frequencies_hz:
                for current in matrix.currents_a:
                    t, x, _v, force = _core.spencer_sinusoid(
                        cfg,
                        damper.k0_npm,
                        damper.k1_npm,
                        damper.x0_m,
                        current,
                        amplitude,
                        frequency,
                        matrix.cycles / frequency,
                        1.0 / matrix.sample_rate_hz,
                        0.5,
                        2e-6,
                    )
                    xm = x + rng.normal(0.0, damper.displacement_noise_m, x.size)
                    xm = np.round(xm / damper.displacement_lsb_m) * damper.displacement_lsb_m
                    fm = force + rng.normal(0.0, damper.force_noise_n, force.size)
                    fm = np.round(fm / damper.force_lsb_n) * damper.force_lsb_n
                    for k in range(t.size):
                        w.writerow([test_id, f"{t[k]:.4f}", f"{xm[k]:.6f}", f"{current:g}", f"{fm[k]:.2f}"])
                    test_id += 1
    return test_id
