"""The stable-baselines3 VecEnv over the Rust batch, and a tiny PPO run on it."""

from __future__ import annotations

import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3")

from mrd.sb3 import RustVecEnv  # noqa: E402


def test_vecenv_contract() -> None:
    env = RustVecEnv(3, episode_duration_s=0.02, warmup_s=0.0)
    assert env.seed(5) == [5, 5, 5]
    obs = env.reset()
    assert obs.shape == (3, 6) and obs.dtype == np.float32
    assert len(env.reset_infos) == 3
    done_seen = False
    for _ in range(20):
        obs, rew, dones, infos = env.step(np.array([0, 3, 6]))
        assert rew.shape == (3,) and dones.shape == (3,) and len(infos) == 3
        if dones.any():
            done_seen = True
            for info in infos:
                assert info["TimeLimit.truncated"] is True
                assert info["terminal_observation"].shape == (6,)
                assert info["episode"]["l"] == 20
                s = info["episode_summary"]
                assert {"rms_body_acc_mps2", "rms_suspension_deflection_m", "rms_dynamic_tire_load_n"} <= set(s)
                assert set(s["reward_terms"]) == {"constant", "body_acc", "suspension_deflection", "dynamic_tire_load"}
                assert s["return"] == pytest.approx(sum(s["reward_terms"].values()), rel=1e-12)
    assert done_seen
    assert env.get_attr("render_mode") == [None] * 3
    assert env.env_method("episode_setup", indices=[1])[0]["road_class"] == "C"
    assert env.env_is_wrapped(object) == [False] * 3
    with pytest.raises(AttributeError):
        env.get_attr("nope")
    # seed() makes the next reset reproducible.
    env.seed(5)
    assert np.array_equal(env.reset(), RustVecEnv(3, seed=5, episode_duration_s=0.02, warmup_s=0.0).reset())


def test_tiny_ppo_run_completes() -> None:
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    env = RustVecEnv(8, episode_duration_s=0.2, warmup_s=0.05)
    model = PPO("MlpPolicy", env, n_steps=256, batch_size=256, n_epochs=2, seed=0, verbose=0)
    model.learn(total_timesteps=4096)
    assert model.num_timesteps >= 4096
    assert len(model.ep_info_buffer) >= 16
    action, _ = model.predict(env.reset(), deterministic=True)
    assert action.shape == (8,) and action.dtype.kind == "i"
