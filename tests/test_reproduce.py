"""`mrd reproduce`: the main job writes its report and every number."""

from __future__ import annotations

import json

from mrd.reproduce import BASELINES, reproduce


def test_reproduce_writes_report_results_and_figures(tmp_path) -> None:
    results = reproduce(tmp_path, duration_s=2.0, seed=3, progress=False)
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk == json.loads(json.dumps(results))
    ident = on_disk["identification"]
    assert ident["equals_default_damper"] is True
    assert ident["relative_fitness"] <= 0.04
    assert set(on_disk["skyhook_tuning"]["best_gain_nspm"]) == {"skyhook", "skyhook-ideal"}
    assert "skyhook_tuning.png" in (tmp_path / "report.md").read_text()
    roads = on_disk["baselines"]["roads"]
    assert set(roads) == {"B", "C", "D"}
    assert all(set(per) == set(BASELINES) for per in roads.values())
    report = (tmp_path / "report.md").read_text()
    for name in ("identification.png", "baselines_vs_passive.png", "histories_C.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
        assert name in report
