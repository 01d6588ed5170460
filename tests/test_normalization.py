"""Observation normalisation (``[train] observation_normalization``, ``mrd.normalization``): the
measured statistics, the wrapper PPO sees, the fold into ``model.zip``, and resuming."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from mrd import ConfigError
from mrd.normalization import STATS_FILE, ObservationStats, fold_into_policy, measure
from mrd.train import load_train_config, train

RUN_TOML = """
[train]
observation_normalization = "rollout"
warm_start = ""
n_steps = 128
batch_size = 128
n_epochs = 2
checkpoint_every = 512
[env]
observation = "paper+current+wheel_acc"
episode_duration_s = 0.3
warmup_s = 0.05
"""


def _env(n_envs: int = 8, seed: int = 3):
    from mrd import default_config
    from mrd.sb3 import RustVecEnv

    cfg = default_config()
    cfg["env"]["observation"] = "paper+current+wheel_acc"
    return RustVecEnv(n_envs, config=cfg, seed=seed)


@pytest.mark.parametrize("teacher", ["lqr-clipped", ""])
def test_the_statistics_centre_and_scale_the_rollout_they_come_from(teacher: str) -> None:
    env = _env()
    stats = measure(env, teacher, seed=4, decisions_per_env=300)
    assert stats.decisions == 300 * 8 and stats.policy == (teacher or "uniform")
    assert len(stats.mean) == len(stats.std) == 6 and min(stats.std) > 0
    # The same rollout again (the batch is reseeded by its first reset), normalised: mean 0 and
    # standard deviation 1 per component.
    again = measure(_env(), teacher, seed=4, decisions_per_env=300)
    assert again == stats
    env2 = _env()
    rng = np.random.default_rng(4)
    rows = [stats.normalize(env2.reset())]
    for _ in range(300):
        act = env2.batch.teacher_levels(teacher) if teacher else rng.integers(0, len(env2.current_levels_a), 8)
        rows.append(stats.normalize(env2.step(act)[0]))
    x = np.concatenate(rows).astype(np.float64)
    assert np.allclose(x.mean(axis=0), 0.0, atol=1e-5)
    assert np.allclose(x.std(axis=0), 1.0, atol=1e-4)


def test_the_wrapper_normalises_every_observation_it_returns() -> None:
    from mrd.sb3 import NormalizedObservations

    raw = _env(4)
    stats = ObservationStats((0.1, -0.2, 0.0, 0.3, 0.0, 1.0), (2.0, 0.5, 1.0, 4.0, 1.0, 0.25), 1, "test")
    wrapped = NormalizedObservations(_env(4), stats)
    assert np.array_equal(wrapped.reset(), stats.normalize(raw.reset()))
    for t in range(80):  # past the 0.3 s episode end, so terminal observations occur
        act = np.full(4, t % 7)
        obs_w, rew_w, done_w, info_w = wrapped.step(act)
        obs_r, rew_r, done_r, info_r = raw.step(act)
        assert np.array_equal(obs_w, stats.normalize(obs_r)) and np.array_equal(rew_w, rew_r)
        assert np.array_equal(done_w, done_r)
        for iw, ir in zip(info_w, info_r, strict=True):
            if "terminal_observation" in ir:
                expect = stats.normalize(ir["terminal_observation"][None, :])[0]
                assert np.array_equal(iw["terminal_observation"], expect)
    assert np.allclose(wrapped.observation_space.high, stats.normalize(raw.observation_space.high[None, :])[0])
    assert wrapped.batch is wrapped.venv.batch  # the Rust batch stays reachable (teacher labels)


def test_folding_moves_the_normalisation_into_the_first_layers() -> None:
    import torch
    from mrd.sb3 import NormalizedObservations
    from stable_baselines3 import PPO

    stats = measure(_env(), "lqr-clipped", seed=1, decisions_per_env=200)
    env = NormalizedObservations(_env(), stats)
    model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": {"pi": [16, 16], "vf": [16, 16]}}, seed=0, device="cpu")
    raw = np.concatenate([_env(8, seed=s).reset() for s in range(8)])
    with torch.no_grad():
        before_logits = model.policy.get_distribution(torch.as_tensor(stats.normalize(raw))).distribution.logits
        before_values = model.policy.predict_values(torch.as_tensor(stats.normalize(raw)))
        fold_into_policy(model.policy, stats)
        after_logits = model.policy.get_distribution(torch.as_tensor(raw)).distribution.logits
        after_values = model.policy.predict_values(torch.as_tensor(raw))
    assert torch.allclose(before_logits, after_logits, atol=1e-5)
    assert torch.allclose(before_values, after_values, atol=1e-5)
    now_on_normalised = model.policy.get_distribution(torch.as_tensor(stats.normalize(raw))).distribution.logits
    assert not torch.equal(before_logits, now_on_normalised)


def _params(path):
    from stable_baselines3 import PPO

    model = PPO.load(path, device="cpu")
    return model, {k: v.numpy().copy() for k, v in model.policy.state_dict().items()}


def test_a_normalised_run_saves_a_model_on_the_env_observations_and_resumes_bit_identically(
    tmp_path, interrupt_env_step
) -> None:
    import torch
    from mrd.sb3 import RustVecEnv
    from mrd.train import TrainingInterrupted

    cfg_file = tmp_path / "run.toml"
    cfg_file.write_text(RUN_TOML)
    tc, env_cfg = load_train_config(cfg_file, timesteps=3072, seed=5, num_envs=4)
    train(tmp_path / "whole", tc, env_cfg, progress=False)
    saved = json.loads((tmp_path / "whole" / STATS_FILE).read_text())
    assert saved["policy"] == "uniform" and saved["decisions"] == 4 * 1000 and len(saved["std"]) == 6
    stats = ObservationStats.read(tmp_path / "whole" / STATS_FILE, 6)

    # model.zip acts on the env's own observations as the checkpoint (the network PPO trained,
    # unfolded) acts on the normalised ones; its observation space is the env's.
    model, _ = _params(tmp_path / "whole" / "model.zip")
    ckpt, _ = _params(tmp_path / "whole" / "checkpoint.zip")
    raw = np.concatenate([_env(8, seed=s).reset() for s in range(4)])
    assert model.observation_space == RustVecEnv(1, config=env_cfg).observation_space
    with torch.no_grad():
        folded = model.policy.get_distribution(torch.as_tensor(raw)).distribution.logits
        trained = ckpt.policy.get_distribution(torch.as_tensor(stats.normalize(raw))).distribution.logits
    assert torch.allclose(folded, trained, atol=1e-5)

    # Interrupted mid-rollout and resumed: the statistics come back from the run's file and the
    # result equals the uninterrupted run, bit for bit.
    interrupt_env_step(1300)  # after the 1 000-decision measuring rollout and two checkpoints
    with pytest.raises(TrainingInterrupted):
        train(tmp_path / "split", tc, env_cfg, progress=False)
    interrupt_env_step(None)
    tc2, env_cfg2 = load_train_config(tmp_path / "split" / "config.toml")
    train(tmp_path / "split", tc2, env_cfg2, resume=True, progress=False)
    _, whole = _params(tmp_path / "whole" / "model.zip")
    _, split = _params(tmp_path / "split" / "model.zip")
    assert whole.keys() == split.keys()
    for k in whole:
        assert np.array_equal(whole[k], split[k]), k

    # A resume without its statistics, or with damaged ones, is refused naming the file.
    (tmp_path / "split" / STATS_FILE).write_text('{"mean": [0.0], "std": [1.0], "decisions": 1, "policy": "x"}')
    with pytest.raises(ConfigError, match=rf"{STATS_FILE}: holds 1 means and 1 deviations, the run observes 6"):
        train(tmp_path / "split", tc2, env_cfg2, resume=True, progress=False)
    (tmp_path / "split" / STATS_FILE).unlink()
    with pytest.raises(ConfigError, match=rf"{STATS_FILE}: missing"):
        train(tmp_path / "split", tc2, env_cfg2, resume=True, progress=False)


def test_an_unknown_normalization_is_refused(tmp_path) -> None:
    cfg_file = tmp_path / "run.toml"
    cfg_file.write_text('[train]\nobservation_normalization = "running"\n')
    expected = r"\[train\] observation_normalization: expected one of \('none', 'rollout'\)"
    with pytest.raises(ConfigError, match=expected):
        load_train_config(cfg_file)
