"""The imitation warm start (``[train] warm_start``, ``mrd.imitation``) and its teacher labels."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from mrd import _core, default_config
from mrd.config import ConfigError
from mrd.train import load_train_config, train

RUN_TOML = """
[train]
warm_start = "lqr-clipped"
warm_start_decisions = 60000
warm_start_rounds = 3
timesteps = 256
n_steps = 64
batch_size = 64
n_epochs = 1
num_envs = 4
[env]
observation = "paper+current+wheel_acc"
"""


def test_teacher_labels_follow_the_teacher_and_its_gains() -> None:
    cfg = default_config()
    cfg["env"]["observation"] = "paper+current+wheel_acc"
    batch = _core.EnvBatch(cfg, 8, 1)
    levels = batch.teacher_levels("lqr-clipped")
    assert levels.dtype == np.int64 and levels.shape == (8,)
    assert np.all((levels >= 0) & (levels < 7))
    seen = set()
    for _ in range(200):
        seen.update(batch.teacher_levels("lqr-clipped").tolist())
        batch.step(batch.teacher_levels("lqr-clipped"))
    assert len(seen) >= 3  # the law modulates the current, it is not stuck at one level
    with pytest.raises(ValueError, match=r'teacher: unknown law "x" \(use one of lqr-clipped, skyhook-passive\)'):
        batch.teacher_levels("x")


def test_warm_start_imitates_the_teacher_and_is_seeded(tmp_path) -> None:
    cfg_file = tmp_path / "run.toml"
    cfg_file.write_text(RUN_TOML)
    tc, env_cfg = load_train_config(cfg_file, seed=2)
    a = train(tmp_path / "a", tc, env_cfg, progress=False)
    report = json.loads((tmp_path / "a" / "warm_start.json").read_text())
    assert report["teacher"] == "lqr-clipped" and 0.99 * 60000 <= report["decisions"] <= 60000
    # After its DAgger rounds the actor reproduces the teacher on most labelled states, and on
    # the states it visits driving the car itself (measured 0.927 and 0.929 at this budget).
    assert report["rounds"][-1]["fit_agreement"] >= 0.85
    assert report["student_agreement"] >= 0.85
    assert report["critic_targets"] > 0 and np.isfinite(report["critic_rmse"])
    # The teacher was tuned for the run's reward (warm_start_tune defaults to true).
    assert set(report["teacher_gains"]) == {"lqr_deflection_weight", "lqr_tire_load_weight", "lqr_force_weight"}
    b = train(tmp_path / "b", tc, env_cfg, progress=False)
    assert a.read_bytes() != b""  # both written
    from stable_baselines3 import PPO

    pa, pb = PPO.load(a, device="cpu").policy, PPO.load(b, device="cpu").policy
    for (na, ta), (nb, tb) in zip(pa.state_dict().items(), pb.state_dict().items(), strict=True):
        assert na == nb and np.array_equal(ta.numpy(), tb.numpy()), na


def test_warm_start_rejects_an_unknown_teacher(tmp_path) -> None:
    cfg_file = tmp_path / "run.toml"
    cfg_file.write_text('[train]\nwarm_start = "pid"\n')
    with pytest.raises(ConfigError, match=r"\[train\] warm_start: expected one of \('', 'lqr-clipped'"):
        load_train_config(cfg_file)
