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
recipe = "ppo"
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
# The 7-level table the agreement thresholds below were measured with (0.5 A apart; at the
# default's 0.2 A neighbouring labels are closer and this budget's fit agrees on 0.83).
current_levels_a = [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
"""


def test_teacher_labels_follow_the_teacher_and_its_gains() -> None:
    cfg = default_config()
    cfg["env"]["observation"] = "paper+current+wheel_acc"
    batch = _core.EnvBatch(cfg, 8, 1)
    levels = batch.teacher_levels("lqr-clipped")
    assert levels.dtype == np.int64 and levels.shape == (8,)
    assert np.all((levels >= 0) & (levels < len(cfg["env"]["current_levels_a"])))
    seen = set()
    for _ in range(200):
        seen.update(batch.teacher_levels("lqr-clipped").tolist())
        batch.step(batch.teacher_levels("lqr-clipped"))
    assert len(seen) >= 3  # the law modulates the current, it is not stuck at one level
    known = r"lqr-clipped, linear-clipped, skyhook-passive, lqr-rollout"
    with pytest.raises(ValueError, match=rf'teacher: unknown law "x" \(use one of {known}\)'):
        batch.teacher_levels("x")


def test_rollout_teacher_labels_are_reproducible_whatever_the_threads() -> None:
    cfg = default_config()
    cfg["sim"].update(control_period_s=0.005, substeps=10)
    cfg["control"].update(rollout_horizon_s=0.1, rollout_samples=2)
    batches = [_core.EnvBatch(cfg, 6, 3, num_threads=n) for n in (1, 2)]
    departs = 0
    for _ in range(40):
        labels = [b.teacher_levels("lqr-rollout") for b in batches]
        np.testing.assert_array_equal(labels[0], labels[1])
        n_levels = len(cfg["env"]["current_levels_a"])
        assert labels[0].dtype == np.int64 and np.all((labels[0] >= 0) & (labels[0] < n_levels))
        departs += int((labels[0] != batches[0].teacher_levels("lqr-clipped")).sum())
        for b in batches:
            b.step(labels[0])
    assert 0 < departs < 240  # it improves on its base law, it does not ignore it
    bad = dict(cfg, control={**cfg["control"], "rollout_samples": 0})
    with pytest.raises(ValueError, match=r"\[control\] rollout_samples"):
        _core.EnvBatch(bad, 2, 1)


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
    # The teacher was tuned for the run's reward (warm_start_tune is true in the "ppo" recipe).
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


ROLLOUT_TOML = """
[train]
warm_start = "lqr-rollout"
warm_start_decisions = 24000
warm_start_rounds = 2
warm_start_epochs = 60
timesteps = 64
n_steps = 16
batch_size = 64
n_epochs = 1
num_envs = 4
control_period_s = 0.005
[control]
rollout_horizon_s = 0.05
rollout_samples = 2
rollout_confirm_samples = 2
"""


def _departures(model_path, env_cfg: dict) -> float:
    """Share of the states of a clipped-LQR drive where the student's level is not the LQR's."""
    from mrd.imitation import _student_levels
    from stable_baselines3 import PPO

    policy = PPO.load(model_path, device="cpu").policy
    batch = _core.EnvBatch(env_cfg, 8, 11)
    differ = 0
    for _ in range(300):
        base = batch.teacher_levels("lqr-clipped")
        differ += int((_student_levels(policy, batch.observations) != base).sum())
        batch.step(base)
    return differ / (300 * 8)


def test_the_departure_weight_makes_the_student_depart_from_the_base_law_more(tmp_path) -> None:
    cfg_file = tmp_path / "run.toml"
    shares = {}
    for weight in (1.0, 8.0):
        text = ROLLOUT_TOML.replace("[control]", f"warm_start_departure_weight = {weight}\n[control]")
        cfg_file.write_text(text)
        tc, env_cfg = load_train_config(cfg_file, seed=5)
        assert tc.warm_start_departure_weight == weight
        model = train(tmp_path / f"w{weight:g}", tc, env_cfg, progress=False)
        report = json.loads((tmp_path / f"w{weight:g}" / "warm_start.json").read_text())
        assert report["departure_weight"] == weight
        # The rollout departs from its base law at some labelled states, not at all of them.
        assert 0.0 < report["departure_share"] < 0.9
        shares[weight] = _departures(model, env_cfg)
    # Weighing the departing labels more makes the student leave the base law's level more often.
    assert shares[8.0] > shares[1.0], shares


def test_the_departure_weight_is_checked_and_changes_nothing_without_a_base_law(tmp_path) -> None:
    cfg_file = tmp_path / "run.toml"
    tiny = RUN_TOML.replace("warm_start_decisions = 60000", "warm_start_decisions = 4000")
    models = []
    for weight in (1.0, 5.0):
        cfg_file.write_text(tiny.replace("[env]", f"warm_start_departure_weight = {weight}\n[env]"))
        tc, env_cfg = load_train_config(cfg_file, seed=2)
        models.append(train(tmp_path / f"w{weight:g}", tc, env_cfg, progress=False))
        report = json.loads((tmp_path / f"w{weight:g}" / "warm_start.json").read_text())
        assert report["departure_share"] is None and report["departure_weight"] == weight
    # The clipped LQR has no base law to depart from: the weight leaves every label at 1.
    from stable_baselines3 import PPO

    pa, pb = (PPO.load(m, device="cpu").policy.state_dict() for m in models)
    assert all(np.array_equal(pa[k].numpy(), pb[k].numpy()) for k in pa)
    for bad in ("0", "-1.0", "nan", '"x"'):
        cfg_file.write_text(f"[train]\nwarm_start_departure_weight = {bad}\n")
        with pytest.raises(ConfigError, match=r"\[train\] warm_start_departure_weight: expected a positive number"):
            load_train_config(cfg_file)


def test_rollout_teacher_costs_rank_the_levels_and_are_reproducible_whatever_the_threads() -> None:
    cfg = default_config()
    cfg["sim"].update(control_period_s=0.005, substeps=10)
    # Without a second look the teacher decides on the same futures the costs average over.
    cfg["control"].update(rollout_horizon_s=0.1, rollout_samples=2, rollout_confirm_samples=0)
    n_levels = len(cfg["env"]["current_levels_a"])
    batches = [_core.EnvBatch(cfg, 6, 3, num_threads=n) for n in (1, 2)]
    departed = 0
    for _ in range(40):
        costs = [b.teacher_costs("lqr-rollout") for b in batches]
        np.testing.assert_array_equal(costs[0], costs[1])
        assert costs[0].dtype == np.float64 and costs[0].shape == (6, n_levels)
        assert np.all(np.isfinite(costs[0]) & (costs[0] > 0))
        labels = batches[0].teacher_levels("lqr-rollout")
        # Where the teacher leaves its base law's level it takes the level it found cheapest.
        away = labels != batches[0].teacher_levels("lqr-clipped")
        np.testing.assert_array_equal(np.argmin(costs[0], axis=1)[away], labels[away])
        departed += int(away.sum())
        for b in batches:
            b.step(labels)
    assert departed > 0
    with pytest.raises(
        ValueError, match=r'teacher_costs: only "lqr-rollout" estimates each level\'s cost, not "lqr-clipped"'
    ):
        batches[0].teacher_costs("lqr-clipped")


def test_soft_cost_targets_share_the_label_among_the_cheap_levels() -> None:
    from mrd.imitation import soft_cost_targets

    costs = np.array([[1.0, 1.0003, 1.01, np.inf], [2.0, 2.0, 2.0, 2.0], [np.inf] * 4, [5.0, 4.0, 4.0012, 9.0]])
    q = soft_cost_targets(costs, 0.0003)
    assert q.dtype == np.float32 and q.shape == costs.shape
    np.testing.assert_allclose(q.sum(axis=1), 1.0, rtol=1e-6)
    # 0.03 % costlier than the cheapest: e^-1 of its share; 1 % costlier or diverged: none.
    np.testing.assert_allclose(q[0, 1] / q[0, 0], np.exp(-1.0), rtol=1e-4)
    assert q[0, 2] < 1e-12 and q[0, 3] == 0.0
    np.testing.assert_allclose(q[1], 0.25)
    np.testing.assert_array_equal(q[2], [1.0, 0.0, 0.0, 0.0])  # nothing finite: no label to learn
    np.testing.assert_allclose(q[3, 2] / q[3, 1], np.exp(-1.0), rtol=1e-4)
    # A hotter label spreads over more levels: e^-1 of the cheapest one's share for 1 % at 0.01.
    hot = soft_cost_targets(costs, 0.01)
    np.testing.assert_allclose(hot[0, 2] / hot[0, 0], np.exp(-1.0), rtol=1e-4)


def test_cost_labels_fit_a_student_to_the_cheap_levels(tmp_path) -> None:
    cfg_file = tmp_path / "run.toml"
    regrets = {}
    for temperature in (0.0003, 1.0):
        text = ROLLOUT_TOML.replace(
            "[control]", f'warm_start_labels = "costs"\nwarm_start_cost_temperature = {temperature}\n[control]'
        )
        cfg_file.write_text(text)
        tc, env_cfg = load_train_config(cfg_file, seed=5)
        train(tmp_path / f"t{temperature:g}", tc, env_cfg, progress=False)
        report = json.loads((tmp_path / f"t{temperature:g}" / "warm_start.json").read_text())
        assert report["cost_temperature"] == temperature
        assert 0.0 < report["departure_share"] < 0.9
        regrets[temperature] = report["rounds"][-1]["fit_regret"]
    # Sharp targets make the student pick levels near the cheapest; at a temperature far above
    # every regret the targets are nearly uniform and only their slight tilt orders its picks
    # (measured: 0.050 % and 0.133 % above the cheapest level's cost).
    assert 0.0 <= regrets[0.0003] < 0.5 * regrets[1.0], regrets


def test_cost_labels_are_checked(tmp_path) -> None:
    cfg_file = tmp_path / "run.toml"
    positive = r"\[train\] warm_start_cost_temperature: expected a positive number"
    cases = {
        'warm_start_labels = "values"': r"\[train\] warm_start_labels: expected one of \('levels', 'costs'\)",
        'warm_start = "lqr-clipped"\nwarm_start_labels = "costs"': (
            r"\[train\] warm_start_labels = \"costs\": only \('lqr-rollout',\) .* not warm_start = 'lqr-clipped'"
        ),
        "warm_start_cost_temperature = 0": positive,
        "warm_start_cost_temperature = nan": positive,
        'warm_start_cost_temperature = "hot"': positive,
    }
    for text, message in cases.items():
        cfg_file.write_text(f"[train]\n{text}\n")
        with pytest.raises(ConfigError, match=message):
            load_train_config(cfg_file)


def test_draws_labels_are_the_level_nearest_the_mean_of_independent_draws() -> None:
    from mrd.imitation import draws_labels

    cfg = default_config()
    cfg["sim"].update(control_period_s=0.005, substeps=10)
    cfg["damper"]["current_lag_s"] = 0.01
    cfg["control"].update(rollout_horizon_s=0.1, rollout_samples=2, rollout_confirm_samples=2, rollout_seed=5)
    table = np.asarray(cfg["env"]["current_levels_a"])
    batch = _core.EnvBatch(cfg, 6, 3)
    # The same envs with each draw's teacher, by hand: rollout seeds 5, 6, 7.
    copies = []
    for k in range(3):
        drawn = {**cfg, "control": {**cfg["control"], "rollout_seed": 5 + k}}
        copies.append(_core.EnvBatch(drawn, 6, 3))
    disagreements = 0
    for _ in range(40):
        labels = draws_labels(batch, "lqr-rollout", cfg, 3)
        picks = np.stack([c.teacher_levels("lqr-rollout") for c in copies])
        disagreements += int((picks != picks[0]).any(axis=0).sum())
        mean_a = table[picks].mean(axis=0)
        want = np.array([min(range(len(table)), key=lambda j, m=m: (abs(table[j] - m), j)) for m in mean_a])
        np.testing.assert_array_equal(labels, want)
        assert labels.dtype == np.int64
        # One draw is the teacher itself, and the batch's teacher is its own again afterwards.
        np.testing.assert_array_equal(draws_labels(batch, "lqr-rollout", cfg, 1), picks[0])
        np.testing.assert_array_equal(batch.teacher_levels("lqr-rollout"), picks[0])
        for b in (batch, *copies):
            b.step(labels)
    # The draws part at some states, so the mean is not any one draw's level everywhere.
    assert disagreements > 0


def test_teacher_draws_reach_warm_start_json_and_are_checked(tmp_path) -> None:
    cfg_file = tmp_path / "run.toml"
    cfg_file.write_text(ROLLOUT_TOML.replace("[control]", "warm_start_teacher_draws = 2\n[control]"))
    tc, env_cfg = load_train_config(cfg_file, seed=5)
    assert tc.warm_start_teacher_draws == 2
    train(tmp_path / "d2", tc, env_cfg, progress=False)
    report = json.loads((tmp_path / "d2" / "warm_start.json").read_text())
    assert report["teacher_draws"] == 2 and 0.0 < report["student_agreement"] <= 1.0
    whole = r"\[train\] warm_start_teacher_draws: expected an integer in \[1, 16\]"
    cases = {
        "warm_start_teacher_draws = 0": whole,
        "warm_start_teacher_draws = 17": whole,
        "warm_start_teacher_draws = 2.5": whole,
        'warm_start_teacher_draws = "3"': whole,
        "warm_start_teacher_draws = true": whole,
        'warm_start = "lqr-clipped"\nwarm_start_teacher_draws = 3': (
            r"warm_start_teacher_draws = 3: only \('lqr-rollout',\) draw road futures, not warm_start = 'lqr-clipped'"
        ),
        'warm_start_labels = "costs"\nwarm_start_teacher_draws = 2': (
            r"warm_start_teacher_draws = 2: averages level labels; warm_start_labels = \"costs\""
        ),
    }
    for text, message in cases.items():
        cfg_file.write_text(f"[train]\n{text}\n")
        with pytest.raises(ConfigError, match=message):
            load_train_config(cfg_file)


def test_the_linear_teacher_and_the_rollouts_base_follow_the_config() -> None:
    """``linear-clipped`` labels the LQR's levels at the LQR's own gain and others at another
    gain; ``lqr-rollout``'s base law is ``[control] rollout_base_law``, so a warm start weighs
    the departures from that law, and tunes ``lqr-clipped`` (the rollout's cost, and the start
    of the linear search) with it."""
    from mrd.imitation import base_law_of, tuned_laws
    from mrd.tuning import LINEAR_GAIN_KEYS

    cfg = default_config()
    cfg["env"]["observation"] = "paper+current+wheel_acc"
    cfg["control"].update(zip(LINEAR_GAIN_KEYS, _core.lqr_gain(cfg), strict=True))
    batch = _core.EnvBatch(cfg, 8, 1)
    differ = 0
    for _ in range(100):
        lqr = batch.teacher_levels("lqr-clipped")
        assert np.array_equal(batch.teacher_levels("linear-clipped"), lqr)
        batch.step(lqr)
    other = {sec: dict(v) for sec, v in cfg.items()}
    other["control"]["linear_gain_body_vel_nspm"] = 4 * cfg["control"]["linear_gain_body_vel_nspm"]
    batch.set_teachers(other)
    for _ in range(100):
        lqr = batch.teacher_levels("lqr-clipped")
        differ += int((batch.teacher_levels("linear-clipped") != lqr).sum())
        batch.step(lqr)
    assert differ > 0
    assert base_law_of("lqr-rollout", cfg) == "lqr-clipped"
    cfg["control"]["rollout_base_law"] = "linear-clipped"
    assert base_law_of("lqr-rollout", cfg) == "linear-clipped"
    assert base_law_of("skyhook-passive", cfg) is None
    assert tuned_laws("linear-clipped") == ("lqr-clipped", "linear-clipped")
    assert tuned_laws("lqr-clipped") == ("lqr-clipped",)
