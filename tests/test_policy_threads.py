"""A trained actor decides on one torch thread and gives torch back its own count
(:class:`mrd.evaluate.TorchPolicy`), with the same actions as on any other count."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from conftest import MODEL
from mrd.evaluate import POLICY_THREADS, TorchPolicy, torch_predictor


@pytest.fixture
def two_threads():
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)


def test_the_policy_decides_on_its_threads_and_restores_torchs(two_threads) -> None:
    pol = torch_predictor(MODEL)
    assert isinstance(pol, TorchPolicy) and pol.threads == POLICY_THREADS == 1
    seen = []
    real = pol._policy.action_net.forward

    def spy(x):
        seen.append(torch.get_num_threads())
        return real(x)

    pol._policy.action_net.forward = spy
    obs = np.random.default_rng(3).normal(size=(64, 7)).astype(np.float32)
    actions = pol(obs)
    assert seen == [1]
    assert torch.get_num_threads() == 2
    other = pol.on_threads(2)
    assert np.array_equal(other(obs), actions)
    assert seen == [1, 2]


def test_torchs_count_is_restored_when_a_decision_fails(two_threads) -> None:
    pol = torch_predictor(MODEL)
    with pytest.raises(RuntimeError):
        pol(np.zeros((3, 2), dtype=np.float32))  # too few inputs for the actor
    assert torch.get_num_threads() == 2


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_a_bad_thread_count_is_refused(bad) -> None:
    pol = torch_predictor(MODEL)
    with pytest.raises(ValueError, match="threads"):
        pol.on_threads(bad)


def test_bench_policy_times_both_counts_and_checks_the_actions(cli) -> None:
    out = json.loads(cli("bench", "policy", "--calls", "3", "--duration", "0.2").stdout)
    assert out["benchmark"] == "policy" and out["torch_threads_policy"] == 1
    assert [r["batch"] for r in out["per_call"]] == [1, 15, 64]
    assert all(r["baseline_us"] > 0 and r["policy_us"] > 0 for r in out["per_call"])
    assert out["same_actions"] is True and out["same_metrics"] is True
