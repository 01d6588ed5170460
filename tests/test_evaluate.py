"""The closed-loop evaluation sees the same roads and physics as the baselines."""

from __future__ import annotations

import numpy as np
import pytest
from mrd import ConfigError, default_config, simulate
from mrd.evaluate import constant_predictor, run_policy, sb3_predictor


def test_constant_policy_equals_the_constant_current_baseline() -> None:
    cfg = default_config()
    levels = cfg["env"]["current_levels_a"]
    for action in (0, 2, 6):
        cfg["control"]["constant_current_a"] = levels[action]
        got = run_policy(constant_predictor(action), "CD", (3, 4), 5.0, cfg)
        for road in "CD":
            for seed, metrics in zip((3, 4), got[road], strict=True):
                want = simulate("constant", road_class=road, duration_s=5.0, seed=seed, config=cfg).metrics
                assert metrics == want  # bit-identical: same road, same physics


def test_trained_model_runs_in_the_loop(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    import torch
    from mrd.sb3 import RustVecEnv
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    model = PPO("MlpPolicy", RustVecEnv(2, episode_duration_s=0.1, warmup_s=0.0), n_steps=64, batch_size=64, seed=0)
    model.save(tmp_path / "m.zip")
    out = run_policy(sb3_predictor(tmp_path / "m.zip"), "B", (1, 2), 1.0)
    assert len(out["B"]) == 2 and all(np.isfinite(m["rms_body_acc_mps2"]) for m in out["B"])


def test_bad_arguments() -> None:
    with pytest.raises(ConfigError, match="road class"):
        run_policy(constant_predictor(0), "X", (1,), 1.0)
    with pytest.raises(ValueError, match=r"actions\[0\] = 9 is out of range"):
        run_policy(constant_predictor(9), "C", (1,), 1.0)
