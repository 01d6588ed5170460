"""The issue-11 baselines (Skyhook with a passive part, Mixed Skyhook-ADD, clipped-optimal LQR)
and the non-causal preview-optimal bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mrd import _core
from mrd.config import ConfigError, default_config, validate
from mrd.simulate import CONTROLLERS, PREVIEW_WEIGHTINGS, preview_bound, simulate
from mrd.tuning import (
    GAIN_SEARCHES,
    LINEAR_GAIN_KEYS,
    OBJECTIVES,
    SEARCH_PASSIVE_MARGIN,
    GainPoint,
    search_linear_gain,
    tune_baselines,
)
from scipy.linalg import solve_continuous_are

NEW = (
    "skyhook-passive",
    "skyhook-passive-ideal",
    "sh-add",
    "sh-add-ideal",
    "lqr-clipped",
    "lqr-clipped-ideal",
    "linear-clipped",
    "linear-clipped-ideal",
)


def agents_config() -> dict:
    """The agents' 5 ms control period (what the bound's speed target is stated at)."""
    cfg = default_config()
    cfg["sim"].update(control_period_s=0.005, substeps=_core.substeps_for_period(0.005))
    return cfg


def test_lqr_gain_matches_scipy_care() -> None:
    cfg = default_config()
    cfg["control"].update(lqr_deflection_weight=0.7, lqr_tire_load_weight=0.2, lqr_force_weight=0.05)
    car = cfg["car"]
    ms, mu, ks, kt = (
        car[k] for k in ("sprung_mass_kg", "unsprung_mass_kg", "suspension_stiffness_npm", "tire_stiffness_npm")
    )
    s = _core.objective_scales()
    w = cfg["control"]
    # x = [zs - zu, zs', zu - zr, zu'], u = damper force (down on the body).
    a = np.array([[0, 1, 0, -1], [-ks / ms, 0, 0, 0], [0, 0, 0, 1], [ks / mu, 0, -kt / mu, 0]], dtype=float)
    b = np.array([[0], [-1 / ms], [0], [1 / mu]])
    c = np.array([[-ks / ms, 0, 0, 0]])  # body acc = c x + d u
    d = np.array([[-1 / ms]])
    wa = w["lqr_body_acc_weight"] / s["body_acc_mps2"] ** 2
    q = wa * c.T @ c + np.diag(
        [
            w["lqr_deflection_weight"] / s["deflection_m"] ** 2,
            0,
            w["lqr_tire_load_weight"] * kt**2 / s["tire_load_n"] ** 2,
            0,
        ]
    )
    n = wa * c.T @ d
    r = wa * d.T @ d + w["lqr_force_weight"] / s["damper_force_n"] ** 2
    p = solve_continuous_are(a, b, q, r, s=n)
    k_ref = np.linalg.solve(r, b.T @ p + n.T).ravel()
    k = np.array(_core.lqr_gain(cfg))
    np.testing.assert_allclose(k, k_ref, rtol=1e-7)
    assert np.all(np.linalg.eigvals(a - b @ k[None, :]).real < 0)


@pytest.mark.parametrize("name", NEW)
def test_new_controllers_run_and_are_deterministic(name: str) -> None:
    assert name in CONTROLLERS
    a = simulate(name, road_class="D", duration_s=5.0, seed=3)
    b = simulate(name, road_class="D", duration_s=5.0, seed=3)
    assert a.metrics == b.metrics
    assert np.isfinite(a.metrics["rms_body_acc_mps2"]) and a.metrics["samples"] == 5000
    assert a.metrics["mean_current_a"] > 0.0  # the law does switch the damper
    # The reward is the env's: C minus non-negative terms.
    assert a.metrics["mean_reward"] < default_config()["reward"]["constant"]


def test_gains_change_the_new_laws() -> None:
    def acc(name: str, **control: float) -> float:
        cfg = default_config()
        cfg["control"].update(control)
        return simulate(name, road_class="C", duration_s=5.0, seed=2, config=cfg).metrics["rms_body_acc_mps2"]

    assert acc("skyhook-passive-ideal", passive_part_nspm=0.0) != acc("skyhook-passive-ideal", passive_part_nspm=900.0)
    assert acc("sh-add", add_crossover_radps=3.0) != acc("sh-add", add_crossover_radps=40.0)
    assert acc("lqr-clipped", lqr_deflection_weight=0.03) != acc("lqr-clipped", lqr_deflection_weight=3.0)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("passive_part_nspm", -1.0, "[control] passive_part_nspm"),
        ("add_crossover_radps", float("nan"), "[control] add_crossover_radps"),
        ("lqr_tire_load_weight", -0.5, "[control] lqr_tire_load_weight"),
        ("preview_horizon_s", 9.0, "[control] preview_horizon_s"),
        ("preview_replan_s", 1.0, "[control] preview_replan_s"),
        ("preview_sweeps", 0, "[control] preview_sweeps"),
    ],
)
def test_bad_new_keys_name_the_key(key: str, value: float, message: str) -> None:
    cfg = default_config()
    cfg["control"][key] = value
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        validate(cfg)


def test_lqr_without_a_stabilising_solution_is_refused() -> None:
    cfg = default_config()
    cfg["control"].update(lqr_deflection_weight=0.0, lqr_tire_load_weight=0.0, lqr_force_weight=0.0)
    with pytest.raises(ConfigError, match=r"\[control\] lqr_deflection_weight"):
        simulate("lqr-clipped", duration_s=1.0, config=cfg)
    cfg["control"].update(lqr_body_acc_weight=0.0)
    with pytest.raises(ConfigError, match=r"\[control\] lqr_force_weight"):
        validate(cfg)


def test_bound_is_deterministic_and_beats_every_causal_baseline_on_comfort() -> None:
    cfg = agents_config()
    kw = {"road_class": "C", "duration_s": 8.0, "seed": 4, "config": cfg}
    a = preview_bound("comfort", **kw)
    assert a.metrics == preview_bound("comfort", **kw).metrics
    bound = a.metrics["rms_body_acc_mps2"]
    for name in CONTROLLERS:
        m = simulate(name, **kw).metrics
        assert bound < m["rms_body_acc_mps2"], name


def test_causal_mpc_is_a_causal_controller_the_bound_beats() -> None:
    cfg = agents_config()
    kw = {"road_class": "C", "duration_s": 6.0, "seed": 5, "config": cfg}
    mpc = preview_bound("comfort", causal=True, **kw)
    assert mpc.controller == "mpc-causal[comfort]"
    assert mpc.metrics == preview_bound("comfort", causal=True, **kw).metrics
    bound = preview_bound("comfort", **kw)
    assert bound.controller == "preview-optimal[comfort]"
    # Knowing the road ahead is worth something: the bound is more comfortable.
    assert bound.metrics["rms_body_acc_mps2"] < mpc.metrics["rms_body_acc_mps2"]
    # With a single level it is that constant-current damper too.
    one = {k: dict(v) for k, v in cfg.items()}
    one["env"]["current_levels_a"] = [1.0]
    assert preview_bound("comfort", causal=True, **{**kw, "config": one}).metrics == (
        simulate("constant", **{**kw, "config": one}).metrics
    )


def test_bound_runs_through_the_mr_damper_and_follows_its_weights() -> None:
    cfg = agents_config()
    kw = {"road_class": "C", "duration_s": 6.0, "seed": 5, "config": cfg}
    comfort = preview_bound("comfort", **kw).metrics
    tire = preview_bound((0.0, 0.0, 1.0), **kw).metrics
    assert tire["rms_dynamic_tire_load_n"] < comfort["rms_dynamic_tire_load_n"]
    assert comfort["rms_body_acc_mps2"] < tire["rms_body_acc_mps2"]
    # Only the env's current levels of the MR damper: 0 A and 3 A bracket the mean current...
    assert 0.0 < comfort["mean_current_a"] < 3.0
    # ... and with a single level the bound is that constant-current MR damper, to the bit.
    one = {k: dict(v) for k, v in cfg.items()}
    one["env"]["current_levels_a"] = [1.0]
    fixed = preview_bound("comfort", **{**kw, "config": one}).metrics
    const = simulate("constant", **{**kw, "config": one}).metrics
    assert fixed == const
    assert set(PREVIEW_WEIGHTINGS) >= {"comfort", "balanced"}
    with pytest.raises(ConfigError, match="weights"):
        preview_bound("fastest", **kw)
    with pytest.raises(ConfigError, match="weights"):
        preview_bound((0.0, 0.0, 0.0), **kw)
    with pytest.raises(ConfigError, match="duration_s"):
        preview_bound("comfort", duration_s=1e6)  # more road than it pre-generates


def test_tune_baselines_picks_the_best_point_per_objective() -> None:
    grids = {"sh-add-ideal": {"add_crossover_radps": (3.0, 20.0)}, "skyhook": {"skyhook_nspm": (500.0, 3000.0)}}
    t = tune_baselines(roads="C", seeds=(101,), duration_s=4.0, grids=grids, progress=False)
    for law, pts in t.points.items():
        assert len(pts) == 2
        assert t.best["comfort"][law] == min(pts, key=lambda p: p.relative_body_acc).gains
        assert t.best["reward"][law] == max(pts, key=lambda p: p.mean_reward).gains
        better = [p for p in pts if p.worst_relative_deflection < 1 and p.worst_relative_tire_load < 1]
        if better:
            assert t.best["all-better"][law] == min(better, key=lambda p: p.relative_body_acc).gains
        else:
            assert law not in t.best["all-better"]
    cfg = t.config_for("skyhook", "comfort")
    assert cfg["control"]["skyhook_nspm"] == t.best["comfort"]["skyhook"]["skyhook_nspm"]
    with pytest.raises(ValueError, match="no gain grid or search for passive"):
        tune_baselines(laws=("passive",), progress=False)


def test_the_all_better_objective_keeps_only_gains_better_than_passive() -> None:
    """Of two LQR weightings, the comfort one raises tire load above passive and the
    tire-weighted one does not: ``all-better`` takes the second although it is less
    comfortable, and a law whose every point is worse than passive gets no entry."""
    grids = {
        "lqr-clipped": {
            "lqr_deflection_weight": (0.1,),
            "lqr_tire_load_weight": (0.0, 3.0),
            "lqr_force_weight": (0.1,),
        },
        "skyhook-ideal": {"skyhook_nspm": (8000.0,)},
    }
    t = tune_baselines(roads="CD", seeds=(101,), duration_s=10.0, grids=grids, progress=False)
    comfort, handling = t.points["lqr-clipped"]
    assert comfort.worst_relative_tire_load > 1 > handling.worst_relative_tire_load
    assert handling.worst_relative_deflection < 1 and handling.better_than_passive
    assert comfort.relative_body_acc < handling.relative_body_acc
    assert t.best["comfort"]["lqr-clipped"] == comfort.gains
    assert t.best["all-better"]["lqr-clipped"] == handling.gains
    (sky,) = t.points["skyhook-ideal"]
    assert not sky.better_than_passive and "skyhook-ideal" not in t.best["all-better"]
    assert set(t.best) == set(OBJECTIVES)


def _perturbed(f: list[float]) -> dict:
    cfg = default_config()
    keys = ("sprung_mass_kg", "unsprung_mass_kg", "suspension_stiffness_npm", "tire_stiffness_npm")
    for key, x in zip(keys, f, strict=True):
        cfg["car"][key] = float(cfg["car"][key]) * x
    return cfg


@pytest.mark.parametrize("name", ["passive", "skyhook-passive", "sh-add", "lqr-clipped"])
def test_car_scales_perturb_the_plant_and_keep_the_design(name: str) -> None:
    """``car_scales`` changes the simulated car only. A law without a model is the same
    whichever way the car is perturbed; the LQR keeps the gain solved for the nominal car,
    so it differs from the LQR solved for the perturbed one."""
    f = [1.15, 0.85, 0.9, 1.2]
    run = {"road_class": "C", "duration_s": 5.0, "seed": 4}
    scaled = simulate(name, car_scales=f, **run).metrics
    redesigned = simulate(name, config=_perturbed(f), **run).metrics
    nominal = simulate(name, **run).metrics
    assert simulate(name, car_scales=[1, 1, 1, 1], **run).metrics == nominal
    assert scaled["rms_body_acc_mps2"] != nominal["rms_body_acc_mps2"]
    if name == "lqr-clipped":
        assert scaled["rms_body_acc_mps2"] != redesigned["rms_body_acc_mps2"]
    else:
        assert scaled == redesigned


@pytest.mark.parametrize(
    ("scales", "message"),
    [
        ([1.0, 1.0, 1.0], "car_scales: expected 4 numbers"),
        ([1.0, 1.0, "2", 1.0], "car_scales: expected 4 numbers"),
        ([1.0, True, 1.0, 1.0], "car_scales: expected 4 numbers"),
        ([1.0, 1.0, float("nan"), 1.0], r"car_scales.*suspension_stiffness_npm"),
        ([0.0, 1.0, 1.0, 1.0], r"car_scales.*sprung_mass_kg"),
    ],
)
def test_bad_car_scales_name_the_argument(scales: list, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        simulate("passive", car_scales=scales, duration_s=1.0)


def _with_gain(k: list[float], cfg: dict | None = None) -> dict:
    cfg = default_config() if cfg is None else cfg
    cfg["control"].update(zip(LINEAR_GAIN_KEYS, k, strict=True))
    return cfg


@pytest.mark.parametrize("ideal", [False, True])
def test_linear_clipped_with_the_lqr_gain_is_the_clipped_lqr(ideal: bool) -> None:
    """``linear-clipped`` is the clipped-LQR law with its gain given instead of solved: at the
    LQR's own gain the two runs are identical, and another gain changes the run."""
    suffix = "-ideal" if ideal else ""
    run = {"road_class": "D", "duration_s": 5.0, "seed": 6}
    cfg = default_config()
    cfg["control"].update(lqr_deflection_weight=0.3, lqr_tire_load_weight=0.1)
    lqr = simulate(f"lqr-clipped{suffix}", config=cfg, **run).metrics
    k = _core.lqr_gain(cfg)
    assert simulate(f"linear-clipped{suffix}", config=_with_gain(k, cfg), **run).metrics == lqr
    other = simulate(f"linear-clipped{suffix}", config=_with_gain([2 * k[0], *k[1:]], cfg), **run).metrics
    assert other["rms_body_acc_mps2"] != lqr["rms_body_acc_mps2"]


@pytest.mark.parametrize("key", LINEAR_GAIN_KEYS)
@pytest.mark.parametrize("value", [float("nan"), float("inf"), -5e7, "1"])
def test_a_bad_linear_gain_names_its_key(key: str, value: object) -> None:
    cfg = default_config()
    cfg["control"][key] = value
    with pytest.raises(ConfigError, match=rf"\[control\] {key}"):
        validate(cfg)
    with pytest.raises(ConfigError, match=key):
        simulate("linear-clipped", duration_s=1.0, config=cfg)


def test_the_gain_search_starts_at_its_start_keeps_its_budget_and_is_deterministic() -> None:
    """The search scores the start first, never runs more than its budget, finds a comfort
    gain no worse than the LQR's it starts from (here better: the LQR is not the clipped
    law's optimum), and gives the same points twice."""
    cfg = default_config()
    cfg["sim"].update(control_period_s=0.005, substeps=_core.substeps_for_period(0.005))
    passive = simulate("passive", road_class="C", duration_s=6.0, seed=101, config=cfg).metrics

    def score(gains: dict[str, float]) -> GainPoint:
        c = {k: dict(v) for k, v in cfg.items()}
        c["control"].update(gains)
        m = simulate("linear-clipped", road_class="C", duration_s=6.0, seed=101, config=c).metrics
        ratio = [
            m[k] / passive[k] for k in ("rms_body_acc_mps2", "rms_suspension_deflection_m", "rms_dynamic_tire_load_n")
        ]
        return GainPoint(gains, ratio[0], m["mean_reward"], ratio[1], ratio[2])

    start = np.array(_core.lqr_gain(cfg))
    ticks: list[int] = []
    pts = search_linear_gain(score, start, "comfort", evaluations=40, tick=ticks.append)
    assert len(pts) == len(ticks) == 40
    assert [pts[0].gains[k] for k in LINEAR_GAIN_KEYS] == list(start)
    best = min(pts, key=lambda p: p.relative_body_acc)
    assert best.relative_body_acc < pts[0].relative_body_acc
    assert search_linear_gain(score, start, "comfort", evaluations=40) == pts
    with pytest.raises(ValueError, match="start: expected 4 finite gains"):
        search_linear_gain(score, np.array([1.0, np.nan, 0.0, 0.0]), "comfort")
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="evaluations: expected a whole number of runs >= 1"):
            search_linear_gain(score, start, "comfort", evaluations=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="objective: expected one of comfort, reward, all-better, got 'comfy'"):
        search_linear_gain(score, start, "comfy")
    # An entry that starts at 0 still moves; a gain beyond the config's limit is not run.
    zero = search_linear_gain(score, np.array([*start[:2], 0.0, start[3]]), "comfort", evaluations=8)
    assert {p.gains["linear_gain_tire_deflection_npm"] for p in zero} != {0.0}
    huge = search_linear_gain(score, np.full(4, 0.9 * _core.MAX_LINEAR_GAIN), "comfort", evaluations=8)
    assert all(max(abs(v) for v in p.gains.values()) <= _core.MAX_LINEAR_GAIN for p in huge)
    # A search at an operating point: at the start's own deflection and tire load, the LQR
    # gain is beaten in body acc within them; all-better's limits are half a point below
    # passive's, point for point.
    limits = (pts[0].worst_relative_deflection, pts[0].worst_relative_tire_load)
    matched = search_linear_gain(score, start, "comfort", evaluations=40, limits=limits)
    inside = [
        p for p in matched if p.worst_relative_deflection <= limits[0] and p.worst_relative_tire_load <= limits[1]
    ]
    assert min(p.relative_body_acc for p in inside) < pts[0].relative_body_acc
    # Within these limits the comfort search's own path never crosses them; tighter ones move it.
    assert matched == pts
    assert search_linear_gain(score, start, "comfort", evaluations=40, limits=(0.9 * limits[0], limits[1])) != pts
    margin = 1.0 - SEARCH_PASSIVE_MARGIN
    assert search_linear_gain(score, start, "all-better", evaluations=12) == search_linear_gain(
        score, start, "comfort", evaluations=12, limits=(margin, margin)
    )
    for bad in ((1.0,), (1.0, math.nan), (0.0, 1.0)):
        with pytest.raises(ValueError, match="limits: expected two finite ratios > 0"):
            search_linear_gain(score, start, "comfort", limits=bad)  # type: ignore[arg-type]


def test_tune_baselines_searches_the_linear_gain_from_the_tuned_lqr() -> None:
    """With a search, ``linear-clipped`` gets a point per objective, each starting from the
    tuned ``lqr-clipped`` point of the same objective, so none is worse than it at that
    objective (the start is among the points searched)."""
    grids = {
        "lqr-clipped": {
            "lqr_deflection_weight": (0.1,),
            "lqr_tire_load_weight": (0.0, 3.0),
            "lqr_force_weight": (0.1,),
        }
    }
    t = tune_baselines(
        roads="CD",
        seeds=(101,),
        duration_s=6.0,
        grids=grids,
        searches={"linear-clipped": GAIN_SEARCHES["linear-clipped"]},
        search_evaluations=25,
        progress=False,
    )
    lqr = {p.gains["lqr_tire_load_weight"]: p for p in t.points["lqr-clipped"]}
    lin = {tuple(p.gains[k] for k in LINEAR_GAIN_KEYS): p for p in t.points["linear-clipped"]}
    assert set(t.best["comfort"]) == set(t.best["reward"]) == {"lqr-clipped", "linear-clipped"}
    comfort = lin[tuple(t.best["comfort"]["linear-clipped"][k] for k in LINEAR_GAIN_KEYS)]
    reward = lin[tuple(t.best["reward"]["linear-clipped"][k] for k in LINEAR_GAIN_KEYS)]
    assert comfort.relative_body_acc <= lqr[0.0].relative_body_acc
    assert reward.mean_reward >= max(p.mean_reward for p in lqr.values())
    if "linear-clipped" in t.best["all-better"]:
        ab = lin[tuple(t.best["all-better"]["linear-clipped"][k] for k in LINEAR_GAIN_KEYS)]
        # Half a point below passive at least: a search runs onto the constraint otherwise.
        assert max(ab.worst_relative_deflection, ab.worst_relative_tire_load) < 1 - SEARCH_PASSIVE_MARGIN
    with pytest.raises(ValueError, match="search_evaluations: expected a whole number"):
        tune_baselines(laws=("linear-clipped",), search_evaluations=0, progress=False)


def test_searches_run_only_for_the_objectives_asked() -> None:
    """``search_objectives`` limits the gain searches (a warm start uses only the reward's
    gain): the other objectives get no ``linear-clipped`` point, the grid laws keep theirs,
    and an unknown or empty choice is refused by name."""
    grids = {
        "lqr-clipped": {
            "lqr_deflection_weight": (0.1,),
            "lqr_tire_load_weight": (0.0, 3.0),
            "lqr_force_weight": (0.1,),
        }
    }
    run = {"roads": "C", "seeds": (101,), "duration_s": 4.0, "progress": False, "search_evaluations": 6}
    t = tune_baselines(grids=grids, searches=dict(GAIN_SEARCHES), search_objectives=("reward",), **run)
    assert "linear-clipped" in t.best["reward"]
    assert "linear-clipped" not in t.best["comfort"] and "linear-clipped" not in t.best["all-better"]
    assert "lqr-clipped" in t.best["comfort"] and "lqr-clipped" in t.best["reward"]
    # The reward's search alone: its best point (the only one kept) came from <= 6 runs.
    assert len(t.points["linear-clipped"]) == 1
    for bad in (("comfort", "speed"), ()):
        with pytest.raises(ValueError, match="search_objectives: expected some of comfort, reward, all-better"):
            tune_baselines(grids=grids, searches=dict(GAIN_SEARCHES), search_objectives=bad, **run)


def test_each_search_starts_from_the_tuned_lqr_point_of_its_objective() -> None:
    """With one run per search, each objective's point is its start: the tuned lqr-clipped
    point's LQR gain, or the config's LQR gain when lqr-clipped is not tuned."""
    grids = {
        "lqr-clipped": {
            "lqr_deflection_weight": (0.1, 1.0),
            "lqr_tire_load_weight": (0.0, 3.0),
            "lqr_force_weight": (0.1,),
        }
    }
    run = {"roads": "CD", "seeds": (101,), "duration_s": 4.0, "progress": False, "search_evaluations": 1}
    t = tune_baselines(grids=grids, searches=dict(GAIN_SEARCHES), laws=("lqr-clipped", "linear-clipped"), **run)
    assert t.best["comfort"]["lqr-clipped"] != t.best["all-better"].get("lqr-clipped")
    checked = 0
    for objective, gains in t.best.items():
        if "linear-clipped" not in gains:
            continue
        start = _core.lqr_gain(t.config_for("lqr-clipped", objective))
        assert [gains["linear-clipped"][k] for k in LINEAR_GAIN_KEYS] == start
        checked += 1
    assert checked >= 2
    alone = tune_baselines(grids=grids, searches=dict(GAIN_SEARCHES), laws=("linear-clipped",), **run)
    got = [alone.best["comfort"]["linear-clipped"][k] for k in LINEAR_GAIN_KEYS]
    assert got == _core.lqr_gain(default_config())
