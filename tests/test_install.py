"""The core install (``pip install mrd``, no torch, no SB3, no TensorBoard, no onnx, no Ray):
simulate, identify, evaluate an exported ONNX policy and replay it with the built-in runner
work from the installed wheel in an empty directory; a command that needs an extra names it."""

from __future__ import annotations

import json
import os
import subprocess

from conftest import MODEL, make_venv

EXTRAS_MODULES = ("torch", "stable_baselines3", "tensorboard", "onnx", "ray")


def test_core_install_without_torch(tmp_path, wheel) -> None:
    from mrd.export import export_all

    exported = tmp_path / "export"
    export_all(MODEL, exported, precisions=("f32",))
    bindir = make_venv(tmp_path / "venv", wheel, hidden=EXTRAS_MODULES)
    work = tmp_path / "empty"
    work.mkdir()
    env = {**os.environ, "PATH": f"{bindir}:/usr/bin:/bin"}
    env.pop("PYTHONPATH", None)

    def mrd(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [str(bindir / "mrd"), *args], capture_output=True, text=True, cwd=work, env=env, check=False, timeout=300
        )

    hidden = subprocess.run(
        [str(bindir / "python"), "-c", "import torch"], capture_output=True, text=True, env=env, check=False
    )
    assert hidden.returncode != 0, "torch must not be importable in the core venv"

    sim = mrd("simulate", "--controller", "skyhook", "--road", "C", "--duration", "2", "--json")
    assert sim.returncode == 0, sim.stderr
    assert json.loads(sim.stdout)["metrics"]["rms_body_acc_mps2"] > 0

    rig = subprocess.run(
        [str(bindir / "python"), "-c", "import mrd.rigdata as r\nwith r.shipped_rig_csv() as p: print(p)"],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    ).stdout.strip()
    ident = mrd("identify", "--data", rig, "--budget", "120", "--population", "10", "--json")
    assert ident.returncode == 0, ident.stderr
    assert 0 < json.loads(ident.stdout)["evaluations"] <= 120

    # No --config: the export's copy of the run's config.toml gives the stored agent's 7-level
    # table (the default has 16).
    assert (exported / "config.toml").is_file()
    ev = mrd(
        "evaluate",
        "--model",
        str(exported / "actor.onnx"),
        "--roads",
        "C",
        "--seeds",
        "1",
        "--duration",
        "2",
        "--no-tune",
        "--bound",
        "none",
        "--log-out",
        "log.csv",
        "--json",
        "--quiet",
    )
    assert ev.returncode == 0, ev.stderr
    assert json.loads(ev.stdout)["roads"]["C"]["agent_a"]["rms_body_acc_mps2"] > 0

    replay = mrd("runner", "--", "--weights", str(exported / "weights.bin"), "--log", "log.csv", "--json")
    assert replay.returncode == 0, replay.stderr
    summary = json.loads(replay.stdout)
    # The runner's f32 decisions are those onnxruntime made in the evaluation.
    assert summary["rows"] > 0 and summary["agreement_fraction"] == 1.0

    for command in (["train", "--out", "run"], ["export", "--model", "m.zip", "--out", "x"]):
        proc = mrd(*command)
        assert proc.returncode == 2 and "pip install 'mrd[train]'" in proc.stderr, proc.stderr
    proc = mrd("sweep", "--out", "s")
    assert proc.returncode == 2 and "pip install 'mrd[sweep]'" in proc.stderr, proc.stderr
