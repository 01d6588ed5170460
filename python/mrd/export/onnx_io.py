"""Writing ``actor.onnx`` from a PPO ``model.zip`` and checking it: onnxruntime against torch (and
torch against SB3's own decisions) on the check states (:mod:`mrd.export.states`).

The file: input ``obs_raw`` (float32, ``(N, n)``, the first ``n`` observables of ``[env] observation`` in
raw units), outputs ``logits`` (float32, ``(N, n_levels)``) and ``level`` (int64, ``(N,)``, the first
index of the largest logit), dynamic batch axis, opset :data:`OPSET`. The graph scales the input as
``mrd_core::env::observe`` does: ``Cast`` to double, ``Div`` by the f64 observation scale, ``Cast`` back
to float. The model's ``metadata_props`` carry the scale (:data:`~mrd.export.onnx_reader.META_OBS_SCALE`),
the current-level table of the training run's ``config.toml`` (:data:`~mrd.onnx_policy.META_LEVELS`)
and its control period (``[sim] control_period_s``, :data:`~mrd.onnx_policy.META_CONTROL_PERIOD`), so
the file alone is enough to convert it (:mod:`mrd.export.onnx_reader`, :mod:`mrd.export.weights`).

torch, onnx, onnxruntime and stable-baselines3 are imported inside the functions."""

from __future__ import annotations

import hashlib
import json
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from mrd.env import OBSERVATION_NAMES, OBSERVATION_SCALE
from mrd.errors import ConfigError
from mrd.export.actor import _load_ppo, _model_path, _torch_threads, actor_layers, actor_module, run_env_config
from mrd.export.files import CHECK_FILE, ONNX_FILE, _writer
from mrd.export.layers import F32
from mrd.export.limits import DEFAULT_FALLBACK_LEVEL, _check_levels, check_control_period
from mrd.export.onnx_reader import META_OBS_SCALE
from mrd.export.states import TIE_TOLERANCE, check_states, compare_decisions
from mrd.export.weights import F32_AGREEMENT, f32_agreement, scale_observations
from mrd.io import atomic_save, atomic_write_text
from mrd.onnx_policy import META_CONTROL_PERIOD, META_LEVELS

if TYPE_CHECKING:
    import onnx
    import torch

#: ONNX opset of ``actor.onnx`` (supported by the pinned onnxruntime; ``Gemm``/``ArgMax``/``Cast``/``Div``).
OPSET = 17

#: metadata_props keys ``actor.onnx`` is written with besides the ones its readers use
#: (:data:`~mrd.export.onnx_reader.META_OBS_SCALE`, :data:`~mrd.onnx_policy.META_LEVELS`,
#: :data:`~mrd.onnx_policy.META_CONTROL_PERIOD`); values are JSON, floats written with ``repr`` so
#: the f64 values round-trip exactly.
META_FORMAT = "mrd.format"
META_OBS_NAMES = "mrd.obs_names"
META_SOURCE_SHA256 = "mrd.source_sha256"
FORMAT_TAG = "mrd-actor/1"

#: Acceptance of the ONNX export: onnxruntime within twice the f32 forward error bound
#: (:func:`~mrd.export.weights.f32_error_bound`) of torch on every logit, and the same decision
#: except at a tie (:data:`~mrd.export.states.TIE_TOLERANCE`). Both are f32 forward passes whose
#: sums run in an order of their own (their GEMM kernels differ by CPU: 3e-5 apart on logits of
#: about 30 on an AVX2 machine, below 1e-5 on an AVX-VNNI one), so each is within the bound of
#: the exact result. A wrong export (a dropped bias, a weight with the wrong sign) misses it by
#: far; a small precision loss need not (the bound is first order in every sum, so it is loose:
#: first-layer weights rounded to f16 stay within it).
ORT_TOLERANCE = F32_AGREEMENT


def _ort_session(model_bytes: bytes) -> Any:
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    return ort.InferenceSession(model_bytes, sess_options=opts, providers=["CPUExecutionProvider"])


def onnx_logits(onnx_model: bytes | str | Path, obs_raw: F32) -> F32:
    """Logits of ``actor.onnx`` (bytes or a path) under onnxruntime (CPU, one thread)."""
    data = onnx_model if isinstance(onnx_model, bytes) else Path(onnx_model).read_bytes()
    out = _ort_session(data).run(["logits"], {"obs_raw": np.ascontiguousarray(obs_raw, dtype=np.float32)})
    return np.asarray(out[0], dtype=np.float32)


def _to_onnx(module: torch.nn.Module, n_obs: int) -> onnx.ModelProto:
    import tempfile

    import onnx
    import torch

    with tempfile.TemporaryDirectory(prefix="mrd-export-") as tmp, warnings.catch_warnings():
        path = Path(tmp) / ONNX_FILE
        # The TorchScript exporter (dynamo=False) warns that it is the legacy path; it needs no
        # onnxscript and gives the plain Cast/Div/Gemm/Relu/ArgMax graph the converter reads.
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module,
            (torch.zeros(1, n_obs, dtype=torch.float32),),
            path,
            dynamo=False,
            opset_version=OPSET,
            input_names=["obs_raw"],
            output_names=["logits", "level"],
            dynamic_axes={"obs_raw": {0: "batch"}, "logits": {0: "batch"}, "level": {0: "batch"}},
            do_constant_folding=True,
        )
        return onnx.load_from_string(path.read_bytes())


@dataclass
class _Exported:
    model_bytes: bytes
    states: F32
    sources: dict[str, tuple[int, int]]
    torch_logits: F32
    ort_logits: F32
    check: dict[str, Any]


def _export_onnx(
    model_zip: str | Path,
    out_dir: str | Path,
    levels_a: Sequence[float] | None,
    seed: int,
    fallback_level: int = DEFAULT_FALLBACK_LEVEL,
    control_period_s: float | None = None,
) -> _Exported:
    import onnx
    import torch

    path = _model_path(model_zip)
    cfg = run_env_config(path, levels_a, control_period_s)
    levels = _check_levels(cfg["env"]["current_levels_a"], f"{path.parent / 'config.toml'}: [env] current_levels_a")
    period = check_control_period(
        cfg["sim"]["control_period_s"], f"{path.parent / 'config.toml'}: [sim] control_period_s"
    )
    if isinstance(fallback_level, bool) or not isinstance(fallback_level, int) or not 0 <= fallback_level < len(levels):
        raise ConfigError(
            f"fallback_level: {fallback_level!r} is not one of the {len(levels)} levels "
            f"{list(levels)} A (0..{len(levels) - 1})"
        )
    model = _load_ppo(path)
    layers = actor_layers(model, str(path))
    if layers[-1].weight.shape[0] != len(levels):
        raise ConfigError(
            f"{path}: the actor has {layers[-1].weight.shape[0]} actions but [env] current_levels_a "
            f"{list(levels)} has {len(levels)} levels"
        )
    n_inputs = int(layers[0].weight.shape[1])
    scale = [float(v) for v in OBSERVATION_SCALE[:n_inputs]]
    with _torch_threads(1):
        actor = actor_module(layers, scale)
        proto = _to_onnx(actor, len(scale))
        meta = {
            META_FORMAT: FORMAT_TAG,
            META_OBS_SCALE: json.dumps(scale),
            META_LEVELS: json.dumps(list(levels)),
            META_CONTROL_PERIOD: repr(period),
            META_OBS_NAMES: json.dumps(list(OBSERVATION_NAMES[:n_inputs])),
            META_SOURCE_SHA256: hashlib.sha256(path.read_bytes()).hexdigest(),
        }
        onnx.helper.set_model_props(proto, meta)
        proto.doc_string = (
            f"Actor of an mrd PPO policy: obs_raw [{', '.join(OBSERVATION_NAMES[:n_inputs])}] -> logits over "
            "the current levels (metadata mrd.levels_a, A) and level = argmax (first index of the largest), "
            "one decision per control period (metadata mrd.control_period_s, s)."
        )
        try:
            onnx.checker.check_model(proto, full_check=True)
        except onnx.checker.ValidationError as e:  # pragma: no cover - the exporter's own output
            raise RuntimeError(f"exported ONNX model fails onnx.checker: {e}") from e
        model_bytes = proto.SerializeToString()

        net = actor.get_submodule("net")

        def predict(obs_scaled: F32) -> npt.NDArray[np.int64]:
            with torch.no_grad():
                logits = net(torch.from_numpy(np.ascontiguousarray(obs_scaled, dtype=np.float32)))
            return torch.argmax(logits, dim=1).numpy()

        states, sources = check_states(predict, cfg, seed=seed, n_inputs=n_inputs)
        with torch.no_grad():
            t_logits, t_level = actor(torch.from_numpy(states))
            # The wrapper must decide as SB3 itself does on the same scaled observations.
            scaled = (torch.from_numpy(states).to(torch.float64) / actor.get_buffer("obs_scale")).to(torch.float32)
            sb3_level = model.policy._predict(scaled, deterministic=True)
        torch_logits = t_logits.numpy().astype(np.float32)
        sb3_differ = sb3_level.numpy() != t_level.numpy()
        sb3_agree = float(1.0 - sb3_differ.mean())
        # SB3 computes the same logits in another order of operations, so only at a tie (top
        # two logits within TIE_TOLERANCE) may its pick differ.
        top2 = np.sort(torch_logits, axis=1)[:, -2:]
        sb3_outside_ties = int((sb3_differ & ((top2[:, 1] - top2[:, 0]) >= TIE_TOLERANCE)).sum())
    ort_logits = onnx_logits(model_bytes, states)
    ort_level = _ort_session(model_bytes).run(["level"], {"obs_raw": states})[0]
    level_ok = bool(ort_level.dtype == np.int64 and np.array_equal(ort_level, np.argmax(ort_logits, axis=1)))
    check = compare_decisions(torch_logits, ort_logits)
    ratio, within = f32_agreement(layers, scale_observations(states, scale), torch_logits, ort_logits)
    check["max_diff_over_f32_bound"] = ratio
    check["passed"] = within and check["disagreements_outside_ties"] == 0 and sb3_outside_ties == 0 and level_ok
    summary: dict[str, Any] = {
        "file": ONNX_FILE,
        "bytes": len(model_bytes),
        "opset": OPSET,
        "input": f"obs_raw float32 (N, {n_inputs}), raw units: " + ", ".join(OBSERVATION_NAMES[:n_inputs]),
        "outputs": "logits float32 (N, n_levels); level int64 (N,)",
        "obs_scale": scale,
        "levels_a": list(levels),
        "control_period_s": period,
        # The plant's coil lag is not in any weights file (it is the plant's, not the
        # controller's); `policy-runner --simulate --current-lag` takes it. Unknown (None)
        # without the run's config.toml.
        "plant_current_lag_s": float(cfg["damper"]["current_lag_s"])
        if (path.parent / "config.toml").is_file()
        else None,
        "source_sha256": meta[META_SOURCE_SHA256],
        "state_sources": {k: v[1] - v[0] for k, v in sources.items()},
        "tolerance": {
            "ort_logit_diff": ORT_TOLERANCE,
            "weights_logit_diff": F32_AGREEMENT,
            "tie_gap": TIE_TOLERANCE,
        },
        "ort_vs_torch": check,
        "ort_level_output_matches_argmax": level_ok,
        "sb3_predict_agreement": sb3_agree,
        "sb3_disagreements_outside_ties": sb3_outside_ties,
    }
    out = Path(out_dir)
    atomic_save(out / ONNX_FILE, _writer(model_bytes))
    return _Exported(model_bytes, states, sources, torch_logits, ort_logits, summary)


def _versions() -> dict[str, str]:
    import onnx
    import onnxruntime
    import stable_baselines3
    import torch

    return {
        "torch": str(torch.__version__),
        "stable_baselines3": str(stable_baselines3.__version__),
        "onnx": str(onnx.__version__),
        "onnxruntime": str(onnxruntime.__version__),
    }


def _raise_if_failed(check: dict[str, Any], what: str, out: Path) -> None:
    if not check["passed"]:
        raise RuntimeError(f"{what} check failed (figures in {out / CHECK_FILE}): {json.dumps(check)}")


def export_onnx(
    model_zip: str | Path,
    out_dir: str | Path,
    levels_a: Sequence[float] | None = None,
    seed: int = 0,
    control_period_s: float | None = None,
) -> dict[str, Any]:
    """Write ``out_dir/actor.onnx`` and ``out_dir/export_check.json`` from a PPO ``model.zip``
    (or its directory); returns the check figures (``["onnx"]["ort_vs_torch"]``). The level table
    and the control period come from ``config.toml`` beside the model unless ``levels_a`` or
    ``control_period_s`` is given; ``seed`` seeds the random part of the check states. Raises
    ``RuntimeError`` when onnxruntime and torch disagree."""
    out = Path(out_dir)
    exported = _export_onnx(model_zip, out, levels_a, seed, control_period_s=control_period_s)
    result = {"onnx": exported.check, "versions": _versions()}
    atomic_write_text(out / CHECK_FILE, json.dumps(result, indent=2) + "\n")
    _raise_if_failed(exported.check["ort_vs_torch"], "ONNX (onnxruntime vs torch)", out)
    return result
