"""The commands of the ``mrd`` command line, one module each.

Every command module exposes ``add_parser(subparsers) -> argparse.ArgumentParser``, which
registers the subcommand (its help, description, epilog and options, and ``extra=`` when it
needs an optional extra), and ``run(args) -> int``, which runs it and returns the exit code.
Imports of heavy or optional packages (torch, stable-baselines3, Ray, matplotlib) stay inside
``run`` so that ``mrd --help`` and the core commands work without them.

:data:`mrd.cli.COMMANDS` lists the modules in the order ``mrd --help`` shows them: a new
command is a new module here plus one line there. Modules whose name starts with ``_``
(:mod:`mrd.commands._args`: option value types and shared help texts) are not commands.
"""
