"""``mrd bench WHAT``: the benchmarks of docs/benchmarks.md (sim, env, train, runner, sweep,
preview, rollout, identify)."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from typing import Any

from mrd.commands._args import CONFIG_HELP, RUNNER_HELP, at_most, int_list, positive_float, positive_int
from mrd.config import load_config
from mrd.io import MAX_RIG_BYTES
from mrd.simulate import PREVIEW_WEIGHTINGS


def _env_counts(text: str) -> list[int]:
    values = int_list(text)
    if max(values) > 4096:
        raise argparse.ArgumentTypeError(f"at most 4096 envs per batch, got {max(values)}")
    return values


def add_parser(sub: Any) -> argparse.ArgumentParser:
    b: argparse.ArgumentParser = sub.add_parser("bench", help="benchmarks (JSON); see docs/benchmarks.md")
    bsub = b.add_subparsers(dest="bench", required=True, metavar="WHAT")
    bs = bsub.add_parser("sim", help="CPU time per simulated second with the MR damper, and accuracy vs RK4")
    bs.add_argument(
        "--duration",
        type=at_most(positive_float, 3600.0),
        default=200.0,
        help="simulated seconds per timed run (at most 3600)",
    )
    bs.add_argument("--repeats", type=at_most(positive_int, 100), default=5, help="timed runs (default 5, at most 100)")
    bs.add_argument("--config", default=None, help=CONFIG_HELP)
    bs.add_argument("--json", action="store_true")
    be = bsub.add_parser(
        "env",
        help="env-steps/s of the Rust VecEnv vs the NumPy oracle and Gymnasium's SyncVectorEnv",
    )
    be.add_argument(
        "--num-envs", type=_env_counts, default=[1, 16, 64, 256], help="comma-separated batch sizes (each <= 4096)"
    )
    be.add_argument("--seconds", type=positive_float, default=1.0, help="wall-clock seconds per measurement")
    be.add_argument("--threads", type=int, default=None, help="Rust threads for batches of >= 128 envs (default 2)")
    be.add_argument("--rust-only", action="store_true", help="skip the NumPy and SyncVectorEnv baselines")
    be.add_argument("--json", action="store_true")
    be.set_defaults(extra="train")
    btr = bsub.add_parser("train", help="env-steps/s of the whole PPO training loop (target 10 000 on 2 cores)")
    btr.add_argument("--timesteps", type=positive_int, default=400_000)
    btr.add_argument("--json", action="store_true", help="(always JSON)")
    btr.set_defaults(extra="train")
    bru = bsub.add_parser("runner", help="policy-runner latency (f32, int8) vs onnxruntime, and file sizes")
    bru.add_argument(
        "--model",
        default="tests/data/agent_regression/model.zip",
        help="model.zip to export and time (at most 256 MiB; the default is a file of the source checkout)",
    )
    bru.add_argument("--iterations", type=positive_int, default=200_000)
    bru.add_argument("--runner", default=None, help=RUNNER_HELP)
    bru.add_argument("--json", action="store_true", help="(always JSON)")
    bru.set_defaults(extra="train")
    bpo = bsub.add_parser(
        "policy",
        help="a trained actor's decisions on one torch thread vs torch's own count: per call, and one evaluation",
    )
    bpo.add_argument(
        "--model",
        default="tests/data/agent_regression/model.zip",
        help="model.zip to time (at most 256 MiB; the default is a file of the source checkout)",
    )
    bpo.add_argument("--calls", type=at_most(positive_int, 10_000_000), default=2000, help="calls per batch size")
    bpo.add_argument(
        "--duration",
        type=at_most(positive_float, 3600.0),
        default=10.0,
        help="simulated seconds per road and seed of the evaluation (3 roads x 5 seeds; default 10)",
    )
    bpo.add_argument("--json", action="store_true", help="(always JSON)")
    bpo.set_defaults(extra="train")
    bsw = bsub.add_parser(
        "sweep", help="mrd sweep: 4 trials on a local Ray vs one after another, and Ray's overhead per trial"
    )
    bsw.add_argument("--trials", type=positive_int, default=4)
    bsw.add_argument("--timesteps", type=positive_int, default=200_000, help="env steps per trial")
    bsw.add_argument("--num-cpus", type=positive_int, default=2, help="CPUs of the local Ray")
    bsw.add_argument("--json", action="store_true", help="(always JSON)")
    bsw.set_defaults(extra="sweep")
    bpv = bsub.add_parser("preview", help="CPU time of the preview-optimal bound, 5 seeds x 100 s (target 60 s)")
    bpv.add_argument("--road", default="C", help="ISO 8608 road class (default C)")
    bpv.add_argument("--duration", type=positive_float, default=100.0, help="simulated seconds per seed")
    bpv.add_argument(
        "--weights",
        choices=PREVIEW_WEIGHTINGS,
        default="comfort",
        help="the bound's weighting (default comfort; handling is the slowest)",
    )
    bpv.add_argument("--json", action="store_true", help="(always JSON)")
    bro = bsub.add_parser(
        "rollout", help="CPU time of the causal lqr-rollout law against its base law lqr-clipped, 3 seeds x 30 s"
    )
    bro.add_argument("--road", default="C", help="ISO 8608 road class (default C)")
    bro.add_argument("--duration", type=positive_float, default=30.0, help="simulated seconds per seed")
    bro.add_argument("--json", action="store_true", help="(always JSON)")
    bi = bsub.add_parser("identify", help="MRFO vs differential evolution at equal budget, and timing")
    bi.add_argument(
        "--data",
        default=None,
        help=f"rig CSV (at most {MAX_RIG_BYTES >> 20} MiB; default the shipped mr_damper_rig.csv)",
    )
    bi.add_argument(
        "--second", default=None, help="second data set (MRFO only; same bound; default the shipped second set)"
    )
    bi.add_argument("--seeds", type=int, default=5)
    bi.add_argument("--budget", type=int, default=4000)
    bi.add_argument("--json", action="store_true")
    return b


def _print_json(obj: object) -> int:
    print(json.dumps(obj, indent=2))
    return 0


def _sim(args: argparse.Namespace) -> int:
    from mrd.bench import bench_sim

    result = bench_sim(duration_s=args.duration, repeats=args.repeats, config=load_config(args.config))
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(
            f"{result['realtime_factor']:.0f}x real time "
            f"(target {result['target_realtime_factor']:.0f}x), "
            f"max error vs RK4 reference {100 * result['accuracy']['max_rel_error']:.3f} %"
        )
    return 0


def _env(args: argparse.Namespace) -> int:
    from mrd.bench import bench_env

    result = bench_env(args.num_envs, seconds=args.seconds, num_threads=args.threads, baselines=not args.rust_only)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for r in result["results"]:
            extra = ""
            if "rust_over_numpy" in r:
                extra = f"  ({r['rust_over_numpy']:.0f}x NumPy oracle, {r['rust_over_sync']:.0f}x SyncVectorEnv)"
            print(f"{r['num_envs']:>5} envs: {r['rust_env_steps_per_s']:>12,.0f} env-steps/s{extra}")
        print(json.dumps(result["checks"]))
    return 0


def _train(args: argparse.Namespace) -> int:
    from mrd.bench import bench_train

    return _print_json(bench_train(args.timesteps))


def _runner(args: argparse.Namespace) -> int:
    from mrd.bench import bench_runner

    return _print_json(bench_runner(args.model, args.iterations, runner=args.runner))


def _policy(args: argparse.Namespace) -> int:
    from mrd.bench import bench_policy

    return _print_json(bench_policy(args.model, calls=args.calls, duration_s=args.duration))


def _sweep(args: argparse.Namespace) -> int:
    from mrd.bench import bench_sweep

    return _print_json(bench_sweep(args.trials, args.timesteps, args.num_cpus))


def _preview(args: argparse.Namespace) -> int:
    from mrd.bench import bench_preview

    return _print_json(bench_preview(road_class=args.road, duration_s=args.duration, weights=args.weights))


def _rollout(args: argparse.Namespace) -> int:
    from mrd.bench import bench_rollout

    return _print_json(bench_rollout(road_class=args.road, duration_s=args.duration))


def _identify(args: argparse.Namespace) -> int:
    from contextlib import ExitStack

    from mrd.bench import bench_identify
    from mrd.rigdata import SECOND_FILE, SHIPPED_FILE, shipped_rig_csv

    with ExitStack() as stack:
        data = args.data or str(stack.enter_context(shipped_rig_csv(SHIPPED_FILE)))
        second = args.second or str(stack.enter_context(shipped_rig_csv(SECOND_FILE)))
        result = bench_identify(data, second, seeds=args.seeds, budget=args.budget)
    print(json.dumps(result, indent=2) if args.json else json.dumps(result["median_fitness_kn"]))
    return 0


#: The function of each ``mrd bench WHAT``.
BENCHES: dict[str, Callable[[argparse.Namespace], int]] = {
    "sim": _sim,
    "env": _env,
    "train": _train,
    "runner": _runner,
    "policy": _policy,
    "sweep": _sweep,
    "preview": _preview,
    "rollout": _rollout,
    "identify": _identify,
}


def run(args: argparse.Namespace) -> int:
    return BENCHES[args.bench](args)
