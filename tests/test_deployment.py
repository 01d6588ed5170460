"""Cross-language regression of the deployed controller: torch (the trained actor) against
onnxruntime (``actor.onnx``) against ``policy-runner`` (``weights.bin``, ``weights-int8.bin``)
on closed-loop logs, and the runner's own closed loop against ``mrd evaluate``'s."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("onnxruntime")

from mrd import _core, default_config
from mrd.evaluate import evaluate, run_physics, run_policy, torch_predictor
from mrd.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "tests" / "data" / "agent_regression" / "model.zip"
#: The stored agent's training physics (its 1 ms period and 7-level table, not the defaults).
MODEL_CONFIG = run_physics(MODEL)
RUNNER = ROOT / "target" / "release" / "policy-runner"
TIE = 1e-6


def _runner(*args: str) -> dict:
    if not RUNNER.is_file():
        pytest.fail(f"{RUNNER} is not built: run `make runner` (make test does)")
    proc = subprocess.run([str(RUNNER), *args, "--json"], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    from mrd.export import export_all

    out = tmp_path_factory.mktemp("export")
    export_all(MODEL, out)
    return out


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    """A closed-loop log of the stored agent: 34 s on B, C and D = 102 000 decisions."""
    path = tmp_path_factory.mktemp("log") / "agent.csv"
    evaluate([MODEL], roads="BCD", seeds=[1], duration_s=34.0, progress=False, log_out=path)
    return path


def _core_metrics(metrics: dict) -> dict:
    """The metrics the runner reports too: mrd-core's summary and the sample count."""
    keys = {"rms_body_acc_mps2", "rms_suspension_deflection_m", "rms_dynamic_tire_load_n", "peak_body_acc_mps2"}
    keys |= {"peak_suspension_deflection_m", "peak_dynamic_tire_load_n", "rms_damper_force_n", "mean_current_a"}
    return {k: v for k, v in metrics.items() if k in keys | {"samples"}}


def _log_states(path: Path) -> tuple[np.ndarray, np.ndarray]:
    import csv

    with path.open(encoding="utf-8") as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    cols = ("body_acc_mps2", "body_vel_mps", "wheel_vel_mps", "suspension_deflection_m")
    raw = np.array([[float(r[k]) for k in cols] for r in rows], dtype=np.float64)
    return raw, np.array([int(r["action"]) for r in rows], dtype=np.int64)


def test_the_stored_agent_still_beats_passive() -> None:
    got = run_policy(torch_predictor(MODEL), "C", (7,), 20.0, MODEL_CONFIG).metrics["C"][0]
    passive = simulate("passive", road_class="C", duration_s=20.0, seed=7, config=MODEL_CONFIG).metrics
    # Measured 0.962 x passive on 2026-12-14; a policy that fell back to passive-like damping fails.
    assert got["rms_body_acc_mps2"] < 0.98 * passive["rms_body_acc_mps2"]


def test_torch_onnxruntime_and_runner_agree_on_100k_logged_states(exported, log, tmp_path) -> None:
    import onnxruntime as ort
    import torch
    from stable_baselines3 import PPO

    raw, logged = _log_states(log)
    assert raw.shape[0] >= 100_000
    scaled = (raw / np.asarray(_core.observation_scale()[:4])).astype(np.float32)  # exactly the env's observe()
    policy = PPO.load(MODEL, device="cpu").policy
    with torch.no_grad():
        t_logits = policy.action_net(policy.mlp_extractor.forward_actor(torch.as_tensor(scaled))).numpy()
    assert np.array_equal(np.argmax(t_logits, 1), logged)  # the log holds torch's decisions
    top2 = np.sort(t_logits, 1)[:, -2:]
    tie = (top2[:, 1] - top2[:, 0]) < TIE

    sess = ort.InferenceSession(str(exported / "actor.onnx"), providers=["CPUExecutionProvider"])
    ort_logits = sess.run(None, {sess.get_inputs()[0].name: raw.astype(np.float32)})[0]
    assert np.max(np.abs(ort_logits - t_logits)) <= 1e-5 * max(1.0, float(np.max(np.abs(t_logits))))
    assert np.all((np.argmax(ort_logits, 1) == logged) | tie)

    f32 = _runner("--weights", str(exported / "weights.bin"), "--log", str(log), "--out", str(tmp_path / "f32.csv"))
    runner_actions = np.genfromtxt(tmp_path / "f32.csv", delimiter=",", names=True)["action"].astype(np.int64)
    differ = runner_actions != logged
    assert f32["fallbacks"] == 0 and f32["rows"] == raw.shape[0]
    assert not np.any(differ & ~tie), f"{int((differ & ~tie).sum())} f32 disagreements outside ties"
    assert f32["agreements"] == f32["rows"] - int(differ.sum())

    int8 = _runner(
        "--weights", str(exported / "weights-int8.bin"), "--log", str(log), "--out", str(tmp_path / "i8.csv")
    )
    assert int8["agreement_fraction"] >= 0.99


def test_runner_closed_loop_equals_evaluate_and_int8_stays_close(exported) -> None:
    want = run_policy(torch_predictor(MODEL), "C", (1,), 10.0, MODEL_CONFIG).metrics["C"][0]

    def simulate_c(weights: str) -> dict:
        return _runner(
            "--weights",
            str(exported / weights),
            "--simulate",
            "--road",
            "C",
            "--speed",
            "20",
            "--duration",
            "10",
            "--seed",
            "1",
        )

    got = simulate_c("weights.bin")
    # Identical action sequence, identical physics (the runner reports the core metrics; the
    # ISO 2631-1 and road-holding keys come from the Python evaluation only).
    assert got["metrics"] == _core_metrics(want)
    i8 = simulate_c("weights-int8.bin")
    rel = i8["metrics"]["rms_body_acc_mps2"] / want["rms_body_acc_mps2"] - 1
    assert abs(rel) <= 0.02


def test_runner_closed_loop_with_a_coil_lag_equals_evaluate(exported) -> None:
    """``--current-lag`` is ``[damper] current_lag_s``: the same run to the bit, and not the
    lag-free one."""
    import copy

    cfg = copy.deepcopy(MODEL_CONFIG)
    cfg["damper"]["current_lag_s"] = 0.01
    want = run_policy(torch_predictor(MODEL), "C", (1,), 4.0, cfg).metrics["C"][0]
    args = ("--weights", str(exported / "weights.bin"), "--simulate", "--road", "C", "--duration", "4", "--seed", "1")
    got = _runner(*args, "--current-lag", "0.01")
    assert got["current_lag_s"] == 0.01 and got["metrics"] == _core_metrics(want)
    free = _runner(*args)
    assert free["current_lag_s"] == 0.0
    assert free["metrics"]["rms_body_acc_mps2"] != got["metrics"]["rms_body_acc_mps2"]


def test_runner_refuses_a_corrupt_weights_file(exported, tmp_path) -> None:
    data = bytearray((exported / "weights.bin").read_bytes())
    data[100] ^= 0x40
    bad = tmp_path / "bad.bin"
    bad.write_bytes(bytes(data))
    proc = subprocess.run(
        [str(RUNNER), "--weights", str(bad), "--simulate", "--road", "C"], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 3 and "checksum" in proc.stderr.lower()


def test_default_config_matches_the_runner_defaults() -> None:
    cfg = default_config()
    assert cfg["sim"]["warmup_s"] == 1.0 and cfg["road"]["speed_mps"] == 20.0


def test_runner_closed_loop_equals_evaluate_at_the_agents_5_ms_period(tmp_path) -> None:
    from mrd.evaluate import evaluation_config
    from mrd.export import export_all
    from mrd.train import load_train_config, train

    cfg_file = tmp_path / "run.toml"
    cfg_file.write_text(
        '[train]\nrecipe = "ppo"\nn_steps = 64\nbatch_size = 64\nn_epochs = 1\n[env]\nepisode_duration_s = 0.5\n'
    )
    tc, env_cfg = load_train_config(cfg_file, timesteps=256, num_envs=2, seed=3)
    assert tc.control_period_s == 0.005 and env_cfg["sim"]["substeps"] == 10
    model = train(tmp_path / "run", tc, env_cfg, progress=False)
    export_all(model, tmp_path / "export")
    cfg = evaluation_config([model])
    assert cfg["sim"]["control_period_s"] == 0.005
    want = run_policy(torch_predictor(model), "D", (2,), 4.0, cfg).metrics["D"][0]
    got = _runner(
        "--weights",
        str(tmp_path / "export" / "weights.bin"),
        "--simulate",
        "--road",
        "D",
        "--duration",
        "4",
        "--seed",
        "2",
    )
    assert got["control_period_s"] == 0.005 and got["metrics"] == _core_metrics(want)


def test_an_agent_observing_current_wheel_acc_and_coil_current_deploys_bit_exactly(tmp_path) -> None:
    """The longest observation kind end to end: trained, exported (7 inputs), replayed from the
    evaluation log and run in the runner's own closed loop, where it must see the same previous
    current, wheel acceleration and coil current as in the Python evaluation."""
    from mrd.evaluate import evaluation_config
    from mrd.export import export_all
    from mrd.train import load_train_config, train

    cfg_file = tmp_path / "run.toml"
    cfg_file.write_text(
        '[train]\nrecipe = "ppo"\nn_steps = 64\nbatch_size = 64\nn_epochs = 1\n'
        '[env]\nepisode_duration_s = 0.5\nobservation = "paper+current+wheel_acc+coil_current"\n'
    )
    tc, env_cfg = load_train_config(cfg_file, timesteps=256, num_envs=2, seed=4)
    model = train(tmp_path / "run", tc, env_cfg, progress=False)
    summary = export_all(model, tmp_path / "export")
    assert "(N, 7)" in json.dumps(summary)
    cfg = evaluation_config([model])
    want = run_policy(torch_predictor(model), "D", (2,), 4.0, cfg).metrics["D"][0]
    weights = str(tmp_path / "export" / "weights.bin")
    got = _runner("--weights", weights, "--simulate", "--road", "D", "--duration", "4", "--seed", "2")
    assert got["metrics"] == _core_metrics(want)
    log = tmp_path / "log.csv"
    evaluate([model], roads="C", seeds=[1], duration_s=5.0, progress=False, log_out=log, config=cfg)
    replay = _runner("--weights", weights, "--log", str(log))
    assert replay["compared"] == replay["rows"] == 1000 and replay["fallbacks"] == 0
    assert replay["agreement_fraction"] == 1.0
    # A log without the extra columns cannot drive a 7-input policy; the error names the first
    # column it lacks.
    lines = [ln for ln in log.read_text().splitlines() if not ln.startswith("#")]
    header = lines[0].split(",")
    for dropped, named in (
        (("previous_current_a", "wheel_acc_mps2", "coil_current_a"), "previous_current_a"),
        (("coil_current_a",), "coil_current_a"),
    ):
        short_log = tmp_path / "short.csv"
        keep = [i for i, c in enumerate(header) if c not in dropped]
        short_log.write_text("\n".join(",".join(ln.split(",")[i] for i in keep) for ln in lines[:10]) + "\n")
        args = [str(RUNNER), "--weights", weights, "--log", str(short_log)]
        proc = subprocess.run(args, capture_output=True, text=True)
        assert proc.returncode == 2 and named in proc.stderr, proc.stderr
