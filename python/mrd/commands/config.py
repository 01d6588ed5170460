"""``mrd config``: print the effective configuration as TOML."""

from __future__ import annotations

import argparse
from typing import Any

from mrd.commands._args import CONFIG_HELP
from mrd.config import load_config, to_toml


def add_parser(sub: Any) -> argparse.ArgumentParser:
    c: argparse.ArgumentParser = sub.add_parser("config", help="print the effective configuration as TOML")
    c.add_argument("--config", default=None, help=CONFIG_HELP + ", merged onto the defaults")
    return c


def run(args: argparse.Namespace) -> int:
    print(to_toml(load_config(args.config)), end="")
    return 0
