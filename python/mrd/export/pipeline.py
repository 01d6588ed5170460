"""The whole export (``mrd export``): ``actor.onnx``, every weights file converted from it, the
integer-only ``weights-int8q.bin`` and its generated C, and ``export_check.json`` with every figure."""

from __future__ import annotations

import json
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mrd import _core
from mrd.errors import ConfigError
from mrd.export import weights
from mrd.export.files import C_FILES, CHECK_FILE, CONFIG_FILE, ONNX_FILE, WEIGHTS_FILES, _writer
from mrd.export.layers import F32
from mrd.export.limits import DEFAULT_FALLBACK_LEVEL, _obs_limit, check_control_period
from mrd.export.onnx_io import _export_onnx, _Exported, _versions
from mrd.export.onnx_reader import read_onnx_actor
from mrd.export.states import compare_decisions
from mrd.io import MAX_CONFIG_BYTES, atomic_save, atomic_write_text, read_text, same_file

#: Check-state sources the integer file is calibrated on (closed-loop states, not the uniform draws).
CALIBRATION_SOURCES = ("closed_loop_policy", "closed_loop_random")


def export_all(
    model_zip: str | Path,
    out_dir: str | Path,
    precisions: Sequence[str] = ("f32", "int8"),
    fallback_level: int = DEFAULT_FALLBACK_LEVEL,
    input_layer: str = "int8",
    obs_limit: Sequence[float] | None = None,
    levels_a: Sequence[float] | None = None,
    seed: int = 0,
    control_period_s: float | None = None,
    c_dir: str | Path | None = None,
) -> dict[str, Any]:
    """Export ``model_zip`` (or its directory) into ``out_dir``: ``actor.onnx``, one weights file
    per precision (``weights.bin``, ``weights-int8.bin``, ``weights-int16.bin``) converted from
    the ONNX file, and ``export_check.json`` with the figures this returns:

    * ``onnx.ort_vs_torch``: onnxruntime vs torch logits on the check states;
    * ``weights.<precision>``: the file's layout and size, its decisions and logits (computed with
      the format's arithmetic) against onnxruntime, and for quantised files against the f32 file
      and the size ratio to it.

    ``input_layer`` (``int8`` or ``int16``) is the type of the first layer of the int8 file.
    ``int8q`` (implied by ``c_dir``) writes the integer-only v2 file and compares its integer
    decisions with the f32 file's; ``c_dir`` receives ``mrd_policy.h`` and ``mrd_policy.c``.
    The control period (written into ``actor.onnx``'s metadata and every weights file) is the
    ``[sim] control_period_s`` of ``config.toml`` beside the model unless ``control_period_s``
    is given. Raises ``RuntimeError`` when the ONNX or the f32 check fails (the JSON is written first)."""
    if not precisions:
        raise ConfigError("precision: give at least one of " + ", ".join(weights.WEIGHT_TYPES))
    for p in precisions:
        if p not in WEIGHTS_FILES:
            raise ConfigError(f"precision: expected some of {', '.join(WEIGHTS_FILES)}, got {p!r}")
    if input_layer not in ("int8", "int16"):
        raise ConfigError(f"input_layer: expected int8 or int16, got {input_layer!r}")
    if c_dir is not None and "int8q" not in precisions:
        precisions = [*precisions, "int8q"]
    out = Path(out_dir)
    if control_period_s is not None:
        control_period_s = check_control_period(control_period_s, "control_period_s")
    config_plan = run_config_plan(model_zip, out, levels_a, control_period_s)  # refuses before any work
    exported = _export_onnx(model_zip, out, levels_a, seed, fallback_level, control_period_s)
    result: dict[str, Any] = {"onnx": exported.check, "weights": {}, "versions": _versions()}
    onnx_file = out / ONNX_FILE
    graph = read_onnx_actor(onnx_file)
    period = exported.check["control_period_s"]
    limit = _obs_limit(obs_limit, len(graph.obs_scale), str(onnx_file))
    x = weights.scale_observations(exported.states, graph.obs_scale)
    levels = tuple(levels_a) if levels_a is not None else (graph.levels_a or ())
    f32_types = weights.layer_types(len(graph.layers), "f32")
    f32_file = weights.encode_weights(graph.layers, f32_types, graph.obs_scale, limit, levels, fallback_level, period)
    f32_logits = weights.weights_logits(f32_file, x)
    f32_bytes: int | None = None
    failures: list[str] = []
    if not exported.check["ort_vs_torch"]["passed"]:
        failures.append("ONNX (onnxruntime vs torch)")
    for precision in sorted(set(precisions), key=list(WEIGHTS_FILES).index):
        if precision == "int8q":
            result["weights"][precision] = _write_int8q(out, f32_file, f32_logits, exported, c_dir)
            continue
        first = input_layer if precision == "int8" else None
        info = weights.onnx_to_weights(
            onnx_file,
            out / WEIGHTS_FILES[precision],
            precision,
            levels_a=levels_a,
            fallback_level=fallback_level,
            obs_limit=limit,
            input_layer=first,
        )
        # The file as written is what the runner will load: its logits, by the runner's code.
        logits = weights.weights_logits((out / WEIGHTS_FILES[precision]).read_bytes(), x)
        info["vs_onnxruntime"] = compare_decisions(exported.ort_logits, logits)
        if precision == "f32":
            f32_bytes = info["bytes"]
            check = info["vs_onnxruntime"]
            ratio, within = weights.f32_agreement(graph.layers, x, exported.ort_logits, logits)
            check["max_diff_over_f32_bound"] = ratio
            check["passed"] = within and check["disagreements_outside_ties"] == 0
            if not check["passed"]:
                failures.append("f32 weights (format arithmetic vs onnxruntime)")
        else:
            vs = compare_decisions(f32_logits, logits)
            vs["by_source"] = {
                name: float(np.mean(np.argmax(f32_logits[a:b], 1) == np.argmax(logits[a:b], 1)))
                for name, (a, b) in exported.sources.items()
            }
            info["vs_f32"] = vs
        result["weights"][precision] = info
    if f32_bytes is None:  # the ratio is to the f32 file that would have been written
        f32_bytes = len(f32_file)
    for precision, info in result["weights"].items():
        if precision != "f32":
            info["size_ratio_vs_f32"] = info["bytes"] / f32_bytes
    atomic_write_text(out / CHECK_FILE, json.dumps(result, indent=2) + "\n")
    if failures:
        raise RuntimeError(f"export check failed ({', '.join(failures)}); figures in {out / CHECK_FILE}")
    copy_run_config(model_zip, out, config_plan)
    return result


#: First line of the copy of the run's config that an export writes (:func:`run_config_plan`
#: replaces or removes only a file that starts with it).
CONFIG_COPY_MARK = "# mrd export: a copy of the config of the run that trained actor.onnx"


def run_config_plan(
    model_zip: str | Path, out: Path, levels_a: Sequence[float] | None, control_period_s: float | None
) -> str:
    """What an export into ``out`` does with :data:`CONFIG_FILE`: ``"copy"`` the training run's
    ``config.toml`` (so the export carries the physics its actor was trained with), ``"remove"``
    an earlier export's copy that the new files would contradict, or ``"keep"`` what is there.
    No copy when the export overrides the level table or the control period (the config would
    contradict the files' metadata), when the run has no config, or when ``out`` is the run's
    own directory. Raises ``ConfigError`` before any file is written when ``out`` holds a
    ``config.toml`` that no export wrote (a run's or the user's own): it is never replaced."""
    from mrd.export.actor import _model_path

    src = _model_path(model_zip).parent / CONFIG_FILE
    dst = out / CONFIG_FILE
    if same_file(src, dst):
        return "keep"
    ours = dst.is_file() and read_text(dst, "config", MAX_CONFIG_BYTES).startswith(CONFIG_COPY_MARK)
    if levels_a is not None or control_period_s is not None or not src.is_file():
        return "remove" if ours else "keep"
    if dst.exists() and not ours:
        raise ConfigError(
            f"{dst}: exists and was not written by mrd export (a run's or your own config); the export "
            f"would replace it with {src}: choose another output directory or move it"
        )
    return "copy"


def copy_run_config(model_zip: str | Path, out: Path, plan: str) -> None:
    """Carries out ``plan`` (:func:`run_config_plan`): the copy is written atomically, with
    :data:`CONFIG_COPY_MARK` as its first line."""
    from mrd.export.actor import _model_path

    dst = out / CONFIG_FILE
    if plan == "copy":
        src = _model_path(model_zip).parent / CONFIG_FILE
        atomic_write_text(dst, f"{CONFIG_COPY_MARK}: {src}\n" + read_text(src, "the run config", MAX_CONFIG_BYTES))
    elif plan == "remove":
        dst.unlink(missing_ok=True)


def _write_int8q(
    out: Path, f32_file: bytes, f32_logits: F32, exported: _Exported, c_dir: str | Path | None
) -> dict[str, Any]:
    """Writes ``weights-int8q.bin`` (and the C into ``c_dir``): the f32 file quantised by the
    runner on the closed-loop check states; returns its figures against the f32 file."""
    states = np.asarray(exported.states, dtype=np.float64)
    rows = [np.arange(*exported.sources[k]) for k in CALIBRATION_SOURCES if k in exported.sources]
    calibration = np.ascontiguousarray(states[np.concatenate(rows)] if rows else states)
    data = _core.quantize_weights(f32_file, calibration)
    atomic_save(out / WEIGHTS_FILES["int8q"], _writer(data))
    levels = _core.int_policy_levels(data, np.ascontiguousarray(states))
    f32_levels = np.argmax(f32_logits, axis=1)
    agree = levels == f32_levels
    info: dict[str, Any] = {
        "file": WEIGHTS_FILES["int8q"],
        "bytes": len(data),
        "crc32": f"{zlib.crc32(data[:-4]) & 0xFFFFFFFF:08x}",
        "precision": "int8q",
        "format_version": 2,
        "layer_types": ["int8q"],
        "calibration_states": int(calibration.shape[0]),
        "vs_f32": {
            "states": int(agree.size),
            "argmax_agree": int(agree.sum()),
            "argmax_agreement": float(agree.mean()),
            "by_source": {name: float(np.mean(agree[a:b])) for name, (a, b) in exported.sources.items()},
        },
    }
    if c_dir is not None:
        header, source = _core.emit_c(data, WEIGHTS_FILES["int8q"])
        cdir = Path(c_dir)
        cdir.mkdir(parents=True, exist_ok=True)
        for name, text in zip(C_FILES, (header, source), strict=True):
            atomic_write_text(cdir / name, text)
        info["c"] = [str(cdir / name) for name in C_FILES]
    return info


#: Alias: the one call that converts a trained model into every deployment file.
convert = export_all
