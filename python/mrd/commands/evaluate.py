"""``mrd evaluate``: the command-line front end of :mod:`mrd.evaluate` (paper Tables 4-5,
Figures 8-11, the Pareto comparison, ISO 2631 comfort, robustness)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from mrd.commands._args import add_command, checked, parsed, positive_int, roads
from mrd.config import load_config
from mrd.errors import ConfigError
from mrd.evaluate import BOUND_WEIGHTINGS
from mrd.io import MAX_CONFIG_BYTES, MAX_MODEL_BYTES, check_output_dir, check_outputs, json_ready


def plot_files(road: str, frequency_roads: str = "") -> tuple[str, ...]:
    """Every file ``--plot DIR`` may write when the figures show ``road`` (and, with
    ``--frequency``, the spectra of ``frequency_roads``)."""
    spectra = tuple(f"{stem}_{r}.png" for r in frequency_roads for stem in ("psd", "band_change"))
    return (
        *spectra,
        f"fig8_responses_{road}.png",
        f"fig9_damper_force_{road}.png",
        f"fig10_current_{road}.png",
        f"fig11_agents_{road}.png",
        "table5_change_vs_passive.png",
        "robustness_boxplots.png",
        "pareto.png",
    )


_EPILOG = """\
Every controller runs on the same seeded ISO 8608 road realisations (seeds 1..N per class).
Skyhook is tuned first (a c_sky sweep on other seeds, classes C and D) unless --no-tune; the
row "skyhook" of each road is the best of skyhook-onoff, skyhook-continuous and
skyhook-ideal there, named in its "law" field.

The Pareto comparison (issue 11) adds every law of `mrd simulate` with gains, tuned three
times on those other seeds (law@comfort: lowest body acceleration; law@reward: highest
training reward; law@all-better: lowest body acceleration with deflection and tire load
below passive on every tuning road, for a law that has such gains), through the MR damper
(kind "mr", the causal competitors) and on the ideal damper (kind "ideal", references), the
tuning's causal front (kind "front": every MR-damper grid point that no other one beats on
all three metrics of the tuning roads, named law@front<k>; competitors too, so dominance and
the gap are asked of a curve, not of three points per law), the
MR damper at 0 A (the other "passive"), and the non-causal
preview-optimal bound for each --bound weighting. For each road it reports every
controller's three RMS ratios to passive with 95 % CIs over seeds, the causal laws that
dominate each agent (no worse on all three, better on one), and the share of the gap to the
bound each agent closes.

outputs:
  stdout       Table 4 (RMS, mean ± std over seeds) and Table 5 (% change against passive),
               or with --json the object {"roads": {"D": {"passive": {...}, "skyhook": {...},
               "agent_a": {...}, ...}, ...}, "pareto": {"D": {"controllers": ...,
               "bound": ..., "dominated_by": ..., "gap_to_bound": ...}}, ...}
  --plot DIR   fig8_responses_C.png, fig9_damper_force_C.png, fig10_current_C.png,
               fig11_agents_C.png (two models), table5_change_vs_passive.png,
               robustness_boxplots.png (with --robustness), pareto.png (body acc vs
               tire load and vs deflection, with the bound's front)
  --frequency  per road (seed 1): Welch PSDs of body acc., deflection and dynamic tire load,
               their transmissibility from the road velocity, and the change against
               passive per third-octave band 0.315-25 Hz (table; with --plot DIR also
               psd_<road>.png and band_change_<road>.png). Needs --duration >= 32 s.
  --log-out F  closed-loop log of the last model on seed 1 of every road (time, raw
               observation, action, current, force; docs/weights-format.md) for policy-runner

exit codes: 0 done, 2 bad input (file, option, config), 3 a run diverged.
"""


def _duration(text: str) -> float:
    v = parsed(float, text, f"expected seconds, got {text!r}")
    return checked(v, 0 < v <= 3600, f"expected 0 < seconds <= 3600, got {text!r}")


def _weightings(text: str) -> list[str]:
    from mrd.simulate import PREVIEW_WEIGHTINGS

    if text.strip().lower() == "none":
        return []
    names = [w.strip() for w in text.split(",") if w.strip()]
    bad = [w for w in names if w not in PREVIEW_WEIGHTINGS]
    if not names or bad:
        raise argparse.ArgumentTypeError(
            f"expected weightings among {', '.join(PREVIEW_WEIGHTINGS)} (or none), got {text!r}"
        )
    return names


def _objectives(text: str) -> list[str]:
    from mrd.tuning import OBJECTIVES

    if text.strip().lower() == "none":
        return []
    names = [o.strip() for o in text.split(",") if o.strip()]
    bad = [o for o in names if o not in OBJECTIVES]
    if not names or bad:
        raise argparse.ArgumentTypeError(f"expected objectives among {', '.join(OBJECTIVES)} (or none), got {text!r}")
    return names


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``mrd evaluate``."""
    ev = add_command(
        sub,
        "evaluate",
        help="agents vs passive and tuned Skyhook on common roads (paper Tables 4-5, Figures 8-11)",
        description="Evaluate trained PPO agents (model.zip from `mrd train`, which needs mrd[train], or an\n"
        "exported actor.onnx from `mrd export`, which runs under onnxruntime in the core install) on\n"
        "the nominal plant.",
        epilog=_EPILOG,
    )
    ev.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="DIR/model.zip",
        help=f"a trained agent (model.zip, actor.onnx) or its run dir (repeat; at most {MAX_MODEL_BYTES >> 20} MiB)",
    )
    ev.add_argument("--roads", type=roads, default="BCD", help="road classes, e.g. B,C,D (default)")
    ev.add_argument("--seeds", type=positive_int, default=5, help="road seeds 1..N per class (default 5)")
    ev.add_argument("--duration", type=_duration, default=100.0, help="recorded seconds per run (default 100)")
    ev.add_argument(
        "--config",
        default=None,
        help=f"TOML of the evaluation physics, at most {MAX_CONFIG_BYTES >> 20} MiB "
        "(default: the first model's training config)",
    )
    ev.add_argument(
        "--no-tune", action="store_true", help="use the [control] gains as given: no c_sky sweep, no Pareto baselines"
    )
    ev.add_argument(
        "--bound",
        type=_weightings,
        default=list(BOUND_WEIGHTINGS),
        metavar="W1,W2",
        help=f"preview-optimal bound weightings on every road and seed (default: {','.join(BOUND_WEIGHTINGS)}; "
        "about 30 s of CPU per weighting for 5 seeds x 100 s of one road, the runs spread over the cores; "
        "'none' skips it)",
    )
    ev.add_argument(
        "--mpc",
        type=_weightings,
        default=[],
        metavar="W1,W2",
        help="also the causal MPC mpc-causal[W] for these weightings, a causal law through the MR damper: the "
        "bound's search with the road ahead replaced by its expected value given the present height (default: "
        "none; about 40 s of CPU per weighting for 5 seeds x 100 s of one road)",
    )
    ev.add_argument(
        "--rollout",
        type=_objectives,
        default=[],
        metavar="O1,O2",
        help="also lqr-rollout@O for these objectives of the tuned baselines (comfort, reward, all-better): the "
        "tuned lqr-clipped@O (or linear-clipped@O, [control] rollout_base_law) improved by one step of stochastic "
        "rollout, a causal law through the MR damper that "
        "never sees the road ahead ([control] rollout_horizon_s, rollout_samples, rollout_seed). Slow: about "
        "67 CPU s per 100 s of road at the defaults, mrd bench rollout (default: none)",
    )
    ev.add_argument("--robustness", type=positive_int, default=None, metavar="N", help="also N plants within +-20 %%")
    ev.add_argument("--robustness-road", type=roads, default="C", help="road class of the robustness study")
    ev.add_argument("--robustness-duration", type=_duration, default=30.0, help="seconds per plant (default 30)")
    ev.add_argument("--plot", default=None, metavar="DIR", help="write Figures 8-11 (and box plots) into DIR")
    ev.add_argument(
        "--log-out", default=None, metavar="FILE.csv", help="closed-loop log of the last model (never an input)"
    )
    ev.add_argument(
        "--frequency",
        action="store_true",
        help="also PSDs, transmissibilities and third-octave band changes against passive (needs --duration >= 32)",
    )
    ev.add_argument("--json", action="store_true", help="print the result as JSON")
    ev.add_argument("--quiet", action="store_true", help="no progress bars")
    return ev


def run(args: argparse.Namespace) -> int:
    from mrd.evaluate import evaluate, pareto_baselines, pareto_text, robust_baselines, robustness, tables_text
    from mrd.tuning import tune_baselines, tune_skyhook

    if not args.model:
        raise ConfigError("evaluate: give at least one --model DIR/model.zip")
    args.model = [str(Path(m) / "model.zip") if Path(m).is_dir() else m for m in args.model]
    for m in args.model:
        if not Path(m).is_file():
            raise ConfigError(f"--model {m}: no such file")
    from mrd.extras import require_extra
    from mrd.onnx_policy import is_onnx

    if not all(is_onnx(m) for m in args.model):
        require_extra("train", "mrd evaluate --model model.zip (an exported actor.onnx needs no extra)")
    inputs: list[tuple[str, str | Path | None]] = [("--config", args.config)]
    for m in args.model:
        inputs += [("--model", m), (f"the run config of --model {m}", Path(m).parent / "config.toml")]
    check_outputs([("--log-out", args.log_out)], inputs)
    if args.plot is not None:
        road = "C" if "C" in args.roads else args.roads[0]
        check_output_dir(
            "--plot",
            args.plot,
            plot_files(road, args.roads if args.frequency else ""),
            [*inputs, ("--log-out", args.log_out)],
        )
    if args.frequency:
        from mrd.frequency import check_duration

        check_duration(args.duration, "--duration")
    if len(args.robustness_road) != 1:
        raise ConfigError("--robustness-road: give one road class")
    if args.mpc and args.no_tune:
        raise ConfigError("--mpc: the causal MPC is reported in the Pareto evaluation, which --no-tune skips")
    if args.rollout and args.no_tune:
        raise ConfigError("--rollout: lqr-rollout improves the tuned LQR laws, which --no-tune skips")
    from mrd.evaluate import evaluation_config

    cfg = evaluation_config(args.model, load_config(args.config) if args.config else None)
    progress = not args.quiet and not args.json
    gains = {}
    tuning = None
    baselines = None
    if not args.no_tune:
        tuning = tune_skyhook("CD", seeds=(101, 102), config=cfg, progress=progress)
        gains = tuning.best_gain_nspm
        baselines = pareto_baselines(tune_baselines(config=cfg, progress=progress), cfg)
    ev = evaluate(
        args.model,
        roads=args.roads,
        seeds=list(range(1, args.seeds + 1)),
        duration_s=args.duration,
        config=cfg,
        skyhook_gains_nspm=gains,
        progress=progress,
        history_road="C" if "C" in args.roads else args.roads[0],
        log_out=args.log_out,
        baselines=baselines,
        bound_weightings=args.bound,
        frequency=args.frequency,
        mpc_weightings=args.mpc,
        rollout_objectives=args.rollout,
    )
    if args.robustness:
        robustness(
            ev,
            args.model,
            args.robustness,
            args.robustness_road,
            args.robustness_duration,
            progress=progress,
            baselines=None if baselines is None else robust_baselines(baselines),
        )
    table = ev.table()
    if tuning is not None:
        table["skyhook_tuning"] = tuning.to_json()
    if args.plot:
        from mrd.plotting import plot_comparison, plot_evaluation_figures, plot_robustness

        Path(args.plot).mkdir(parents=True, exist_ok=True)
        plot_evaluation_figures(ev.histories, "C" if "C" in args.roads else args.roads[0], args.plot)
        means = {r: {c: e for c, e in per.items()} for r, per in table["roads"].items()}
        plot_comparison(means, Path(args.plot) / "table5_change_vs_passive.png")
        if ev.robustness is not None:
            plot_robustness(ev.robustness, Path(args.plot) / "robustness_boxplots.png")
        if "pareto" in table:
            from mrd.plotting import plot_pareto

            plot_pareto(table["pareto"], Path(args.plot) / "pareto.png")
        if ev.spectra:
            from mrd.frequency import plot_frequency

            for road, per in ev.spectra.items():
                plot_frequency(per, road, float(cfg["road"]["speed_mps"]), 1, args.plot)
    if args.json:
        json.dump(json_ready(table), sys.stdout, indent=2)
        print()
    else:
        print(tables_text(table))
        if "pareto" in table:
            print()
            print(pareto_text(table))
        if "frequency" in table:
            from mrd.frequency import band_table_text

            for road, freq in table["frequency"].items():
                print()
                print(band_table_text(freq, road))
        if ev.robustness is not None:
            rob = ev.robustness
            head = f"{rob['n_plants']} plants within ±20 %, class {rob['road']}, Skyhook = {rob['skyhook_law']}"
            print(f"\nrobustness: {head}")
            for name, e in rob["controllers"].items():
                extra = (
                    f", beats Skyhook on {100 * e['beats_skyhook_fraction']:.0f} %"
                    if "beats_skyhook_fraction" in e
                    else ""
                )
                acc = e["rms_body_acc_mps2"]
                print(f"  {name}: body acc. {acc['mean']:.3f} ± {acc['std']:.3f} m/s²{extra}")
    return 0
