"""``mrd tune-skyhook``: sweep the Skyhook gain c_sky and report the best one per law."""

from __future__ import annotations

import argparse
import json
from typing import Any

from mrd.commands._args import CONFIG_HELP, at_most, int_list, positive_float, roads
from mrd.config import load_config
from mrd.io import check_outputs


def add_parser(sub: Any) -> argparse.ArgumentParser:
    ts: argparse.ArgumentParser = sub.add_parser(
        "tune-skyhook", help="sweep the Skyhook gain c_sky and report the best one per law"
    )
    ts.add_argument("--roads", type=roads, default="CD", help="ISO 8608 classes to tune on (default CD)")
    ts.add_argument("--seeds", type=int_list, default=[1, 2], help="comma-separated road seeds")
    ts.add_argument(
        "--duration", type=at_most(positive_float, 3600.0), default=60.0, help="seconds per run (at most 3600)"
    )
    ts.add_argument("--config", default=None, help=CONFIG_HELP)
    ts.add_argument("--plot", default=None, metavar="FILE.png")
    ts.add_argument("--json", action="store_true")
    return ts


def run(args: argparse.Namespace) -> int:
    from mrd.tuning import tune_skyhook

    check_outputs([("--plot", args.plot)], [("--config", args.config)])
    tuning = tune_skyhook(
        args.roads, tuple(args.seeds), args.duration, config=load_config(args.config), progress=not args.json
    )
    if args.plot is not None:
        from mrd.plotting import plot_skyhook_tuning

        plot_skyhook_tuning(tuning, args.plot)
    if args.json:
        print(json.dumps(tuning.to_json(), indent=2))
    else:
        for law, gain in tuning.best_gain_nspm.items():
            k = tuning.gains_nspm.index(gain)
            rel = ", ".join(f"{r}: {100 * (v[k] - 1):+.1f} %" for r, v in tuning.relative[law].items())
            print(f"{law:<14} best c_sky = {gain:g} N s/m  (body acc. vs passive {rel})")
    return 0
