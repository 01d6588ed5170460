"""The RL environment: determinism, batching, reward, randomisation, API contracts."""

from __future__ import annotations

import csv
import math
import warnings
from pathlib import Path

import gymnasium as gym
import mrd
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from mrd import _core, default_config
from mrd.env import OBSERVATION_KINDS, OBSERVATION_SCALE, REWARD_TERMS, QuarterCarEnv, QuarterCarVectorEnv
from mrd.simulate import simulate
from scipy.stats import kstest

SHORT = {"episode_duration_s": 0.15, "warmup_s": 0.05}


def _rollout(batch: _core.EnvBatch, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n = batch.num_envs
    obs, rew, fin = [], [], []
    for _ in range(steps):
        batch.step(rng.integers(0, 7, size=n))
        obs.append(batch.observations.copy())
        rew.append(batch.rewards.copy())
        fin.append(np.where(batch.truncated[:, None], batch.final_observations, 0))
    return np.array(obs), np.array(rew), np.array(fin)


def _config(**env):
    cfg = default_config()
    cfg["env"].update(SHORT | env)
    return cfg


def test_two_seeded_rollouts_identical_to_the_bit() -> None:
    a = _core.EnvBatch(_config(randomization=0.2), 6, 11)
    b = _core.EnvBatch(_config(randomization=0.2), 6, 11)
    ra, rb = _rollout(a, 400, 1), _rollout(b, 400, 1)
    for x, y in zip(ra, rb, strict=True):
        assert x.tobytes() == y.tobytes()
    c = _core.EnvBatch(_config(randomization=0.2), 6, 12)
    assert not np.array_equal(ra[0], _rollout(c, 400, 1)[0])


def test_thread_count_and_batch_size_do_not_change_bits() -> None:
    cfg = _config(randomization=0.2, road_classes="BCD")
    one = _core.EnvBatch(cfg, 160, 5, num_threads=1)
    two = _core.EnvBatch(cfg, 160, 5, num_threads=2)
    assert two.num_threads == 2
    r1, r2 = _rollout(one, 350, 3), _rollout(two, 350, 3)
    for x, y in zip(r1, r2, strict=True):
        assert x.tobytes() == y.tobytes()
    # Env i's stream does not depend on the batch size: the first 5 envs of a 160-env batch
    # equal a 5-env batch stepped with the same actions.
    small = _core.EnvBatch(cfg, 5, 5)
    big = _core.EnvBatch(cfg, 160, 5)
    rng = np.random.default_rng(0)
    for _ in range(350):
        acts = rng.integers(0, 7, size=160)
        small.step(acts[:5])
        big.step(acts)
        assert small.observations.tobytes() == big.observations[:5].tobytes()
        assert small.rewards.tobytes() == big.rewards[:5].tobytes()


def test_vector_env_equals_single_envs_stepped_alone() -> None:
    n, seed = 4, 21
    venv = QuarterCarVectorEnv(n, randomization=0.2, **SHORT)
    singles = [QuarterCarEnv(env_index=i, randomization=0.2, **SHORT) for i in range(n)]
    obs_v, _ = venv.reset(seed=seed)
    obs_s = np.array([e.reset(seed=seed)[0] for e in singles])
    assert obs_v.tobytes() == obs_s.tobytes()
    rng = np.random.default_rng(2)
    ended = 0
    for _ in range(400):
        acts = rng.integers(0, 7, size=n)
        obs_v, rew_v, _, trunc_v, info = venv.step(acts)
        for i, e in enumerate(singles):
            o, r, _, tr, _ = e.step(acts[i])
            assert r == rew_v[i]
            assert tr == trunc_v[i]
            if tr:
                ended += 1
                assert info["_final_obs"][i]
                assert info["final_obs"][i].tobytes() == o.tobytes()
                assert info["final_info"][i]["length"] == 150
                o, _ = e.reset()
            assert o.tobytes() == obs_v[i].tobytes()
    assert ended == 8


def test_reward_equals_sum_of_terms_exactly() -> None:
    batch = _core.EnvBatch(_config(), 16, 3)
    rng = np.random.default_rng(4)
    for _ in range(200):
        batch.step(rng.integers(0, 7, size=16))
        t = batch.terms
        total = ((t[:, 0] + t[:, 1]) + t[:, 2]) + t[:, 3]
        assert total.tobytes() == batch.rewards.tobytes()
        assert np.all(t[:, 0] == 5.0) and np.all(t[:, 1:] <= 0)
    env = QuarterCarEnv()
    env.reset(seed=0)
    _, r, _, _, info = env.step(3)
    terms = list(info["reward_terms"].values())
    assert r == ((terms[0] + terms[1]) + terms[2]) + terms[3]


def test_randomisation_within_bounds_and_uniform() -> None:
    nominal = default_config()["car"]
    batch = _core.EnvBatch(_config(randomization=0.2), 3000, 9)
    setups = batch.setups()
    scales = np.array([s["car_scale"] for s in setups])
    assert scales.min() >= 0.8 and scales.max() < 1.2
    for j in range(4):
        p = kstest(scales[:, j], "uniform", args=(0.8, 0.4)).pvalue
        assert p > 1e-3, f"component {j}: KS p = {p}"
    assert np.corrcoef(scales.T)[np.triu_indices(4, 1)].max() < 0.1
    s0 = setups[0]
    assert s0["sprung_mass_kg"] == nominal["sprung_mass_kg"] * s0["car_scale"][0]
    assert s0["tire_stiffness_npm"] == nominal["tire_stiffness_npm"] * s0["car_scale"][3]
    # Without randomisation every episode uses the nominal car.
    plain = _core.EnvBatch(_config(), 50, 9)
    assert all(s["car_scale"] == [1.0] * 4 for s in plain.setups())
    # Road classes are drawn from the configured set.
    mixed = _core.EnvBatch(_config(road_classes="BD"), 400, 1)
    classes = [s["road_class"] for s in mixed.setups()]
    assert set(classes) == {"B", "D"} and 150 < classes.count("B") < 250


@pytest.mark.parametrize(
    ("actions", "message"),
    [
        (np.zeros(5, dtype=np.int64), r"expected shape \(4,\), got \(5,\)"),
        (np.zeros(4, dtype=np.float64), r"expected an int64 or int32 array of shape \(4,\), got dtype float64"),
        (np.zeros((4, 1), dtype=np.int64), r"expected an int64 or int32 array"),
        (np.array([0, 1, 16, 2]), r"actions\[2\] = 16 is out of range 0..16"),
        (np.array([0, -1, 0, 2]), r"actions\[1\] = -1 is out of range"),
        ([0, 1, 2, 3], r"expected an int64 or int32 array"),
    ],
)
def test_bad_actions_raise_value_error(actions, message) -> None:
    venv = QuarterCarVectorEnv(4)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        venv.step(actions)


def test_single_env_rejects_bad_actions() -> None:
    env = QuarterCarEnv()
    env.reset(seed=0)
    for bad in (1.0, True, "2", np.array([1, 2])):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    with pytest.raises(ValueError, match="out of range"):
        env.step(16)


def test_gymnasium_make_passes_env_checker_without_warnings() -> None:
    env = gym.make(mrd.ENV_ID)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    obs, _ = env.reset(seed=1)
    assert obs.dtype == np.float32 and obs.shape == (6,)  # the default paper+current+wheel_acc
    assert env.action_space.n == 16  # the default table: 0 to 3 A, 0.2 A apart


def test_vector_env_spaces_and_metadata() -> None:
    venv = QuarterCarVectorEnv(3)
    assert venv.single_observation_space.shape == (6,)
    assert venv.single_action_space.n == 16
    assert venv.observation_space.shape == (3, 6)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    assert venv.current_levels_a == [round(0.2 * k, 1) for k in range(16)]
    assert len(OBSERVATION_SCALE) == 7  # the longest kind, paper+current+wheel_acc+coil_current


def test_observation_kinds_are_prefixes_of_one_vector() -> None:
    """Every kind observes a prefix of the same vector: the paper's four, then the previous
    commanded current (0 A after the warm-up, then the level of the last action) and the wheel
    acceleration, whose sum with the body's, mass-weighted, is minus the dynamic tire load."""
    obs = {}
    for kind, n in OBSERVATION_KINDS.items():
        venv = QuarterCarVectorEnv(2, observation=kind)
        assert venv.single_observation_space.shape == (n,)
        o0, _ = venv.reset(seed=3)
        o1, *_ = venv.step(np.array([15, 5]))
        o2, *_ = venv.step(np.array([5, 10]))
        obs[kind] = (o0, o1, o2)
    full = obs["paper+current+wheel_acc+coil_current"]
    for kind, n in OBSERVATION_KINDS.items():
        for a, b in zip(obs[kind], full, strict=True):
            np.testing.assert_array_equal(a, b[:, :n])
    scale = OBSERVATION_SCALE[4]
    np.testing.assert_array_equal(full[0][:, 4], [0.0, 0.0])
    np.testing.assert_array_equal(full[1][:, 4] * scale, [3.0, 1.0])
    np.testing.assert_array_equal(full[2][:, 4] * scale, [1.0, 2.0])
    # Without a coil lag the current in the coil is the one commanded over the last period.
    for o in full:
        np.testing.assert_array_equal(o[:, 6], o[:, 4])
    # The tire load seen through the two accelerometers gives the reward's tire-load term when
    # the period has one substep: the reward charges the trapezoid rule over the period, whose
    # ends are the samples of the last observation and of this one (the tire load does not jump
    # when the current does).
    one = default_config()
    one["sim"]["substeps"] = 1
    venv = QuarterCarVectorEnv(1, config=one, observation="paper+current+wheel_acc")
    o, _ = venv.reset(seed=5)
    cfg = venv.config
    m_s, m_u = cfg["car"]["sprung_mass_kg"], cfg["car"]["unsprung_mass_kg"]
    f_bar, k3 = cfg["reward"]["tire_load_scale_n"], cfg["reward"]["tire_load_weight"]
    tire_term = REWARD_TERMS.index("dynamic_tire_load")

    def penalty(o: np.ndarray) -> float:
        y = -(m_s * float(o[0, 0]) * OBSERVATION_SCALE[0] + m_u * float(o[0, 5]) * OBSERVATION_SCALE[5]) / f_bar
        return abs(y) if cfg["reward"]["form"] == "absolute" else y * y

    before = penalty(o)
    for a in (0, 3, 6, 2):
        o, _, _, _, info = venv.step(np.array([a]))
        term = float(info["reward_terms"][0, tire_term])
        assert term != 0.0
        after = penalty(o)
        assert -k3 * 0.5 * (before + after) == pytest.approx(term, rel=1e-4)
        before = after


def test_road_class_scaling_weighs_every_class_alike() -> None:
    # The linear passive car on class B, C and D roads of one seed: every output doubles per
    # class, so with the scales doubled too the reward is the same to the bit.
    def mean_reward(road: str, scaling: str) -> float:
        cfg = mrd.default_config()
        cfg["reward"]["scaling"] = scaling
        return simulate("passive", road_class=road, duration_s=4.0, seed=3, config=cfg).metrics["mean_reward"]

    scaled = [mean_reward(r, "road_class") for r in "BCD"]
    assert scaled[0] == scaled[1] == scaled[2]
    fixed = [mean_reward(r, "fixed") for r in "BCD"]
    assert fixed[1] == scaled[1]  # class C is the reference
    assert fixed[0] > fixed[1] > fixed[2]  # fixed scales: rough roads cost more
    cfg = mrd.default_config()
    cfg["reward"]["scaling"] = "per_class"
    message = r'\[reward\] scaling: unknown scaling "per_class" \(use one of fixed, road_class\)'
    with pytest.raises(mrd.ConfigError, match=message):
        simulate("passive", duration_s=1.0, config=cfg)


def test_unknown_observation_kind_is_refused() -> None:
    with pytest.raises(mrd.ConfigError, match=r'\[env\] observation: unknown kind "x" \(use one of paper, '):
        QuarterCarVectorEnv(1, observation="x")


def test_configurable_level_table_and_episode_length() -> None:
    venv = QuarterCarVectorEnv(2, current_levels_a=[0.0, 3.0], episode_duration_s=0.01, warmup_s=0.0)
    venv.reset(seed=0)
    for k in range(10):
        _, _, _, trunc, info = venv.step(np.array([0, 1]))
        assert info["current_a"].tolist() == [0.0, 3.0]
        assert trunc.tolist() == [k == 9] * 2


def test_divergence_is_an_error_naming_the_env() -> None:
    cfg = _config()
    cfg["sim"].update(integrator="rk4", substeps=1)  # explicit RK4 at 1 ms is unstable here
    with pytest.raises(RuntimeError, match=r"env \d+ diverged at t = .* body"):
        batch = _core.EnvBatch(cfg, 3, 0)
        for _ in range(2000):
            batch.step(np.full(3, 6))


def test_bad_env_config() -> None:
    with pytest.raises(mrd.ConfigError, match=r"\[env\] randomization: is out of range"):
        QuarterCarEnv(randomization=1.5)
    with pytest.raises(mrd.ConfigError, match=r"\[env\] current_levels_a: is out of range"):
        QuarterCarEnv(current_levels_a=[0.0, 4.0])
    with pytest.raises(mrd.ConfigError, match=r"road class"):
        QuarterCarEnv(road_classes="BX")
    with pytest.raises(mrd.ConfigError, match=r"unknown \[env\] key 'episodes'"):
        QuarterCarEnv(episodes=3)


def test_golden_trajectory_reproduced_exactly() -> None:
    path = Path(__file__).parent / "data" / "golden_env.csv"
    lines = path.read_text().splitlines()
    header = dict(kv.split("=") for kv in lines[0].lstrip("# ").split(";")[0].split())
    cfg = default_config()
    cfg["env"].update(
        episode_duration_s=int(header["episode_steps"]) * 1e-3,
        warmup_s=int(header["warmup_steps"]) * 1e-3,
        randomization=float(header["randomization"]),
        road_classes=header["road_classes"],
        observation="paper",
    )
    cfg["reward"].update(
        deflection_scale_m=float(header["deflection_scale_m"]),
        tire_load_scale_n=float(header["tire_load_scale_n"]),
        form="absolute",
    )
    seed = int(header["seed"])
    env = _core.Env(cfg, seed, int(header["index"]))
    env.reset(seed)
    rows = list(csv.DictReader(lines[1:]))
    assert len(rows) == 500
    for row in rows:
        obs, reward, _, trunc, terms, current = env.step(int(row["action"]))
        assert [float(x) for x in obs] == [float(row[f"obs{j}"]) for j in range(4)]
        assert reward == float(row["reward"])
        assert terms.tolist() == [float(row[f"term{j}"]) for j in range(4)]
        assert current == float(row["current_a"]) and trunc == (row["truncated"] == "1")
        if trunc:
            env.reset(None)


def test_divergence_during_reset_is_an_error_not_nan() -> None:
    cfg = default_config()
    cfg["sim"].update(integrator="rk4", control_period_s=0.05, substeps=1)
    with pytest.raises(RuntimeError, match="diverged"):
        QuarterCarEnv(config=cfg)
    with pytest.raises(RuntimeError, match="diverged"):
        QuarterCarVectorEnv(2, config=cfg)
    with pytest.raises(RuntimeError, match="diverged"):
        mrd.simulate("passive", config=cfg, duration_s=1.0)


def test_bad_constructor_arguments() -> None:
    for bad in (-1, 2.5, 0):
        with pytest.raises(mrd.ConfigError, match="num_envs"):
            QuarterCarVectorEnv(bad)
    with pytest.raises(mrd.ConfigError, match="env_index"):
        QuarterCarEnv(env_index=-1)
    env = QuarterCarEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="out of range"):
        env.step(2**70)


def test_the_coil_current_lags_the_commanded_one() -> None:
    # [damper] current_lag_s is a first-order lag updated exactly: after one 5 ms period at
    # 3 A from 0 A, the coil carries 3 (1 - exp(-T / tau)) A, and the observation says so while
    # its previous-current component says 3 A.
    cfg = default_config()
    cfg["sim"].update(control_period_s=0.005, substeps=10)
    cfg["damper"]["current_lag_s"] = 0.01
    venv = QuarterCarVectorEnv(1, config=cfg, observation="paper+current+wheel_acc+coil_current")
    venv.reset(seed=2)
    top = len(venv.current_levels_a) - 1
    o1, *_ = venv.step(np.array([top]))
    commanded = venv.current_levels_a[top]
    assert float(o1[0, 4]) * OBSERVATION_SCALE[4] == pytest.approx(commanded)
    want = commanded * (1.0 - math.exp(-0.005 / 0.01))
    assert float(o1[0, 6]) * OBSERVATION_SCALE[6] == pytest.approx(want, rel=1e-6)
    o2, *_ = venv.step(np.array([0]))
    assert float(o2[0, 6]) * OBSERVATION_SCALE[6] == pytest.approx(want * math.exp(-0.5), rel=1e-6)
