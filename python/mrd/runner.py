"""Running ``policy-runner``: the binary when there is one, else the same Rust code in process.

The runner's command line lives once, in ``policy_runner::cli`` (crates/policy-runner). The
binary (``cargo install --path crates/policy-runner --locked``) and :func:`mrd._core.policy_runner`
are its two entry points; :func:`run_runner` picks the binary given by ``--runner``, else
``policy-runner`` on ``PATH``, else the built-in one, and returns the same result either way."""

from __future__ import annotations

import json
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mrd import _core

#: Name of the runner binary looked up on ``PATH``.
RUNNER_NAME = "policy-runner"
#: What :func:`find_runner` returns when no binary is found: the in-process runner.
BUILTIN = "built-in (mrd._core.policy_runner)"


@dataclass(frozen=True)
class RunnerResult:
    """The exit code and output of one runner command."""

    code: int
    stdout: str
    stderr: str
    #: The binary's path, or :data:`BUILTIN`.
    runner: str


class RunnerFailed(RuntimeError):
    """The runner exited non-zero (its exit code and message are in the text)."""


def find_runner(runner: str | Path | None = None) -> Path | None:
    """The runner binary: ``runner`` when given (it must be an executable file), else
    ``policy-runner`` on ``PATH``, else ``None`` (use the built-in runner)."""
    if runner is not None:
        path = Path(runner)
        if not path.is_file():
            raise FileNotFoundError(f"--runner {path}: no such file (build it with `make runner`)")
        return path
    found = shutil.which(RUNNER_NAME)
    return Path(found) if found else None


def run_runner(argv: list[str], runner: str | Path | None = None) -> RunnerResult:
    """``policy-runner ARGV`` through :func:`find_runner`'s binary, or in process."""
    binary = find_runner(runner)
    if binary is None:
        code, out, err = _core.policy_runner(argv)
        return RunnerResult(code, out, err, BUILTIN)
    proc = subprocess.run([str(binary), *argv], capture_output=True, text=True, check=False)
    return RunnerResult(proc.returncode, proc.stdout, proc.stderr, str(binary))


def replay(weights: Path, log: Path, out_csv: Path | None = None, runner: str | Path | None = None) -> dict[str, Any]:
    """Replay the closed-loop ``log`` through the policy in ``weights`` (``--log``): the
    runner's JSON summary plus ``"runner"`` (which entry point ran it)."""
    argv = ["--weights", str(weights), "--log", str(log), "--json"]
    if out_csv is not None:
        argv += ["--out", str(out_csv)]
    result = run_runner(argv, runner)
    if result.code != 0:
        raise RunnerFailed(f"policy-runner failed (exit {result.code}): {result.stderr.strip()}")
    summary: dict[str, Any] = json.loads(result.stdout)
    summary["runner"] = result.runner
    return summary
