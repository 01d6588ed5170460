"""The optional extras of the package and the check a command makes before it needs one.

``pip install mrd`` is the core (simulate, identify, tune, evaluate exported ONNX policies,
replay with the runner). Training and export need ``mrd[train]``, sweeps ``mrd[sweep]``;
``make`` installs everything (requirements.lock)."""

from __future__ import annotations

import importlib

#: The import names each extra provides (pyproject.toml ``[project.optional-dependencies]``).
EXTRAS: dict[str, tuple[str, ...]] = {
    "train": ("torch", "stable_baselines3", "tensorboard", "onnx"),
    "sweep": ("torch", "stable_baselines3", "tensorboard", "onnx", "ray"),
}


class MissingExtra(ImportError):
    """A command needs an optional extra that is not installed (the message names it; the
    command line exits 2)."""


def require_extra(extra: str, what: str) -> None:
    """Raise :class:`MissingExtra` naming ``pip install 'mrd[extra]'`` when a module of
    ``extra`` cannot be imported; ``what`` is the command or function that needs it."""
    missing = []
    for module in EXTRAS[extra]:
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(module)
    if missing:
        raise MissingExtra(
            f"{what} needs the optional extra mrd[{extra}] ({', '.join(missing)} not installed): "
            f"pip install 'mrd[{extra}]'"
        )
