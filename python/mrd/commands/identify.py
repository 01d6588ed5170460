"""``mrd identify``: fit the MR damper model to rig data (MRFO or differential evolution)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from mrd.commands._args import CONFIG_HELP, add_command, positive_int, seed
from mrd.config import load_config
from mrd.io import MAX_RIG_BYTES, check_outputs


def add_parser(sub: Any) -> argparse.ArgumentParser:
    idp = add_command(
        sub,
        "identify",
        help="fit the MR damper model to rig data (MRFO or differential evolution)",
        description="Fit the 9 parameters of the MR damper model to rig tests by minimising the pooled RMS\n"
        "force error (paper eq. 3). Rig CSV: test_id,t_s,displacement_m,current_a,force_n[,velocity_mps].",
    )
    idp.add_argument(
        "--data",
        required=True,
        help=f"rig CSV (for example the shipped python/mrd/data/mr_damper_rig.csv; at most {MAX_RIG_BYTES >> 20} MiB, "
        "about 2e6 rows)",
    )
    idp.add_argument("--algorithm", choices=["mrfo", "de"], default="mrfo", help="optimiser (default mrfo)")
    idp.add_argument("--budget", type=positive_int, default=4000, help="objective evaluations (default 4000)")
    idp.add_argument("--population", type=positive_int, default=30, help="agents / DE population (default 30)")
    idp.add_argument("--seed", type=seed, default=1)
    idp.add_argument("--threads", type=positive_int, default=None, help="threads for the objective (default 2)")
    idp.add_argument(
        "--config", default=None, help=CONFIG_HELP + "; its [damper] max_current_a and current_lag_s are kept"
    )
    idp.add_argument("--out", default=None, metavar="damper.toml", help="write the identified [damper] section")
    idp.add_argument("--plot", default=None, metavar="FILE.png", help="model vs measured loops (paper Figure 3)")
    idp.add_argument("--json", action="store_true")
    idp.add_argument("--quiet", action="store_true", help="no progress bar")
    return idp


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from mrd.identify import check_identify_args, identify, read_rig_csv, write_damper_toml

    # Arguments and outputs first: reading a large rig file takes time.
    check_identify_args(args.algorithm, args.budget, args.population, args.threads)
    check_outputs([("--out", args.out), ("--plot", args.plot)], [("--data", args.data), ("--config", args.config)])
    config = load_config(args.config)
    tests = read_rig_csv(args.data)
    population = args.population
    per_iteration = 2 * population if args.algorithm == "mrfo" else population
    total = max(0, (args.budget - population) // per_iteration)
    with tqdm(total=total, desc=f"{args.algorithm} ({args.budget} evaluations)", unit="it", disable=args.quiet) as bar:

        def progress(_it: int, best_n: float) -> None:
            bar.set_postfix(rms_force_n=f"{best_n:.1f}")
            bar.update(1)

        result = identify(
            tests,
            args.algorithm,
            args.budget,
            args.seed,
            population,
            config,
            num_threads=args.threads,
            progress=progress,
        )
    if args.out is not None:
        write_damper_toml(args.out, result, config, str(args.data))
    if args.plot is not None:
        from mrd.plotting import plot_identification

        fitted = {k: dict(v) for k, v in config.items()}
        fitted["damper"].update(result.params)
        plot_identification(tests, fitted, args.plot)
    if args.json:
        print(json.dumps(result.to_json(), indent=2))
    else:
        print(
            f"{result.algorithm}: RMS force error {result.fitness_kn * 1e3:.1f} N = "
            f"{100 * result.relative_fitness:.2f} % of max |F| {result.max_force_kn * 1e3:.0f} N, "
            f"{result.evaluations} evaluations in {result.seconds:.1f} s"
        )
        for k, v in result.params.items():
            print(f"  {k:<20} {v:.6g}")
        if args.out is not None:
            print(f"wrote {args.out}")
    return 0
