"""The ``mrd`` command line: :func:`build_parser` registers every command of :data:`COMMANDS`
(one module each in :mod:`mrd.commands`) and :func:`main` runs the one asked for, mapping its
errors to exit codes."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from importlib import import_module
from types import ModuleType

from mrd.commands._args import FORMATTER
from mrd.errors import ConfigError
from mrd.train import TrainingInterrupted

#: The command modules of :mod:`mrd.commands`, in the order ``mrd --help`` lists them: adding a
#: command is its module plus its name here. Each has ``add_parser(subparsers) ->
#: ArgumentParser`` and ``run(args) -> int`` (the exit code); heavy imports stay inside ``run``.
COMMAND_NAMES = (
    "simulate",
    "road",
    "damper",
    "config",
    "bench",
    "identify",
    "train",
    "tune_skyhook",
    "rig_data",
    "reproduce",
    "runner",
    "evaluate",
    "match_linear",
    "export",
    "sweep",
)
COMMANDS: tuple[ModuleType, ...] = tuple(import_module(f"mrd.commands.{name}") for name in COMMAND_NAMES)

DESCRIPTION = """\
Semi-active MR-damper suspension, from rig data to an embedded controller:
  identify   fit the MR damper model to rig data (MRFO, or differential evolution)
  simulate   the quarter car on ISO 8608 roads (`mrd road`) with the classical baselines:
             passive, Skyhook (tuned by `mrd tune-skyhook`), groundhook, hybrid, clipped LQR
  train      PPO agents on the Rust vector env: Agent A (nominal plant), Agent B (+-20 %
             randomisation)
  evaluate   agents vs the baselines on common roads: Pareto comparison with the
             preview-optimal bound, ISO 2631-1 comfort, robustness over plants
  match-linear
             what a controller adds beyond the clipped linear law at its own deflection
             and tire load
  sweep      training settings x seeds on Ray Tune
  export     a policy to ONNX, weights files (f32, int8, integer-only) and C99, replayed by
             the deterministic policy-runner (`mrd runner`)
`mrd reproduce` runs the whole pipeline into one report."""

EPILOG = (
    "Config files are TOML with sections [car] [damper] [road] [sim] [control] [env] [reward];\n"
    "`mrd config` prints every key with its default and unit.\n\n"
    "Exit codes: 0 success; 2 bad input (arguments, config, data file: the message names it);\n"
    "3 a run that could not complete (for example a diverged simulation); 130 / 143 interrupted\n"
    "by SIGINT / SIGTERM (no partial output is left).\n\n"
    "Files: every reader is bounded (config TOML 1 MiB, rig CSV 128 MiB, road CSV 256 MiB, model\n"
    "zip 256 MiB); an output is never one of the command's inputs (same path or inode), never\n"
    "an existing directory, symlink or device (- is stdout where a command says so), and is\n"
    "written to a temporary file then renamed into place."
)


def build_parser() -> argparse.ArgumentParser:
    """The ``mrd`` parser: one subcommand per module of :data:`COMMANDS`, whose ``run`` is the
    parsed namespace's ``func``."""
    p = argparse.ArgumentParser(prog="mrd", description=DESCRIPTION, formatter_class=FORMATTER, epilog=EPILOG)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub).set_defaults(func=command.run)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    import signal

    from mrd.extras import MissingExtra, require_extra
    from mrd.io import Terminated

    try:
        if getattr(args, "extra", None):
            what = " ".join(str(w) for w in ("mrd", args.command, getattr(args, "bench", None)) if w)
            require_extra(args.extra, what)
        code: int = args.func(args)
    except MissingExtra as e:
        print(f"mrd: error: {e}", file=sys.stderr)
        return 2
    except ConfigError as e:
        print(f"mrd: error: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:
        print(f"mrd: error: {e}", file=sys.stderr)
        return 3
    except BrokenPipeError:
        # The reader (for example `| head`) closed the pipe: not an error of ours.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except OSError as e:
        where = f"{e.filename}: " if e.filename else ""
        print(f"mrd: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    except TrainingInterrupted as e:  # from a command that trains on the way (reproduce)
        name = signal.Signals(e.signum).name
        print(f"\nmrd: interrupted ({name}); {e.checkpoint} holds step {e.timesteps}", file=sys.stderr)
        return 128 + e.signum
    except KeyboardInterrupt:
        print("\nmrd: interrupted (SIGINT); no partial output was left", file=sys.stderr)
        return 130
    except Terminated:
        print("mrd: terminated (SIGTERM); no partial output was left", file=sys.stderr)
        return 143
    except MemoryError:
        print("mrd: error: out of memory (the inputs ask for more than this machine has)", file=sys.stderr)
        return 3
    return code


if __name__ == "__main__":
    sys.exit(main())
