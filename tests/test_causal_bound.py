"""The causal floor (``mrd_core::causal_bound`` through ``mrd.simulate.causal_floor``) against an
independent SciPy oracle, the analytic passive car, and simulated causal laws."""

from __future__ import annotations

import math

import numpy as np
import pytest
from causal_bound_oracle import LinearCar
from linear_oracle import stationary_rms
from mrd import InputError, default_config, simulate
from mrd.pareto import PAPER_CLAIM_D
from mrd.simulate import RMS_METRICS, causal_floor

POINTS = [(1.0, 1.0), (1.021, 1.339), (0.84, 1.18), (0.835, 0.941), (1.5, 2.0)]


@pytest.mark.parametrize("speed_mps", [10.0, 20.0, 35.0])
@pytest.mark.parametrize(("deflection", "tire_load"), POINTS)
def test_floor_matches_the_scipy_oracle(speed_mps: float, deflection: float, tire_load: float) -> None:
    f = causal_floor(deflection, tire_load, speed_mps=speed_mps)
    car = LinearCar("C", speed_mps=speed_mps)
    # The oracle's own Riccati solution at the Rust search's dual weights gives the same floor...
    assert f.body_acc_ratio == pytest.approx(car.floor(*f.weights, deflection, tire_load), rel=1e-7)
    # ...and no dual weights of a grid give a tighter one (every weighting is a valid floor).
    grid = [0.0, *np.geomspace(1e-3, 1e2, 16)]
    best = max(car.floor(wx, wt, deflection, tire_load) for wx in grid[1:] for wt in grid)
    assert best <= f.body_acc_ratio + 1e-9
    # The active LQR at those weights reaches the floor within the limits (complementary slackness).
    a, x, t = f.active_ratios
    assert a == pytest.approx(f.body_acc_ratio, rel=1e-6)
    assert x <= deflection * (1 + 1e-6) and t <= tire_load * (1 + 1e-6)
    oracle_ratios = np.sqrt(car.active(*f.weights)[1])
    assert oracle_ratios == pytest.approx([a, x, t], rel=1e-6)


@pytest.mark.parametrize("road", ["B", "C", "D"])
def test_passive_reference_is_the_analytic_passive_car(road: str) -> None:
    cfg = default_config()
    cfg["road"]["class"] = road
    got = causal_floor(1.0, 1.0, config=cfg).passive_rms
    want = stationary_rms(road)
    for m in RMS_METRICS:
        assert got[m] == pytest.approx(want[m], rel=1e-9)


def test_the_ratio_floor_does_not_depend_on_the_road_class() -> None:
    cfg = default_config()
    floors = []
    for road in "BCD":
        cfg["road"]["class"] = road
        floors.append(causal_floor(1.021, 1.339, config=cfg).body_acc_ratio)
    assert max(floors) - min(floors) < 1e-9


def test_no_causal_controller_reaches_the_paper_claim() -> None:
    # The paper's D road: body acc 0.502 x passive with deflection and tire load better.
    f = causal_floor(PAPER_CLAIM_D["deflection_ratio_at_most"], PAPER_CLAIM_D["tire_load_ratio_at_most"])
    assert f.body_acc_ratio > PAPER_CLAIM_D["body_acc_ratio"] + 0.25
    # A looser limit lowers the floor, a tighter one raises it.
    assert causal_floor(1.2, 1.0).body_acc_ratio < f.body_acc_ratio < causal_floor(0.9, 1.0).body_acc_ratio


@pytest.mark.parametrize("controller", ["passive", "skyhook-ideal", "lqr-clipped", "mrd-max"])
def test_simulated_causal_laws_lie_above_the_floor(controller: str) -> None:
    runs = {
        c: [simulate(c, road_class="C", duration_s=60.0, seed=s).metrics for s in (3, 4)]
        for c in (controller, "passive")
    }
    ratio = [
        math.sqrt(sum(r[m] ** 2 for r in runs[controller]) / sum(r[m] ** 2 for r in runs["passive"]))
        for m in RMS_METRICS
    ]
    floor = causal_floor(ratio[1], ratio[2]).body_acc_ratio
    # Two minutes of road: the ratio's sampling error is about 1 %.
    assert ratio[0] >= floor - 0.02, (controller, ratio, floor)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, True, "1"])
def test_bad_ratios_are_named(bad: object) -> None:
    with pytest.raises(InputError, match="tire_load_ratio"):
        causal_floor(1.0, bad)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="deflection_ratio"):
        causal_floor(bad, 1.0)  # type: ignore[arg-type]


def test_bad_physics_is_named() -> None:
    cfg = default_config()
    cfg["car"]["passive_damping_nspm"] = 0.0
    with pytest.raises(InputError, match=r"\[car\] passive_damping_nspm"):
        causal_floor(1.0, 1.0, config=cfg)
    with pytest.raises(InputError, match="speed_mps"):
        causal_floor(1.0, 1.0, speed_mps=99.0)
