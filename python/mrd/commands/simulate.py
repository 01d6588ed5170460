"""``mrd simulate``: a closed-loop quarter-car run of one controller (or all) on an ISO 8608 road."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from typing import Any

from mrd.commands._args import CONFIG_HELP, add_command, positive_float, road_class, seed
from mrd.config import load_config
from mrd.errors import ConfigError
from mrd.io import MAX_ROAD_BYTES, check_outputs
from mrd.simulate import CONTROLLERS, SimulationResult, simulate

#: Longest run ``mrd simulate --plot`` records (it keeps every control period's signals), s.
MAX_RECORDED_S = 3600.0


def add_parser(sub: Any) -> argparse.ArgumentParser:
    ctrl_help = "\n".join(f"  {k:<14} {v}" for k, v in CONTROLLERS.items())
    s = add_command(
        sub,
        "simulate",
        help="run a controller on a random ISO 8608 road and print RMS metrics",
        description="Closed-loop quarter-car run. Controllers:\n" + ctrl_help + "\n  all            every one of them",
    )
    s.add_argument("--controller", default="skyhook", choices=[*CONTROLLERS, "all"], metavar="NAME")
    s.add_argument("--road", type=road_class, default=None, help="ISO 8608 class A-H (default: [road] class)")
    s.add_argument("--speed", type=positive_float, default=None, help="speed in m/s (default: [road] speed_mps)")
    s.add_argument(
        "--duration", type=positive_float, default=120.0, help="recorded seconds after warm-up (default 120)"
    )
    s.add_argument("--seed", type=seed, default=1, help="road seed (default 1)")
    s.add_argument("--config", default=None, help=CONFIG_HELP)
    s.add_argument(
        "--road-csv",
        default=None,
        help=f"replay a measured profile (t_s,z_m CSV, at most {MAX_ROAD_BYTES >> 20} MiB, resampled to at most "
        "2e7 control periods) instead",
    )
    s.add_argument("--json", action="store_true", help="print one JSON object (a list for --controller all)")
    s.add_argument("--plot", default=None, metavar="FILE.png", help="draw time histories (records at most 3600 s)")
    s.add_argument("--plot-window", type=positive_float, default=10.0, help="seconds shown in --plot")
    return s


def print_table(results: Sequence[SimulationResult]) -> None:
    """The RMS metrics of ``results`` (runs on one road) as a table, with the change against
    passive when passive is among them."""
    r0 = results[0]
    print(
        f"ISO 8608 class {r0.road_class}, {r0.speed_mps:g} m/s, {r0.duration_s:g} s, seed {r0.seed}"
        f" (control period {r0.config['sim']['control_period_s'] * 1e3:g} ms)"
    )
    passive = next((r for r in results if r.controller == "passive"), None)
    w = max(15, 1 + max(len(r.controller) for r in results))
    head = f"{'controller':<{w}}{'RMS acc [m/s2]':>16}{'RMS defl [mm]':>15}{'RMS tire [N]':>14}{'mean I [A]':>12}"
    if passive is not None and len(results) > 1:
        head += f"{'acc vs passive':>16}"
    print(head)
    print("-" * len(head))
    for r in results:
        m = r.metrics
        line = (
            f"{r.controller:<{w}}{m['rms_body_acc_mps2']:>16.4f}{m['rms_suspension_deflection_m'] * 1e3:>15.3f}"
            f"{m['rms_dynamic_tire_load_n']:>14.1f}{m['mean_current_a']:>12.2f}"
        )
        if passive is not None and len(results) > 1:
            ratio = m["rms_body_acc_mps2"] / passive.metrics["rms_body_acc_mps2"] - 1
            line += f"{100 * ratio:>+15.1f}%"
        print(line)


def run(args: argparse.Namespace) -> int:
    check_outputs([("--plot", args.plot)], [("--config", args.config), ("--road-csv", args.road_csv)])
    if args.plot is not None and args.duration > MAX_RECORDED_S:
        raise ConfigError(
            f"--plot records every control period: --duration at most {MAX_RECORDED_S:g} s with --plot, "
            f"got {args.duration:g}"
        )
    config = load_config(args.config)
    names = list(CONTROLLERS) if args.controller == "all" else [args.controller]
    samples = None
    if args.road_csv is not None:
        from mrd.road import read_road_csv, resample

        t, z = read_road_csv(args.road_csv)
        total = args.duration + config["sim"]["warmup_s"]
        samples = resample(t, z, config["sim"]["control_period_s"], total)
    results = [
        simulate(
            name,
            road_class=args.road,
            speed_mps=args.speed,
            duration_s=args.duration,
            seed=args.seed,
            config=config,
            record=args.plot is not None,
            road_samples_m=samples,
        )
        for name in names
    ]
    if args.json:
        objs = [r.to_json() | ({"road_csv": args.road_csv} if args.road_csv else {}) for r in results]
        print(json.dumps(objs[0] if len(objs) == 1 else objs, indent=2))
    else:
        from mrd.ride_quality import ride_quality_text

        print_table(results)
        print()
        print(ride_quality_text(results))
    if args.plot is not None:
        from mrd.plotting import plot_histories

        plot_histories(results, args.plot, window_s=args.plot_window)
        if not args.json:
            print(f"wrote {args.plot}")
    return 0
