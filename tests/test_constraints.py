"""Constrained training (``[train] constraint = "passive"``, ``mrd.constraints``): the per-class
Lagrange multipliers, the rewards PPO sees, the passive references, and a run that resumes."""

from __future__ import annotations

import csv

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from mrd import ConfigError, default_config
from mrd.constraints import (
    CONSTRAINT_FILE,
    CONSTRAINT_PLOT,
    EPISODE_WEIGHT,
    MULTIPLIER_RANGE,
    ConstraintState,
    PassiveLagrangian,
    passive_references,
)
from mrd.train import load_train_config, train

REFS = {"B": (0.004, 150.0), "C": (0.008, 300.0), "D": (0.016, 600.0)}

RUN_TOML = """
[train]
constraint = "passive"
constraint_ratio = 0.5
constraint_lr = 2.0
warm_start = ""
n_steps = 64
batch_size = 128
n_epochs = 1
checkpoint_every = 256
[env]
episode_duration_s = 0.3
warmup_s = 0.05
"""


def _summary(road: str, deflection_m: float, tire_load_n: float) -> dict:
    return {
        "setup": {"road_class": road},
        "rms_suspension_deflection_m": deflection_m,
        "rms_dynamic_tire_load_n": tire_load_n,
    }


def test_the_multipliers_follow_each_class_ratio_to_its_target() -> None:
    lag = PassiveLagrangian(REFS, target_ratio=0.9, lr=0.5)
    lag.observe(_summary("B", 0.004 * 1.2, 150.0 * 0.6))
    # The first episode of a class is its estimate; later ones enter with EPISODE_WEIGHT.
    assert lag.ratios()[0] == pytest.approx([1.2, 0.6])
    lag.observe(_summary("B", 0.004 * 0.2, 150.0 * 0.6))
    ms = (1 - EPISODE_WEIGHT) * 1.2**2 + EPISODE_WEIGHT * 0.2**2
    assert lag.ratios()[0, 0] == pytest.approx(np.sqrt(ms))
    assert np.isnan(lag.ratios()[1:]).all()
    lag.update()
    b = lag.multipliers[0]
    # Deflection above the target on B: its weight grows; tire load below: its weight shrinks.
    assert b[0] == pytest.approx(np.exp(0.5 * (np.sqrt(ms) / 0.9 - 1)))
    assert b[1] == pytest.approx(np.exp(0.5 * (0.6 / 0.9 - 1))) and b[1] < 1 < b[0]
    # Classes not seen yet keep their weights.
    assert (lag.multipliers[1:] == 1.0).all() and lag.updates == 1
    # A pair of targets: one per metric.
    pair = PassiveLagrangian(REFS, target_ratio=(1.2, 0.6), lr=0.5)
    pair.mean_squares = lag.mean_squares.copy()
    pair.update()
    assert pair.multipliers[0] == pytest.approx([np.exp(0.5 * (np.sqrt(ms) / 1.2 - 1)), 1.0])
    # The dual steps stop at the range's ends.
    for _ in range(10_000):
        lag.update()
    assert lag.multipliers[0, 0] == MULTIPLIER_RANGE[1] and lag.multipliers[0, 1] == MULTIPLIER_RANGE[0]

    row = lag.row(1234)
    assert row["update"] == 10_001 and row["timesteps"] == 1234
    assert row["B_deflection_multiplier"] == MULTIPLIER_RANGE[1] and np.isnan(row["C_tire_load_ratio"])
    again = PassiveLagrangian(REFS, 0.9, 0.5)
    again.load_state(ConstraintState.from_dict(lag.state().as_dict(), again.classes))
    assert np.array_equal(again.multipliers, lag.multipliers) and again.updates == lag.updates
    assert np.array_equal(again.mean_squares, lag.mean_squares, equal_nan=True)


def test_bad_references_classes_and_states_are_refused() -> None:
    with pytest.raises(ConfigError, match="passive references of class C must be two positive numbers"):
        PassiveLagrangian({"C": (0.0, 300.0)}, 0.9, 0.5)
    with pytest.raises(ConfigError, match="no road class"):
        PassiveLagrangian({}, 0.9, 0.5)
    lag = PassiveLagrangian({"C": (0.008, 300.0)}, 0.9, 0.5)
    with pytest.raises(ConfigError, match="an episode is on class D, which has no passive reference"):
        lag.observe(_summary("D", 0.01, 100.0))
    with pytest.raises(ConfigError, match="constraint state: damaged"):
        ConstraintState.from_dict({"multipliers": {}}, ("C",))


def test_the_rewards_ppo_sees_are_the_env_terms_reweighed_per_class() -> None:
    from mrd.sb3 import ConstrainedRewards, RustVecEnv

    cfg = default_config()
    cfg["env"]["episode_duration_s"] = 0.05
    cfg["env"]["warmup_s"] = 0.01
    inner = RustVecEnv(6, config=cfg, seed=11)
    lag = PassiveLagrangian(REFS, 0.9, 0.5)
    env = ConstrainedRewards(inner, lag)
    env.reset()
    rng = np.random.default_rng(0)
    levels = len(inner.current_levels_a)
    ended = 0
    for step in range(300):
        if step == 150:
            lag.multipliers = np.array([[2.0, 0.5], [3.0, 0.25], [0.5, 4.0]])
        classes = [s["road_class"] for s in inner.batch.setups()]
        _, rewards, _, infos = env.step(rng.integers(0, levels, 6))
        terms = inner.batch.terms
        if step < 150:
            # Multipliers of 1: the env's own rewards, to the bit.
            assert np.array_equal(rewards, inner.batch.rewards.astype(np.float32))
        else:
            m = lag.multipliers[[lag.classes.index(c) for c in classes]]
            n = (1 + m[:, 0] + m[:, 1]) / 3
            expected = terms[:, 0] + (terms[:, 1] + m[:, 0] * terms[:, 2] + m[:, 1] * terms[:, 3]) / n
            assert np.allclose(rewards, expected, rtol=1e-6)
            assert not np.allclose(rewards, inner.batch.rewards, rtol=1e-3)
        ended += sum("episode_summary" in i for i in infos)
    # Every finished episode reached the multipliers' estimates.
    assert ended >= 18 and not np.isnan(lag.ratios()).any()


def test_the_passive_references_are_the_passive_car_on_each_class() -> None:
    cfg = default_config()
    cfg["env"]["road_classes"] = "CD"
    refs = passive_references(cfg)
    assert list(refs) == ["C", "D"]
    # The passive car is linear and class D has four times class C's road PSD: twice the RMS,
    # up to the realisations' differences.
    assert refs["D"][0] / refs["C"][0] == pytest.approx(2.0, rel=0.1)
    assert refs["D"][1] / refs["C"][1] == pytest.approx(2.0, rel=0.1)
    assert 0.002 < refs["C"][0] < 0.05 and 100 < refs["C"][1] < 3000


def test_a_constrained_run_records_its_multipliers_and_resumes_bit_identically(tmp_path, interrupt_env_step) -> None:
    from mrd.train import TrainingInterrupted
    from stable_baselines3 import PPO

    cfg_file = tmp_path / "run.toml"
    cfg_file.write_text(RUN_TOML)
    tc, env_cfg = load_train_config(cfg_file, timesteps=2048, seed=5, num_envs=4)
    train(tmp_path / "whole", tc, env_cfg, progress=False)
    with open(tmp_path / "whole" / CONSTRAINT_FILE) as f:
        rows = list(csv.DictReader(f))
    assert [int(r["update"]) for r in rows] == list(range(1, 9))  # 2048 / (4 x 64)
    assert (tmp_path / "whole" / CONSTRAINT_PLOT).stat().st_size > 10_000
    # Each multiplier moves with its class's ratio to the target (half of passive): one whose
    # ratio stayed above it has grown, one whose ratio stayed below it has shrunk (a
    # 2 048-step agent on 0.3 s episodes has both: B's deflection ratio stays near 0.3-0.45,
    # every tire-load ratio of B and C above 1).
    checked = {"grown": 0, "shrunk": 0}
    for road in "BCD":
        for metric in ("deflection", "tire_load"):
            ratios = [float(r[f"{road}_{metric}_ratio"]) for r in rows]
            seen = [x for x in ratios if np.isfinite(x)]  # NaN until the class's first episode ends
            multiplier = float(rows[-1][f"{road}_{metric}_multiplier"])
            if seen and min(seen) > 0.5:
                assert multiplier > 1.0, (road, metric, ratios)
                checked["grown"] += 1
            elif seen and max(seen) < 0.5:
                assert multiplier < 1.0, (road, metric, ratios)
                checked["shrunk"] += 1
    assert checked["grown"] >= 3 and checked["shrunk"] >= 1, checked

    interrupt_env_step(300)
    with pytest.raises(TrainingInterrupted):
        train(tmp_path / "split", tc, env_cfg, progress=False)
    interrupt_env_step(None)
    tc2, env_cfg2 = load_train_config(tmp_path / "split" / "config.toml")
    assert tc2.constraint == "passive" and tc2.constraint_ratio == 0.5
    train(tmp_path / "split", tc2, env_cfg2, resume=True, progress=False)
    whole = PPO.load(tmp_path / "whole" / "model.zip", device="cpu").policy.state_dict()
    split = PPO.load(tmp_path / "split" / "model.zip", device="cpu").policy.state_dict()
    for k in whole:
        assert np.array_equal(whole[k].numpy(), split[k].numpy()), k
    assert (tmp_path / "split" / CONSTRAINT_FILE).read_text() == (tmp_path / "whole" / CONSTRAINT_FILE).read_text()


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ('constraint = "lagrange"', r"\[train\] constraint: expected one of \('none', 'passive'\)"),
        ("constraint_ratio = 0", r"\[train\] constraint_ratio: expected a number in \(0, 2\] or two .*, got 0"),
        ("constraint_ratio = [1.0, 1.0, 1.0]", r"constraint_ratio: expected a number .*, got \[1.0, 1.0, 1.0\]"),
        ("constraint_ratio = [1.0, true]", r"constraint_ratio: expected a number .*, got \[1.0, True\]"),
        ("constraint_lr = -1.0", r"\[train\] constraint_lr: expected a positive number, got -1.0"),
    ],
)
def test_bad_constraint_settings_are_refused(tmp_path, line: str, message: str) -> None:
    cfg_file = tmp_path / "run.toml"
    cfg_file.write_text(f"[train]\n{line}\n")
    with pytest.raises(ConfigError, match=message):
        load_train_config(cfg_file)
