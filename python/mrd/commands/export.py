"""``mrd export``: the command-line front end of :mod:`mrd.export` (the package; :func:`mrd.export.export_all`
does the work, issue 6)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from mrd.commands._args import add_command, checked, parsed

_DESCRIPTION = """\
Convert a trained PPO policy (the model.zip of `mrd train`) into the deployment files, in DIR:

  actor.onnx         the actor as ONNX (opset {opset}): input obs_raw float32 (N, 4) in raw units
                     [body acc. m/s^2, body vel. m/s, wheel vel. m/s, deflection m], scaled inside
                     the graph exactly as the env does; outputs logits (N, levels) and level (N,)
                     int64. Its metadata carry the observation scale (mrd.obs_scale), the
                     current of each level (mrd.levels_a, from config.toml beside model.zip) and
                     the control period (mrd.control_period_s, s: [sim] control_period_s of that
                     config.toml, or --control-period).
  weights.bin        f32 weights file (docs/weights-format.md v1), converted from actor.onnx; the
                     file `policy-runner` reads (its control_period_s is the period
                     `policy-runner --simulate` runs the plant at)
  weights-int8.bin   the same with int8 weights per output channel (about 30 % of the size)
  weights-int16.bin  with --precision int16
  weights-int8q.bin  with --precision int8q (or --c): the integer-only file (format v2): int8
                     weights, int32 biases, per-channel fixed-point requantisation, int16
                     observation; no float on the decision path. Quantised by policy-runner's
                     own code, calibrated on the closed-loop check states
  --c CDIR           also writes CDIR/mrd_policy.h and CDIR/mrd_policy.c: C99 of weights-int8q.bin
                     (const tables, no malloc, no stdio; int mrd_policy_decide(const float obs[N],
                     uint8_t *level) and the int16 variant mrd_policy_decide_q), bit-identical to
                     `policy-runner` on that file
  export_check.json  the checks: onnxruntime vs torch on {states} states (closed-loop states of
                     the policy, states under random currents, uniform draws): max |logit
                     difference| <= 1e-5 and identical decisions (ties within 1e-6 counted);
                     each weights file against onnxruntime, and int8 decision agreement and size
                     ratio against f32
  config.toml        a copy of the run's config.toml (its physics and level table), so that
                     `mrd evaluate --model DIR/actor.onnx` needs no --config; not written with
                     --levels-a or --control-period, whose values it would contradict (an
                     earlier export's copy is then removed). A config.toml in DIR that no
                     export wrote is never replaced: the export stops before writing anything

The run's coil lag ([damper] current_lag_s) belongs to the plant, not the controller, so no weights
file holds it: export_check.json gives it (onnx.plant_current_lag_s; null without the run's
config.toml), and when it is not 0 the export prints the `policy-runner --simulate --current-lag`
that simulates the policy with that lag (the runner's car and damper are otherwise the defaults).

The weights files command --fallback-level (default 0 = the lowest current: 0 A, the soft state an
MR damper takes when its driver loses power) for a reading outside the sensor range --obs-limit
(default 100 m/s^2, 10 m/s, 20 m/s, 0.5 m) or not finite.
"""


def _levels(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _obs_limit(text: str) -> list[float]:
    values = _levels(text)
    if len(values) != 4 or not all(v > 0 and v != float("inf") for v in values):
        raise argparse.ArgumentTypeError(f"expected 4 positive numbers (m/s^2, m/s, m/s, m), got {text!r}")
    return values


def _precisions(text: str) -> list[str]:
    from mrd.export import WEIGHTS_FILES

    values = [x.strip() for x in text.split(",") if x.strip()]
    bad = [v for v in values if v not in WEIGHTS_FILES]
    if not values or bad:
        raise argparse.ArgumentTypeError(f"expected some of {','.join(WEIGHTS_FILES)}, got {text!r}")
    return values


def _period(text: str) -> float:
    from mrd.export import MAX_CONTROL_PERIOD_S

    v = parsed(float, text, f"expected a number of seconds, got {text!r}")
    # NaN fails too; inf is above the limit.
    return checked(
        v, 0 < v <= MAX_CONTROL_PERIOD_S, f"must be a period in s, > 0 and <= {MAX_CONTROL_PERIOD_S}, got {text!r}"
    )


def _level(text: str) -> int:
    v = parsed(int, text, f"not an integer: {text!r}")
    return checked(v, v >= 0, f"must be a level index >= 0, got {v}")


def run(args: argparse.Namespace) -> int:
    from mrd.export import C_FILES, CHECK_FILE, CONFIG_FILE, ONNX_FILE, WEIGHTS_FILES, export_all
    from mrd.export.actor import _model_path
    from mrd.export.pipeline import run_config_plan
    from mrd.io import check_output_dir

    model = _model_path(args.model)
    precisions = list(args.precision)
    if args.c is not None and "int8q" not in precisions:
        precisions.append("int8q")
    files = [ONNX_FILE, CHECK_FILE, *(WEIGHTS_FILES[p] for p in precisions)]
    if run_config_plan(model, Path(args.out), args.levels_a, args.control_period) == "copy":
        files.append(CONFIG_FILE)  # copied beside actor.onnx (export_all)
    check_output_dir(
        "--out", args.out, files, [("--model", model), ("the run config of --model", model.parent / "config.toml")]
    )

    if args.c is not None:
        check_output_dir("--c", args.c, list(C_FILES), [("--model", model)])
    result = export_all(
        args.model,
        args.out,
        precisions=precisions,
        c_dir=args.c,
        fallback_level=args.fallback_level,
        input_layer=args.input_layer,
        obs_limit=args.obs_limit,
        levels_a=args.levels_a,
        control_period_s=args.control_period,
    )
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    o = result["onnx"]
    c = o["ort_vs_torch"]
    print(
        f"{args.out}/{o['file']}: {o['bytes']} bytes, opset {o['opset']}; "
        f"onnxruntime vs torch on {c['states']} states: "
        f"max |dlogit| {c['max_abs_logit_diff']:.3g}, decisions {100 * c['argmax_agreement']:.3f} % "
        f"({c['ties']} ties); control period {o['control_period_s']!r} s"
    )
    for precision, w in result["weights"].items():
        line = f"{args.out}/{w['file']}: {w['bytes']} bytes ({'/'.join(dict.fromkeys(w['layer_types']))})"
        if precision == "f32":
            v = w["vs_onnxruntime"]
            line += f", vs onnxruntime max |dlogit| {v['max_abs_logit_diff']:.3g}, decisions "
            line += f"{100 * v['argmax_agreement']:.3f} %"
        else:
            v = w["vs_f32"]
            line += (
                f" = {100 * w['size_ratio_vs_f32']:.1f} % of f32, decisions vs f32 {100 * v['argmax_agreement']:.3f} %"
            )
        print(line)
        for path in w.get("c", []):
            print(f"wrote {path}")
    print(f"wrote {args.out}/export_check.json")
    lag = o["plant_current_lag_s"]
    if lag:
        print(lag_note(lag, Path(args.out) / WEIGHTS_FILES[precisions[0]]))
    return 0


def lag_note(lag_s: float, weights_file: Path) -> str:
    """What ``mrd export`` says about a training run's coil lag of ``lag_s`` > 0 s: no weights
    file holds it, so ``policy-runner --simulate`` needs it as ``--current-lag`` (at most
    ``mrd._core.MAX_RUNNER_CURRENT_LAG_S``)."""
    from mrd._core import MAX_RUNNER_CURRENT_LAG_S

    head = (
        f"note: the training run's damper has a coil lag ([damper] current_lag_s = {lag_s!r} s), "
        "which no weights file holds"
    )
    if lag_s > MAX_RUNNER_CURRENT_LAG_S:
        return f"{head}; policy-runner --simulate takes at most {MAX_RUNNER_CURRENT_LAG_S} s (--current-lag)"
    return (
        f"{head}: simulate the policy with it by `policy-runner --weights {weights_file} --simulate "
        f"--current-lag {lag_s!r} ...` (the runner's car and damper are otherwise the defaults)"
    )


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``mrd export``."""
    from mrd.export import CHECK_STATES, DEFAULT_FALLBACK_LEVEL, OPSET

    ex = add_command(
        sub,
        "export",
        help="convert a trained policy into actor.onnx and the weights files policy-runner reads",
        description=_DESCRIPTION.format(opset=OPSET, states=CHECK_STATES),
    )
    ex.add_argument(
        "--model",
        required=True,
        metavar="RUN/model.zip",
        help="the PPO model (or its run directory; at most 256 MiB, config.toml beside it at most 1 MiB)",
    )
    ex.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="output directory (created if needed; its files are never the model or its config)",
    )
    ex.add_argument(
        "--precision",
        type=_precisions,
        default=["f32", "int8"],
        metavar="LIST",
        help="weights files to write, comma-separated from f32,int8,int16,int8q (default f32,int8; "
        "int8q is the integer-only v2 file)",
    )
    ex.add_argument(
        "--c",
        default=None,
        metavar="CDIR",
        help="also write the C99 controller CDIR/mrd_policy.h, CDIR/mrd_policy.c (implies int8q)",
    )
    ex.add_argument(
        "--fallback-level",
        type=_level,
        default=DEFAULT_FALLBACK_LEVEL,
        metavar="K",
        help="level commanded on an invalid reading (default 0: the lowest current, 0 A)",
    )
    ex.add_argument(
        "--input-layer",
        choices=["int8", "int16"],
        default="int8",
        help="weight type of the first (4 -> 64) layer of weights-int8.bin (default int8)",
    )
    ex.add_argument(
        "--obs-limit",
        type=_obs_limit,
        default=None,
        metavar="A,V,W,D",
        help="sensor range in raw units: body acc. m/s^2, body vel. m/s, wheel vel. m/s, deflection m "
        "(default 100,10,20,0.5)",
    )
    ex.add_argument(
        "--levels-a",
        type=_levels,
        default=None,
        metavar="I0,I1,...",
        help="current of each level, A (default: [env] current_levels_a of config.toml beside the model)",
    )
    ex.add_argument(
        "--control-period",
        type=_period,
        default=None,
        metavar="S",
        help="the period the policy decides at, s, written into the ONNX metadata and the weights files "
        "(default: [sim] control_period_s of config.toml beside the model)",
    )
    ex.add_argument("--json", action="store_true", help="print export_check.json's figures as JSON")
    ex.set_defaults(extra="train")
    return ex
