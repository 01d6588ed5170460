"""Configuration files: TOML with sections ``[car]``, ``[damper]``, ``[road]``, ``[sim]``,
``[control]``, ``[env]`` and ``[reward]``; every field name carries its unit.

The defaults come from the Rust core (:func:`mrd._core.default_config`), so they exist once.
This module checks the file's structure (unknown sections or keys, wrong value types) and
merges it onto the defaults; the Rust side validates the values themselves. Every error names
the file, the section and the key.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

from mrd import _core
from mrd.errors import InputError

#: The older name of InputError, re-exported here for `from mrd.config import ConfigError`.
ConfigError = InputError

Config = dict[str, dict[str, Any]]

FIELD_DOCS: dict[str, dict[str, str]] = {
    "car": {
        "sprung_mass_kg": "body mass of the quarter car, kg",
        "unsprung_mass_kg": "wheel mass, kg",
        "suspension_stiffness_npm": "suspension spring k_s, N/m",
        "tire_stiffness_npm": "tire stiffness k_t, N/m",
        "passive_damping_nspm": "damping c_s of the passive baseline, N s/m",
    },
    "damper": {
        "alpha_a_npm": "alpha at 0 A, N/m",
        "alpha_b_npm_per_a": "slope of alpha with current, N/(m A)",
        "c0_a_nspm": "c0 at 0 A, N s/m",
        "c0_b_nspm_per_a": "slope of c0, N s/(m A)",
        "c1_a_nspm": "c1 at 0 A, N s/m",
        "c1_b_nspm_per_a": "slope of c1, N s/(m A)",
        "beta_per_m2": "Bouc-Wen beta, 1/m^2",
        "gamma_per_m2": "Bouc-Wen gamma (>= beta), 1/m^2",
        "a_hysteresis": "Bouc-Wen A, dimensionless",
        "max_current_a": "largest coil current, A",
        "current_lag_s": "first-order current lag time constant, s (0 = none)",
    },
    "road": {
        "class": "ISO 8608 class, one letter A-H",
        "speed_mps": "vehicle speed, m/s (0 < v <= 40)",
    },
    "sim": {
        "control_period_s": "control and road sample period, s",
        "substeps": "integration substeps per control period",
        "integrator": '"split" (implicit damper, default) or "rk4" (reference, tiny steps only)',
        "warmup_s": "simulated time before metrics are recorded, s",
    },
    "control": {
        "skyhook_nspm": "Skyhook gain c_sky, N s/m",
        "groundhook_nspm": "groundhook gain c_gnd, N s/m",
        "hybrid_sky_weight": "Skyhook share of the hybrid law, 0..1",
        "constant_current_a": "current of the 'constant' controller, A",
        "passive_part_nspm": "passive part c_p of skyhook-passive (c = c_p + c_sky zs'/(zs'-zu')), N s/m",
        "add_crossover_radps": "crossover frequency alpha of sh-add (Skyhook if zs''^2 <= alpha^2 zs'^2), rad/s",
        "lqr_body_acc_weight": "lqr-clipped cost weight on (body acc / 1.400 m/s^2)^2",
        "lqr_deflection_weight": "lqr-clipped cost weight on (deflection / 10.87 mm)^2",
        "lqr_tire_load_weight": "lqr-clipped cost weight on (dynamic tire load / 783.6 N)^2",
        "lqr_force_weight": "lqr-clipped cost weight on (damper force / 381 N)^2",
        "preview_horizon_s": "look-ahead of the preview-optimal bound, s",
        "preview_replan_s": "time between re-optimisations of the preview bound, s",
        "preview_sweeps": "coordinate-descent passes per re-optimisation of the preview bound",
    },
    "env": {
        "episode_duration_s": "length of an RL episode, s",
        "warmup_s": "simulated at 0 A before an episode's first observation, s",
        "road_classes": 'ISO 8608 classes drawn from per episode, e.g. "C" or "BCD"',
        "randomization": "half-width r of the uniform draw of m_s, m_u, k_s, k_t (0.2 = +-20 %)",
        "current_levels_a": "action table: the current of each discrete action, A",
        "observation": 'what the agent observes: "paper" (z_s acc, z_s vel, z_u vel, deflection), '
        '"paper+current" (and the previous commanded current) '
        'or "paper+current+wheel_acc" (and the wheel acceleration)',
    },
    "reward": {
        "constant": "C in r = C - (K1 |a|/a_bar + K2 |x|/x_bar + K3 |F|/F_bar)",
        "body_acc_weight": "K1",
        "deflection_weight": "K2",
        "tire_load_weight": "K3",
        "body_acc_scale_mps2": "a_bar, m/s^2 (passive RMS on the training road)",
        "deflection_scale_m": "x_bar, m (chosen by mrd sweep, docs/results.md)",
        "tire_load_scale_n": "F_bar, N (chosen by mrd sweep, docs/results.md)",
        "form": 'penalty of each normalised term: "absolute" |y| (the paper) or "squared" y^2 (mean squares, as RMS)',
    },
}


# A configuration file or override that cannot be used is an InputError (alias ConfigError);
# the message says where.


def default_config() -> Config:
    """A fresh copy of every default parameter."""
    return copy.deepcopy(_core.default_config())


def _check_type(where: str, default: Any, value: Any) -> Any:
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {type(value).__name__} {value!r}")
        return value
    if isinstance(default, bool):
        raise AssertionError("no boolean fields")  # pragma: no cover
    if isinstance(default, list):
        if not isinstance(value, list):
            raise ConfigError(f"{where}: expected a list of numbers, got {type(value).__name__} {value!r}")
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ConfigError(f"{where}[{i}]: expected a number, got {type(v).__name__} {v!r}")
        return [float(v) for v in value]
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {type(value).__name__} {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where}: expected a number, got {type(value).__name__} {value!r}")
    return float(value)


def merge(base: Config, overrides: dict[str, Any], source: str) -> Config:
    """``base`` updated with ``overrides``; unknown sections/keys and wrong types raise."""
    out = copy.deepcopy(base)
    for section, table in overrides.items():
        if section not in out:
            known = ", ".join(f"[{s}]" for s in out)
            raise ConfigError(f"{source}: unknown section [{section}] (known: {known})")
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: [{section}] must be a table")
        for key, value in table.items():
            where = f"{source}: [{section}] {key}"
            if key not in out[section]:
                known = ", ".join(out[section])
                raise ConfigError(f"{where}: unknown key (known in [{section}]: {known})")
            out[section][key] = _check_type(where, out[section][key], value)
    return out


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of the TOML file at ``path`` (at most ``mrd.io.MAX_CONFIG_BYTES``; a UTF-8
    byte-order mark is allowed); every problem is a :class:`ConfigError` naming the file."""
    from mrd.io import MAX_CONFIG_BYTES, read_text

    text = read_text(path, "config file", MAX_CONFIG_BYTES)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: invalid TOML: {e}") from e


def load_config(path: str | Path | None = None) -> Config:
    """Defaults, updated with the TOML file at ``path`` when given (a run's ``config.toml`` with
    its ``[train]`` section included), and validated."""
    config = default_config()
    if path is None:
        return config
    path = Path(path)
    data = read_toml(path)
    # A training run's config.toml carries a [train] section for `mrd train`; the physics
    # commands use the other sections of the same file.
    train = data.pop("train", None)
    if train is not None and not isinstance(train, dict):
        raise ConfigError(f"{path}: [train] must be a table")
    config = merge(config, data, str(path))
    validate(config, str(path))
    return config


def validate(config: Config, source: str = "config") -> None:
    """Lets the Rust core check every value; raises :class:`ConfigError` naming the field."""
    try:
        _core.validate_config(config)
    except ValueError as e:
        raise ConfigError(f"{source}: {e}") from e


def to_toml(config: Config) -> str:
    """The config as TOML text (sections in the canonical order, one commented line per key)."""
    lines: list[str] = []
    for section, table in config.items():
        lines.append(f"[{section}]")
        for key, value in table.items():
            doc = FIELD_DOCS.get(section, {}).get(key, "")
            rendered = f'"{value}"' if isinstance(value, str) else repr(value)
            lines.append(f"{key} = {rendered}" + (f"  # {doc}" if doc else ""))
        lines.append("")
    return "\n".join(lines)
