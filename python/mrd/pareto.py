"""Multi-objective comparison of controllers: ratios to a reference with confidence intervals,
Pareto dominance, the gap to the preview bound (issue 11), and the causal floor under it all.

Every controller is a point in (body acceleration, suspension deflection, dynamic tire load),
each an RMS ratio to a passive reference on the same road seeds, lower is better. ``a``
dominates ``b`` when ``a`` is no worse on all three means and better on at least one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from mrd.simulate import RMS_METRICS

#: The three objectives, in table order.
METRICS = tuple(RMS_METRICS)
#: Short names used in result keys and tables.
SHORT = dict(zip(METRICS, ("body_acc", "deflection", "tire_load"), strict=True))
#: Named points: name -> (body acc, deflection, tire load) ratios.
Points = Mapping[str, Sequence[float]]
#: Controller kinds that are causal laws through the MR damper, the competitors: ``mr`` (the
#: tuned and fixed laws) and ``front`` (the tuning's causal front,
#: :meth:`mrd.tuning.BaselineTuning.causal_front`: the same laws at the other gains no grid
#: point beats on the tuning roads). Both decide dominance and the gap to the bound.
CAUSAL_KINDS = ("mr", "front")
#: Kinds that cannot see the road ahead, so none may lie below the causal floor: the causal
#: laws, their ideal-damper references, the agents and passive.
NON_ANTICIPATING_KINDS = (*CAUSAL_KINDS, "ideal", "agent", "passive")
#: ``floor(deflection_ratio, tire_load_ratio)``: the least body-acc ratio of any causal
#: controller at no worse deflection and tire load (:func:`mrd.simulate.causal_floor`).
Floor = Callable[[float, float], float]


def t_quantile_975(dof: int) -> float:
    """Two-sided 95 % Student-t quantile for ``dof`` degrees of freedom (NaN below 1)."""
    table = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228)
    if dof < 1:
        return math.nan
    if dof <= len(table):
        return table[dof - 1]
    return 1.96 + 2.4 / dof  # within 0.3 % of the exact quantile above 10 degrees of freedom


def mean_ci95(values: Sequence[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % confidence interval (Student t; NaN for one value)."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return math.nan, math.nan
    if x.size == 1:
        return float(x[0]), math.nan
    return float(x.mean()), float(t_quantile_975(x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))


def ratio_stats(
    per_seed: Sequence[Mapping[str, float]], reference: Sequence[Mapping[str, float]]
) -> dict[str, dict[str, float]]:
    """Per metric: mean and 95 % CI over seeds of the per-seed ratio ``per_seed / reference``
    (paired by seed, so the common road cancels)."""
    if len(per_seed) != len(reference):
        raise ValueError(f"ratio_stats: {len(per_seed)} runs against {len(reference)} reference runs")
    out = {}
    for k in METRICS:
        m, h = mean_ci95([a[k] / b[k] for a, b in zip(per_seed, reference, strict=True)])
        out[k] = {"mean": m, "ci95": h}
    return out


def means(stats: Mapping[str, Mapping[str, float]]) -> tuple[float, ...]:
    """The three mean ratios of :func:`ratio_stats`."""
    return tuple(float(stats[k]["mean"]) for k in METRICS)


def dominates(a: Sequence[float], b: Sequence[float]) -> bool:
    """``a`` is no worse than ``b`` on every objective and better on at least one."""
    return all(x <= y for x, y in zip(a, b, strict=True)) and any(x < y for x, y in zip(a, b, strict=True))


def dominated_by(points: Points, candidates: Points) -> dict[str, list[str]]:
    """For each of ``points``, the names in ``candidates`` that dominate it."""
    return {name: [c for c, q in candidates.items() if c != name and dominates(q, p)] for name, p in points.items()}


def front(points: Points) -> list[str]:
    """The names of the non-dominated points."""
    return [n for n, p in points.items() if not any(dominates(q, p) for m, q in points.items() if m != n)]


def best_body_acc_within(points: Points, deflection: float, tire_load: float) -> tuple[str, float] | None:
    """The point with the lowest body-acc ratio among those whose deflection and tire-load
    ratios are at most ``deflection`` and ``tire_load``, or None."""
    ok = [(p[0], n) for n, p in points.items() if p[1] <= deflection and p[2] <= tire_load]
    if not ok:
        return None
    acc, name = min(ok)
    return name, acc


def gap_closed(agent: Sequence[float], causal: Points, bound: Points) -> dict[str, Any]:
    """How much of the body-acc gap between the best causal point and the best bound point
    (both at deflection and tire load no worse than the agent's) the agent closes: 1 means it
    reaches the bound, 0 the best causal controller; None where either side has no such point
    (the passive reference (1, 1, 1) stands in for a missing causal point)."""
    d, t = agent[1], agent[2]
    c = best_body_acc_within(causal, d, t) or ("passive", 1.0 if d >= 1 and t >= 1 else math.nan)
    b = best_body_acc_within(bound, d, t)
    out: dict[str, Any] = {"causal": c[0], "causal_body_acc": c[1], "bound": None, "bound_body_acc": None}
    if b is None or not math.isfinite(c[1]) or c[1] <= b[1]:
        out["fraction"] = None
        return out
    out.update({"bound": b[0], "bound_body_acc": b[1], "fraction": (c[1] - agent[0]) / (c[1] - b[1])})
    return out


#: The paper's D-road claim: PPO body acceleration -49.8 % against passive, with deflection
#: and dynamic tire load better too.
PAPER_CLAIM_D = {"body_acc_ratio": 0.502, "deflection_ratio_at_most": 1.0, "tire_load_ratio_at_most": 1.0}


def causal_floor_road(
    stats: Mapping[str, Mapping[str, Any]],
    kinds: Mapping[str, str],
    bound_pts: Points,
    floor: Floor,
) -> dict[str, Any]:
    """The causal floor on one road: at each controller's and each bound point's deflection and
    tire load (``vs_passive`` means of ``stats``), the least body acc any causal controller can
    have there; the controllers that cannot see the road ahead yet lie below it by more than
    their 95 % CI (``below``: it should be empty); and the paper's claim region, deflection and
    tire load no worse than each passive reference."""
    pts = {n: means(st["vs_passive"]) for n, st in stats.items()}
    at = {n: floor(p[1], p[2]) for n, p in pts.items() if n != "passive"}

    def ci(n: str) -> float:  # (one road seed has no interval: the mean itself decides)
        h = stats[n]["vs_passive"][METRICS[0]]["ci95"]
        return h if math.isfinite(h) else 0.0

    below = [n for n, f in at.items() if kinds.get(n, "mr") in NON_ANTICIPATING_KINDS and pts[n][0] + ci(n) < f]
    claim = {"vs_passive": floor(1.0, 1.0)}
    if "mrd-min" in pts:
        a0, d0, t0 = pts["mrd-min"]
        claim["vs_mr_0a"] = floor(d0, t0) / a0
    return {
        "controllers": at,
        "bound": {w: {"body_acc_ratio": p[0], "floor": floor(p[1], p[2])} for w, p in bound_pts.items()},
        "below": below,
        "at_no_worse_deflection_and_tire_load": claim,
    }


def pareto_road(
    per_seed: Mapping[str, Sequence[Mapping[str, float]]],
    kinds: Mapping[str, str],
    bound: Mapping[str, Sequence[Mapping[str, float]]],
    floor: Floor | None = None,
) -> dict[str, Any]:
    """One road of the comparison. ``per_seed`` maps each controller (``passive`` included, and
    ``mrd-min``, the MR damper at 0 A, when present) to its per-seed metrics, ``kinds`` says
    what each is (``passive``, ``mr``, ``ideal``, ``agent``) and ``bound`` maps each
    preview-bound weighting to its per-seed metrics.

    Returns every controller's and bound point's ratios with 95 % CIs against both passive
    references (``vs_passive``: the linear c_s; ``vs_mr_0a``: the MR damper at 0 A), which
    causal MR laws dominate each agent and which it dominates, the non-dominated set of causal
    laws and agents, each agent's share of the body-acc gap to the bound it closes, and how far
    the bound reaches at no worse deflection and tire load than each passive reference. With
    ``floor``, also the causal floor (:func:`causal_floor_road`), and in each agent's gap the
    floor at its deflection and tire load and the body acc that would close half the gap."""
    refs = {"vs_passive": per_seed["passive"]}
    if "mrd-min" in per_seed:
        refs["vs_mr_0a"] = per_seed["mrd-min"]
    stats = {n: {r: ratio_stats(runs, ref) for r, ref in refs.items()} for n, runs in per_seed.items()}
    controllers: dict[str, dict[str, Any]] = {n: {"kind": kinds.get(n, "mr"), **st} for n, st in stats.items()}
    bound_out = {w: {r: ratio_stats(runs, ref) for r, ref in refs.items()} for w, runs in bound.items()}
    pts = {n: means(st["vs_passive"]) for n, st in stats.items()}
    causal = {n: p for n, p in pts.items() if kinds.get(n) in CAUSAL_KINDS}
    agents = {n: p for n, p in pts.items() if kinds.get(n) == "agent"}
    bound_pts = {w: means(e["vs_passive"]) for w, e in bound_out.items()}
    reach: dict[str, Any] = {}
    for r in refs:
        inside = [(means(e[r])[0], w) for w, e in bound_out.items() if max(means(e[r])[1:]) <= 1.0]
        reach[r] = {"weighting": min(inside)[1], "body_acc_ratio": min(inside)[0]} if inside else None
    gaps = {a: gap_closed(p, causal, bound_pts) for a, p in agents.items()}
    out: dict[str, Any] = {
        "controllers": controllers,
        "bound": bound_out,
        "dominated_by": dominated_by(agents, causal),
        "dominates": {a: [c for c, q in causal.items() if dominates(p, q)] for a, p in agents.items()},
        "front": front({**causal, **agents}),
        "gap_to_bound": gaps,
        "bound_at_no_worse_deflection_and_tire_load": reach,
    }
    if floor is not None:
        out["causal_floor"] = causal_floor_road(stats, kinds, bound_pts, floor)
        for a, g in gaps.items():
            g["causal_floor"] = out["causal_floor"]["controllers"][a]
            g["half_gap_body_acc"] = (
                None if g["fraction"] is None else 0.5 * (g["causal_body_acc"] + g["bound_body_acc"])
            )
    return out
