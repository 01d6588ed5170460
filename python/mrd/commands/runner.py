"""``mrd runner``: run policy-runner (the binary on PATH or --runner, else the same runner
built into mrd)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from mrd.commands._args import RUNNER_HELP, add_command


def add_parser(sub: Any) -> argparse.ArgumentParser:
    rn = add_command(
        sub,
        "runner",
        help="run policy-runner (the binary on PATH or --runner, else the same runner built into mrd)",
        description="Passes ARGS to policy-runner and exits with its code, e.g.\n"
        "  mrd runner -- --weights export/weights.bin --log eval_log.csv --out actions.csv --json\n"
        "`mrd runner -- --help` prints the runner's own help.",
    )
    rn.add_argument("--runner", default=None, help=RUNNER_HELP)
    rn.add_argument("args", nargs=argparse.REMAINDER, help="the runner's arguments (after --)")
    return rn


def run(args: argparse.Namespace) -> int:
    from mrd.runner import run_runner

    argv = args.args[1:] if args.args[:1] == ["--"] else args.args
    result = run_runner(argv, args.runner)
    sys.stderr.write(result.stderr)
    sys.stdout.write(result.stdout)
    code: int = result.code
    return code
