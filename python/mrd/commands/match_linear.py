"""``mrd match-linear``: the clipped linear law at a controller's own operating point, and what
the controller adds beyond it (:mod:`mrd.matched`)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from mrd.commands._args import (
    CONFIG_HELP,
    add_command,
    at_most,
    int_list,
    non_negative_int,
    positive_float,
    positive_int,
    roads,
)
from mrd.io import MAX_MODEL_BYTES, check_outputs
from mrd.matched import DURATION_S, EVALUATION_SEEDS, EVALUATIONS, RESTARTS, MatchedLinear
from mrd.tuning import TUNING_SEEDS

_DESCRIPTION = """\
What a controller adds beyond a clipped linear law at its own operating point.

For each road class, the controller runs on the tuning roads; the gain K of `linear-clipped`
(u = -K x, the clipped-optimal LQR's law with K searched instead of solved from a Riccati
equation, through the same MR damper) is then searched for the least body acceleration at
deflection and tire load no worse than the controller's there (Nelder-Mead from the config's
gain, --evaluations runs, then --restarts more searches from the best point). Both then run on
the evaluation roads. The linear law is tuned per road class: an advantage a learned
controller, one policy for every road, does not have."""

#: Search runs of one controller on three road classes at the defaults.
_RUNS = 3 * EVALUATIONS * (1 + RESTARTS) * len(EVALUATION_SEEDS)

_EPILOG = f"""\
outputs:
  stdout     per controller and road: the controller's and the matched law's body acc /
             deflection / tire load RMS as ratios to the linear passive damper (means over
             the seeds), on the tuning and on the evaluation roads, and the body-acc margin on
             the evaluation roads in points of passive (controller minus matched law;
             negative: the controller is better). "outside" marks a road where no searched
             gain was within the controller's deflection and tire load on the tuning roads
             (the least-exceeding one is shown). With --json, {{"matched": [{{...}}, ...]}}.
  --out F    the same JSON object, written atomically.

cost: at the defaults at most {_RUNS} closed-loop runs of {DURATION_S:g} s per controller and three
  road classes, about 12 CPU-min. Deterministic.

examples:
  mrd match-linear --model report/agent_a_imitation
  mrd match-linear --law lqr-rollout --config report/agent_a_imitation/config.toml --roads C,D

exit codes: 0 done, 2 bad input (file, option, config), 3 a run diverged.
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = add_command(
        sub, "match-linear", "the clipped linear law at a controller's own operating point", _DESCRIPTION, _EPILOG
    )
    p.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="DIR/model.zip",
        help=f"a trained agent (model.zip) or its run dir (repeat; at most {MAX_MODEL_BYTES >> 20} MiB)",
    )
    p.add_argument(
        "--law",
        action="append",
        default=[],
        metavar="NAME",
        help="a causal law at the config's gains: a `mrd simulate` law or lqr-rollout (repeat)",
    )
    p.add_argument(
        "--config",
        default=None,
        help=f"{CONFIG_HELP} (default: the first model's training config, else the defaults)",
    )
    p.add_argument("--roads", type=roads, default="BCD", help="ISO 8608 classes, each matched alone (default B,C,D)")
    p.add_argument(
        "--tuning-seeds",
        type=int_list,
        default=list(TUNING_SEEDS),
        help=f"road seeds the gain is searched on (default {','.join(map(str, TUNING_SEEDS))})",
    )
    p.add_argument(
        "--seeds",
        type=int_list,
        default=list(EVALUATION_SEEDS),
        help=f"evaluation road seeds, not among the tuning seeds (default {','.join(map(str, EVALUATION_SEEDS))})",
    )
    p.add_argument(
        "--duration",
        type=at_most(positive_float, 3600.0),
        default=DURATION_S,
        help=f"seconds per run (default {DURATION_S:g}, at most 3600)",
    )
    p.add_argument(
        "--evaluations",
        type=at_most(positive_int, 100_000),
        default=EVALUATIONS,
        help=f"closed-loop runs per search (default {EVALUATIONS})",
    )
    p.add_argument(
        "--restarts",
        type=at_most(non_negative_int, 100),
        default=RESTARTS,
        help=f"searches restarted from the best point so far (default {RESTARTS})",
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.add_argument("--out", default=None, metavar="FILE.json", help="also write the JSON object here")
    return p


def _ratios(r: tuple[float, float, float]) -> str:
    return " / ".join(f"{v:.3f}" for v in r)


def table(rows: list[MatchedLinear]) -> str:
    """The text table of ``rows``."""
    head = (
        "controller | road | on tuning roads: controller | matched | on evaluation roads: controller | matched | margin"
    )
    lines = [head, "-" * len(head)]
    for m in rows:
        flag = "" if m.within_limits else " (outside)"
        lines.append(
            f"{m.controller} | {m.road} | {_ratios(m.controller_on_tuning)} | {_ratios(m.matched_on_tuning)}{flag} | "
            f"{_ratios(m.controller_on_evaluation)} | {_ratios(m.matched_on_evaluation)} | "
            f"{m.body_acc_margin_points:+.1f} points"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from mrd.config import load_config
    from mrd.errors import ConfigError
    from mrd.evaluate import evaluation_config
    from mrd.io import atomic_write_text, json_ready
    from mrd.matched import law_runs, match_linear, model_file, model_runs

    if not args.model and not args.law:
        raise ConfigError("give at least one --model or --law to match")
    if set(args.tuning_seeds) & set(args.seeds):
        raise ConfigError(f"--seeds {args.seeds}: overlap the --tuning-seeds {args.tuning_seeds}")
    models = [model_file(m) for m in args.model]
    check_outputs([("--out", args.out)], [("--config", args.config), *(("--model", m) for m in models)])
    config = evaluation_config(models, load_config(args.config) if args.config is not None else None)
    controllers = [(str(m), model_runs(m, config)) for m in models]
    controllers += [(law, law_runs(law, config)) for law in args.law]
    total = len(controllers) * len(args.roads) * args.evaluations * (1 + args.restarts)
    rows: list[MatchedLinear] = []
    with tqdm(total=total, desc="searching K", unit="run", disable=args.json) as bar:
        for k, (name, runs) in enumerate(controllers, 1):
            bar.set_postfix_str(name)
            rows += match_linear(
                name,
                runs,
                config,
                roads=args.roads,
                tuning_seeds=args.tuning_seeds,
                evaluation_seeds=args.seeds,
                duration_s=args.duration,
                evaluations=args.evaluations,
                restarts=args.restarts,
                tick=bar.update,
            )
            # A search that converges stops short of its budget: count the budget as done.
            bar.update(k * total // len(controllers) - bar.n)
    out = json_ready({"matched": [m.to_json() for m in rows]})
    if args.out is not None:
        atomic_write_text(args.out, json.dumps(out, indent=2, allow_nan=False) + "\n")
    print(json.dumps(out, indent=2) if args.json else table(rows))
    return 0
