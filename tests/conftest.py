"""Shared helpers for the Python tests."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    """Run ``python -m mrd.cli ARGS`` and capture its output."""
    proc = subprocess.run(
        [sys.executable, "-m", "mrd.cli", *args], capture_output=True, text=True, cwd=ROOT, check=False
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"mrd {' '.join(args)} failed ({proc.returncode}):\n{proc.stderr}")
    return proc


def mrd_foreground(*args: str) -> list[str]:
    """The command of ``python -m mrd.cli ARGS`` as a terminal runs it in the foreground, with
    Python's own SIGINT handler (Ctrl-C raises KeyboardInterrupt). A shell starts background
    jobs with SIGINT ignored, and Python then leaves it ignored in every child: a test that
    sends SIGINT must not depend on how the suite itself was started."""
    code = (
        "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "sys.argv = ['mrd', *sys.argv[1:]]; runpy.run_module('mrd.cli', run_name='__main__')"
    )
    return [sys.executable, "-c", code, *args]


@pytest.fixture
def cli():
    return run_cli


@pytest.fixture
def interrupt_env_step(monkeypatch):
    """``interrupt(n)``: the ``n``-th ``RustVecEnv.step_wait`` from now raises KeyboardInterrupt
    (Ctrl-C in the middle of a rollout); ``interrupt(None)`` restores the real one."""
    from mrd.sb3 import RustVecEnv

    real_step_wait = RustVecEnv.step_wait

    def interrupt(n: int | None) -> None:
        if n is None:
            monkeypatch.setattr(RustVecEnv, "step_wait", real_step_wait)
            return
        calls = {"n": 0}

        def interrupting_step_wait(self):
            calls["n"] += 1
            if calls["n"] == n:
                raise KeyboardInterrupt
            return real_step_wait(self)

        monkeypatch.setattr(RustVecEnv, "step_wait", interrupting_step_wait)

    return interrupt


RUNNER = ROOT / "target" / "release" / "policy-runner"
MODEL = ROOT / "tests" / "data" / "agent_regression" / "model.zip"


def make_weights(path: Path, seed: int = 0) -> Path:
    """A small valid weights file (4 -> 8 -> 7, f32, random weights) for the runner."""
    import numpy as np
    from mrd import _core
    from mrd.export import DEFAULT_OBS_LIMIT, DenseLayer, encode_weights, layer_types

    rng = np.random.default_rng(seed)
    layers = [
        DenseLayer(rng.normal(size=(8, 4)).astype(np.float32), rng.normal(size=8).astype(np.float32), True),
        DenseLayer(rng.normal(size=(7, 8)).astype(np.float32), rng.normal(size=7).astype(np.float32), False),
    ]
    levels = [0.5 * k for k in range(7)]
    data = encode_weights(
        layers, layer_types(2, "f32"), _core.observation_scale()[:4], DEFAULT_OBS_LIMIT[:4], levels, 0, 0.005
    )
    path.write_bytes(data)
    return path


def runner(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    """Run the policy-runner binary (built by `make runner`)."""
    if not RUNNER.is_file():
        pytest.fail(f"{RUNNER} is not built: run `make runner` (make test does)")
    return subprocess.run([str(RUNNER), *args], capture_output=True, text=True, check=False, timeout=timeout)


LOG_HEADER = "time_s,body_acc_mps2,body_vel_mps,wheel_vel_mps,suspension_deflection_m,action\n"


def _build_wheel(out: Path) -> Path:
    """``maturin build --release`` of this checkout into ``out`` (reuses target/'s artefacts)."""
    venv = Path(sys.prefix)
    env = {**__import__("os").environ, "VIRTUAL_ENV": str(venv), "PYO3_PYTHON": sys.executable}
    proc = subprocess.run(
        [str(venv / "bin" / "maturin"), "build", "--release", "--quiet", "-i", sys.executable, "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        check=False,
    )
    if proc.returncode != 0:
        raise AssertionError(f"maturin build failed ({proc.returncode}):\n{proc.stderr}")
    (wheel,) = out.glob("mrd-*.whl")
    return wheel


def make_venv(path: Path, wheel: Path, hidden: tuple[str, ...] = ()) -> Path:
    """A fresh venv at ``path`` with ``wheel`` installed (no dependencies from the network: the
    project's installed dependencies are reused through a .pth line, after the venv's own
    site-packages, so the wheel's ``mrd`` is the one imported). ``hidden`` top-level modules are
    made unimportable, as if not installed. Returns the venv's bin/ directory."""
    import site
    import sysconfig

    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(path)], check=True)
    bindir = path / "bin"
    purelib = Path(
        subprocess.run(
            [str(bindir / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    )
    deps = Path(sysconfig.get_paths()["purelib"])
    assert deps in map(Path, site.getsitepackages()), deps
    (purelib / "zz_project_deps.pth").write_text(f"{deps}\n")
    if hidden:
        (purelib / "zz_hide_extras.pth").write_text(
            "import sys; sys.modules.update({name: None for name in " + repr(list(hidden)) + "})\n"
        )
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--python", str(bindir / "python")]
    subprocess.run([*pip, "install", "--quiet", "--no-deps", "--no-index", str(wheel)], check=True)
    return bindir


@pytest.fixture(scope="session")
def wheel(tmp_path_factory) -> Path:
    """The wheel of this checkout (built once per session)."""
    return _build_wheel(tmp_path_factory.mktemp("wheel"))
