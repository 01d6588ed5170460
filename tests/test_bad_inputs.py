"""Issue 12 ("Reliability"): one regression test per defect found, in the issue's order.

Commands run in-process through :func:`mrd.cli.main` where that is enough, and as
subprocesses where the test needs a signal, a resource limit or the process's peak memory.
"""

from __future__ import annotations

import errno
import hashlib
import os
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import LOG_HEADER, MODEL, ROOT, RUNNER, make_weights, mrd_foreground, runner
from mrd.cli import main

TINY_TRAIN = textwrap.dedent(
    """\
    [train]
    recipe = "ppo"
    n_steps = 64
    batch_size = 64
    n_epochs = 1
    [env]
    episode_duration_s = 0.3
    warmup_s = 0.05
    """
)


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def mrd(capsys):
    """``mrd ARGS`` in-process: (exit code, stdout, stderr)."""

    def run(*args: str) -> tuple[int, str, str]:
        try:
            code = main([str(a) for a in args])
        except SystemExit as e:  # argparse
            code = int(e.code or 0)
        out, err = capsys.readouterr()
        assert "Traceback" not in err, err
        return code, out, err

    return run


@pytest.fixture
def weights(tmp_path) -> Path:
    return make_weights(tmp_path / "w.bin")


def write_log(path: Path, rows: int = 3) -> Path:
    path.write_text(LOG_HEADER + "".join(f"{k * 0.005},0.1,0.01,-0.2,0.001,3\n" for k in range(rows)))
    return path


def python(code: str, **kwargs) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=False, timeout=120, **kwargs
    )


# -- data loss ------------------------------------------------------------------------------------


def test_1_runner_never_writes_over_its_inputs(tmp_path, weights) -> None:
    log = write_log(tmp_path / "run.csv")
    before = (digest(weights), digest(log))
    for args in (
        ("--weights", weights, "--log", log, "--out", log),
        ("--weights", weights, "--log", log, "--out", weights),
        ("--weights", weights, "--simulate", "--duration", "1", "--log-out", weights),
    ):
        p = runner(*map(str, args))
        assert p.returncode == 2 and "same file as" in p.stderr, (args, p.stderr)
        assert (digest(weights), digest(log)) == before, args


def test_2_identify_and_evaluate_never_write_over_their_inputs(tmp_path, mrd) -> None:
    rig = tmp_path / "rig.csv"
    shutil.copy(ROOT / "python" / "mrd" / "data" / "mr_damper_rig.csv", rig)
    before = digest(rig)
    code, _, err = mrd("identify", "--data", rig, "--out", rig, "--budget", "90", "--quiet")
    assert code == 2 and "same file as --data" in err
    assert digest(rig) == before
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(MODEL, run / "model.zip")
    shutil.copy(MODEL.parent / "config.toml", run / "config.toml")
    before = digest(run / "model.zip")
    for target in (run / "model.zip", run / "config.toml"):
        code, _, err = mrd("evaluate", "--model", run, "--log-out", target, "--no-tune", "--quiet")
        assert code == 2 and "same file as" in err, err
    assert digest(run / "model.zip") == before


def test_3_outputs_that_are_devices_or_symlinks_are_refused(tmp_path, mrd, weights) -> None:
    target = tmp_path / "keep.csv"
    target.write_text("keep\n")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    for out in (link, Path("/dev/null")):
        code, _, err = mrd("road", "--duration", "1", "--out", out)
        assert code == 2 and "not a regular file" in err, err
        p = runner("--weights", str(weights), "--log", str(write_log(tmp_path / "r.csv")), "--out", str(out))
        assert p.returncode == 2, p.stderr
    assert link.is_symlink() and target.read_text() == "keep\n"
    # `-` is stdout where a command supports it (mrd road).
    code, out, _ = mrd("road", "--duration", "0.01", "--out", "-")
    assert code == 0 and out.startswith("t_s,z_m\n") and len(out.splitlines()) == 12


def _train(mrd, out: Path, *extra: str) -> tuple[int, str, str]:
    cfg = out.parent / "tiny.toml"
    cfg.write_text(TINY_TRAIN)
    return mrd("train", "--out", out, "--config", cfg, "--timesteps", "256", "--num-envs", "2", "--quiet", *extra)


def test_4_train_refuses_a_directory_holding_a_run(tmp_path, mrd) -> None:
    out = tmp_path / "run"
    assert _train(mrd, out)[0] == 0
    files = {p.name: digest(p) for p in out.iterdir() if p.is_file()}
    code, _, err = _train(mrd, out, "--agent", "B")
    assert code == 2 and "already holds a run" in err and "--force" in err
    assert {p.name: digest(p) for p in out.iterdir() if p.is_file()} == files
    # --force replaces the whole run: no agent-A file is left beside the agent-B config.
    (out / "model.zip").rename(out / "kept-aside.zip")
    code, _, err = _train(mrd, out, "--agent", "B", "--force", "--timesteps", "0")
    assert code == 2  # --timesteps 0 is refused before anything is deleted
    assert (out / "config.toml").is_file()
    from mrd.train import FINISHED_RUN_FILES, load_train_config, train

    tc, env_cfg = load_train_config(out.parent / "tiny.toml", agent="B", timesteps=128, num_envs=2)
    seen = []
    train(out, tc, env_cfg, progress=False, force=True, on_checkpoint=lambda step, _rows: seen.append(step))
    assert seen[0] == 0  # the old checkpoint was deleted, the new run starts at step 0
    assert load_train_config(out / "config.toml")[0].agent == "B"
    assert all((out / n).is_file() for n in FINISHED_RUN_FILES)


def _params(path: Path) -> tuple[int, dict[str, np.ndarray]]:
    from stable_baselines3 import PPO

    model = PPO.load(path, device="cpu")
    return model.num_timesteps, {k: v.numpy().copy() for k, v in model.policy.state_dict().items()}


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory) -> tuple[Path, Path]:
    """An uninterrupted tiny run: (its config file, its directory)."""
    from mrd.train import load_train_config, train

    base = tmp_path_factory.mktemp("reference")
    cfg = base / "tiny.toml"
    cfg.write_text(TINY_TRAIN)
    tc, env_cfg = load_train_config(cfg, timesteps=64 * 4 * 40, num_envs=4, seed=3)
    train(base / "whole", tc, env_cfg, progress=False)
    return cfg, base / "whole"


def _interrupt_and_resume(tmp_path: Path, reference_run: tuple[Path, Path], signum: int) -> None:
    """Start the reference run as `mrd train`, send ``signum`` at a random point after its first
    checkpoint, check that the checkpoint is the last completed update, resume it in-process
    and compare bit for bit with the uninterrupted run."""
    from mrd.train import load_train_config, train

    cfg, whole = reference_run
    out = tmp_path / "split"
    seed = int.from_bytes(os.urandom(4), "little")
    # The run writes a checkpoint after every one of its 40 updates: the signal goes after a
    # random one of the first 20 writes (plus a random fraction of an update), so it lands
    # mid-run however fast or loaded the machine is.
    rng = random.Random(seed)
    writes, delay = rng.randint(1, 20), rng.uniform(0.0, 0.02)
    args = ["train", "--config", str(cfg), "--out", str(out), "--timesteps", str(64 * 4 * 40)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "mrd.cli", *args, "--num-envs", "4", "--seed", "3", "--quiet"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        seen, last = 0, None
        while seen < writes and proc.poll() is None and time.monotonic() < deadline:
            try:
                stamp = (out / "checkpoint.zip").stat().st_mtime_ns
            except FileNotFoundError:
                stamp = None
            if stamp is not None and stamp != last:
                seen, last = seen + 1, stamp
            time.sleep(0.002)
        time.sleep(delay)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    why = f"signal {signum} after checkpoint write {writes} + {delay:.3f} s (seed {seed}): {err}"
    assert "Traceback" not in err, why
    # The run takes several seconds after its first checkpoint: the signal interrupts it.
    assert proc.returncode == 128 + signum, why
    step = int(err.split("(step ")[1].split(")")[0])
    assert _params(out / "checkpoint.zip")[0] == step, why
    assert step % (64 * 4) == 0 and step < 64 * 4 * 40, why
    tc, env_cfg = load_train_config(out / "config.toml")
    train(out, tc, env_cfg, resume=True, progress=False)
    n_whole, a = _params(whole / "model.zip")
    n_split, b = _params(out / "model.zip")
    assert n_whole == n_split
    for k in a:
        assert np.array_equal(a[k], b[k]), (k, why)
    assert (whole / "episodes.csv").read_text() == (out / "episodes.csv").read_text(), why


def test_5_sigint_saves_the_last_update_and_resumes_bit_identically(tmp_path, reference_run) -> None:
    _interrupt_and_resume(tmp_path, reference_run, signal.SIGINT)


def test_5_sigterm_saves_the_last_update_and_resumes_bit_identically(tmp_path, reference_run) -> None:
    _interrupt_and_resume(tmp_path, reference_run, signal.SIGTERM)


def test_5_default_checkpoint_every_loses_at_most_one_update(tmp_path) -> None:
    from mrd.train import TrainConfig, load_train_config, train

    assert TrainConfig().checkpoint_every == 1
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY_TRAIN)
    tc, env_cfg = load_train_config(cfg, timesteps=128 * 4, num_envs=2)
    seen: list[int] = []
    train(tmp_path / "run", tc, env_cfg, progress=False, on_checkpoint=lambda step, _rows: seen.append(step))
    assert seen == [0, 128, 256, 384, 512]  # every update, and the final save


# -- unbounded memory or time ---------------------------------------------------------------------


def test_6_runner_reads_no_more_than_the_largest_weights_file(tmp_path) -> None:
    log = write_log(tmp_path / "run.csv")
    t0 = time.monotonic()
    p = runner("--weights", "/dev/zero", "--log", str(log), timeout=30)
    assert p.returncode == 3 and "413712 bytes" in p.stderr, p.stderr
    assert time.monotonic() - t0 < 10


PEAK_RSS = """
import resource, subprocess, sys
p = subprocess.run(sys.argv[1:], capture_output=True, text=True)
print(p.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
sys.stderr.write(p.stderr)
"""


def peak_rss_kib(*cmd: str) -> tuple[int, int, str]:
    """Exit code and peak RSS (KiB) of ``cmd``, measured with getrusage in a parent of its own."""
    p = subprocess.run(
        [sys.executable, "-c", PEAK_RSS, *cmd], capture_output=True, text=True, check=False, timeout=300, cwd=ROOT
    )
    code, rss = p.stdout.split()
    return int(code), int(rss), p.stderr


def test_7_runner_streams_a_50_mb_log_in_constant_memory(tmp_path, weights) -> None:
    log = tmp_path / "big.csv"
    row = "0.005,0.123456789012345678,0.0123456789012345678,-0.234567890123456789,0.00123456789012345678,3\n"
    rows = 52_000_000 // len(row) + 1
    with log.open("w") as f:
        f.write(LOG_HEADER)
        for _ in range(rows // 10_000):
            f.write(row * 10_000)
    assert log.stat().st_size >= 50_000_000
    code, rss, err = peak_rss_kib(str(RUNNER), "--weights", str(weights), "--log", str(log), "--json")
    assert code == 0, err
    assert rss < 32 * 1024, f"peak RSS {rss} KiB for a {log.stat().st_size / 1e6:.0f} MB log"


def test_8_road_is_generated_and_written_in_chunks(tmp_path, mrd) -> None:
    from mrd.road import road_chunks, road_profile

    t, z = road_profile("D", 20.0, 3.0, 7, 1e-3)
    parts = list(road_chunks("D", 20.0, 3.0, 7, 1e-3, chunk=1000))
    assert max(len(c[1]) for c in parts) == 1000
    assert np.array_equal(np.concatenate([c[0] for c in parts]), t)
    assert np.array_equal(np.concatenate([c[1] for c in parts]), z)
    # Memory does not grow with the duration: 1e6 samples peak within 25 MB of 1e3 samples.
    small = peak_rss_kib(sys.executable, "-m", "mrd.cli", "road", "--duration", "0.1", "--sample-period", "1e-4",
                         "--out", str(tmp_path / "small.csv"))  # fmt: skip
    large = peak_rss_kib(sys.executable, "-m", "mrd.cli", "road", "--duration", "100", "--sample-period", "1e-4",
                         "--out", str(tmp_path / "large.csv"))  # fmt: skip
    assert small[0] == large[0] == 0, large[2]
    assert large[1] - small[1] < 25 * 1024, (small[1], large[1])
    # Beyond the generator's 1e9 samples: refused at once, nothing allocated.
    t0 = time.monotonic()
    code, _, err = mrd("road", "--duration", "900000", "--sample-period", "1e-4", "--out", tmp_path / "x.csv")
    assert code == 2 and "1e9 samples" in err and time.monotonic() - t0 < 5
    assert not (tmp_path / "x.csv").exists()


def test_9_train_caps_the_batch_of_envs(tmp_path, mrd) -> None:
    t0 = time.monotonic()
    code, _, err = mrd("train", "--num-envs", "1048576", "--timesteps", "100", "--out", tmp_path / "run")
    assert code == 2 and "num_envs: at most 1024" in err
    assert time.monotonic() - t0 < 5 and not (tmp_path / "run").exists()
    from mrd import ConfigError
    from mrd.train import TrainConfig

    with pytest.raises(ConfigError, match="num_envs x n_steps"):
        TrainConfig(num_envs=1024, n_steps=4096).validate()


# -- wrong results or confusing failures ----------------------------------------------------------


def test_10_road_times_have_full_precision(tmp_path, mrd) -> None:
    road = tmp_path / "fine.csv"
    assert mrd("road", "--duration", "0.01", "--sample-period", "1e-7", "--out", road)[0] == 0
    t = np.loadtxt(road, delimiter=",", skiprows=1, usecols=0)
    assert np.all(np.diff(t) > 0) and t[1] == 1e-7
    cfg = tmp_path / "nowarmup.toml"
    cfg.write_text("[sim]\nwarmup_s = 0.0\n")
    code, _, err = mrd("simulate", "--road-csv", road, "--config", cfg, "--duration", "0.005", "--json")
    assert code == 0, err


def test_11_current_levels_are_validated_when_the_config_is_loaded(tmp_path, mrd) -> None:
    from mrd import ConfigError
    from mrd.config import load_config
    from mrd.train import load_train_config

    cfg = tmp_path / "levels.toml"
    cfg.write_text("[env]\ncurrent_levels_a = [3.0, 1.0, 1.0]\n")
    for load in (load_config, load_train_config):
        with pytest.raises(ConfigError, match="current_levels_a: must be strictly increasing"):
            load(cfg)
    code, _, err = mrd("train", "--config", cfg, "--out", tmp_path / "run")
    assert code == 2 and "strictly increasing" in err and not (tmp_path / "run").exists()


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty", "directory"])
def test_12_a_damaged_checkpoint_is_refused_cleanly(tmp_path, mrd, damage) -> None:
    from mrd.train import TrainConfig, run_toml

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.toml").write_text(run_toml(TrainConfig(num_envs=2), load_config_defaults()))
    ckpt = run / "checkpoint.zip"
    if damage == "truncated":
        ckpt.write_bytes(MODEL.read_bytes()[:5000])
    elif damage == "garbage":
        ckpt.write_bytes(os.urandom(4096))
    elif damage == "empty":
        ckpt.write_bytes(b"")
    else:
        ckpt.mkdir()
    code, _, err = mrd("train", "--resume", run, "--quiet")
    assert code == 2 and "checkpoint" in err, err


def load_config_defaults():
    from mrd.train import load_train_config

    return load_train_config(None, num_envs=2)[1]


# -- minor ----------------------------------------------------------------------------------------


def test_minor_a_runs_config_is_accepted_by_the_physics_commands(tmp_path, mrd) -> None:
    from mrd.train import TrainConfig, run_toml

    cfg = tmp_path / "config.toml"
    cfg.write_text(run_toml(TrainConfig(), load_config_defaults()))
    for args in (
        ("simulate", "--duration", "0.5"),
        ("config",),
        ("damper", "--current", "0,1"),
        ("tune-skyhook", "--roads", "C", "--seeds", "1", "--duration", "0.5", "--json"),
    ):
        code, _, err = mrd(*args, "--config", cfg)
        assert code == 0, (args, err)


def test_minor_help_has_no_argparse_internals(mrd) -> None:
    code, out, _ = mrd("--help")
    assert code == 0
    assert "+-20 % randomisation" in out.replace("\n", " ").replace("  ", " ")
    assert "'prog'" not in out and "{'" not in out


def test_minor_a_refused_train_leaves_no_directory(tmp_path, mrd) -> None:
    from mrd import ConfigError
    from mrd.train import TrainConfig, train

    for args in (("--timesteps", "0"), ("--seed", str(2**40)), ("--num-envs", "5000")):
        code, _, _ = mrd("train", "--out", tmp_path / "a", *args)
        assert code == 2 and not (tmp_path / "a").exists(), args
    with pytest.raises(ConfigError, match="no checkpoint"):
        train(tmp_path / "b", TrainConfig(), load_config_defaults(), resume=True, progress=False)
    assert not (tmp_path / "b").exists()


def test_minor_utf8_byte_order_marks_are_accepted(tmp_path, mrd) -> None:
    from mrd.config import load_config
    from mrd.identify import read_rig_csv
    from mrd.road import read_road_csv

    bom = b"\xef\xbb\xbf"
    toml = tmp_path / "c.toml"
    toml.write_bytes(bom + b"[car]\nsprung_mass_kg = 300.0\n")
    assert load_config(toml)["car"]["sprung_mass_kg"] == 300.0
    road = tmp_path / "r.csv"
    road.write_bytes(bom + b"t_s,z_m\n0,0\n0.001,0.001\n")
    assert read_road_csv(road)[0].size == 2
    rig = tmp_path / "rig.csv"
    rig.write_bytes(bom + (ROOT / "python" / "mrd" / "data" / "mr_damper_rig.csv").read_bytes())
    assert len(read_rig_csv(rig)) == len(read_rig_csv(ROOT / "python" / "mrd" / "data" / "mr_damper_rig.csv"))
    assert mrd("config", "--config", toml)[0] == 0


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_minor_an_interrupted_road_leaves_no_traceback_and_no_temp_file(tmp_path, signum) -> None:
    proc = subprocess.Popen(
        mrd_foreground("road", "--duration", "100000", "--out", str(tmp_path / "road.csv")),
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not any(tmp_path.iterdir()) and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.3)
        proc.send_signal(signum)
        try:
            _, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            # Say what the child printed (a lost signal shows up as "Exception ignored ...").
            proc.kill()
            out, err = proc.communicate()
            pytest.fail(f"mrd road still running 30 s after {signum.name}; stdout {out!r}; stderr {err!r}")
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signum, err
    assert "Traceback" not in err and ("interrupted" in err or "terminated" in err)
    assert list(tmp_path.iterdir()) == []


def test_sigterm_outside_a_write_still_stops_a_long_computation_at_once(tmp_path) -> None:
    # SIGTERM is turned into a clean-up only while a temporary output exists: a long Rust
    # computation (which runs no Python signal handler) must stay killable.
    args = ["--budget", "100000000", "--population", "100000", "--quiet", "--out", str(tmp_path / "d.toml")]
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mrd.cli",
            "identify",
            "--data",
            str(ROOT / "python" / "mrd" / "data" / "mr_damper_rig.csv"),
            *args,
        ],
        cwd=ROOT,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(3)
        proc.terminate()
        t0 = time.monotonic()
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGTERM and time.monotonic() - t0 < 5
    assert list(tmp_path.iterdir()) == []


def test_minor_a_trailing_slash_is_refused(tmp_path, mrd) -> None:
    code, _, err = mrd("road", "--duration", "1", "--out", f"{tmp_path}/newdir/")
    assert code == 2 and "names a directory" in err
    assert not (tmp_path / "newdir").exists()


def test_minor_identify_checks_its_arguments_before_reading(tmp_path, mrd) -> None:
    big = tmp_path / "big.csv"
    big.write_bytes(b"")  # never read: the budget is refused first
    os.truncate(big, 10**9)
    t0 = time.monotonic()
    code, _, err = mrd("identify", "--data", big, "--budget", "10", "--population", "30")
    assert code == 2 and "budget" in err and time.monotonic() - t0 < 2


def test_minor_disk_full_names_the_path(tmp_path) -> None:
    out = tmp_path / "road.csv"
    limit = "import resource; resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))"
    args = ["road", "--duration", "60", "--out", str(out)]
    p = python(f"{limit}\nimport sys\nfrom mrd.cli import main\nsys.exit(main({args!r}))")
    assert p.returncode == 2 and str(out) in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert list(tmp_path.iterdir()) == []

    # The runner too (SIGXFSZ ignored, as Python does, so the write fails with EFBIG).
    def small_files() -> None:
        import resource

        resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)

    weights = make_weights(tmp_path.parent / f"{tmp_path.name}-w.bin")
    log = write_log(tmp_path.parent / f"{tmp_path.name}-log.csv", rows=20_000)
    actions = tmp_path / "actions.csv"
    p = subprocess.run(
        [str(RUNNER), "--weights", str(weights), "--log", str(log), "--out", str(actions)],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
        preexec_fn=small_files,
    )
    assert p.returncode == 4 and f"{actions}: write failed" in p.stderr, p.stderr
    assert list(tmp_path.iterdir()) == []
    # ENOSPC itself carries no file name; the writer adds it.
    from mrd.io import atomic_write_text

    def full(_fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    real = os.fsync
    os.fsync = full
    try:
        with pytest.raises(OSError) as e:
            atomic_write_text(out, "x")
    finally:
        os.fsync = real
    assert e.value.filename == str(out) and e.value.errno == errno.ENOSPC


def test_minor_tiny_numbers_are_echoed_short(tmp_path, mrd) -> None:
    cfg = tmp_path / "p.toml"
    cfg.write_text("[sim]\ncontrol_period_s = 1e-300\n")
    code, _, err = mrd("simulate", "--config", cfg)
    assert code == 2 and "1e-300" in err and len(err) < 300, err
    cfg.write_text("[train]\ncontrol_period_s = 1e-300\n")
    code, _, err = mrd("train", "--config", cfg, "--out", tmp_path / "run")
    assert code == 2 and "1e-300" in err and len(err) < 400, err


def test_reader_bounds_are_in_the_help(mrd) -> None:
    for cmd, needle in (
        ("simulate", "MiB"),
        ("identify", "MiB"),
        ("train", "1024"),
        ("road", "chunks"),
        ("evaluate", "MiB"),
        ("export", "MiB"),
    ):
        code, out, _ = mrd(cmd, "--help")
        assert code == 0 and needle in out, cmd
    p = runner("--help")
    assert "413 712 bytes" in p.stdout and "constant memory" in p.stdout
