"""The runner's two entry points, the binary and ``mrd._core.policy_runner``, are one
implementation: the same exit code, the same output files and the same summary for the same
command (only the file paths in the summary differ)."""

from __future__ import annotations

import json

import pytest
from conftest import LOG_HEADER, RUNNER, make_weights, runner
from mrd import _core
from mrd.runner import BUILTIN, find_runner, replay, run_runner


def _log(path):
    rows = [
        f"{0.005 * k},{0.3 * k % 1 - 0.5},{0.01 * k % 0.2},{-0.02 * k % 0.3},{0.001 * k % 0.01},{k % 7}"
        for k in range(200)
    ]
    path.write_text(LOG_HEADER + "\n".join(rows) + "\n")
    return path


def test_binary_and_builtin_give_the_same_replay_and_simulation(tmp_path) -> None:
    weights = make_weights(tmp_path / "w.bin")
    log = _log(tmp_path / "log.csv")
    commands = {
        "replay": ["--weights", str(weights), "--log", str(log), "--json", "--out"],
        "simulate": ["--weights", str(weights), "--simulate", "--duration", "2", "--json", "--log-out"],
    }
    for name, argv in commands.items():
        binary = runner(*argv, str(tmp_path / f"{name}_bin.csv"))
        code, out, err = _core.policy_runner([*argv, str(tmp_path / f"{name}_core.csv")])
        assert (code, err) == (binary.returncode, binary.stderr) and code == 0, err
        a, b = json.loads(binary.stdout), json.loads(out)
        a.pop("out", None) or a.pop("log_out", None)
        b.pop("out", None) or b.pop("log_out", None)
        assert a == b
        assert (tmp_path / f"{name}_bin.csv").read_bytes() == (tmp_path / f"{name}_core.csv").read_bytes()


def test_builtin_runner_errors_match_the_binary(tmp_path) -> None:
    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"not a weights file")
    for argv in (["--weights", str(bad), "--simulate"], ["--bogus"], ["--weights", str(tmp_path / "missing.bin")]):
        binary = runner(*argv)
        assert _core.policy_runner(argv) == (binary.returncode, binary.stdout, binary.stderr)
        assert binary.returncode in (2, 3, 4)


def test_runner_lookup(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))
    assert find_runner() is None
    assert run_runner(["--version"]).runner == BUILTIN
    with pytest.raises(FileNotFoundError, match="--runner"):
        find_runner(tmp_path / "nope")
    assert find_runner(RUNNER) == RUNNER
    weights = make_weights(tmp_path / "w.bin")
    log = _log(tmp_path / "log.csv")
    assert replay(weights, log, runner=RUNNER)["runner"] == str(RUNNER)
    summary = replay(weights, log)
    assert summary["runner"] == BUILTIN and summary["rows"] == 200
