"""``mrd rig-data``: regenerate the synthetic rig data set (see python/mrd/data/README.md)."""

from __future__ import annotations

import argparse
from typing import Any

from mrd.commands._args import seed
from mrd.io import check_outputs


def add_parser(sub: Any) -> argparse.ArgumentParser:
    rd: argparse.ArgumentParser = sub.add_parser(
        "rig-data", help="regenerate the synthetic rig data set (see python/mrd/data/README.md)"
    )
    rd.add_argument("--damper", choices=["shipped", "second"], default="shipped", help="which true damper")
    rd.add_argument("--seed", type=seed, default=2026, help="noise seed")
    rd.add_argument("--out", required=True)
    return rd


def run(args: argparse.Namespace) -> int:
    from mrd.rigdata import SECOND, SHIPPED, generate

    damper = {"shipped": SHIPPED, "second": SECOND}[args.damper]
    check_outputs([("--out", args.out)])
    n = generate(args.out, damper, seed=args.seed)
    print(f"wrote {args.out}: {n} synthetic tests of the {damper.name!r} true damper")
    return 0
