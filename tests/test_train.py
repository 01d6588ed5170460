"""`mrd train`: a tiny PPO run end to end, its outputs, and resuming it."""

from __future__ import annotations

import csv

import pytest

pytest.importorskip("stable_baselines3")

from mrd import ConfigError
from mrd.train import TrainConfig, load_train_config, train


def test_tiny_training_run_writes_everything_and_resumes(tmp_path, cli) -> None:
    cfg_file = tmp_path / "run.toml"
    cfg_file.write_text(
        "[train]\nn_steps = 256\ncheckpoint_every = 1024\n[env]\nepisode_duration_s = 0.2\nwarmup_s = 0.05\n"
    )
    out = tmp_path / "agentB"
    cli(
        "train",
        "--agent",
        "B",
        "--timesteps",
        "2048",
        "--num-envs",
        "4",
        "--seed",
        "2",
        "--out",
        str(out),
        "--config",
        str(cfg_file),
        "--quiet",
    )
    for name in ("model.zip", "checkpoint.zip", "config.toml", "episodes.csv", "training_curve.png"):
        assert (out / name).stat().st_size > 0, name
    assert any((out / "tb").rglob("events.out.tfevents.*"))
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert len(rows) == 8  # 2048 steps of 4 envs = 2 episodes of 200 steps per env
    assert all(float(r["length"]) == 200 for r in rows)
    tc, env_cfg = load_train_config(out / "config.toml")
    assert tc.agent == "B" and tc.n_steps == 256 and env_cfg["env"]["randomization"] == 0.2
    cli("train", "--resume", str(out), "--timesteps", "4096", "--quiet")
    from stable_baselines3 import PPO

    model = PPO.load(out / "model.zip")
    assert model.num_timesteps == 4096
    assert len(list(csv.DictReader((out / "episodes.csv").open()))) == 16


def test_bad_train_settings_are_refused(tmp_path) -> None:
    with pytest.raises(ConfigError, match="agent"):
        TrainConfig(agent="C").validate()
    with pytest.raises(ConfigError, match="batch_size"):
        TrainConfig(batch_size=0).validate()
    p = tmp_path / "t.toml"
    p.write_text("[train]\nlearnin_rate = 0.1\n")
    with pytest.raises(ConfigError, match="unknown key"):
        load_train_config(p)
    with pytest.raises(ConfigError, match="no checkpoint"):
        train(tmp_path / "empty", TrainConfig(), load_train_config(None)[1], resume=True, progress=False)
