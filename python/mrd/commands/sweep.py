"""``mrd sweep``: the command-line front end of :mod:`mrd.sweep`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from mrd.commands._args import add_command, positive_float, positive_int
from mrd.errors import ConfigError

_DESCRIPTION = """\
Train many PPO agents (every point of a grid or random search x every seed) on Ray Tune and
rank the points. Each trial trains with `mrd train`'s code, reports its progress to Tune after
every checkpoint (so --early-stop can end weak trials), then evaluates the model with
`mrd evaluate`'s code on held-out road seeds and reports body acceleration, deflection and
dynamic tire load as ratios to passive, its training return and its steps/s.

Ray runs on this machine by default (all cores, no dashboard, 1 CPU per trial). Join a
cluster with --address (see docs/sweeps.md)."""

_EPILOG = """\
sweep file (TOML; every option below can also be set there, command-line options win):
  [sweep]
  agent = "A"
  seeds = "1-5"                          # or [1, 2, 3]
  timesteps = 2000000
  objective = "body_acc"                 # body_acc | deflection | tire_load | mean_ratio | return
  search = "grid"                        # grid | random (num_samples draws, search_seed)
  early_stopping = false                 # ASHA on the training return
  eval_roads = "CD"
  eval_seeds = [201, 202, 203]
  eval_duration_s = 30.0
  [sweep.grid]
  "reward.deflection_scale_m" = [0.04, 0.08]
  [sweep.random]                         # with search = "random"
  "train.learning_rate" = { loguniform = [1e-4, 1e-3] }
  [train]                                # the base config: any section `mrd train` accepts
  recipe = "ppo"                         # default "imitation" (see `mrd train --help`)
  n_steps = 256

outputs in OUT:
  results.csv, results.json   one row per trial: point values, seed, status, metrics
  summary.md                  per point: mean +- 95 % CI over seeds, ranked by the objective
  pareto.png                  body-acc ratio vs tire-load ratio per trial, coloured by point
  seeds_boxplot.png           body-acc ratio over seeds, per point
  best_config.toml            the best point as a config for `mrd train --config`
  tune/                       Ray Tune's experiment (trial runs, checkpoints); --resume OUT

examples:
  mrd sweep --agent A --seeds 1-5 --set reward.deflection_scale_m=0.04,0.08 \\
      --set train.recipe=ppo --timesteps 2000000 --out runs/sweep1   # the paper's PPO
  mrd sweep sweep.toml --out runs/sweep2 --early-stop
  mrd sweep --resume runs/sweep1            # after Ctrl-C: finished trials are kept
  mrd sweep --resume runs/sweep1 --retry-errored   # also rerun failed trials

exit codes: 0 every trial done; 2 bad input (sweep file, --set, --address: before any trial
starts); 3 some trials failed (each is listed with its error); 130 interrupted (resumable).
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``mrd sweep``."""
    sw = add_command(
        sub,
        "sweep",
        help="grid or random search over training settings x seeds, on Ray Tune",
        description=_DESCRIPTION,
        epilog=_EPILOG,
    )
    sw.add_argument("file", nargs="?", default=None, metavar="SWEEP.toml", help="sweep file ([sweep] + base config)")
    sw.add_argument("--out", default=None, metavar="DIR", help="where results and Tune's experiment go")
    sw.add_argument("--resume", default=None, metavar="DIR", help="continue the interrupted sweep in DIR")
    sw.add_argument("--force", action="store_true", help="start a new sweep in a DIR that holds one")
    sw.add_argument(
        "--retry-errored", action="store_true", help="with --resume: run failed trials again from their checkpoint"
    )
    sw.add_argument("--agent", choices=["A", "B"], default=None, help="agent of every trial (default A)")
    sw.add_argument("--seeds", default=None, help="training seeds, e.g. 1-5 or 1,2,7 (default 1)")
    sw.add_argument(
        "--timesteps",
        type=positive_int,
        default=None,
        help="PPO steps per trial (default: each trial's [train] timesteps, else its recipe's: "
        "4096 for imitation, 200000 for ppo)",
    )
    sw.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=V1,V2",
        help="a grid axis over a [train], [reward], [env] or [control] key (repeat for more axes)",
    )
    sw.add_argument("--search", choices=["grid", "random"], default=None, help="search kind (default grid)")
    sw.add_argument("--num-samples", type=positive_int, default=None, help="points drawn by a random search")
    sw.add_argument(
        "--objective",
        choices=["body_acc", "deflection", "tire_load", "mean_ratio", "return"],
        default=None,
        help="what ranks the points (default body_acc: the lowest body-acc ratio)",
    )
    sw.add_argument("--early-stop", action="store_true", default=None, help="ASHA stops trials falling behind")
    sw.add_argument("--cpus-per-trial", type=positive_float, default=None, help="CPUs per trial (default 1)")
    sw.add_argument("--max-concurrent", type=positive_int, default=None, help="trials at once (default: CPUs)")
    sw.add_argument("--eval-roads", default=None, help="evaluation road classes (default CD)")
    sw.add_argument("--eval-seeds", default=None, help="evaluation road seeds (default 201-203)")
    sw.add_argument("--eval-duration", type=positive_float, default=None, help="seconds per evaluation run")
    sw.add_argument(
        "--address", default=None, help="join a Ray cluster: auto, HOST:PORT or ray://HOST:10001 (default: local)"
    )
    sw.add_argument("--num-cpus", type=positive_int, default=None, help="CPUs of the local Ray (default: all)")
    sw.add_argument("--json", action="store_true", help="print the rows as JSON")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(extra="sweep")
    return sw


def _spec_from_args(args: argparse.Namespace) -> Any:
    from mrd.sweep import SweepSpec, parse_seeds, parse_set, read_sweep_file

    sweep: dict[str, Any] = {}
    base: dict[str, Any] = {}
    source = "command line"
    if args.file is not None:
        sweep, base = read_sweep_file(args.file)
        source = args.file
    options = {
        "agent": args.agent,
        "timesteps": args.timesteps,
        "search": args.search,
        "num_samples": args.num_samples,
        "objective": args.objective,
        "early_stopping": args.early_stop,
        "cpus_per_trial": args.cpus_per_trial,
        "max_concurrent": args.max_concurrent,
        "eval_roads": args.eval_roads,
        "eval_duration_s": args.eval_duration,
    }
    sweep.update({k: v for k, v in options.items() if v is not None})
    if args.seeds is not None:
        sweep["seeds"] = parse_seeds(args.seeds, "--seeds")
    if args.eval_seeds is not None:
        sweep["eval_seeds"] = parse_seeds(args.eval_seeds, "--eval-seeds")
    if args.set:
        sweep["grid"] = {**sweep.get("grid", {}), **parse_set(args.set)}
    return SweepSpec.from_dict(sweep, base, source)


def run(args: argparse.Namespace) -> int:
    from mrd.sweep import load_spec, require_ray, run_sweep

    require_ray()
    if args.resume is not None:
        given = [
            opt
            for opt, v in (("SWEEP.toml", args.file), ("--out", args.out), ("--set", args.set or None))
            if v is not None
        ]
        if given:
            raise ConfigError(f"sweep --resume: {', '.join(given)} cannot change a sweep; it continues DIR/sweep.json")
        out = Path(args.resume)
        spec = load_spec(out)
    else:
        if args.out is None:
            raise ConfigError("sweep: give --out DIR (or --resume DIR)")
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise ConfigError(f"--out {out}: exists and is not a directory")
        if (out / "sweep.json").exists() and not args.force:
            raise ConfigError(f"--out {out}: holds a sweep already; --resume {out} continues it, --force replaces it")
        spec = _spec_from_args(args)
        if args.force and (out / "tune").exists():
            import shutil

            shutil.rmtree(out / "tune")
    if args.retry_errored and args.resume is None:
        raise ConfigError("--retry-errored goes with --resume DIR")
    outcome = run_sweep(
        spec,
        out,
        address=args.address,
        num_cpus=args.num_cpus,
        resume=args.resume is not None,
        progress=not args.quiet,
        retry_errored=args.retry_errored,
    )
    if args.json:
        print(json.dumps(outcome.rows, indent=2, default=str))
    else:
        print((out / "summary.md").read_text(encoding="utf-8"))
        print(f"wrote {out}/results.csv, results.json, summary.md, best_config.toml and plots")
    if outcome.interrupted:
        print(f"interrupted: `mrd sweep --resume {out}` continues it (finished trials are kept)")
        return 130
    failed = [r for r in outcome.rows if r["status"] == "error"]
    return 3 if failed else 0
