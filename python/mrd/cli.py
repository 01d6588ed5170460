"""The ``mrd`` command line."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from typing import TypeVar

from mrd.cli_args import positive_float, positive_int, road_class, seed
from mrd.config import load_config, to_toml
from mrd.errors import ConfigError
from mrd.io import MAX_CONFIG_BYTES, MAX_RIG_BYTES, MAX_ROAD_BYTES, check_output_dir, check_outputs
from mrd.simulate import CONTROLLERS, SimulationResult, simulate
from mrd.train import TrainingInterrupted

_FORMATTER = argparse.RawDescriptionHelpFormatter
#: Help of every --config option: the reader's bound is part of it.
RUNNER_HELP = (
    "the policy-runner binary (default: policy-runner on PATH, else the same Rust runner built into mrd; "
    "install the binary with `cargo install --path crates/policy-runner --locked`)"
)
_CONFIG_HELP = f"TOML config file (at most {MAX_CONFIG_BYTES >> 20} MiB; a run's config.toml is accepted)"


def _currents(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated currents in A, got {text!r}") from None


def _print_table(results: Sequence[SimulationResult]) -> None:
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


#: Longest run ``mrd simulate --plot`` records (it keeps every control period's signals), s.
MAX_RECORDED_S = 3600.0


def cmd_simulate(args: argparse.Namespace) -> int:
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

        _print_table(results)
        print()
        print(ride_quality_text(results))
    if args.plot is not None:
        from mrd.plotting import plot_histories

        plot_histories(results, args.plot, window_s=args.plot_window)
        if not args.json:
            print(f"wrote {args.plot}")
    return 0


#: Samples of the profile ``mrd road --plot`` draws (the first ones).
ROAD_PLOT_SAMPLES = 2_000_000


def cmd_road(args: argparse.Namespace) -> int:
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


def cmd_damper(args: argparse.Namespace) -> int:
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


def cmd_config(args: argparse.Namespace) -> int:
    print(to_toml(load_config(args.config)), end="")
    return 0


def cmd_bench_env(args: argparse.Namespace) -> int:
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


def cmd_identify(args: argparse.Namespace) -> int:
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


def cmd_tune_skyhook(args: argparse.Namespace) -> int:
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


def cmd_train(args: argparse.Namespace) -> int:
    from mrd.train import RUN_FILES, load_train_config, train

    if args.resume is not None:
        fixed = ("agent", "seed", "num_envs", "out", "config", "force")
        given = [f"--{k.replace('_', '-')}" for k in fixed if getattr(args, k)]
        if given:
            raise ConfigError(
                f"train --resume: {', '.join(given)} cannot change a run; it continues with DIR/config.toml "
                "(only --timesteps may extend it)"
            )
        out = args.resume
        check_output_dir("--resume", out)
        tc, env_cfg = load_train_config(f"{out}/config.toml", timesteps=args.timesteps)
    else:
        if args.out is None:
            raise ConfigError("train: give --out DIR (or --resume DIR)")
        out = args.out
        check_output_dir("--out", out, RUN_FILES, [("--config", args.config)])
        tc, env_cfg = load_train_config(
            args.config, agent=args.agent, timesteps=args.timesteps, seed=args.seed, num_envs=args.num_envs
        )
    try:
        model = train(out, tc, env_cfg, resume=args.resume is not None, progress=not args.quiet, force=args.force)
    except TrainingInterrupted as e:
        import signal

        name = signal.Signals(e.signum).name
        print(
            f"\ninterrupted ({name}): {e.checkpoint} holds the last completed update (step {e.timesteps}); "
            f"`mrd train --resume {out}` continues it",
            file=sys.stderr,
        )
        return 128 + e.signum
    print(f"wrote {model}, {out}/config.toml, {out}/episodes.csv, {out}/training_curve.png, {out}/tb/")
    return 0


def cmd_rig_data(args: argparse.Namespace) -> int:
    from mrd.rigdata import SECOND, SHIPPED, generate

    damper = {"shipped": SHIPPED, "second": SECOND}[args.damper]
    check_outputs([("--out", args.out)])
    n = generate(args.out, damper, seed=args.seed)
    print(f"wrote {args.out}: {n} synthetic tests of the {damper.name!r} true damper")
    return 0


def cmd_bench_identify(args: argparse.Namespace) -> int:
    from contextlib import ExitStack

    from mrd.bench import bench_identify
    from mrd.rigdata import SECOND_FILE, SHIPPED_FILE, shipped_rig_csv

    with ExitStack() as stack:
        data = args.data or str(stack.enter_context(shipped_rig_csv(SHIPPED_FILE)))
        second = args.second or str(stack.enter_context(shipped_rig_csv(SECOND_FILE)))
        result = bench_identify(data, second, seeds=args.seeds, budget=args.budget)
    print(json.dumps(result, indent=2) if args.json else json.dumps(result["median_fitness_kn"]))
    return 0


def _int_list(text: str) -> list[int]:
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def _roads(text: str) -> str:
    from mrd.evaluate_cli import _roads as roads

    return roads(text)


#: An option's number type (int or float).
_N = TypeVar("_N", int, float)


def _at_most(parse: Callable[[str], _N], limit: _N) -> Callable[[str], _N]:
    """``parse`` (a positive-number option type) with an upper bound ``limit``."""

    def bounded(text: str) -> _N:
        v = parse(text)
        if v > limit:
            raise argparse.ArgumentTypeError(f"at most {limit:g}, got {text}")
        return v

    return bounded


def _env_counts(text: str) -> list[int]:
    values = _int_list(text)
    if max(values) > 4096:
        raise argparse.ArgumentTypeError(f"at most 4096 envs per batch, got {max(values)}")
    return values


def _print_json(obj: object) -> int:
    print(json.dumps(obj, indent=2))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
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


def cmd_runner(args: argparse.Namespace) -> int:
    from mrd.runner import run_runner

    argv = args.args[1:] if args.args[:1] == ["--"] else args.args
    result = run_runner(argv, args.runner)
    sys.stderr.write(result.stderr)
    sys.stdout.write(result.stdout)
    return result.code


def cmd_reproduce(args: argparse.Namespace) -> int:
    from mrd.evaluate import tables_text
    from mrd.reproduce import markdown_table, reproduce

    check_output_dir("--out", args.out)
    results = reproduce(args.out, budget=args.budget, seed=args.seed, progress=not args.quiet, runner=args.runner)
    print(markdown_table(results["baselines"]["roads"]))
    print()
    print(tables_text(results["evaluation"]))
    print(f"\nwrote {args.out}/report.md, {args.out}/results.json and figures")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mrd",
        description="Semi-active MR-damper suspension: simulate baselines, generate roads, inspect the damper.",
        formatter_class=_FORMATTER,
        epilog="Config files are TOML with sections [car] [damper] [road] [sim] [control] [env] [reward];\n"
        "`mrd config` prints every key with its default and unit.\n\n"
        "Exit codes: 0 success; 2 bad input (arguments, config, data file: the message names it);\n"
        "3 a run that could not complete (for example a diverged simulation); 130 / 143 interrupted\n"
        "by SIGINT / SIGTERM (no partial output is left).\n\n"
        "Files: every reader is bounded (config TOML 1 MiB, rig CSV 128 MiB, road CSV 256 MiB, model\n"
        "zip 256 MiB); an output is never one of the command's inputs (same path or inode), never\n"
        "an existing directory, symlink or device (- is stdout where a command says so), and is\n"
        "written to a temporary file then renamed into place.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    ctrl_help = "\n".join(f"  {k:<14} {v}" for k, v in CONTROLLERS.items())
    s = sub.add_parser(
        "simulate",
        help="run a controller on a random ISO 8608 road and print RMS metrics",
        formatter_class=_FORMATTER,
        description="Closed-loop quarter-car run. Controllers:\n" + ctrl_help + "\n  all            every one of them",
    )
    s.add_argument("--controller", default="skyhook", choices=[*CONTROLLERS, "all"], metavar="NAME")
    s.add_argument("--road", type=road_class, default=None, help="ISO 8608 class A-H (default: [road] class)")
    s.add_argument("--speed", type=positive_float, default=None, help="speed in m/s (default: [road] speed_mps)")
    s.add_argument(
        "--duration", type=positive_float, default=120.0, help="recorded seconds after warm-up (default 120)"
    )
    s.add_argument("--seed", type=seed, default=1, help="road seed (default 1)")
    s.add_argument("--config", default=None, help=_CONFIG_HELP)
    s.add_argument(
        "--road-csv",
        default=None,
        help=f"replay a measured profile (t_s,z_m CSV, at most {MAX_ROAD_BYTES >> 20} MiB, resampled to at most "
        "2e7 control periods) instead",
    )
    s.add_argument("--json", action="store_true", help="print one JSON object (a list for --controller all)")
    s.add_argument("--plot", default=None, metavar="FILE.png", help="draw time histories (records at most 3600 s)")
    s.add_argument("--plot-window", type=positive_float, default=10.0, help="seconds shown in --plot")
    s.set_defaults(func=cmd_simulate)

    r = sub.add_parser(
        "road",
        help="write a random ISO 8608 road profile as t_s,z_m CSV",
        formatter_class=_FORMATTER,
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
    r.set_defaults(func=cmd_road)

    d = sub.add_parser("damper", help="hysteresis loops of the MR damper model under sinusoidal motion")
    d.add_argument("--current", type=_currents, default=[0.0, 1.0, 2.0, 3.0], help="comma-separated currents, A")
    d.add_argument("--amplitude", type=positive_float, default=0.02, help="displacement amplitude, m")
    d.add_argument("--frequency", type=positive_float, default=1.5, help="frequency, Hz")
    d.add_argument("--config", default=None, help=_CONFIG_HELP + "; its [damper] section is used")
    d.add_argument("--json", action="store_true")
    d.add_argument("--plot", default=None, metavar="FILE.png", help="force-displacement and force-velocity loops")
    d.set_defaults(func=cmd_damper)

    c = sub.add_parser("config", help="print the effective configuration as TOML")
    c.add_argument("--config", default=None, help=_CONFIG_HELP + ", merged onto the defaults")
    c.set_defaults(func=cmd_config)

    b = sub.add_parser("bench", help="benchmarks (JSON); see docs/benchmarks.md")
    bsub = b.add_subparsers(dest="bench", required=True, metavar="WHAT")
    bs = bsub.add_parser("sim", help="CPU time per simulated second with the MR damper, and accuracy vs RK4")
    bs.add_argument(
        "--duration",
        type=_at_most(positive_float, 3600.0),
        default=200.0,
        help="simulated seconds per timed run (at most 3600)",
    )
    bs.add_argument(
        "--repeats", type=_at_most(positive_int, 100), default=5, help="timed runs (default 5, at most 100)"
    )
    bs.add_argument("--config", default=None, help=_CONFIG_HELP)
    bs.add_argument("--json", action="store_true")
    bs.set_defaults(func=cmd_bench)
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
    be.set_defaults(func=cmd_bench_env, extra="train")
    btr = bsub.add_parser("train", help="env-steps/s of the whole PPO training loop (target 10 000 on 2 cores)")
    btr.add_argument("--timesteps", type=positive_int, default=400_000)
    btr.add_argument("--json", action="store_true", help="(always JSON)")
    btr.set_defaults(
        func=lambda a: _print_json(__import__("mrd.bench", fromlist=["x"]).bench_train(a.timesteps)), extra="train"
    )
    bru = bsub.add_parser("runner", help="policy-runner latency (f32, int8) vs onnxruntime, and file sizes")
    bru.add_argument(
        "--model",
        default="tests/data/agent_regression/model.zip",
        help="model.zip to export and time (at most 256 MiB; the default is a file of the source checkout)",
    )
    bru.add_argument("--iterations", type=positive_int, default=200_000)
    bru.add_argument("--runner", default=None, help=RUNNER_HELP)
    bru.add_argument("--json", action="store_true", help="(always JSON)")
    bru.set_defaults(
        extra="train",
        func=lambda a: _print_json(
            __import__("mrd.bench", fromlist=["x"]).bench_runner(a.model, a.iterations, runner=a.runner)
        ),
    )
    bsw = bsub.add_parser(
        "sweep", help="mrd sweep: 4 trials on a local Ray vs one after another, and Ray's overhead per trial"
    )
    bsw.add_argument("--trials", type=positive_int, default=4)
    bsw.add_argument("--timesteps", type=positive_int, default=200_000, help="env steps per trial")
    bsw.add_argument("--num-cpus", type=positive_int, default=2, help="CPUs of the local Ray")
    bsw.add_argument("--json", action="store_true", help="(always JSON)")
    bsw.set_defaults(
        extra="sweep",
        func=lambda a: _print_json(
            __import__("mrd.bench", fromlist=["x"]).bench_sweep(a.trials, a.timesteps, a.num_cpus)
        ),
    )
    bpv = bsub.add_parser("preview", help="CPU time of the preview-optimal bound, 5 seeds x 100 s (target 60 s)")
    bpv.add_argument("--road", default="C")
    bpv.add_argument("--duration", type=positive_float, default=100.0, help="simulated seconds per seed")
    bpv.add_argument("--json", action="store_true", help="(always JSON)")
    bpv.set_defaults(
        func=lambda a: _print_json(
            __import__("mrd.bench", fromlist=["x"]).bench_preview(road_class=a.road, duration_s=a.duration)
        )
    )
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
    bi.set_defaults(func=cmd_bench_identify)

    idp = sub.add_parser(
        "identify",
        help="fit the MR damper model to rig data (MRFO or differential evolution)",
        formatter_class=_FORMATTER,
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
        "--config", default=None, help=_CONFIG_HELP + "; its [damper] max_current_a and current_lag_s are kept"
    )
    idp.add_argument("--out", default=None, metavar="damper.toml", help="write the identified [damper] section")
    idp.add_argument("--plot", default=None, metavar="FILE.png", help="model vs measured loops (paper Figure 3)")
    idp.add_argument("--json", action="store_true")
    idp.add_argument("--quiet", action="store_true", help="no progress bar")
    idp.set_defaults(func=cmd_identify)

    tr = sub.add_parser(
        "train",
        help="train a PPO agent (A: nominal plant, B: +-20 %% randomisation) on the Rust vector env",
        formatter_class=_FORMATTER,
        description="stable-baselines3 PPO with the paper's settings (see `python -m pydoc mrd.train.TrainConfig`).\n"
        "Writes DIR/model.zip, checkpoint.zip, config.toml, episodes.csv, training_curve.png and tb/\n"
        "(TensorBoard). A checkpoint is saved after every update (default checkpoint_every = 1), so\n"
        "SIGKILL or a power cut loses at most one update; Ctrl-C or SIGTERM lets the current update\n"
        "finish and saves it (exit 130 / 143). --resume DIR continues bit-identically. A DIR that\n"
        "already holds a run is refused unless --resume or --force. Limits: --num-envs <= 1024,\n"
        "num_envs x n_steps <= 2^21 decisions per rollout, --timesteps <= 1e10; the progress bar\n"
        "shows the steps done.",
    )
    tr.add_argument("--agent", choices=["A", "B"], default=None, help="agent (default A)")
    tr.add_argument("--timesteps", type=positive_int, default=None, help="total env steps (default 200000)")
    tr.add_argument("--seed", type=seed, default=None)
    tr.add_argument("--num-envs", type=positive_int, default=None, help="envs per batch (default 16, at most 1024)")
    tr.add_argument("--out", default=None, metavar="DIR", help="run directory (refused if it holds a run)")
    tr.add_argument(
        "--config", default=None, help=f"TOML with [train] and physics sections (at most {MAX_CONFIG_BYTES} bytes)"
    )
    tr.add_argument("--force", action="store_true", help="replace the run already in --out DIR (deletes its files)")
    tr.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="continue the run in DIR from its checkpoint (checkpoint.zip at most 256 MiB)",
    )
    tr.add_argument("--quiet", action="store_true", help="no progress bar")
    tr.set_defaults(func=cmd_train, extra="train")

    ts = sub.add_parser("tune-skyhook", help="sweep the Skyhook gain c_sky and report the best one per law")
    ts.add_argument("--roads", type=_roads, default="CD", help="ISO 8608 classes to tune on (default CD)")
    ts.add_argument("--seeds", type=_int_list, default=[1, 2], help="comma-separated road seeds")
    ts.add_argument(
        "--duration", type=_at_most(positive_float, 3600.0), default=60.0, help="seconds per run (at most 3600)"
    )
    ts.add_argument("--config", default=None, help=_CONFIG_HELP)
    ts.add_argument("--plot", default=None, metavar="FILE.png")
    ts.add_argument("--json", action="store_true")
    ts.set_defaults(func=cmd_tune_skyhook)

    rd = sub.add_parser("rig-data", help="regenerate the synthetic rig data set (see python/mrd/data/README.md)")
    rd.add_argument("--damper", choices=["shipped", "second"], default="shipped", help="which true damper")
    rd.add_argument("--seed", type=seed, default=2026, help="noise seed")
    rd.add_argument("--out", required=True)
    rd.set_defaults(func=cmd_rig_data)

    rp = sub.add_parser(
        "reproduce",
        help="the whole pipeline: identification, Skyhook tuning, Agents A and B, evaluation, export, replay",
        formatter_class=_FORMATTER,
        description="Runs every stage and writes OUT/report.md (every table and figure) and OUT/results.json\n"
        "(every number). Budgets: quick (2 000 episodes = 2e6 steps of 5 ms per agent, about 15 min on\n"
        "2 cores), paper (5 000 episodes = 5e6 steps per agent), smoke (seconds; for tests). A finished\n"
        "agent with the same settings in OUT is reused; an interrupted one is resumed.",
    )
    rp.add_argument("--out", default="report", help="output directory (default report/)")
    rp.add_argument("--budget", choices=["quick", "paper", "smoke"], default="quick")
    rp.add_argument("--seed", type=seed, default=1)
    rp.add_argument("--quiet", action="store_true", help="no progress bars")
    rp.add_argument("--runner", default=None, help=RUNNER_HELP)
    rp.set_defaults(func=cmd_reproduce, extra="train")

    rn = sub.add_parser(
        "runner",
        help="run policy-runner (the binary on PATH or --runner, else the same runner built into mrd)",
        formatter_class=_FORMATTER,
        description="Passes ARGS to policy-runner and exits with its code, e.g.\n"
        "  mrd runner -- --weights export/weights.bin --log eval_log.csv --out actions.csv --json\n"
        "`mrd runner -- --help` prints the runner's own help.",
    )
    rn.add_argument("--runner", default=None, help=RUNNER_HELP)
    rn.add_argument("args", nargs=argparse.REMAINDER, help="the runner's arguments (after --)")
    rn.set_defaults(func=cmd_runner)

    from mrd import evaluate_cli, export_cli, sweep_cli

    evaluate_cli.add_parsers(sub, formatter=_FORMATTER)
    export_cli.add_parsers(sub, formatter=_FORMATTER)
    sweep_cli.add_parsers(sub, formatter=_FORMATTER)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    import signal

    from mrd.extras import MissingExtra, require_extra
    from mrd.io import Terminated

    try:
        if getattr(args, "extra", None):
            what = " ".join(str(w) for w in ("mrd", args.command, getattr(args, "bench", None)) if w)
            require_extra(args.extra, what)
        code: int = args.func(args)
    except MissingExtra as e:
        print(f"mrd: error: {e}", file=sys.stderr)
        return 2
    except ConfigError as e:
        print(f"mrd: error: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:
        print(f"mrd: error: {e}", file=sys.stderr)
        return 3
    except BrokenPipeError:
        # The reader (for example `| head`) closed the pipe: not an error of ours.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except OSError as e:
        where = f"{e.filename}: " if e.filename else ""
        print(f"mrd: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    except TrainingInterrupted as e:  # from a command that trains on the way (reproduce)
        name = signal.Signals(e.signum).name
        print(f"\nmrd: interrupted ({name}); {e.checkpoint} holds step {e.timesteps}", file=sys.stderr)
        return 128 + e.signum
    except KeyboardInterrupt:
        print("\nmrd: interrupted (SIGINT); no partial output was left", file=sys.stderr)
        return 130
    except Terminated:
        print("mrd: terminated (SIGTERM); no partial output was left", file=sys.stderr)
        return 143
    except MemoryError:
        print("mrd: error: out of memory (the inputs ask for more than this machine has)", file=sys.stderr)
        return 3
    return code


if __name__ == "__main__":
    sys.exit(main())
