"""``mrd bench``: speed figures, printed as JSON. Timing lives here, never in tests."""

from __future__ import annotations

import functools
import platform
import time
from datetime import date
from typing import Any

from mrd import _core
from mrd.config import Config, default_config
from mrd.simulate import RMS_METRICS, simulate

#: The issue's targets.
TARGET_REALTIME_FACTOR = 2000.0
TARGET_MAX_REL_ERROR = 0.005
#: Largest extra cost of the comfort and road-holding metrics in a simulate run (issue 14).
TARGET_RIDE_QUALITY_OVERHEAD = 0.10


def bench_sim(
    controller: str = "skyhook-onoff",
    road_class: str = "C",
    duration_s: float = 200.0,
    repeats: int = 5,
    reference_duration_s: float = 30.0,
    config: Config | None = None,
) -> dict[str, Any]:
    """CPU seconds per simulated second at the default settings with the MR damper, and the
    accuracy of the same settings against an RK4 reference at a 1 µs step (same road)."""
    cfg = default_config() if config is None else config
    simulate(controller, road_class=road_class, duration_s=1.0, config=cfg)  # warm caches
    per_run = []
    per_run_plain = []
    cfg_run = simulate(controller, road_class=road_class, duration_s=1.0, config=cfg).config
    for k in range(repeats):
        t0 = time.process_time()
        simulate(controller, road_class=road_class, duration_s=duration_s, seed=k + 1, config=cfg)
        per_run.append((time.process_time() - t0) / (duration_s + cfg["sim"]["warmup_s"]))
        # The same run without the ISO 2631-1 comfort and road-holding metrics, interleaved so
        # both see the same machine load.
        t0 = time.process_time()
        _core.simulate(cfg_run, controller, duration_s, k + 1, False, None, False)
        per_run_plain.append((time.process_time() - t0) / (duration_s + cfg["sim"]["warmup_s"]))
    best = min(per_run)
    best_plain = min(per_run_plain)

    ref_cfg = {k: dict(v) for k, v in cfg.items()}
    ref_cfg["sim"].update(integrator="rk4", substeps=round(cfg["sim"]["control_period_s"] / 1e-6))
    t0 = time.process_time()
    run_ref = simulate(controller, road_class="D", duration_s=reference_duration_s, seed=1, config=ref_cfg)
    t_ref = time.process_time() - t0
    t0 = time.process_time()
    run_def = simulate(controller, road_class="D", duration_s=reference_duration_s, seed=1, config=cfg)
    t_def = time.process_time() - t0
    errors = {m: run_def.metrics[m] / run_ref.metrics[m] - 1.0 for m in RMS_METRICS}
    max_err = max(abs(e) for e in errors.values())
    return {
        "benchmark": "sim",
        "date": date.today().isoformat(),
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "controller": controller,
        "road_class": road_class,
        "speed_mps": cfg["road"]["speed_mps"],
        "control_period_s": cfg["sim"]["control_period_s"],
        "substeps": cfg["sim"]["substeps"],
        "simulated_s_per_run": duration_s + cfg["sim"]["warmup_s"],
        "cpu_s_per_sim_s": best,
        "cpu_s_per_sim_s_all_runs": per_run,
        "ride_quality": {
            "what": "the same runs without the ISO 2631-1 comfort and road-holding metrics",
            "cpu_s_per_sim_s_without": best_plain,
            "cpu_s_per_sim_s_without_all_runs": per_run_plain,
            "overhead": best / best_plain - 1.0,
            "target_max_overhead": TARGET_RIDE_QUALITY_OVERHEAD,
        },
        "realtime_factor": 1.0 / best,
        "target_realtime_factor": TARGET_REALTIME_FACTOR,
        "accuracy": {
            "reference": "rk4, 1 us step, same D road (seed 1)",
            "duration_s": reference_duration_s,
            "rel_error": errors,
            "max_rel_error": max_err,
            "speedup_vs_reference": t_ref / t_def,
            "target_max_rel_error": TARGET_MAX_REL_ERROR,
        },
        "meets_targets": (1.0 / best) >= TARGET_REALTIME_FACTOR
        and max_err <= TARGET_MAX_REL_ERROR
        and best / best_plain - 1.0 <= TARGET_RIDE_QUALITY_OVERHEAD,
    }


#: Targets of the environment benchmark.
TARGET_SIM_S_PER_WALL_S_AT_64 = 1000.0
TARGET_RUST_OVER_NUMPY = 30.0
TARGET_16_OVER_64_PER_ENV = 0.5


#: Where the NumPy oracle lives: under tests/ of a source checkout (the one allowed second copy
#: of the physics), never in the installed package.
NUMPY_ORACLE_NEEDS = "a source checkout (tests/numpy_oracle.py next to python/mrd)"


def _load_numpy_oracle() -> Any:
    """The NumPy oracle of a source checkout, or ``None`` in an installed package (the
    comparison then says it needs a checkout)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "tests" / "numpy_oracle.py"
    if not path.is_file():
        return None
    spec = importlib.util.spec_from_file_location("numpy_oracle", path)
    if spec is None or spec.loader is None:
        return None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _rate(step: Any, actions: Any, num_envs: int, min_seconds: float) -> float:
    """Env-steps per wall-clock second of ``step(actions[k])`` repeated for ``min_seconds``."""
    for k in range(min(20, len(actions))):  # warm-up
        step(actions[k])
    calls = 0
    t0 = time.perf_counter()
    while True:
        step(actions[calls % len(actions)])
        calls += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= min_seconds and calls >= 10:
            return calls * num_envs / elapsed


def bench_env(
    num_envs: list[int], seconds: float = 1.0, num_threads: int | None = None, baselines: bool = True
) -> dict[str, Any]:
    """Env-steps per second of (a) the Rust batch through the SB3 VecEnv API, (b) the NumPy
    oracle vectorised over envs, (c) Gymnasium's SyncVectorEnv over the single env."""
    import gymnasium as gym
    import numpy as np

    from mrd.env import QuarterCarEnv, QuarterCarVectorEnv
    from mrd.road import road_profile
    from mrd.sb3 import RustVecEnv

    cfg = default_config()
    period = float(cfg["sim"]["control_period_s"])
    oracle_mod = _load_numpy_oracle() if baselines else None
    rows = []
    for n in num_envs:
        rng = np.random.default_rng(0)
        actions = rng.integers(0, 7, size=(512, n))
        sb3_env = RustVecEnv(n, config=cfg, num_threads=num_threads, seed=1)
        sb3_env.reset()
        rust = _rate(sb3_env.step, actions, n, seconds)
        venv = QuarterCarVectorEnv(n, config=cfg, num_threads=num_threads)
        venv.reset(seed=1)
        gym_rate = _rate(venv.step, actions, n, seconds)
        row: dict[str, Any] = {
            "num_envs": n,
            "rust_env_steps_per_s": rust,
            "rust_sim_s_per_wall_s": rust * period,
            "rust_gymnasium_vector_env_steps_per_s": gym_rate,
            "threads": sb3_env.batch.num_threads if n >= 128 else 1,
        }
        if oracle_mod is not None:
            steps = 600
            setups = sb3_env.batch.setups()
            roads = np.array(
                [
                    road_profile(s["road_class"], cfg["road"]["speed_mps"], (steps + 600) * period, i)[1]
                    for i, s in enumerate(setups)
                ]
            )
            keys = ("sprung_mass_kg", "unsprung_mass_kg", "suspension_stiffness_npm", "tire_stiffness_npm")
            cars = {k: np.array([s[k] for s in setups]) for k in keys}
            oracle = oracle_mod.NumpyQuarterCarBatch(cfg, cars, roads)
            oracle.reset()
            t0 = time.perf_counter()
            done = 0
            while done < steps and (time.perf_counter() - t0 < seconds or done < 10):
                oracle.step(actions[done % len(actions)])
                done += 1
            row["numpy_oracle_env_steps_per_s"] = done * n / (time.perf_counter() - t0)
            row["rust_over_numpy"] = rust / row["numpy_oracle_env_steps_per_s"]
        if baselines:
            sync = gym.vector.SyncVectorEnv(
                [functools.partial(QuarterCarEnv, config=cfg, env_index=i) for i in range(n)]
            )
            sync.reset(seed=1)
            row["sync_vector_env_steps_per_s"] = _rate(sync.step, actions, n, min(seconds, 0.5))
            row["rust_over_sync"] = rust / row["sync_vector_env_steps_per_s"]
            sync.close()
        rows.append(row)
    by_n = {r["num_envs"]: r for r in rows}
    checks: dict[str, Any] = {}
    if 64 in by_n:
        checks["sim_s_per_wall_s_at_64"] = by_n[64]["rust_sim_s_per_wall_s"]
        checks["meets_1000_sim_s_per_wall_s_at_64"] = by_n[64]["rust_sim_s_per_wall_s"] >= TARGET_SIM_S_PER_WALL_S_AT_64
        if "rust_over_numpy" in by_n[64]:
            checks["rust_over_numpy_at_64"] = by_n[64]["rust_over_numpy"]
            checks["meets_30x_numpy_at_64"] = by_n[64]["rust_over_numpy"] >= TARGET_RUST_OVER_NUMPY
        if 16 in by_n:
            ratio = (by_n[16]["rust_env_steps_per_s"] / 16) / (by_n[64]["rust_env_steps_per_s"] / 64)
            checks["per_env_rate_16_over_64"] = ratio
            checks["meets_16_over_64_half"] = ratio >= TARGET_16_OVER_64_PER_ENV
    if baselines and oracle_mod is None:
        checks["numpy_oracle"] = f"skipped: the NumPy oracle comparison needs {NUMPY_ORACLE_NEEDS}"
    return {
        "benchmark": "env",
        "date": date.today().isoformat(),
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "control_period_s": period,
        "substeps": cfg["sim"]["substeps"],
        "api": "mrd.sb3.RustVecEnv.step (step_async + step_wait, infos included), wall clock",
        "results": rows,
        "targets": {
            "sim_s_per_wall_s_at_64": TARGET_SIM_S_PER_WALL_S_AT_64,
            "rust_over_numpy_at_64": TARGET_RUST_OVER_NUMPY,
            "per_env_rate_16_over_64": TARGET_16_OVER_64_PER_ENV,
        },
        "checks": checks,
    }


def bench_identify(
    data: str, second: str | None, seeds: int = 5, budget: int = 4000, population: int = 30
) -> dict[str, Any]:
    """MRFO against scipy's differential evolution at equal evaluation budget over ``seeds``
    seeds on ``data``, and MRFO's relative fitness on the ``second`` data set."""
    import statistics

    from tqdm import tqdm

    from mrd.identify import identify, read_rig_csv

    tests = read_rig_csv(data)
    runs: dict[str, list[dict[str, Any]]] = {"mrfo": [], "de": []}
    jobs = [(seed, algorithm) for seed in range(1, seeds + 1) for algorithm in ("mrfo", "de")]
    for seed, algorithm in tqdm(jobs, desc="identification runs", unit="run"):
        r = identify(tests, algorithm, budget, seed, population)
        runs[algorithm].append(
            {
                "seed": seed,
                "fitness_kn": r.fitness_kn,
                "relative_fitness": r.relative_fitness,
                "evaluations": r.evaluations,
                "seconds": r.seconds,
            }
        )
    median = {a: statistics.median(x["fitness_kn"] for x in v) for a, v in runs.items()}
    out: dict[str, Any] = {
        "benchmark": "identify",
        "date": date.today().isoformat(),
        "data": data,
        "budget": budget,
        "population": population,
        "runs": runs,
        "median_fitness_kn": median,
        "mrfo_not_worse_than_de": median["mrfo"] <= median["de"],
        "default_run_seconds": runs["mrfo"][0]["seconds"],
        "max_force_kn": max(float(abs(t.force_n).max()) for t in tests) / 1e3,
    }
    if second is not None:
        r2 = identify(read_rig_csv(second), "mrfo", budget, 1, population)
        out["second_data"] = {
            "data": second,
            "fitness_kn": r2.fitness_kn,
            "relative_fitness": r2.relative_fitness,
            "seconds": r2.seconds,
            "params": r2.params,
        }
    return out


#: Issue 5's target for the whole PPO loop on 2 cores, env-steps per second.
TARGET_TRAIN_STEPS_PER_S = 10_000.0


def bench_train(timesteps: int = 400_000, seed: int = 1) -> dict[str, Any]:
    """Env-steps per wall second of the whole PPO loop (Rust env + SB3 PPO updates) with the
    default :class:`mrd.train.TrainConfig` but no warm start (its tuning and imitation come
    once before the loop, a few per cent of a quick-budget run), and the env alone for the
    same batch size."""
    import tempfile

    import numpy as np

    from mrd.sb3 import RustVecEnv
    from mrd.train import load_train_config, train

    tc, env_cfg = load_train_config(None, timesteps=timesteps, seed=seed, warm_start="")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        train(tmp, tc, env_cfg, progress=False)
        wall = time.perf_counter() - t0
    env = RustVecEnv(tc.num_envs, config=env_cfg, seed=seed)
    env.reset()
    actions = np.zeros(tc.num_envs, dtype=np.int64)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < 2.0:
        env.step(actions)
        n += tc.num_envs
    env_rate = n / (time.perf_counter() - t0)
    return {
        "benchmark": "train",
        "date": date.today().isoformat(),
        "machine": platform.processor() or platform.machine(),
        "timesteps": timesteps,
        "num_envs": tc.num_envs,
        "n_steps": tc.n_steps,
        "n_epochs": tc.n_epochs,
        "torch_threads": tc.torch_threads,
        "wall_s": wall,
        "train_steps_per_s": timesteps / wall,
        "env_only_steps_per_s": env_rate,
        "target_train_steps_per_s": TARGET_TRAIN_STEPS_PER_S,
        "meets_target": timesteps / wall >= TARGET_TRAIN_STEPS_PER_S,
    }


def bench_runner(
    model_zip: str, iterations: int = 200_000, batch: int = 256, runner: str | None = None
) -> dict[str, Any]:
    """Per-decision latency of ``policy-runner`` (f32, int8 and the integer-only v2 file, one
    observation per call; the integer-only one timed against f32 in the same runner run, its
    RAM beyond the file beside it) against onnxruntime from Python (one observation per call,
    and ``batch`` per call), and the file sizes, for the model ``model_zip`` (exported into a
    temporary directory). The
    runner is the binary ``runner``, else ``policy-runner`` on PATH, else the built-in one
    (:mod:`mrd.runner`; the same Rust code, timed in process)."""
    import json as _json
    import tempfile
    from pathlib import Path

    import numpy as np
    import onnxruntime as ort

    from mrd.export import export_all
    from mrd.runner import RunnerFailed, run_runner

    with tempfile.TemporaryDirectory() as tmp:
        export_all(model_zip, tmp, precisions=("f32", "int8", "int8q"))
        out: dict[str, Any] = {"benchmark": "runner", "date": date.today().isoformat(), "model": str(model_zip)}
        for name in ("weights.bin", "weights-int8.bin", "weights-int8q.bin"):
            argv = ["bench", "--weights", str(Path(tmp) / name), "--iterations", str(iterations), "--json"]
            if name == "weights-int8q.bin":
                argv += ["--baseline", str(Path(tmp) / "weights.bin")]
            result = run_runner(argv, runner)
            if result.code != 0:
                raise RunnerFailed(f"policy-runner failed (exit {result.code}): {result.stderr.strip()}")
            out[name] = {**_json.loads(result.stdout), "runner": result.runner}
        sess = ort.InferenceSession(str(Path(tmp) / "actor.onnx"), providers=["CPUExecutionProvider"])
        feed = sess.get_inputs()[0].name
        rng = np.random.default_rng(0)
        n_inputs = int(out["weights.bin"]["layers"].split("-")[0])
        x1 = rng.normal(size=(1, n_inputs)).astype(np.float32)
        xb = rng.normal(size=(batch, n_inputs)).astype(np.float32)
        for _ in range(200):
            sess.run(None, {feed: x1})
        n = 20_000
        t0 = time.perf_counter()
        for _ in range(n):
            sess.run(None, {feed: x1})
        single = (time.perf_counter() - t0) / n
        nb = 2_000
        t0 = time.perf_counter()
        for _ in range(nb):
            sess.run(None, {feed: xb})
        batched = (time.perf_counter() - t0) / (nb * batch)
        out["onnxruntime_single_ns"] = single * 1e9
        out["onnxruntime_batched_ns_per_decision"] = batched * 1e9
        out["onnxruntime_batch"] = batch
        out["actor_onnx_bytes"] = (Path(tmp) / "actor.onnx").stat().st_size
    return out


def bench_sweep(trials: int = 4, timesteps: int = 200_000, num_cpus: int = 2) -> dict[str, Any]:
    """``mrd sweep`` on this machine: ``trials`` seeds of the default training config, each
    ``timesteps`` steps plus a 10 s evaluation on one road, run (1) one after another in this
    process without Ray (the baseline), (2) on a local Ray with 1 CPU per trial and as many
    at once as ``num_cpus`` allows, and (3) on Ray one at a time. (2)/(1) is the parallel
    speed-up; ((3) - (1)) / trials is Ray's overhead per trial (worker start, reports,
    checkpoints, result collection), given as a share of a trial's own time."""
    import shutil
    import tempfile
    from pathlib import Path

    from mrd.sweep import SweepSpec, init_ray, run_sweep, train_and_evaluate

    sweep = {"seeds": list(range(1, trials + 1)), "timesteps": timesteps}
    sweep |= {"eval_roads": "C", "eval_seeds": [201], "eval_duration_s": 10.0}
    spec = SweepSpec.from_dict(sweep, {}, "bench")
    point = spec.points()[0]
    tmp = Path(tempfile.mkdtemp(prefix="mrd-bench-sweep-"))
    try:
        per_trial = []
        t0 = time.perf_counter()
        for seed in spec.seeds:
            t1 = time.perf_counter()
            train_and_evaluate(spec, point, seed, tmp / f"plain{seed}")
            per_trial.append(time.perf_counter() - t1)
        sequential_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        init_ray(num_cpus=num_cpus)
        ray_init_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_sweep(spec, tmp / "parallel", progress=False)
        parallel_s = time.perf_counter() - t0
        one_at_a_time = SweepSpec.from_dict({**sweep, "max_concurrent": 1}, {}, "bench")
        t0 = time.perf_counter()
        run_sweep(one_at_a_time, tmp / "serial", progress=False)
        ray_serial_s = time.perf_counter() - t0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    trial_s = sequential_s / trials
    overhead_s = (ray_serial_s - sequential_s) / trials
    return {
        "benchmark": "sweep",
        "date": date.today().isoformat(),
        "machine": platform.processor() or platform.machine(),
        "cpus": num_cpus,
        "trials": trials,
        "timesteps_per_trial": timesteps,
        "sequential_in_process_s": sequential_s,
        "trial_s": {"mean": trial_s, "each": per_trial},
        "ray_init_s": ray_init_s,
        "ray_parallel_s": parallel_s,
        "parallel_over_sequential": parallel_s / sequential_s,
        "target_parallel_over_sequential": 0.6,
        "ray_one_at_a_time_s": ray_serial_s,
        "ray_overhead_per_trial_s": overhead_s,
        "ray_overhead_pct_of_trial": 100 * overhead_s / trial_s,
        "target_ray_overhead_pct_of_trial": 5.0,
    }


#: Issue 11's target: the preview bound on 5 seeds x 100 s of one road class, CPU seconds.
TARGET_PREVIEW_S = 60.0


def _road_bench_config(config: Config | None, control_period_s: float) -> Config:
    """A copy of ``config`` (default: the defaults) at the control period ``control_period_s``."""
    from mrd import _core

    cfg = default_config() if config is None else {k: dict(v) for k, v in config.items()}
    cfg["sim"].update(control_period_s=control_period_s, substeps=_core.substeps_for_period(control_period_s))
    return cfg


def _road_bench_header(
    name: str, road_class: str, seeds: tuple[int, ...], duration_s: float, cfg: Config
) -> dict[str, Any]:
    """The JSON fields every benchmark of a law on ``seeds`` x ``duration_s`` of ``road_class``
    starts with."""
    return {
        "benchmark": name,
        "date": date.today().isoformat(),
        "machine": platform.processor() or platform.machine(),
        "road_class": road_class,
        "seeds": list(seeds),
        "duration_s_per_seed": duration_s,
        "warmup_s": cfg["sim"]["warmup_s"],
        "control_period_s": cfg["sim"]["control_period_s"],
    }


def _relative_to(runs: list[dict[str, float]], passive: list[dict[str, float]]) -> dict[str, float]:
    """Each RMS metric of ``runs`` against ``passive`` on the same roads, as a mean of ratios."""
    return {m: sum(r[m] / p[m] for r, p in zip(runs, passive, strict=True)) / len(runs) for m in RMS_METRICS}


def bench_preview(
    road_class: str = "C",
    seeds: tuple[int, ...] = (1, 2, 3, 4, 5),
    duration_s: float = 100.0,
    weights: str = "comfort",
    control_period_s: float = 0.005,
    config: Config | None = None,
) -> dict[str, Any]:
    """CPU seconds (one thread) of the ``preview-optimal`` bound on ``seeds`` x ``duration_s``
    of ``road_class`` at the agents' control period, and of ``simulate`` (on-off Skyhook, the
    MR damper) on the same roads in the same run, with the bound's metrics against passive; and
    the wall time of the same runs one after another and spread over the cores as ``mrd
    evaluate`` runs them (:func:`mrd.evaluate.map_on_cores`), with whether they agree."""
    from mrd import _core
    from mrd.evaluate import map_on_cores, worker_threads
    from mrd.simulate import preview_bound

    cfg = _road_bench_config(config, control_period_s)
    kw: dict[str, Any] = {"road_class": road_class, "duration_s": duration_s, "config": cfg}
    t0, w0 = time.process_time(), time.perf_counter()
    bound = [preview_bound(weights, seed=s, **kw).metrics for s in seeds]
    t_bound, wall_serial = time.process_time() - t0, time.perf_counter() - w0
    # The same runs as `mrd evaluate` makes them: one thread per core, in the seeds' order.
    w0 = time.perf_counter()
    spread = map_on_cores(lambda s: preview_bound(weights, seed=s, **kw).metrics, list(seeds), "bound", False)
    wall_cores = time.perf_counter() - w0
    t0 = time.process_time()
    for s in seeds:
        simulate("skyhook-onoff", seed=s, **kw)
    t_sim = time.process_time() - t0
    passive = [simulate("passive", seed=s, **kw).metrics for s in seeds]
    search = _core.preview_bound(cfg, weights, 1.0, 1)["search"]
    return {
        **_road_bench_header("preview", road_class, seeds, duration_s, cfg),
        "substeps": cfg["sim"]["substeps"],
        "weights": weights,
        "horizon_s": cfg["control"]["preview_horizon_s"],
        "replan_s": cfg["control"]["preview_replan_s"],
        "sweeps": cfg["control"]["preview_sweeps"],
        "block_periods": search["block_periods"],
        "bound_cpu_s": t_bound,
        "simulate_cpu_s": t_sim,
        "bound_over_simulate": t_bound / t_sim if t_sim > 0 else float("inf"),
        "serial_wall_s": wall_serial,
        "on_cores_wall_s": wall_cores,
        "threads": worker_threads(len(seeds)),
        "on_cores_speedup": wall_serial / wall_cores if wall_cores > 0 else float("inf"),
        "on_cores_same_metrics": [m for _, m in spread] == bound,
        "bound_relative_to_passive": _relative_to(bound, passive),
        "target_cpu_s": TARGET_PREVIEW_S,
        "meets_target": t_bound <= TARGET_PREVIEW_S,
    }


def bench_rollout(
    road_class: str = "C",
    seeds: tuple[int, ...] = (1, 2, 3),
    duration_s: float = 30.0,
    control_period_s: float = 0.005,
    config: Config | None = None,
) -> dict[str, Any]:
    """CPU seconds (one thread) of the causal ``lqr-rollout`` law on ``seeds`` x ``duration_s``
    of ``road_class`` at the agents' control period, and of its base law ``lqr-clipped`` on the
    same roads in the same run, with both laws' metrics against passive and the search's work."""
    from mrd import _core
    from mrd.simulate import rollout_law

    cfg = _road_bench_config(config, control_period_s)
    kw: dict[str, Any] = {"road_class": road_class, "duration_s": duration_s, "config": cfg}
    t0 = time.process_time()
    law = [rollout_law(seed=s, **kw).metrics for s in seeds]
    t_law = time.process_time() - t0
    t0 = time.process_time()
    base = [simulate(str(cfg["control"]["rollout_base_law"]), seed=s, **kw).metrics for s in seeds]
    t_base = time.process_time() - t0
    passive = [simulate("passive", seed=s, **kw).metrics for s in seeds]
    search = _core.rollout_law(cfg, 1.0, seeds[0])["search"]
    return {
        **_road_bench_header("rollout", road_class, seeds, duration_s, cfg),
        "horizon_s": cfg["control"]["rollout_horizon_s"],
        "samples": cfg["control"]["rollout_samples"],
        "confirm_samples": cfg["control"]["rollout_confirm_samples"],
        "periods_per_decision": search["rollout_periods"] / search["decisions"],
        "rollout_cpu_s": t_law,
        "lqr_clipped_cpu_s": t_base,
        "rollout_over_lqr_clipped": t_law / t_base if t_base > 0 else float("inf"),
        "rollout_cpu_s_per_100_s": t_law * 100.0 / (len(seeds) * (duration_s + cfg["sim"]["warmup_s"])),
        "rollout_relative_to_passive": _relative_to(law, passive),
        "lqr_clipped_relative_to_passive": _relative_to(base, passive),
    }


def bench_policy(
    model: str,
    batch_sizes: tuple[int, ...] = (1, 15, 64),
    calls: int = 2000,
    roads: str = "BCD",
    seeds: tuple[int, ...] = (1, 2, 3, 4, 5),
    duration_s: float = 10.0,
) -> dict[str, Any]:
    """Wall time of a trained actor's greedy decisions (:class:`mrd.evaluate.TorchPolicy`) on
    :data:`mrd.evaluate.POLICY_THREADS` torch intra-op threads against torch's own count (the
    baseline), in the same run: per call at each of ``batch_sizes``, and for one closed-loop
    evaluation of ``roads`` x ``seeds`` x ``duration_s`` (:func:`mrd.evaluate.run_policy`, one
    batch of every road and seed). Both must decide the same actions (checked)."""
    import numpy as np
    import torch

    from mrd.evaluate import POLICY_THREADS, TorchPolicy, evaluation_config, run_policy, torch_predictor

    fast = torch_predictor(model)
    assert isinstance(fast, TorchPolicy)
    own = torch.get_num_threads()
    base = fast.on_threads(own)
    rng = np.random.default_rng(0)
    per_call = []
    for k in batch_sizes:
        obs = rng.normal(size=(k, 7)).astype(np.float32)
        times = {}
        for name, pol in (("baseline", base), ("policy", fast)):
            pol(obs)
            t0 = time.perf_counter()
            for _ in range(calls):
                pol(obs)
            times[name] = (time.perf_counter() - t0) / calls * 1e6
        per_call.append(
            {
                "batch": k,
                "baseline_us": times["baseline"],
                "policy_us": times["policy"],
                "policy_over_baseline": times["policy"] / times["baseline"],
            }
        )
    check = rng.normal(size=(4096, 7)).astype(np.float32)
    cfg = evaluation_config([model])
    walls, metrics = {}, {}
    for name, pol in (("baseline", base), ("policy", fast)):
        t0 = time.perf_counter()
        metrics[name] = run_policy(pol, list(roads), list(seeds), duration_s, cfg).metrics
        walls[name] = time.perf_counter() - t0
    return {
        "benchmark": "policy",
        "date": date.today().isoformat(),
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "model": str(model),
        "torch_threads_baseline": own,
        "torch_threads_policy": POLICY_THREADS,
        "per_call": per_call,
        "evaluation": {
            "roads": roads,
            "seeds": list(seeds),
            "duration_s": duration_s,
            "baseline_wall_s": walls["baseline"],
            "policy_wall_s": walls["policy"],
            "policy_over_baseline": walls["policy"] / walls["baseline"],
        },
        "same_actions": bool(np.array_equal(fast(check), base(check))),
        "same_metrics": metrics["baseline"] == metrics["policy"],
    }
