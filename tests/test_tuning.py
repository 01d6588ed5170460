"""The Skyhook gain sweep picks the gain with the lowest body-acceleration RMS."""

from __future__ import annotations

import json

import numpy as np
from mrd.tuning import TUNED_LAWS, tune_skyhook


def test_sweep_picks_the_argmin_and_beats_passive(cli) -> None:
    gains = (500.0, 3000.0, 12000.0)
    t = tune_skyhook("CD", seeds=(4,), duration_s=10.0, gains_nspm=gains, progress=False)
    for law in TUNED_LAWS:
        mean = np.mean([t.relative[law][r] for r in "CD"], axis=0)
        assert t.best_gain_nspm[law] == gains[int(np.argmin(mean))]
        assert mean.min() < 1.0  # a tuned Skyhook improves on passive on C and D roads
    obj = json.loads(cli("tune-skyhook", "--roads", "C", "--seeds", "1", "--duration", "5", "--json").stdout)
    assert set(obj["best_gain_nspm"]) == set(TUNED_LAWS)
    assert len(obj["relative_body_acc"]["skyhook"]["C"]) == len(obj["gains_nspm"])


def test_causal_front_keeps_the_non_dominated_mr_points_best_first() -> None:
    from mrd.tuning import BaselineTuning, GainPoint

    def pt(g: float, acc: float, dfl: float, tire: float) -> GainPoint:
        return GainPoint({"gain": g}, acc, 0.0, dfl, tire)

    t = BaselineTuning("CD", (101,), 1.0)
    t.points = {
        "lqr-clipped": [
            pt(1, 0.80, 1.00, 1.00),
            pt(2, 0.85, 1.05, 1.05),  # dominated by gain 1
            pt(3, 0.70, 1.20, 1.30),
            pt(4, 0.80, 1.00, 1.00),  # the same figures as gain 1: the first swept is kept
            pt(5, float("nan"), 0.5, 0.5),  # a point without a figure never enters
        ],
        "skyhook-passive": [pt(6, 0.90, 0.90, 1.10)],
        "lqr-clipped-ideal": [pt(7, 0.50, 0.50, 0.50)],  # dominates all, but is no MR-damper law
    }
    assert t.causal_front() == [
        ("lqr-clipped", {"gain": 3}),
        ("lqr-clipped", {"gain": 1}),
        ("skyhook-passive", {"gain": 6}),
    ]
