"""``mrd road``: write a random ISO 8608 road profile as t_s,z_m CSV."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from mrd.commands._args import add_command, positive_float, road_class, seed
from mrd.io import check_outputs

#: Samples of the profile ``mrd road --plot`` draws (the first ones).
ROAD_PLOT_SAMPLES = 2_000_000


def add_parser(sub: Any) -> argparse.ArgumentParser:
    r = add_command(
        sub,
        "road",
        help="write a random ISO 8608 road profile as t_s,z_m CSV",
        description="Generates and writes the profile in chunks of 65 536 samples (constant memory, at\n"
        "most 1e9 samples); times are written to full precision. --plot draws the first 2e6 samples.",
    )
    r.add_argument("--class", dest="road_class", type=road_class, default="C", help="ISO 8608 class A-H")
    r.add_argument("--speed", type=positive_float, default=20.0, help="speed in m/s")
    r.add_argument("--duration", type=positive_float, default=600.0, help="seconds")
    r.add_argument("--seed", type=seed, default=1)
    r.add_argument("--sample-period", type=positive_float, default=1e-3, help="seconds between samples")
    r.add_argument("--out", required=True, help="output CSV (- for stdout)")
    r.add_argument("--plot", default=None, metavar="FILE.png", help="draw the profile and its PSD vs ISO")
    return r


def run(args: argparse.Namespace) -> int:
    from mrd.io import STDOUT, atomic_open
    from mrd.road import road_chunks, write_road_chunks

    check_outputs([("--out", args.out), ("--plot", args.plot)], allow_stdout=["--out"])
    chunks = road_chunks(args.road_class, args.speed, args.duration, args.seed, args.sample_period)
    keep = ROAD_PLOT_SAMPLES if args.plot is not None else 0
    to_stdout = args.out == STDOUT
    if to_stdout:
        n, std, t, z = write_road_chunks(sys.stdout, chunks, keep)
        sys.stdout.flush()
    else:
        with atomic_open(args.out) as f:
            n, std, t, z = write_road_chunks(f, chunks, keep)
    report = sys.stderr if to_stdout else sys.stdout
    print(f"wrote {args.out}: {n} samples, std {std * 1e3:.2f} mm", file=report)
    if args.plot is not None:
        from mrd.plotting import plot_road

        plot_road(t, z, args.road_class, args.speed, args.plot)
        print(f"wrote {args.plot}" + (f" (first {z.size} samples)" if z.size < n else ""), file=report)
    return 0
