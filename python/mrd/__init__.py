"""MR-damper semi-active suspension toolkit.

The physics (damper, quarter car, road, integrator, controllers) lives in the Rust crate
``mrd-core`` and is reached through the private native module :mod:`mrd._core`; this package is
the curated Python front: configuration, simulation runs, plots and the ``mrd`` command line.
"""

from mrd._core import __version__
from mrd.config import default_config, load_config
from mrd.damper import damper_summary, hysteresis_loops
from mrd.env import ENV_ID, QuarterCarEnv, QuarterCarVectorEnv, register
from mrd.errors import ConfigError, DivergedError, InputError
from mrd.road import road_profile
from mrd.simulate import CONTROLLERS, PREVIEW_WEIGHTINGS, SimulationResult, preview_bound, simulate

register()

__all__ = [
    "CONTROLLERS",
    "ENV_ID",
    "PREVIEW_WEIGHTINGS",
    "ConfigError",
    "DivergedError",
    "InputError",
    "QuarterCarEnv",
    "QuarterCarVectorEnv",
    "SimulationResult",
    "__version__",
    "damper_summary",
    "default_config",
    "hysteresis_loops",
    "load_config",
    "preview_bound",
    "road_profile",
    "simulate",
]
