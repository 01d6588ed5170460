"""The ``mrd`` command line is one module per command (:mod:`mrd.commands`): every module is
registered in :data:`mrd.cli.COMMANDS` and the other way round, each has ``add_parser`` and
``run``, every command's help works, ``train``'s TrainConfig options are made from
``dataclasses.fields(TrainConfig)``, and the parser needs none of the optional extras."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib
import io
import os
import pkgutil
import subprocess
import sys
from pathlib import Path

import mrd.commands
import pytest
from mrd import cli
from mrd.commands import train as train_command
from mrd.train import TrainConfig, field_docs

ROOT = Path(__file__).resolve().parents[1]


def command_modules() -> set[str]:
    """Every command module of the package (``_args`` and other ``_`` modules are helpers)."""
    return {m.name for m in pkgutil.iter_modules(mrd.commands.__path__) if not m.name.startswith("_")}


def subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (action,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def help_of(*argv: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as e:
        cli.build_parser().parse_args([*argv, "--help"])
    assert e.value.code == 0, argv
    return out.getvalue()


def test_every_command_module_is_registered_and_the_other_way_round() -> None:
    registered = [m.__name__.removeprefix("mrd.commands.") for m in cli.COMMANDS]
    assert len(registered) == len(set(registered)), registered
    assert set(registered) == command_modules()
    for name in command_modules():
        module = importlib.import_module(f"mrd.commands.{name}")
        assert module in cli.COMMANDS
        assert callable(getattr(module, "add_parser", None)), name
        assert callable(getattr(module, "run", None)), name


def test_each_module_registers_its_command_and_runs_it() -> None:
    parsers = subparsers(cli.build_parser())
    assert list(parsers) == [m.__name__.rsplit(".", 1)[1].replace("_", "-") for m in cli.COMMANDS]
    for module in cli.COMMANDS:
        name = module.__name__.rsplit(".", 1)[1].replace("_", "-")
        assert parsers[name].get_default("func") is module.run, name
        # add_parser returns the parser it registered.
        sub = argparse.ArgumentParser(prog="x").add_subparsers()
        assert module.add_parser(sub) is sub.choices[name]


@pytest.mark.parametrize("module", cli.COMMANDS, ids=lambda m: m.__name__.rsplit(".", 1)[1])
def test_help_of_every_command(module) -> None:
    name = module.__name__.rsplit(".", 1)[1].replace("_", "-")
    text = help_of(name)
    assert text.startswith(f"usage: mrd {name}") and "Traceback" not in text


def test_help_of_every_benchmark() -> None:
    benches = subparsers(subparsers(cli.build_parser())["bench"])
    assert set(benches) == set(mrd.commands.bench.BENCHES)
    for what in benches:
        assert help_of("bench", what).startswith(f"usage: mrd bench {what}")


def test_bench_preview_times_the_weighting_asked_for(capsys) -> None:
    import json

    assert cli.main(["bench", "preview", "--duration", "0.2", "--weights", "handling"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["weights"] == "handling" and out["road_class"] == "C"
    # The runs spread over the cores give the serial runs' metrics.
    assert out["on_cores_same_metrics"] is True and out["threads"] >= 1
    with pytest.raises(SystemExit):
        cli.main(["bench", "preview", "--weights", "fastest"])
    assert "invalid choice: 'fastest'" in capsys.readouterr().err


def test_bench_rollout_compares_with_its_base_law(capsys) -> None:
    import json

    assert cli.main(["bench", "rollout", "--duration", "0.5", "--road", "D"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["benchmark"] == "rollout" and out["road_class"] == "D" and out["samples"] == 8
    assert out["rollout_cpu_s"] > out["lqr_clipped_cpu_s"] > 0
    assert 0 < out["periods_per_decision"] <= 17 * 8 * 50  # (16 levels + the LQR's) x futures x periods


def test_top_level_help_says_what_the_tool_does() -> None:
    text = " ".join(help_of().split())
    for words in ("MRFO", "ISO 8608", "PPO", "Agent A", "Agent B", "Pareto", "ISO 2631", "robustness", "Ray Tune"):
        assert words in text, words
    for words in ("ONNX", "weights", "C99", "policy-runner"):
        assert words in text, words


def test_train_options_are_the_trainconfig_fields() -> None:
    fields = {f.name: f for f in dataclasses.fields(TrainConfig)}
    docs = field_docs(TrainConfig)
    assert set(docs) == set(fields), "every TrainConfig field is documented"
    parser = subparsers(cli.build_parser())["train"]
    options = {a.dest: a for a in parser._actions if a.option_strings}
    assert set(train_command.FIELD_FLAGS) <= set(fields)
    for name in train_command.FIELD_FLAGS:
        f = fields[name]
        action = options.pop(name)
        assert action.option_strings == ["--" + name.replace("_", "-")]
        # Left out, the option is None: the --config file's [train] value, else the field's default.
        assert action.default is None
        assert f"default {f.default}" in (action.help or "")
        first_words = " ".join(docs[name].split()[1:4]).replace("``", "")
        assert first_words in (action.help or ""), (name, first_words)
        # The field's default is a value the option accepts.
        if action.type is not None:
            assert action.type(str(f.default)) == f.default
        if action.choices is not None:
            assert f.default in action.choices
    # The options that are not TrainConfig fields.
    assert set(options) == {"help", "out", "config", "force", "resume", "quiet"}
    help_text = help_of("train")
    for name in train_command.FIELD_FLAGS:
        assert "--" + name.replace("_", "-") in help_text


def test_train_options_reach_the_config(tmp_path) -> None:
    from mrd.train import load_train_config

    args = cli.build_parser().parse_args(
        ["train", "--out", str(tmp_path / "run"), "--agent", "B", "--timesteps", "1000", "--seed", "0"]
    )
    given = {name: getattr(args, name) for name in train_command.FIELD_FLAGS}
    assert given == {"agent": "B", "recipe": None, "timesteps": 1000, "seed": 0, "num_envs": None}
    tc, _ = load_train_config(None, **given)
    assert (tc.agent, tc.timesteps, tc.seed, tc.num_envs) == ("B", 1000, 0, TrainConfig().num_envs)


def test_train_resume_refuses_options_that_change_a_run(tmp_path, capsys) -> None:
    pytest.importorskip("torch")
    code = cli.main(["train", "--resume", str(tmp_path), "--agent", "B", "--num-envs", "4", "--force"])
    assert code == 2
    assert "train --resume: --agent, --num-envs, --force cannot change a run" in capsys.readouterr().err


def python(code: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "python")}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=cwd, check=False)


def test_the_parser_imports_no_optional_extra(tmp_path) -> None:
    p = python(
        "import sys\n"
        "from mrd.cli import build_parser\n"
        "build_parser()\n"
        "print(sorted(m for m in ('torch', 'stable_baselines3', 'tensorboard', 'onnx', 'ray', 'matplotlib')"
        " if m in sys.modules))\n",
        tmp_path,
    )
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("hidden", "argv", "extra"),
    [
        (("torch",), ["train", "--out", "run"], "train"),
        (("torch",), ["export", "--model", "m.zip", "--out", "x"], "train"),
        (("torch",), ["reproduce", "--out", "r"], "train"),
        (("ray",), ["sweep", "--out", "s"], "sweep"),
        (("torch",), ["bench", "train"], "train"),
    ],
)
def test_a_missing_extra_is_named(tmp_path, hidden, argv, extra) -> None:
    p = python(
        f"import sys; sys.modules.update({{m: None for m in {hidden!r}}})\n"
        f"from mrd.cli import main\nsys.exit(main({argv!r}))\n",
        tmp_path,
    )
    assert p.returncode == 2, p.stderr
    assert f"pip install 'mrd[{extra}]'" in p.stderr and "Traceback" not in p.stderr
    assert not any(tmp_path.iterdir()), "nothing written"
