"""`mrd match-linear` and :mod:`mrd.matched`: the clipped linear law at a controller's own
operating point (small searches on short roads; the figures are in docs/results.md)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import MODEL
from mrd import default_config
from mrd.matched import MatchedLinear, law_runs, match_linear, matched_gain, model_runs
from mrd.tuning import LINEAR_GAIN_KEYS, TuningRuns

SMALL = {"tuning_seeds": (1,), "evaluation_seeds": (2,), "duration_s": 2.0}


@pytest.fixture(scope="module")
def cfg():
    c = default_config()
    c["sim"].update(control_period_s=0.005, substeps=10)
    return c


@pytest.fixture(scope="module")
def own_law(cfg) -> list[MatchedLinear]:
    """``linear-clipped`` at the config's gain, matched to itself on two road classes."""
    return match_linear(
        "linear-clipped", law_runs("linear-clipped", cfg), cfg, roads="CD", evaluations=12, restarts=1, **SMALL
    )


def test_a_linear_law_matched_to_itself_is_no_worse_than_itself(own_law) -> None:
    # The search starts at the config's gain, which is the controller: its own point is within
    # the limits with no slack, so the match is within them and has at most its body acc.
    for m in own_law:
        assert m.within_limits
        assert m.matched_on_tuning[0] <= m.controller_on_tuning[0]
        assert m.matched_on_tuning[1] <= m.controller_on_tuning[1]
        assert m.matched_on_tuning[2] <= m.controller_on_tuning[2]
        assert all(np.isfinite([*m.controller_on_evaluation, *m.matched_on_evaluation]))
    assert [m.road for m in own_law] == ["C", "D"]


def test_the_margin_is_the_evaluation_body_acc_difference_in_points(own_law) -> None:
    for m in own_law:
        assert m.body_acc_margin_points == pytest.approx(
            100 * (m.controller_on_evaluation[0] - m.matched_on_evaluation[0]), abs=1e-12
        )
        j = m.to_json()
        assert j["body_acc_margin_points"] == m.body_acc_margin_points
        assert set(j["gain"]) == set(LINEAR_GAIN_KEYS)


def test_matching_is_deterministic(cfg, own_law) -> None:
    again = match_linear(
        "linear-clipped", law_runs("linear-clipped", cfg), cfg, roads="CD", evaluations=12, restarts=1, **SMALL
    )
    assert [m.to_json() for m in again] == [m.to_json() for m in own_law]


def test_the_match_keeps_to_a_tighter_operating_point_or_says_it_could_not(cfg) -> None:
    on = TuningRuns.of("C", (1,), 2.0, cfg)
    start = np.array([float(cfg["control"][k]) for k in LINEAR_GAIN_KEYS])
    own = on.score("linear-clipped", {k: float(v) for k, v in zip(LINEAR_GAIN_KEYS, start, strict=True)})
    limits = (own.worst_relative_deflection * 0.97, own.worst_relative_tire_load)
    best = matched_gain(on, start, limits, evaluations=20, restarts=1)
    inside = best.worst_relative_deflection <= limits[0] and best.worst_relative_tire_load <= limits[1]
    if inside:
        # The start is outside the tighter limits, so an inside point is another gain.
        assert best.gains != {k: float(v) for k, v in zip(LINEAR_GAIN_KEYS, start, strict=True)}
    else:
        # The least-exceeding point: no worse than the start's excess.
        excess = max(best.worst_relative_deflection - limits[0], best.worst_relative_tire_load - limits[1])
        assert excess <= own.worst_relative_deflection - limits[0]


def test_a_trained_model_is_matched(cfg) -> None:
    from mrd.evaluate import evaluation_config

    c = evaluation_config([MODEL])
    (m,) = match_linear(str(MODEL), model_runs(MODEL.parent, c), c, roads="C", evaluations=6, restarts=0, **SMALL)
    assert m.controller == str(MODEL)
    assert all(np.isfinite([*m.controller_on_tuning, *m.matched_on_tuning, *m.controller_on_evaluation]))
    assert m.within_limits == (
        m.matched_on_tuning[1] <= m.controller_on_tuning[1] and m.matched_on_tuning[2] <= m.controller_on_tuning[2]
    )


def test_bad_arguments_are_refused_by_name(cfg) -> None:
    from mrd.errors import ConfigError

    with pytest.raises(ConfigError, match="--law 'skyhok'"):
        law_runs("skyhok", cfg)
    runs = law_runs("passive", cfg)
    with pytest.raises(ValueError, match="overlap"):
        match_linear("passive", runs, cfg, tuning_seeds=(1, 2), evaluation_seeds=(2, 3))
    with pytest.raises(ValueError, match="evaluations"):
        match_linear("passive", runs, cfg, evaluations=0)
    on = TuningRuns.of("C", (1,), 1.0, cfg)
    with pytest.raises(ValueError, match="restarts"):
        matched_gain(on, np.ones(4), (1.0, 1.0), evaluations=2, restarts=-1)


def test_the_command_prints_and_writes_the_same_json(cli, tmp_path) -> None:
    out = tmp_path / "matched.json"
    args = ["--roads", "C", "--tuning-seeds", "1", "--seeds", "2", "--duration", "2", "--evaluations", "4"]
    proc = cli("match-linear", "--law", "skyhook", *args, "--restarts", "0", "--json", "--out", str(out))
    printed = json.loads(proc.stdout)
    assert printed == json.loads(out.read_text())
    (row,) = printed["matched"]
    assert row["controller"] == "skyhook" and row["road"] == "C"
    text = cli("match-linear", "--law", "skyhook", *args, "--restarts", "0").stdout
    assert "skyhook | C |" in text and "points" in text


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([], "at least one --model or --law"),
        (["--law", "nope"], "--law 'nope'"),
        (["--law", "passive", "--seeds", "101"], "overlap"),
        (["--model", "no/such/model.zip"], "no/such/model.zip"),
        (["--law", "passive", "--restarts", "-1"], "--restarts"),
        (["--law", "passive", "--evaluations", "0"], "--evaluations"),
    ],
)
def test_the_command_refuses_bad_input_by_name(cli, args, message) -> None:
    proc = cli("match-linear", *args, check=False)
    assert proc.returncode == 2
    assert message in proc.stderr
