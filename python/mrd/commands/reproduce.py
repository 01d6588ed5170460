"""``mrd reproduce``: the whole pipeline (identification, Skyhook tuning, Agents A and B,
evaluation, export, replay) into one report."""

from __future__ import annotations

import argparse
from typing import Any

from mrd.commands._args import RUNNER_HELP, add_command, seed
from mrd.io import check_output_dir


def add_parser(sub: Any) -> argparse.ArgumentParser:
    rp = add_command(
        sub,
        "reproduce",
        help="the whole pipeline: identification, Skyhook tuning, Agents A and B, evaluation, export, replay",
        description="Runs every stage and writes OUT/report.md (every table and figure) and OUT/results.json\n"
        "(every number, and issue 11's targets with met / missed). It trains six agents into OUT/<name>/:\n"
        "agent_a and agent_b (the paper's PPO, `mrd train --recipe ppo`, on the nominal and the +-20 %\n"
        "plants), agent_a2 (a second reward weighting), and agent_a_imitation, agent_b_imitation and\n"
        "agent_a2_imitation (`mrd train`'s default recipe: DAgger from the causal lqr-rollout law, then\n"
        "one PPO update; the last with the teacher weighted for road holding). agent_a_imitation and\n"
        "agent_a also train at the next four seeds (OUT/<name>_seed<k>/), and their means,\n"
        "agent_a_imitation-mean5 and agent_a-mean5, decide issue 11's targets on the best agent (a\n"
        "mean of >= 5 seeds); the single agents are reported beside them. The paper's tables, the\n"
        "export and the replay are Agent B's (PPO).\n"
        "Budgets: quick (2 000 episodes = 2e6 steps of 5 ms per PPO agent; the time on 2\n"
        "cores is in docs/results.md), paper (5 000 episodes = 5e6 steps per agent), smoke (seconds;\n"
        "for tests). A finished agent with the same settings in OUT is reused; an interrupted one is\n"
        "resumed.",
    )
    rp.add_argument("--out", default="report", help="output directory (default report/)")
    rp.add_argument("--budget", choices=["quick", "paper", "smoke"], default="quick")
    rp.add_argument("--seed", type=seed, default=1)
    rp.add_argument("--quiet", action="store_true", help="no progress bars")
    rp.add_argument("--runner", default=None, help=RUNNER_HELP)
    rp.set_defaults(extra="train")
    return rp


def run(args: argparse.Namespace) -> int:
    from mrd.evaluate import tables_text
    from mrd.reproduce import markdown_table, reproduce

    check_output_dir("--out", args.out)
    results = reproduce(args.out, budget=args.budget, seed=args.seed, progress=not args.quiet, runner=args.runner)
    print(markdown_table(results["baselines"]["roads"]))
    print()
    print(tables_text(results["evaluation"]))
    print(f"\nwrote {args.out}/report.md, {args.out}/results.json and figures")
    return 0
