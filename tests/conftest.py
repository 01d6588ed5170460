"""Shared helpers for the Python tests."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    """Run ``python -m mrd.cli ARGS`` and capture its output."""
    proc = subprocess.run(
        [sys.executable, "-m", "mrd.cli", *args], capture_output=True, text=True, cwd=ROOT, check=False
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"mrd {' '.join(args)} failed ({proc.returncode}):\n{proc.stderr}")
    return proc


@pytest.fixture
def cli():
    return run_cli
