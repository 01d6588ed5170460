"""`mrd sweep`: trials on a local Ray equal plain `mrd train` + evaluate runs to the bit, an
interrupted sweep resumes without rerunning finished trials, bad input is refused before any
trial starts, and a failing trial does not stop the others."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("ray")
pytest.importorskip("stable_baselines3")

from conftest import ROOT, mrd_foreground
from mrd import ConfigError
from mrd.sweep import SweepSpec, mean_ci95, parse_seeds, parse_set, run_sweep

#: A tiny training run: 4 envs, 1 s episodes, one epoch over 512-step rollouts.
TINY_BASE = {
    "train": {"recipe": "ppo", "num_envs": 4, "n_steps": 128, "batch_size": 128, "n_epochs": 1},
    "env": {"episode_duration_s": 1.0, "warmup_s": 0.05},
}
TINY_SWEEP = {"eval_roads": "C", "eval_seeds": [201], "eval_duration_s": 2.0}


def _tiny_toml(path, seeds: str, timesteps: int, grid: str = "") -> None:
    path.write_text(
        f'[sweep]\nagent = "A"\nseeds = "{seeds}"\ntimesteps = {timesteps}\neval_roads = "C"\n'
        f"eval_seeds = [201]\neval_duration_s = 2.0\nreport_every = 2048\n{grid}"
        '[train]\nrecipe = "ppo"\nnum_envs = 4\nn_steps = 128\nbatch_size = 128\nn_epochs = 1\n'
        "[env]\nepisode_duration_s = 1.0\nwarmup_s = 0.05\n"
    )


@pytest.fixture(scope="module")
def local_ray():
    import ray

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def _params(path):
    from stable_baselines3 import PPO

    model = PPO.load(path, device="cpu")
    return {k: v.numpy().copy() for k, v in model.policy.state_dict().items()}


def test_two_trials_equal_plain_train_and_evaluate_runs(tmp_path, local_ray, cli) -> None:
    spec = SweepSpec.from_dict({"seeds": [1, 2], "timesteps": 2048, **TINY_SWEEP}, TINY_BASE, "test")
    outcome = run_sweep(spec, tmp_path / "sweep", progress=False)
    assert not outcome.interrupted
    rows = {r["seed"]: r for r in outcome.rows}
    assert sorted(rows) == [1, 2] and all(r["status"] == "done" for r in rows.values())

    from mrd.evaluate import evaluate

    run_cfg = tmp_path / "plain.toml"
    run_cfg.write_text(
        '[train]\nrecipe = "ppo"\nnum_envs = 4\nn_steps = 128\nbatch_size = 128\nn_epochs = 1\n'
        "[env]\nepisode_duration_s = 1.0\nwarmup_s = 0.05\n"
    )
    for seed in (1, 2):
        out = tmp_path / f"plain{seed}"
        cli_out = ["train", "--agent", "A", "--timesteps", "2048", "--seed", str(seed), "--config", str(run_cfg)]
        cli(*cli_out, "--out", str(out), "--quiet")
        trial_model = tmp_path / "sweep" / "tune" / f"point000_seed{seed}" / "run" / "model.zip"
        plain, swept = _params(out / "model.zip"), _params(trial_model)
        assert plain.keys() == swept.keys()
        for k in plain:
            assert np.array_equal(plain[k], swept[k]), (seed, k)
        table = evaluate([out / "model.zip"], roads="C", seeds=[201], duration_s=2.0, progress=False).table()
        per = table["roads"]["C"]
        agent = next(k for k in per if k.startswith("agent"))
        for metric, short in (
            ("rms_body_acc_mps2", "body_acc"),
            ("rms_suspension_deflection_m", "deflection"),
            ("rms_dynamic_tire_load_n", "tire_load"),
        ):
            assert rows[seed][f"{short}_ratio"] == per[agent][metric] / per["passive"][metric], (seed, short)

    # What a person reads: one CSV row per trial, a ranked summary, plots, a usable best config.
    out = tmp_path / "sweep"
    assert len(list(csv.DictReader((out / "results.csv").open()))) == 2
    assert len(json.loads((out / "results.json").read_text())["trials"]) == 2
    assert "2/2" in (out / "summary.md").read_text()
    for png in ("pareto.png", "seeds_boxplot.png"):
        assert (out / png).stat().st_size > 10_000, png
    from mrd.train import load_train_config

    tc, _ = load_train_config(out / "best_config.toml")
    assert (tc.agent, tc.timesteps, tc.n_steps) == ("A", 2048, 128)


def test_a_failing_trial_is_reported_and_the_others_finish(tmp_path, local_ray) -> None:
    def flaky(config, sweep):
        from ray import tune

        if config["seed"] == 2:
            raise RuntimeError("trial 2 broke on purpose")
        tune.report({"timesteps": 1, "evaluated": True, "body_acc_ratio": 0.9})

    spec = SweepSpec.from_dict({"seeds": [1, 2, 3], "timesteps": 2048, **TINY_SWEEP}, TINY_BASE, "test")
    outcome = run_sweep(spec, tmp_path / "s", progress=False, trainable=flaky)
    status = {r["seed"]: (r["status"], r["error"]) for r in outcome.rows}
    assert status[1] == ("done", "") and status[3] == ("done", "")
    assert status[2][0] == "error" and "trial 2 broke on purpose" in status[2][1]
    assert "broke on purpose" in (tmp_path / "s" / "summary.md").read_text()


def test_early_stopping_ends_the_weaker_point(tmp_path, local_ray) -> None:
    def learner(config, sweep):
        from ray import tune

        good = config["point"]["reward.constant"] == 5.0
        for k in range(1, 9):
            tune.report({"timesteps": 256 * k, "episode_return_mean": float(k if good else -k)})
        tune.report({"timesteps": 2048, "evaluated": True, "body_acc_ratio": 0.9})

    sweep = {"seeds": [1, 2], "timesteps": 2048, "early_stopping": True, "max_concurrent": 1, **TINY_SWEEP}
    spec = SweepSpec.from_dict({**sweep, "grid": {"reward.constant": [5.0, 4.0]}}, TINY_BASE, "test")
    rows = run_sweep(spec, tmp_path / "s", progress=False, trainable=learner).rows
    status = {(r["point"], r["seed"]): r["status"] for r in rows}
    assert status[(0, 1)] == status[(0, 2)] == "done"
    assert "stopped early" in (status[(1, 1)], status[(1, 2)])


def _wait_for(predicate, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.5)
    return False


def test_interrupted_sweep_resumes_without_rerunning_finished_trials(tmp_path) -> None:
    sweep_file = tmp_path / "sweep.toml"
    _tiny_toml(sweep_file, "1-3", 8192)
    out = tmp_path / "s"
    args = ("sweep", str(sweep_file), "--out", str(out), "--max-concurrent", "1", "--quiet")
    proc = subprocess.Popen(mrd_foreground(*args), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = out / "tune" / "point000_seed1" / "result.json"
    try:
        assert _wait_for(lambda: first.is_file() and '"evaluated": true' in first.read_text(), 240)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert [r["status"] for r in rows].count("done") < 3

    resumed = subprocess.run(
        [sys.executable, "-m", "mrd.cli", "sweep", "--resume", str(out), "--quiet"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert resumed.returncode == 0, resumed.stderr
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert [(r["seed"], r["status"]) for r in rows] == [("1", "done"), ("2", "done"), ("3", "done")]
    # The finished trial was not started again (its directory keeps its only start record);
    # the others, resumed from their last Tune checkpoint or started anew, end with the
    # weights of an uninterrupted run.
    starts = (out / "tune" / "point000_seed1" / "starts.txt").read_text().split()
    assert starts[1::2] == ["fresh"]
    from mrd.sweep import load_spec
    from mrd.train import train

    spec = load_spec(out)
    for seed in (2, 3):
        tc, env_cfg = spec.trial_config(spec.points()[0], seed)
        train(tmp_path / f"plain{seed}", tc, env_cfg, progress=False)
        plain = _params(tmp_path / f"plain{seed}" / "model.zip")
        swept = _params(out / "tune" / f"point000_seed{seed}" / "run" / "model.zip")
        for k in plain:
            assert np.array_equal(plain[k], swept[k]), (seed, k)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--set", "reward.deflection_scale=0.04,0.08"], "unknown key"),
        (["--set", "car.sprung_mass_kg=300,400"], "section one of"),
        (["--set", "reward.deflection_scale_m=abc"], "expected a number"),
        (["--set", "train.n_steps=128.5"], "positive integer"),
        (["--set", "reward.deflection_scale_m="], "empty list"),
        (["--set", "reward.deflection_scale_m=-1"], "deflection_scale_m"),
        (["--set", "train.seed=1,2"], "set by the sweep"),
        (["--set", "nodot=1"], "section.key"),
        (["--seeds", "5-1"], "seeds"),
        (["--seeds", "1,1"], "repeat"),
        (["--eval-roads", "CZ"], "eval_roads"),
        (["--address", "127.0.0.1:1"], "Ray cluster at --address 127.0.0.1:1"),
        (["--address", "ray://127.0.0.1:1"], "nothing answers at 127.0.0.1:1"),
        (["--address", "no port"], "HOST:PORT"),
    ],
)
def test_bad_input_is_refused_before_any_trial(tmp_path, cli, args, message) -> None:
    out = tmp_path / "s"
    proc = cli("sweep", "--out", str(out), "--timesteps", "2048", *args, check=False)
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert not (out / "tune").exists()


def test_bad_sweep_files_are_refused(tmp_path) -> None:
    with pytest.raises(ConfigError, match=r"\[sweep\] unknown key"):
        SweepSpec.from_dict({"seed": [1]}, {}, "f.toml")
    with pytest.raises(ConfigError, match="empty list"):
        SweepSpec.from_dict({"grid": {"reward.deflection_scale_m": []}}, {}, "f.toml")
    with pytest.raises(ConfigError, match="unknown section"):
        SweepSpec.from_dict({}, {"cars": {"x": 1}}, "f.toml")
    with pytest.raises(ConfigError, match="loguniform"):
        SweepSpec.from_dict(
            {"search": "random", "random": {"train.learning_rate": {"loguniform": [0, 1e-3]}}}, {}, "f.toml"
        )
    with pytest.raises(ConfigError, match="search = 'random'"):
        SweepSpec.from_dict({"random": {"train.learning_rate": {"uniform": [1e-4, 1e-3]}}}, {}, "f.toml")


def test_existing_sweep_needs_resume_or_force(tmp_path, cli) -> None:
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "sweep.json").write_text("{}")
    proc = cli("sweep", "--out", str(tmp_path / "s"), check=False)
    assert proc.returncode == 2 and "--resume" in proc.stderr
    proc = cli("sweep", "--resume", str(tmp_path / "nothing"), check=False)
    assert proc.returncode == 2 and "cannot read the sweep's spec" in proc.stderr


def test_missing_ray_names_the_extra(tmp_path) -> None:
    code = (
        "import sys; sys.modules['ray'] = None\n"
        "from mrd.cli import main\n"
        f"sys.exit(main(['sweep', '--out', {str(tmp_path / 's')!r}]))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=False)
    assert proc.returncode == 2 and "pip install 'mrd[sweep]'" in proc.stderr


def test_points_seeds_and_statistics() -> None:
    assert parse_seeds("1-3,7") == [1, 2, 3, 7]
    assert parse_set(["train.hidden_sizes=[[64,64],[32]]", "reward.constant=5,6"]) == {
        "train.hidden_sizes": [[64, 64], [32]],
        "reward.constant": [5, 6],
    }
    grid = SweepSpec.from_dict({"grid": {"reward.constant": [5, 6], "train.n_epochs": [1, 2, 3]}}, {}, "test").points()
    assert len(grid) == 6 and [p["point"] for p in grid] == list(range(6))
    rand = {"train.learning_rate": {"loguniform": [1e-4, 1e-3]}, "train.n_epochs": {"randint": [1, 3]}}
    spec = SweepSpec.from_dict({"search": "random", "num_samples": 5, "random": rand}, {}, "test")
    pts = spec.points()
    assert pts == spec.points()  # the draws are seeded
    assert all(1e-4 <= p["train.learning_rate"] <= 1e-3 and p["train.n_epochs"] in (1, 2, 3) for p in pts)
    m, h = mean_ci95([1.0, 2.0, 3.0])
    assert m == 2.0 and h == pytest.approx(4.303 * 1.0 / np.sqrt(3))


def test_the_sweep_files_behind_docs_results_are_valid() -> None:
    from mrd.sweep import read_sweep_file

    files = sorted((ROOT / "docs" / "sweeps").glob("*.toml"))
    assert files
    for f in files:
        sweep, base = read_sweep_file(f)
        spec = SweepSpec.from_dict(sweep, base, str(f))
        assert spec.points() and len(spec.seeds) >= 2


def test_a_sweep_without_timesteps_takes_each_trials_recipes() -> None:
    def steps(sweep: dict, base: dict) -> list[int]:
        spec = SweepSpec.from_dict(sweep, base, "f.toml")
        return [spec.trial_config(p, spec.seeds[0])[0].timesteps for p in spec.points()]

    assert steps({}, {}) == [4096]
    assert steps({}, {"train": {"recipe": "ppo"}}) == [200_000]
    assert steps({}, {"train": {"recipe": "ppo", "timesteps": 1000}}) == [1000]
    assert steps({"timesteps": 2048}, {"train": {"recipe": "ppo"}}) == [2048]
    # A grid over the recipe gives each point its recipe's budget; early stopping's horizon is
    # the longest.
    grid = {"grid": {"train.recipe": ["imitation", "ppo"]}}
    assert steps(grid, {}) == [4096, 200_000]
    assert SweepSpec.from_dict(grid, {}, "f.toml").trial_steps() == 200_000
    spec = SweepSpec.from_dict(grid, {}, "f.toml")
    assert [spec.trial_data(p, 1)["train"]["checkpoint_every"] for p in spec.points()] == [409, 20_000]
    with pytest.raises(ConfigError, match=r"f\.toml: point .*\[train\] recipe: expected one of 'imitation', 'ppo'"):
        SweepSpec.from_dict({}, {"train": {"recipe": "dagger"}}, "f.toml")
