"""The causal ``lqr-rollout`` law: the clipped LQR improved by one step of stochastic rollout."""

from __future__ import annotations

import argparse

import pytest
from mrd import _core
from mrd.config import ConfigError, default_config, validate
from mrd.simulate import rollout_law, simulate


def quick_config() -> dict:
    """The agents' 5 ms period and a short, cheap search."""
    cfg = default_config()
    cfg["sim"].update(control_period_s=0.005, substeps=_core.substeps_for_period(0.005), warmup_s=0.5)
    cfg["control"].update(rollout_horizon_s=0.2, rollout_samples=3, rollout_seed=4)
    return cfg


def lqr_cost(metrics: dict[str, float], cfg: dict) -> float:
    """Mean stage cost of the LQR's objective, from the RMS values (means of squares)."""
    s, w = _core.objective_scales(), cfg["control"]
    return (
        w["lqr_body_acc_weight"] * (metrics["rms_body_acc_mps2"] / s["body_acc_mps2"]) ** 2
        + w["lqr_deflection_weight"] * (metrics["rms_suspension_deflection_m"] / s["deflection_m"]) ** 2
        + w["lqr_tire_load_weight"] * (metrics["rms_dynamic_tire_load_n"] / s["tire_load_n"]) ** 2
        + w["lqr_force_weight"] * (metrics["rms_damper_force_n"] / s["damper_force_n"]) ** 2
    )


def test_defaults_are_in_the_schema() -> None:
    c = default_config()["control"]
    assert (c["rollout_horizon_s"], c["rollout_samples"], c["rollout_seed"]) == (0.25, 8, 0)
    assert c["rollout_terminal_weight"] == 1.0  # the LQR's cost-to-go charged at the horizon
    assert c["rollout_confirm_samples"] == 16  # a second look on 16 fresh futures


def test_rollout_is_deterministic_seeded_and_departs_from_the_lqr() -> None:
    cfg = quick_config()
    a = rollout_law(road_class="C", duration_s=3.0, seed=2, config=cfg)
    b = rollout_law(road_class="C", duration_s=3.0, seed=2, config=cfg)
    assert a.metrics == b.metrics
    assert a.controller == "lqr-rollout" and a.metrics["samples"] == 600
    base = simulate("lqr-clipped", road_class="C", duration_s=3.0, seed=2, config=cfg)
    # The same road (same seed): the rollout departs from its base law. Whether it lowers the
    # LQR's cost is a measurement, not a property: charged over every substep it does not
    # (docs/results.md, fifteenth round; at the end-of-period sample it seemed to by 2-5 %).
    assert lqr_cost(a.metrics, cfg) != lqr_cost(base.metrics, cfg)
    other = dict(cfg, control={**cfg["control"], "rollout_seed": 5})
    assert rollout_law(road_class="C", duration_s=3.0, seed=2, config=other).metrics != a.metrics
    # The LQR cost-to-go charged beyond the horizon (the default weight 1) changes the
    # decisions, deterministically.
    assert cfg["control"]["rollout_terminal_weight"] == 1.0
    uncharged = dict(cfg, control={**cfg["control"], "rollout_terminal_weight": 0.0})
    c = rollout_law(road_class="C", duration_s=3.0, seed=2, config=uncharged)
    assert c.metrics != a.metrics
    assert rollout_law(road_class="C", duration_s=3.0, seed=2, config=uncharged).metrics == c.metrics


def test_the_second_look_overturns_some_picks_deterministically() -> None:
    screen = quick_config()
    screen["control"]["rollout_confirm_samples"] = 0
    looked = dict(screen, control={**screen["control"], "rollout_confirm_samples": 6})
    validate(screen)
    validate(looked)
    a = _core.rollout_law(screen, 2.0, 3)
    b = _core.rollout_law(looked, 2.0, 3)
    assert a["search"]["overturned_share"] == 0.0 and a["search"]["confirm_samples"] == 0
    assert b["search"]["confirm_samples"] == 6
    # Some of the screen's picks lose on the fresh futures, and the base law's current is kept.
    assert 0.0 < b["search"]["overturned_share"] < a["search"]["changed_share"]
    assert b["search"]["rollout_periods"] > a["search"]["rollout_periods"]
    run = {"road_class": "C", "duration_s": 2.0, "seed": 3}
    assert rollout_law(**run, config=looked).metrics != rollout_law(**run, config=screen).metrics
    assert rollout_law(**run, config=looked).metrics == rollout_law(**run, config=looked).metrics


def test_search_figures() -> None:
    cfg = quick_config()
    validate(cfg)
    out = _core.rollout_law(cfg, 1.0, 1)
    search = out["search"]
    assert search["horizon_periods"] == 40 and search["samples"] == 3
    assert search["decisions"] == 300  # 0.5 s of warm-up and 1 s, at 5 ms
    assert 0.0 < search["changed_share"] < 1.0
    # At most ((16 levels + the LQR's own current) x 3 futures + 2 x 16 futures of the
    # second look) x 40 periods per decision.
    assert search["confirm_samples"] == 16
    assert 0 < search["rollout_periods"] <= 300 * (17 * 3 + 2 * 16) * 40


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("rollout_samples", 0),
        ("rollout_samples", 257),
        ("rollout_samples", 2.5),
        ("rollout_seed", -1),
        ("rollout_horizon_s", 0.001),
        ("rollout_horizon_s", float("nan")),
        ("rollout_horizon_s", 9.0),
        ("rollout_terminal_weight", -0.5),
        ("rollout_terminal_weight", float("inf")),
        ("rollout_terminal_weight", 101.0),
        ("rollout_confirm_samples", -1),
        ("rollout_confirm_samples", 257),
        ("rollout_confirm_samples", 1.5),
    ],
)
def test_bad_settings_name_the_key(key: str, value: float) -> None:
    cfg = quick_config()
    cfg["control"][key] = value
    with pytest.raises(ConfigError, match=rf"\[control\] {key}"):
        rollout_law(road_class="C", duration_s=1.0, seed=1, config=cfg)


def test_evaluate_refuses_an_untuned_objective() -> None:
    from mrd.commands.evaluate import _objectives
    from mrd.evaluate import Baseline, evaluate

    with pytest.raises(argparse.ArgumentTypeError, match="comfort"):
        _objectives("comfy")
    assert _objectives("none") == []
    only = {"lqr-clipped@comfort": Baseline("lqr-clipped", default_config(), "mr")}
    with pytest.raises(ConfigError, match=r"no tuned lqr-clipped@reward.*tuned: comfort"):
        evaluate([], roads="C", seeds=[1], duration_s=1.0, baselines=only, rollout_objectives=["reward"])
    with pytest.raises(ConfigError, match="give baselines"):
        evaluate([], roads="C", seeds=[1], duration_s=1.0, rollout_objectives=["comfort"])


def test_evaluate_reports_the_rollout_law_in_the_pareto_comparison_only() -> None:
    from mrd.evaluate import Baseline, evaluate

    cfg = quick_config()
    cfg["control"].update(rollout_horizon_s=0.1, rollout_samples=2)
    base = {"lqr-clipped@comfort": Baseline("lqr-clipped", cfg, "mr")}
    ev = evaluate(
        [], roads="CD", seeds=[1, 2], duration_s=1.0, config=cfg, baselines=base, rollout_objectives=["comfort"]
    )
    table = ev.table()
    assert "lqr-rollout@comfort" not in table["roads"]["C"]  # Tables 4-5 keep the paper's set
    entry = table["pareto"]["C"]["controllers"]["lqr-rollout@comfort"]
    assert entry["kind"] == "mr"
    # The runs share the cores; each road's seeds still come back in order, bit for bit.
    for road in "CD":
        direct = [rollout_law(road_class=road, duration_s=1.0, seed=s, config=cfg).metrics for s in (1, 2)]
        assert ev.per_seed[road]["lqr-rollout@comfort"] == direct


def test_cli_refuses_rollout_without_tuning_and_unknown_objectives(capsys) -> None:
    from mrd.cli import main

    model = "tests/data/agent_regression/model.zip"
    assert main(["evaluate", "--model", model, "--rollout", "comfort", "--no-tune"]) == 2
    assert "--rollout: lqr-rollout improves the tuned LQR laws, which --no-tune skips" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["evaluate", "--model", model, "--rollout", "comfy"])
    assert "expected objectives among comfort, reward, all-better" in capsys.readouterr().err


def test_with_a_coil_lag_the_rollout_plans_around_it() -> None:
    # The rollouts copy the whole plant, the coil's lag included, so a lag the clipped LQR
    # ignores widens the rollout's lead over it (docs/results.md, twenty-first round: 2-3 points
    # of body acc at 10 ms). Measured here on 4 s of C at a cheap search: the LQR cost falls
    # 4 % below the clipped LQR's without a lag and 11 % with 20 ms, body acc 2 % and 6.5 %.
    def lead(lag_s: float) -> tuple[float, float]:
        cfg = quick_config()
        cfg["damper"]["current_lag_s"] = lag_s
        a = rollout_law(road_class="C", duration_s=4.0, seed=2, config=cfg)
        b = simulate("lqr-clipped", road_class="C", duration_s=4.0, seed=2, config=cfg)
        acc = "rms_body_acc_mps2"
        return lqr_cost(a.metrics, cfg) / lqr_cost(b.metrics, cfg), a.metrics[acc] / b.metrics[acc]

    cost_0, acc_0 = lead(0.0)
    cost_lag, acc_lag = lead(0.02)
    assert cost_lag < cost_0 - 0.04
    assert acc_lag < acc_0 - 0.03


def test_the_rollout_improves_the_base_law_its_config_names() -> None:
    """``[control] rollout_base_law = "linear-clipped"`` makes the rollout improve the clipped
    linear law of ``linear_gain_*``, with the LQR weights' cost: at the LQR's own gain it is the
    default rollout run for run, at another gain it is not; the key is checked."""
    from mrd.tuning import LINEAR_GAIN_KEYS

    cfg = quick_config()
    run = {"road_class": "C", "duration_s": 2.0, "seed": 3}
    default = rollout_law(config=cfg, **run).metrics
    same = {sec: dict(v) for sec, v in cfg.items()}
    same["control"].update(
        rollout_base_law="linear-clipped", **dict(zip(LINEAR_GAIN_KEYS, _core.lqr_gain(cfg), strict=True))
    )
    assert rollout_law(config=same, **run).metrics == default
    other = {sec: dict(v) for sec, v in cfg.items()}
    other["control"]["rollout_base_law"] = "linear-clipped"  # the default linear gain
    assert rollout_law(config=other, **run).metrics != default
    bad = {sec: dict(v) for sec, v in cfg.items()}
    bad["control"]["rollout_base_law"] = "skyhook"
    with pytest.raises(ConfigError, match=r'\[control\] rollout_base_law: unknown law "skyhook"'):
        validate(bad)


def test_the_evaluations_rollout_takes_the_tuned_linear_gain_of_its_objective() -> None:
    from mrd.evaluate import Baseline, rollout_config
    from mrd.tuning import LINEAR_GAIN_KEYS

    lqr = default_config()
    lqr["control"]["lqr_tire_load_weight"] = 0.3
    lin = default_config()
    lin["control"]["linear_gain_body_vel_nspm"] = -4000.0
    base = {"lqr-clipped@comfort": Baseline("lqr-clipped", lqr, "mr")}
    assert rollout_config(base, "comfort") == lqr
    base["linear-clipped@comfort"] = Baseline("linear-clipped", lin, "mr")
    got = rollout_config(base, "comfort")
    assert got["control"]["lqr_tire_load_weight"] == 0.3
    assert [got["control"][k] for k in LINEAR_GAIN_KEYS] == [lin["control"][k] for k in LINEAR_GAIN_KEYS]
    assert lqr["control"]["linear_gain_body_vel_nspm"] != -4000.0  # the tuned configs are not changed
    # A rollout on linear-clipped without a tuned linear-clipped@O is refused, not run on an
    # untuned gain.
    del base["linear-clipped@comfort"]
    lqr["control"]["rollout_base_law"] = "linear-clipped"
    with pytest.raises(ConfigError, match=r"rollout_base_law = \"linear-clipped\": lqr-rollout@comfort needs a tuned"):
        rollout_config(base, "comfort")
