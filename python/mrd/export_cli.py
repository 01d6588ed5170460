"""``mrd export``: the command-line front end of :mod:`mrd.export` (issue 6)."""

from __future__ import annotations

import argparse
from typing import Any


def add_parsers(sub: Any, formatter: type[argparse.HelpFormatter]) -> None:
    """Register the deployment subcommands on the ``mrd`` sub-parser set."""
