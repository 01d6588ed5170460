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
        '[train]\nrecipe = "ppo"\nn_steps = 256\ncheckpoint_every = 1024\n'
        "[env]\nepisode_duration_s = 1.0\nwarmup_s = 0.05\n"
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
    assert len(rows) == 8  # 2048 steps of 4 envs = 2 episodes of 200 steps (1 s at 5 ms) per env
    assert all(float(r["length"]) == 200 for r in rows)
    tc, env_cfg = load_train_config(out / "config.toml")
    assert tc.agent == "B" and tc.n_steps == 256 and env_cfg["env"]["randomization"] == 0.2
    cli("train", "--resume", str(out), "--timesteps", "4096", "--quiet")
    from stable_baselines3 import PPO

    model = PPO.load(out / "model.zip")
    assert model.num_timesteps == 4096
    # 1024 steps per env = 5 whole episodes each: the episode in progress at the checkpoint
    # continues after the resume instead of restarting.
    assert len(list(csv.DictReader((out / "episodes.csv").open()))) == 20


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


def _policy_params(path):
    from stable_baselines3 import PPO

    model = PPO.load(path, device="cpu")
    return model.num_timesteps, {k: v.numpy().copy() for k, v in model.policy.state_dict().items()}


def test_interrupted_and_resumed_run_equals_an_uninterrupted_one(tmp_path, interrupt_env_step) -> None:
    import numpy as np
    from mrd.train import TrainingInterrupted

    cfg_file = tmp_path / "run.toml"
    cfg_file.write_text(
        "[train]\nn_steps = 128\nbatch_size = 128\nn_epochs = 2\ncheckpoint_every = 512\n"
        # The env-step count below interrupts PPO's rollout; a warm start would take those steps.
        'warm_start = ""\n'
        "[env]\nepisode_duration_s = 0.3\nwarmup_s = 0.05\n"
    )
    tc, env_cfg = load_train_config(cfg_file, agent="B", timesteps=3072, seed=5, num_envs=4)
    train(tmp_path / "whole", tc, env_cfg, progress=False)

    # Ctrl-C in the middle of a rollout, after two checkpoints (steps 0 and 1024).
    interrupt_env_step(300)
    with pytest.raises(TrainingInterrupted):
        train(tmp_path / "split", tc, env_cfg, progress=False)
    interrupt_env_step(None)
    assert _policy_params(tmp_path / "split" / "checkpoint.zip")[0] == 1024
    tc2, env_cfg2 = load_train_config(tmp_path / "split" / "config.toml")
    train(tmp_path / "split", tc2, env_cfg2, resume=True, progress=False)

    n_whole, whole = _policy_params(tmp_path / "whole" / "model.zip")
    n_split, split = _policy_params(tmp_path / "split" / "model.zip")
    assert n_whole == n_split == 3072
    assert whole.keys() == split.keys()
    for k in whole:
        assert np.array_equal(whole[k], split[k]), k
    assert (tmp_path / "whole" / "episodes.csv").read_text() == (tmp_path / "split" / "episodes.csv").read_text()


def test_resume_refuses_a_checkpoint_without_resume_state(tmp_path) -> None:
    cfg_file = tmp_path / "run.toml"
    cfg_file.write_text(
        '[train]\nrecipe = "ppo"\nn_steps = 64\nbatch_size = 64\nn_epochs = 1\n[env]\nepisode_duration_s = 0.1\n'
    )
    tc, env_cfg = load_train_config(cfg_file, timesteps=256, num_envs=2)
    out = tmp_path / "run"
    train(out, tc, env_cfg, progress=False)
    (out / "checkpoint.zip").write_bytes((out / "model.zip").read_bytes())
    with pytest.raises(ConfigError, match="no resume state"):
        train(out, tc, env_cfg, resume=True, progress=False)


def test_resume_refuses_options_it_would_ignore(tmp_path, cli) -> None:
    proc = cli("train", "--resume", str(tmp_path), "--seed", "3", check=False)
    assert proc.returncode == 2 and "--seed" in proc.stderr


def test_the_default_recipe_is_the_imitation_and_ppo_is_a_named_recipe(tmp_path) -> None:
    from mrd.train import RECIPE_KEYS, RECIPES, run_toml

    tc, _ = load_train_config(None)
    assert tc.recipe == "imitation"
    assert (tc.timesteps, tc.warm_start, tc.warm_start_decisions, tc.warm_start_epochs, tc.warm_start_tune) == (
        4096,
        "lqr-rollout",
        200_000,
        20,
        False,
    )
    ppo, _ = load_train_config(None, recipe="ppo")
    assert {k: getattr(ppo, k) for k in RECIPE_KEYS} == RECIPES["ppo"]
    assert (ppo.timesteps, ppo.warm_start, ppo.warm_start_tune) == (200_000, "lqr-clipped", True)
    # A key given in the file or as an override wins over the recipe's default.
    p = tmp_path / "t.toml"
    p.write_text('[train]\nrecipe = "ppo"\nwarm_start_epochs = 7\n')
    given, _ = load_train_config(p, timesteps=1000)
    assert (given.recipe, given.warm_start_epochs, given.timesteps, given.warm_start) == ("ppo", 7, 1000, "lqr-clipped")
    # The run's config.toml records every key, so it reloads to the same settings.
    for cfg in (tc, ppo, given):
        run = tmp_path / f"{cfg.recipe}{cfg.timesteps}.toml"
        run.write_text(run_toml(cfg, load_train_config(None)[1]))
        assert load_train_config(run)[0] == cfg
    p.write_text('[train]\nrecipe = "dagger"\n')
    with pytest.raises(
        ConfigError, match=r"t\.toml: \[train\] recipe: expected one of 'imitation', 'ppo', got 'dagger'"
    ):
        load_train_config(p)
    with pytest.raises(ConfigError, match=r"\[train\] recipe"):
        TrainConfig(recipe="").validate()


def test_mrd_train_defaults_train_the_imitation_of_lqr_rollout(tmp_path, cli) -> None:
    """`mrd train` with no recipe: the DAgger warm start from lqr-rollout with the config's
    gains (not tuned), 20 passes, then PPO (here a tiny budget of both)."""
    import json

    cfg_file = tmp_path / "run.toml"
    cfg_file.write_text(
        "[train]\nwarm_start_decisions = 400\nwarm_start_rounds = 2\nn_steps = 64\nbatch_size = 64\nn_epochs = 1\n"
        "[env]\nepisode_duration_s = 0.5\nwarmup_s = 0.05\n"
    )
    out = tmp_path / "run"
    cli("train", "--timesteps", "128", "--num-envs", "2", "--config", str(cfg_file), "--out", str(out), "--quiet")
    tc, _ = load_train_config(out / "config.toml")
    assert (tc.recipe, tc.warm_start, tc.warm_start_epochs, tc.warm_start_tune) == (
        "imitation",
        "lqr-rollout",
        20,
        False,
    )
    report = json.loads((out / "warm_start.json").read_text())
    assert report["teacher"] == "lqr-rollout" and report["teacher_gains"] == {}
    assert report["decisions"] >= 400 and len(report["rounds"]) == 2
    from stable_baselines3 import PPO

    assert PPO.load(out / "model.zip", device="cpu").num_timesteps == 128
