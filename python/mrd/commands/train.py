"""``mrd train``: train a PPO agent (A: nominal plant, B: +-20 % randomisation) on the Rust
vector env.

The options that set :class:`mrd.train.TrainConfig` fields are made from
``dataclasses.fields(TrainConfig)``: :data:`FIELD_FLAGS` names the fields given on the command
line (the others come from ``--config``'s ``[train]`` table) and their option types; each
option's help is the field's documentation (:func:`mrd.train.field_docs`) and its default. An
option left out is ``None``: the config file's value, else the field's default, applies."""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
from typing import Any

from mrd.commands._args import add_command, positive_int, seed
from mrd.errors import ConfigError
from mrd.io import MAX_CONFIG_BYTES, check_output_dir
from mrd.train import AGENT_RANDOMIZATION, MAX_NUM_ENVS, RECIPES, TrainConfig, TrainingInterrupted, field_docs

#: The :class:`TrainConfig` fields that are options of ``mrd train`` (``--num-envs`` for
#: ``num_envs``), with the keyword arguments of their ``add_argument`` (``limit``: a bound the
#: help states after the default). Adding an entry adds the option.
FIELD_FLAGS: dict[str, dict[str, Any]] = {
    "agent": {"choices": list(AGENT_RANDOMIZATION)},
    "recipe": {"choices": list(RECIPES)},
    "timesteps": {"type": positive_int},
    "seed": {"type": seed},
    "num_envs": {"type": positive_int, "limit": f"at most {MAX_NUM_ENVS}"},
}
#: Options that a ``--resume`` refuses, since they would change the run (``--timesteps`` may extend it).
_FIXED_ON_RESUME = (*(name for name in FIELD_FLAGS if name != "timesteps"), "out", "config", "force")


def flag(name: str) -> str:
    """The option of the :class:`TrainConfig` field ``name``."""
    return "--" + name.replace("_", "-")


def field_help(f: dataclasses.Field[Any], doc: str, limit: str | None = None) -> str:
    """The help of the option of field ``f``: its documentation ``doc`` on one line, without
    reST markup or the provenance notes "(paper)" and "(chosen)", then its default (and
    ``limit``), escaped for argparse."""
    text = re.sub(r"\s+", " ", doc.replace("``", "")).strip().rstrip(".")
    text = re.sub(r" \((?:paper|chosen)\)", "", text).replace("(chosen; ", "(").replace("(paper; ", "(")
    text = text[:1].lower() + text[1:]
    default = f"default {f.default}" + (f", {limit}" if limit else "")
    return (f"{text} ({default})" if text else default).replace("%", "%%")


def add_parser(sub: Any) -> argparse.ArgumentParser:
    tr = add_command(
        sub,
        "train",
        help="train a PPO agent (A: nominal plant, B: +-20 %% randomisation) on the Rust vector env",
        description="stable-baselines3 PPO after an imitation warm start\n"
        "(see `python -m pydoc mrd.train.TrainConfig`).\n"
        "--recipe imitation (the default, the best configuration of docs/results.md): DAgger of the\n"
        "causal lqr-rollout law for 200 000 decisions, then one PPO update (about 4 min on 2 cores).\n"
        "--recipe ppo: the paper's PPO, 200 000 steps (--timesteps) after a short warm start from the\n"
        "clipped LQR tuned for the reward. Keys given in --config's [train] or as options win over\n"
        "the recipe's defaults.\n"
        "Writes DIR/model.zip, checkpoint.zip, config.toml, episodes.csv, training_curve.png and tb/\n"
        '(TensorBoard), and constraint.csv and .png with [train] constraint = "passive" (the Lagrange\n'
        "multipliers that hold deflection and tire load below passive per road class).\n"
        "A checkpoint is saved after every update (default checkpoint_every = 1), so\n"
        "SIGKILL or a power cut loses at most one update; Ctrl-C or SIGTERM lets the current update\n"
        "finish and saves it (exit 130 / 143). --resume DIR continues bit-identically. A DIR that\n"
        "already holds a run is refused unless --resume or --force. Limits: --num-envs <= 1024,\n"
        "num_envs x n_steps <= 2^21 decisions per rollout, --timesteps <= 1e10; the progress bar\n"
        "shows the steps done.",
    )
    docs = field_docs(TrainConfig)
    for f in dataclasses.fields(TrainConfig):
        if f.name in FIELD_FLAGS:
            kwargs = dict(FIELD_FLAGS[f.name])
            limit = kwargs.pop("limit", None)
            tr.add_argument(flag(f.name), default=None, help=field_help(f, docs.get(f.name, ""), limit), **kwargs)
    tr.add_argument("--out", default=None, metavar="DIR", help="run directory (refused if it holds a run)")
    tr.add_argument(
        "--config", default=None, help=f"TOML with [train] and physics sections (at most {MAX_CONFIG_BYTES} bytes)"
    )
    tr.add_argument("--force", action="store_true", help="replace the run already in --out DIR (deletes its files)")
    tr.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="continue the run in DIR from its checkpoint (checkpoint.zip at most 256 MiB)",
    )
    tr.add_argument("--quiet", action="store_true", help="no progress bar")
    tr.set_defaults(extra="train")
    return tr


def run(args: argparse.Namespace) -> int:
    from mrd.train import RUN_FILES, load_train_config, train

    if args.resume is not None:
        given = [flag(k) for k in _FIXED_ON_RESUME if getattr(args, k)]
        if given:
            raise ConfigError(
                f"train --resume: {', '.join(given)} cannot change a run; it continues with DIR/config.toml "
                "(only --timesteps may extend it)"
            )
        out = args.resume
        check_output_dir("--resume", out)
        tc, env_cfg = load_train_config(f"{out}/config.toml", timesteps=args.timesteps)
    else:
        if args.out is None:
            raise ConfigError("train: give --out DIR (or --resume DIR)")
        out = args.out
        check_output_dir("--out", out, RUN_FILES, [("--config", args.config)])
        tc, env_cfg = load_train_config(args.config, **{name: getattr(args, name) for name in FIELD_FLAGS})
    try:
        model = train(out, tc, env_cfg, resume=args.resume is not None, progress=not args.quiet, force=args.force)
    except TrainingInterrupted as e:
        import signal

        name = signal.Signals(e.signum).name
        print(
            f"\ninterrupted ({name}): {e.checkpoint} holds the last completed update (step {e.timesteps}); "
            f"`mrd train --resume {out}` continues it",
            file=sys.stderr,
        )
        return 128 + e.signum
    print(f"wrote {model}, {out}/config.toml, {out}/episodes.csv, {out}/training_curve.png, {out}/tb/")
    return 0
