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
