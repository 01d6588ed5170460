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

#: The documentation (with unit) of every key, by section. It is declared in Rust next to the
#: key's default and parser (``crates/mrd-py/src/config.rs``), so adding a key touches the core
#: struct that holds it and that one file.
FIELD_DOCS: dict[str, dict[str, str]] = _core.config_docs()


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
