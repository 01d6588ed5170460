"""The closed-loop evaluation sees the same roads and physics as the baselines."""

from __future__ import annotations

import numpy as np
import pytest
from mrd import ConfigError, default_config, simulate
from mrd.evaluate import constant_predictor, evaluate, run_policy, torch_predictor


def test_constant_policy_equals_the_constant_current_baseline() -> None:
    cfg = default_config()
    levels = cfg["env"]["current_levels_a"]
    for action in (0, 2, 6):
        cfg["control"]["constant_current_a"] = levels[action]
        got = run_policy(constant_predictor(action), "CD", (3, 4), 5.0, cfg)
        for road in "CD":
            for seed, metrics in zip((3, 4), got.metrics[road], strict=True):
                want = simulate("constant", road_class=road, duration_s=5.0, seed=seed, config=cfg).metrics
                want.pop("mean_reward")  # simulate adds the env reward; ClosedLoop reports ride metrics
                assert metrics == want  # bit-identical: same road, same physics


def test_trained_model_runs_in_the_loop(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    import torch
    from mrd.sb3 import RustVecEnv
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    model = PPO("MlpPolicy", RustVecEnv(2, episode_duration_s=0.1, warmup_s=0.0), n_steps=64, batch_size=64, seed=0)
    model.save(tmp_path / "m.zip")
    out = run_policy(torch_predictor(tmp_path / "m.zip"), "B", (1, 2), 1.0)
    assert len(out.metrics["B"]) == 2 and all(np.isfinite(m["rms_body_acc_mps2"]) for m in out.metrics["B"])


def test_perturbed_plants_equal_the_baseline_on_the_scaled_car() -> None:
    from mrd.evaluate import PERTURBED, draw_plants

    cfg = default_config()
    scales = draw_plants(2, 0.2, seed=4)
    assert np.all(np.abs(scales - 1) <= 0.2) and scales.shape == (2, 4)
    got = run_policy(constant_predictor(0), "C", (5, 6), 3.0, cfg, car_scales=scales.tolist())
    for k, seed in enumerate((5, 6)):
        c = {s: dict(v) for s, v in cfg.items()}
        for (sec, key), f in zip(PERTURBED, scales[k], strict=True):
            c[sec][key] = cfg[sec][key] * f
        c["control"]["constant_current_a"] = 0.0
        want = simulate("constant", road_class="C", duration_s=3.0, seed=seed, config=c).metrics
        want.pop("mean_reward")  # simulate adds the env reward; ClosedLoop reports ride metrics
        assert got.metrics["C"][k] == want


def test_recorded_history_matches_the_metrics() -> None:
    runs = run_policy(constant_predictor(3), "C", (2,), 2.0, record=[("C", 2)])
    h = runs.histories[("C", 2)]
    assert h["t_s"].size == 2000 and np.all(h["action"] == 3)
    # The history holds the end-of-period samples, the metrics every substep: at a constant
    # current the two RMS values agree closely, and are not the same computation.
    rms = float(np.sqrt(np.mean(h["body_acc_mps2"] ** 2)))
    metric = runs.metrics["C"][0]["rms_body_acc_mps2"]
    assert rms == pytest.approx(metric, rel=2e-3) and rms != metric
    assert np.all(h["current_a"] == default_config()["env"]["current_levels_a"][3])


def test_torch_predictor_is_sb3_greedy_action() -> None:
    pytest.importorskip("stable_baselines3")
    from mrd.evaluate import torch_predictor
    from stable_baselines3 import PPO

    path = "tests/data/agent_regression/model.zip"
    obs = np.random.default_rng(0).normal(size=(5000, 4)).astype(np.float32)
    want, _ = PPO.load(path, device="cpu").predict(obs, deterministic=True)
    assert np.array_equal(torch_predictor(path)(obs), want)


def test_evaluate_json_schema_and_log(tmp_path, cli) -> None:
    pytest.importorskip("stable_baselines3")
    import json

    log = tmp_path / "log.csv"
    out = cli(
        "evaluate",
        "--model",
        "tests/data/agent_regression/model.zip",
        "--roads",
        "C,D",
        "--seeds",
        "2",
        "--duration",
        "1",
        "--no-tune",
        "--robustness",
        "2",
        "--robustness-duration",
        "0.5",
        "--log-out",
        str(log),
        "--json",
        "--quiet",
    )
    table = json.loads(out.stdout)
    for road in "CD":
        per = table["roads"][road]
        assert list(per)[:2] == ["passive", "skyhook"]
        assert {"skyhook-onoff", "skyhook-continuous", "skyhook-ideal", "agent_a"} <= set(per)
        for entry in per.values():
            for k in ("rms_body_acc_mps2", "rms_suspension_deflection_m", "rms_dynamic_tire_load_n"):
                assert np.isfinite(entry[k]) and k in entry["std"]
            assert len(entry["per_seed"]) == 2
        assert per["agent_a"]["change_vs_passive_pct"].keys() == per["agent_a"]["std"].keys()
    assert table["robustness"]["n_plants"] == 2
    assert 0 <= table["robustness"]["controllers"]["agent_a"]["beats_skyhook_fraction"] <= 1
    lines = [x for x in log.read_text().splitlines() if not x.startswith("#")]
    assert lines[0].split(",")[:3] == ["run", "time_s", "body_acc_mps2"]
    assert len(lines) == 1 + 2 * 1000  # first seed of C and D, 1 s each


def test_bad_arguments() -> None:
    with pytest.raises(ConfigError, match="road class"):
        run_policy(constant_predictor(0), "X", (1,), 1.0)
    with pytest.raises(ValueError, match=r"actions\[0\] = 16 is out of range"):
        run_policy(constant_predictor(16), "C", (1,), 1.0)


def test_evaluate_refuses_a_level_table_the_model_was_not_trained_with(tmp_path, cli) -> None:
    pytest.importorskip("stable_baselines3")
    cfg = tmp_path / "levels.toml"
    cfg.write_text("[env]\ncurrent_levels_a = [0.0, 3.0]\n")
    proc = cli(
        "evaluate",
        "--model",
        "tests/data/agent_regression",
        "--config",
        str(cfg),
        "--no-tune",
        "--quiet",
        check=False,
    )
    assert proc.returncode == 2 and "current_levels_a" in proc.stderr and "Traceback" not in proc.stderr
    proc = cli("evaluate", "--model", str(tmp_path / "missing.zip"), check=False)
    assert proc.returncode == 2 and "missing.zip" in proc.stderr


def test_evaluate_refuses_a_causal_mpc_it_could_not_report(cli) -> None:
    # --mpc lands in the Pareto evaluation, which --no-tune skips: refused before any run.
    proc = cli("evaluate", "--model", "tests/data/agent_regression", "--mpc", "comfort", "--no-tune", check=False)
    assert proc.returncode == 2 and "--mpc" in proc.stderr and "--no-tune" in proc.stderr
    assert "Traceback" not in proc.stderr
    proc = cli("evaluate", "--model", "tests/data/agent_regression", "--mpc", "fastest", check=False)
    assert proc.returncode == 2 and "expected weightings among comfort" in proc.stderr
    with pytest.raises(ConfigError, match="mpc_weightings"):
        evaluate(["tests/data/agent_regression/model.zip"], roads="C", seeds=[1], mpc_weightings=("comfort",))


def test_run_policy_refuses_a_model_with_another_action_count() -> None:
    """A 7-action agent on a 16-level table would index it without an error and command
    the wrong currents (action 6 is 3 A on its table, 1.2 A on the finer one)."""
    pytest.importorskip("stable_baselines3")
    from mrd.evaluate import model_levels

    path = "tests/data/agent_regression/model.zip"
    trained = model_levels(path)
    assert trained is not None
    predict = torch_predictor(path)
    assert getattr(predict, "n_actions", None) == len(trained)
    cfg = default_config()
    cfg["env"]["current_levels_a"] = [round(0.2 * k, 1) for k in range(16)]
    with pytest.raises(ConfigError, match=r"the model has 7 actions.*current_levels_a has 16 levels"):
        run_policy(predict, "C", (1,), 0.1, cfg)
    cfg["env"]["current_levels_a"] = trained
    assert np.isfinite(run_policy(predict, "C", (1,), 0.1, cfg).metrics["C"][0]["rms_body_acc_mps2"])
