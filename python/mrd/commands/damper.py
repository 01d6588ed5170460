"""``mrd damper``: hysteresis loops of the MR damper model under sinusoidal motion."""

from __future__ import annotations

import argparse
import json
from typing import Any

from mrd.commands._args import CONFIG_HELP, positive_float
from mrd.config import load_config
from mrd.io import check_outputs


def _currents(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated currents in A, got {text!r}") from None


def add_parser(sub: Any) -> argparse.ArgumentParser:
    d: argparse.ArgumentParser = sub.add_parser(
        "damper", help="hysteresis loops of the MR damper model under sinusoidal motion"
    )
    d.add_argument("--current", type=_currents, default=[0.0, 1.0, 2.0, 3.0], help="comma-separated currents, A")
    d.add_argument("--amplitude", type=positive_float, default=0.02, help="displacement amplitude, m")
    d.add_argument("--frequency", type=positive_float, default=1.5, help="frequency, Hz")
    d.add_argument("--config", default=None, help=CONFIG_HELP + "; its [damper] section is used")
    d.add_argument("--json", action="store_true")
    d.add_argument("--plot", default=None, metavar="FILE.png", help="force-displacement and force-velocity loops")
    return d


def run(args: argparse.Namespace) -> int:
    from mrd.damper import damper_summary, hysteresis_loops

    check_outputs([("--plot", args.plot)], [("--config", args.config)])
    config = load_config(args.config)
    loops = hysteresis_loops(args.current, args.amplitude, args.frequency, config)
    summary = damper_summary(config)
    if args.json:
        peaks = {f"{lp.current_a:g}": float(abs(lp.force_n).max()) for lp in loops}
        print(json.dumps({"summary": summary, "peak_force_n": peaks}, indent=2))
    else:
        print(f"z_u = {summary['yield_hysteresis_m'] * 1e3:.3f} mm")
        print(
            f"c_eq: {summary['equivalent_damping_min_nspm']:.0f} N s/m at 0 A, "
            f"{summary['equivalent_damping_max_nspm']:.0f} N s/m at {summary['max_current_a']:g} A"
        )
        print(
            f"F_y : {summary['yield_force_min_n']:.0f} N at 0 A, "
            f"{summary['yield_force_max_n']:.0f} N at {summary['max_current_a']:g} A"
        )
        for lp in loops:
            print(f"  {lp.current_a:4g} A: peak force {abs(lp.force_n).max():8.1f} N")
    if args.plot is not None:
        from mrd.plotting import plot_hysteresis

        plot_hysteresis(loops, args.amplitude, args.frequency, args.plot)
        if not args.json:
            print(f"wrote {args.plot}")
    return 0
