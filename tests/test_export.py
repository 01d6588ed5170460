"""`mrd export`: ONNX export checked against torch, weights files checked against onnxruntime
by an independent reader (tests/weights_reader.py), quantisation, errors, CLI, determinism."""

from __future__ import annotations

import dataclasses
import itertools
import json
import shutil
import struct
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
onnx = pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

import weights_reader  # noqa: E402
from mrd import _core  # noqa: E402
from mrd.commands.export import lag_note  # noqa: E402
from mrd.config import ConfigError, validate  # noqa: E402
from mrd.export import (  # noqa: E402
    DEFAULT_OBS_LIMIT,
    META_CONTROL_PERIOD,
    META_LEVELS,
    META_OBS_SCALE,
    OPSET,
    DenseLayer,
    encode_weights,
    export_all,
    onnx_to_weights,
    read_onnx_actor,
    weights_logits,
)
from mrd.export.pipeline import CONFIG_COPY_MARK  # noqa: E402
from mrd.train import load_train_config, run_toml  # noqa: E402

#: A level table that is not the default one, so the tests see it come from config.toml.
LEVELS = [0.0, 0.75, 1.5, 2.25, 3.0]
#: A control period that is not a default one, so the tests see it come from config.toml.
PERIOD = 0.002


def _ppo(env, seed, activation="ReLU"):
    import torch
    from stable_baselines3 import PPO

    return PPO(
        "MlpPolicy",
        env,
        n_steps=64,
        batch_size=64,
        n_epochs=2,
        policy_kwargs={
            "net_arch": {"pi": [64, 64, 64], "vf": [64, 64, 64]},
            "activation_fn": getattr(torch.nn, activation),
        },
        seed=seed,
        device="cpu",
    )


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory):
    """A tiny PPO run (the paper's actor 4 → 64 → 64 → 64 → 5 levels, 2 ms control period) with
    its config.toml."""
    import torch
    from mrd.sb3 import RustVecEnv

    out = tmp_path_factory.mktemp("run")
    tc, cfg = load_train_config(None, num_envs=4, n_steps=64, batch_size=64, timesteps=1024, control_period_s=PERIOD)
    cfg["env"].update(episode_duration_s=0.2, warmup_s=0.05, current_levels_a=LEVELS, observation="paper")
    validate(cfg)
    assert cfg["sim"]["control_period_s"] == PERIOD
    (out / "config.toml").write_text(run_toml(tc, cfg))
    torch.set_num_threads(1)
    model = _ppo(RustVecEnv(4, config=cfg, seed=5), seed=5)
    model.learn(1024)
    model.save(out / "model.zip")
    return out


@pytest.fixture(scope="session")
def exported(run_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("export")
    result = export_all(run_dir / "model.zip", out)
    return out, result


@pytest.fixture(scope="session")
def states(run_dir):
    """≥ 10 000 raw observations: random-current rollouts of the Rust env batch (scaled
    observations multiplied back by the scale) plus uniform draws within ±3 scale units."""
    from mrd.sb3 import RustVecEnv

    cfg = load_train_config(run_dir / "config.toml")[1]
    env = RustVecEnv(16, config=cfg, seed=11)
    rng = np.random.default_rng(3)
    scale = np.asarray(_core.observation_scale()[:4])
    rows = [env.reset()]
    for _ in range(700):
        obs, *_ = env.step(rng.integers(0, len(LEVELS), size=16))
        rows.append(obs)
    scaled = np.concatenate(rows).astype(np.float64)
    uniform = rng.uniform(-3, 3, size=(2000, 4))
    return (np.concatenate([scaled, uniform]) * scale).astype(np.float32)


def _ort_logits(path, raw):
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    sess = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
    logits, level = sess.run(["logits", "level"], {"obs_raw": raw})
    assert level.dtype == np.int64 and np.array_equal(level, np.argmax(logits, axis=1))
    return logits


def _agreement(ref, other, tie=1e-6):
    """(fraction of equal decisions, ties of ref, disagreements outside ties)."""
    top2 = np.sort(ref, axis=1)[:, -2:]
    ties = (top2[:, 1] - top2[:, 0]) < tie
    differ = np.argmax(ref, axis=1) != np.argmax(other, axis=1)
    return 1 - differ.mean(), int(ties.sum()), int((differ & ~ties).sum())


def test_export_writes_every_file_and_the_onnx_check_passes(exported, run_dir) -> None:
    out, result = exported
    for name in ("actor.onnx", "weights.bin", "weights-int8.bin", "export_check.json"):
        assert (out / name).stat().st_size > 0, name
    # The run's config travels with the actor (mrd evaluate --model DIR/actor.onnx reads it),
    # under a first line that marks it as the export's copy.
    mark, copied = (out / "config.toml").read_text().split("\n", 1)
    assert mark.startswith(CONFIG_COPY_MARK) and copied == (run_dir / "config.toml").read_text()
    assert json.loads((out / "export_check.json").read_text()) == json.loads(json.dumps(result))
    check = result["onnx"]["ort_vs_torch"]
    assert check["states"] >= 10_000 and check["passed"]
    # Both f32 passes are within the forward error bound of the exact logits.
    assert check["max_diff_over_f32_bound"] <= 1.0
    assert check["disagreements_outside_ties"] == 0
    # SB3's own predict decides as the wrapper does, except at a tie of the top two logits
    # (it computes them in another order of operations; onnx_io's contract).
    assert result["onnx"]["sb3_disagreements_outside_ties"] == 0
    assert result["onnx"]["sb3_predict_agreement"] >= 0.999
    assert result["weights"]["f32"]["vs_onnxruntime"]["passed"]
    model = onnx.load(str(out / "actor.onnx"))
    onnx.checker.check_model(model, full_check=True)
    assert model.opset_import[0].version == OPSET
    meta = {p.key: p.value for p in model.metadata_props}
    assert json.loads(meta[META_OBS_SCALE]) == _core.observation_scale()[:4]  # the Rust constant, f64
    assert json.loads(meta[META_LEVELS]) == LEVELS  # from config.toml beside model.zip
    assert meta[META_CONTROL_PERIOD] == repr(PERIOD)  # [sim] control_period_s of config.toml
    assert result["onnx"]["control_period_s"] == PERIOD
    assert read_onnx_actor(out / "actor.onnx").control_period_s == PERIOD
    for info in result["weights"].values():
        assert info["control_period_s"] == PERIOD
    assert [i.name for i in model.graph.input] == ["obs_raw"]
    assert [o.name for o in model.graph.output] == ["logits", "level"]


def test_onnx_scaling_reproduces_the_env_observation(exported, run_dir) -> None:
    """The graph's scaling (f64 divide, then f32) maps raw readings back onto the env's own
    scaled observations: the scale is the Rust one, not a second copy."""
    import torch
    from mrd.export import actor_layers, actor_module
    from mrd.sb3 import RustVecEnv

    env = RustVecEnv(4, config=load_train_config(run_dir / "config.toml")[1], seed=2)
    obs = env.reset()
    for _ in range(200):
        obs, *_ = env.step(np.zeros(4, dtype=np.int64))
    graph = read_onnx_actor(exported[0] / "actor.onnx")
    raw = obs.astype(np.float64) * np.asarray(graph.obs_scale)
    rescaled = (raw / np.asarray(graph.obs_scale)).astype(np.float32)
    assert np.array_equal(rescaled, obs)
    from stable_baselines3 import PPO

    actor = actor_module(actor_layers(PPO.load(run_dir / "model.zip", device="cpu"), "model"), graph.obs_scale)
    with torch.no_grad():
        logits, _ = actor(torch.from_numpy(raw.astype(np.float32)))
    assert np.abs(_ort_logits(exported[0] / "actor.onnx", raw.astype(np.float32)) - logits.numpy()).max() <= 1e-5


def test_f32_weights_parse_and_match_onnxruntime(exported, states) -> None:
    out, _ = exported
    policy = weights_reader.read(str(out / "weights.bin"))
    assert policy.n_inputs == 4 and policy.n_levels == len(LEVELS) and policy.fallback_level == 0
    assert policy.control_period_s == PERIOD
    assert policy.obs_scale.tolist() == _core.observation_scale()[:4]
    assert policy.obs_limit.tolist() == list(DEFAULT_OBS_LIMIT[:4])
    assert policy.levels_a.tolist() == LEVELS
    assert [(layer.n_in, layer.n_out, layer.relu, layer.weight_type) for layer in policy.layers] == [
        (4, 64, True, 0),
        (64, 64, True, 0),
        (64, 64, True, 0),
        (64, len(LEVELS), False, 0),
    ]
    ref = _ort_logits(out / "actor.onnx", states)
    mine = weights_reader.logits(policy, states)
    assert states.shape[0] >= 10_000
    assert np.abs(mine - ref).max() <= 1e-5
    agree, ties, outside = _agreement(ref, mine)
    assert outside == 0, (agree, ties)
    # The stored f32 weights are the ONNX initializers, bit for bit.
    graph = read_onnx_actor(out / "actor.onnx")
    for layer, stored in zip(graph.layers, policy.layers, strict=True):
        assert np.array_equal(layer.weight, stored.weights) and np.array_equal(layer.bias, stored.bias)


def test_int8_weights_agree_with_f32_and_are_small(exported, states) -> None:
    out, result = exported
    f32 = weights_reader.read(str(out / "weights.bin"))
    q8 = weights_reader.read(str(out / "weights-int8.bin"))
    assert [layer.weight_type for layer in q8.layers] == [1, 1, 1, 1]
    assert q8.control_period_s == PERIOD
    size8, size32 = (out / "weights-int8.bin").stat().st_size, (out / "weights.bin").stat().st_size
    assert size8 < 0.30 * size32
    assert result["weights"]["int8"]["size_ratio_vs_f32"] == size8 / size32
    agree, _, _ = _agreement(weights_reader.logits(f32, states), weights_reader.logits(q8, states))
    assert agree >= 0.99
    assert result["weights"]["int8"]["vs_f32"]["argmax_agreement"] >= 0.99
    # The independent reader's int8 logits equal the runner's own (what export checked with).
    data = (out / "weights-int8.bin").read_bytes()
    x = (np.asarray(states, dtype=np.float64) / q8.obs_scale).astype(np.float32)
    assert np.array_equal(weights_reader.logits(q8, states), weights_logits(data, x))


def test_int16_input_layer_and_options(exported, states, tmp_path) -> None:
    out, _ = exported
    info = onnx_to_weights(
        out / "actor.onnx",
        tmp_path / "w.bin",
        "int8",
        input_layer="int16",
        fallback_level=2,
        obs_limit=[50.0, 5.0, 10.0, 0.2],
    )
    assert info["layer_types"] == ["int16", "int8", "int8", "int8"]
    policy = weights_reader.read(str(tmp_path / "w.bin"))
    assert [layer.weight_type for layer in policy.layers] == [2, 1, 1, 1]
    assert policy.fallback_level == 2 and policy.obs_limit.tolist() == [50.0, 5.0, 10.0, 0.2]
    f32 = weights_reader.read(str(out / "weights.bin"))
    agree, _, _ = _agreement(weights_reader.logits(f32, states), weights_reader.logits(policy, states))
    assert agree >= 0.99
    bad = np.array([[np.nan, 0, 0, 0], [0, 6.0, 0, 0], [0, 0, 0, 0.1]], dtype=np.float32)
    assert weights_reader.decide(policy, bad)[:2].tolist() == [2, 2]


def quantize(w: np.ndarray, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """The stored integers and scales of ``w`` as one linear layer written by the runner's
    encoder (``_core.encode_weights``), read back by the independent reader."""
    layer = DenseLayer(w, np.zeros(w.shape[0], np.float32), False)
    levels = [0.5 * k for k in range(w.shape[0])]
    data = encode_weights([layer], [kind], [1.0] * w.shape[1], [1e3] * w.shape[1], levels, 0, 0.005)
    (stored,) = weights_reader.parse(data).layers
    return stored.weights, stored.scales


def test_the_default_sensor_range_covers_every_observable() -> None:
    # DEFAULT_OBS_LIMIT is kept beside mrd_core's OBSERVATION_NAMES: one limit per observable,
    # so a policy of the longest observation kind gets a full obs_limit.
    assert len(DEFAULT_OBS_LIMIT) == len(_core.observation_names())
    assert all(v > 0 for v in DEFAULT_OBS_LIMIT)


def test_quantisation_rule() -> None:
    w = np.array([[0.0, 0.0, 0.0], [1.27, -0.005, 0.015], [-2.0, 1.0, 0.5]], dtype=np.float32)
    q, s = quantize(w, "int8")
    assert s.dtype == np.float32 and q.dtype == np.int8
    assert s[0] == 1.0 and q[0].tolist() == [0, 0, 0]  # a zero row gets s = 1
    assert s[1] == np.float32(np.float64(np.float32(1.27)) / 127) and q[1, 0] == 127
    assert np.abs(q).max() <= 127 and q[2, 0] == -127
    assert np.array_equal(q[1:], np.rint(w[1:].astype(np.float64) / s[1:, None].astype(np.float64)))
    # Round half to even: values exactly between two steps.
    half = np.array([[127.0, 0.5, 1.5, 2.5, -0.5]], dtype=np.float32)
    qh, sh = quantize(half, "int8")
    assert sh[0] == 1.0 and qh[0].tolist() == [127, 0, 2, 2, 0]
    q16, s16 = quantize(w, "int16")
    assert q16.dtype == np.int16 and q16[2, 0] == -32767 and s16[2] == np.float32(2.0 / 32767)


def test_written_layout_matches_the_spec_byte_for_byte(exported) -> None:
    data = (exported[0] / "weights-int8.bin").read_bytes()
    magic, version, bom, n_in, n_layers, n_levels, fallback, period = struct.unpack_from("<8sHHHHHHd", data)
    assert (magic, version, n_in, n_layers, n_levels, fallback) == (b"MRDPOLCY", 1, 4, 4, len(LEVELS), 0)
    assert data[10:12] == b"\xff\xfe" and bom == 0xFEFF
    assert data[20:28] == struct.pack("<d", PERIOD) and period == PERIOD  # control_period_s at byte 20
    assert struct.unpack("<I", data[-4:])[0] == zlib.crc32(data[:-4])
    n_levels = len(LEVELS)
    header = 28 + 8 * (4 + 4 + n_levels)
    assert struct.unpack_from("<4d", data, 28) == tuple(_core.observation_scale()[:4])  # obs_scale follows
    layers = [(4, 64), (64, 64), (64, 64), (64, n_levels)]
    assert len(data) == header + sum(6 + 4 * o + o * i + 4 * o for i, o in layers) + 4
    flipped = bytearray(data)
    flipped[100] ^= 1
    with pytest.raises(ValueError, match="crc32"):
        weights_reader.parse(bytes(flipped))
    with pytest.raises(ValueError, match="follow the checksum"):
        weights_reader.parse(data + b"\0")
    flipped = bytearray(data)
    flipped[22] ^= 1  # inside control_period_s: a value behind the checksum
    with pytest.raises(ValueError, match="crc32"):
        weights_reader.parse(bytes(flipped))
    for bad in (0.0, -0.001, 1.5, float("nan"), float("inf")):
        patched = data[:20] + struct.pack("<d", bad) + data[28:-4]
        patched += struct.pack("<I", zlib.crc32(patched))
        with pytest.raises(ValueError, match="control_period_s"):
            weights_reader.parse(patched)


def test_control_period_override_and_metadata(exported, tmp_path) -> None:
    src = exported[0] / "actor.onnx"
    info = onnx_to_weights(src, tmp_path / "w.bin", control_period_s=0.01)
    assert info["control_period_s"] == 0.01
    assert weights_reader.read(str(tmp_path / "w.bin")).control_period_s == 0.01
    for bad in (0, -1.0, 1.5, float("nan"), float("inf"), True, "0.001"):
        with pytest.raises(ConfigError, match="control_period_s"):
            onnx_to_weights(src, tmp_path / "bad.bin", control_period_s=bad)  # type: ignore[arg-type]
    assert not (tmp_path / "bad.bin").exists()
    # 1 s, the limit, is accepted.
    assert onnx_to_weights(src, tmp_path / "slow.bin", control_period_s=1.0)["control_period_s"] == 1.0

    def drop_period(model):
        keep = [p for p in model.metadata_props if p.key != META_CONTROL_PERIOD]
        del model.metadata_props[:]
        model.metadata_props.extend(keep)

    no_period = _edited(src, tmp_path / "noperiod.onnx", drop_period)
    assert read_onnx_actor(no_period).control_period_s is None
    with pytest.raises(ConfigError, match=f"no {META_CONTROL_PERIOD} metadata"):
        onnx_to_weights(no_period, tmp_path / "w2.bin")
    onnx_to_weights(no_period, tmp_path / "w2.bin", control_period_s=PERIOD)  # an explicit period is enough
    assert (tmp_path / "w2.bin").read_bytes() == (exported[0] / "weights.bin").read_bytes()

    for text, message in (("abc", "expected a number of seconds"), ("2.0", "<= 1.0"), ("nan", "finite")):

        def set_period(model, text=text):
            next(p for p in model.metadata_props if p.key == META_CONTROL_PERIOD).value = text

        with pytest.raises(ConfigError, match=f"metadata {META_CONTROL_PERIOD}.*{message}"):
            read_onnx_actor(_edited(src, tmp_path / "period.onnx", set_period))


def test_export_is_deterministic(exported, run_dir, tmp_path) -> None:
    out, result = exported
    onnx_to_weights(out / "actor.onnx", tmp_path / "a.bin", "int8")
    onnx_to_weights(out / "actor.onnx", tmp_path / "b.bin", "int8")
    assert (
        (tmp_path / "a.bin").read_bytes()
        == (tmp_path / "b.bin").read_bytes()
        == (out / "weights-int8.bin").read_bytes()
    )
    again = export_all(run_dir / "model.zip", tmp_path / "again")
    for name in ("actor.onnx", "weights.bin", "weights-int8.bin", "export_check.json"):
        assert (tmp_path / "again" / name).read_bytes() == (out / name).read_bytes(), name
    assert again == result


def test_writes_are_atomic(exported, tmp_path, monkeypatch) -> None:
    import mrd.io

    target = tmp_path / "weights.bin"
    target.write_bytes(b"old")

    def fail(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(mrd.io.os, "replace", fail)
    with pytest.raises(OSError):
        onnx_to_weights(exported[0] / "actor.onnx", target)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["weights.bin"]  # no temporary file left


def _edited(src, dst, edit):
    model = onnx.load(str(src))
    edit(model)
    onnx.save(model, str(dst))
    return dst


def test_unreadable_or_unexpected_onnx_is_refused(exported, tmp_path) -> None:
    src = exported[0] / "actor.onnx"
    (tmp_path / "junk.onnx").write_bytes(b"\x08\x07garbage" * 10)
    with pytest.raises(ConfigError, match=r"junk\.onnx: not a readable ONNX model"):
        read_onnx_actor(tmp_path / "junk.onnx")
    with pytest.raises(ConfigError, match="no such ONNX file"):
        read_onnx_actor(tmp_path / "missing.onnx")

    def tanh(model):
        next(n for n in model.graph.node if n.op_type == "Relu").op_type = "Tanh"

    with pytest.raises(ConfigError, match=r"tanh\.onnx: node .*expected Relu, found Tanh"):
        read_onnx_actor(_edited(src, tmp_path / "tanh.onnx", tanh))

    def drop_levels(model):
        keep = [p for p in model.metadata_props if p.key != META_LEVELS]
        del model.metadata_props[:]
        model.metadata_props.extend(keep)

    no_levels = _edited(src, tmp_path / "nolevels.onnx", drop_levels)
    with pytest.raises(ConfigError, match=f"no {META_LEVELS} metadata"):
        onnx_to_weights(no_levels, tmp_path / "w.bin")
    onnx_to_weights(no_levels, tmp_path / "w.bin", levels_a=LEVELS)  # explicit levels are enough

    def wrong_scale(model):
        next(p for p in model.metadata_props if p.key == META_OBS_SCALE).value = "[5.0, 0.25, 1.0, 0.02]"

    with pytest.raises(ConfigError, match="disagrees with the graph's divisor"):
        read_onnx_actor(_edited(src, tmp_path / "scale.onnx", wrong_scale))
    with pytest.raises(ConfigError, match="fallback_level"):
        onnx_to_weights(src, tmp_path / "w.bin", fallback_level=len(LEVELS))
    with pytest.raises(ConfigError, match="precision"):
        onnx_to_weights(src, tmp_path / "w.bin", precision="f16")


def test_bad_models_are_refused(run_dir, tmp_path) -> None:
    import gymnasium as gym
    from mrd.sb3 import RustVecEnv

    with pytest.raises(ConfigError, match="no such model file"):
        export_all(tmp_path / "none" / "model.zip", tmp_path / "out")
    shutil.copy(run_dir / "config.toml", tmp_path / "config.toml")
    (tmp_path / "model.zip").write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(ConfigError, match=r"model\.zip: not a readable stable-baselines3 PPO model"):
        export_all(tmp_path / "model.zip", tmp_path / "out")

    cfg = load_train_config(run_dir / "config.toml")[1]
    tanh = tmp_path / "tanh"
    tanh.mkdir()
    shutil.copy(run_dir / "config.toml", tanh / "config.toml")
    _ppo(RustVecEnv(2, config=cfg, seed=1), seed=1, activation="Tanh").save(tanh / "model.zip")
    with pytest.raises(ConfigError, match=r"Linear → Tanh .* not the supported \(Linear → ReLU\)\* chain"):
        export_all(tanh / "model.zip", tmp_path / "out")

    class ThreeObs(gym.Env):
        observation_space = gym.spaces.Box(-1, 1, shape=(3,))
        action_space = gym.spaces.Discrete(len(LEVELS))

    small = tmp_path / "small"
    small.mkdir()
    shutil.copy(run_dir / "config.toml", small / "config.toml")
    _ppo(ThreeObs(), seed=1).save(small / "model.zip")
    with pytest.raises(ConfigError, match=r"observation space .* shape \(3,\)"):
        export_all(small, tmp_path / "out")  # a run directory works as --model too

    lonely = tmp_path / "lonely"
    lonely.mkdir()
    shutil.copy(run_dir / "model.zip", lonely / "model.zip")
    with pytest.raises(ConfigError, match=r"config\.toml: missing"):
        export_all(lonely / "model.zip", tmp_path / "out")
    with pytest.raises(ConfigError, match="5 actions but"):
        export_all(lonely / "model.zip", tmp_path / "out", levels_a=[0.0, 1.0, 2.0])
    assert not (tmp_path / "out").exists()


def test_cli_names_the_plants_coil_lag(run_dir, tmp_path, cli, exported) -> None:
    """A run trained with a coil lag: the lag is the plant's, so no weights file holds it, but
    export_check.json gives it and the export prints the runner flag that runs that plant."""
    assert exported[1]["onnx"]["plant_current_lag_s"] == 0.0
    lagged = tmp_path / "lagged"
    lagged.mkdir()
    shutil.copy(run_dir / "model.zip", lagged / "model.zip")
    tc, cfg = load_train_config(run_dir / "config.toml")
    cfg["damper"]["current_lag_s"] = 0.015
    (lagged / "config.toml").write_text(run_toml(tc, cfg))
    out = tmp_path / "exp"
    proc = cli("export", "--model", str(lagged), "--out", str(out), "--precision", "f32")
    assert f"policy-runner --weights {out / 'weights.bin'} --simulate --current-lag 0.015" in proc.stdout
    assert json.loads((out / "export_check.json").read_text())["onnx"]["plant_current_lag_s"] == 0.015
    plain = cli("export", "--model", str(run_dir), "--out", str(tmp_path / "plain"), "--precision", "f32")
    assert "--current-lag" not in plain.stdout
    # Without the run's config.toml the lag is unknown, and said to be.
    lonely = tmp_path / "lonely"
    lonely.mkdir()
    shutil.copy(run_dir / "model.zip", lonely / "model.zip")
    bare = export_all(lonely / "model.zip", tmp_path / "bare", precisions=["f32"], levels_a=LEVELS)
    assert bare["onnx"]["plant_current_lag_s"] is None
    # A lag beyond what the runner simulates is said to be.
    assert "takes at most 1.0 s" in lag_note(2.0, out / "weights.bin")


def test_cli(run_dir, tmp_path, cli) -> None:
    out = tmp_path / "exp"
    proc = cli(
        "export",
        "--model",
        str(run_dir / "model.zip"),
        "--out",
        str(out),
        "--precision",
        "f32,int16",
        "--control-period",
        "0.005",
        "--json",
    )
    result = json.loads(proc.stdout)
    assert set(result["weights"]) == {"f32", "int16"}
    # --control-period overrides config.toml's 2 ms in the ONNX metadata and every weights file.
    assert result["onnx"]["control_period_s"] == 0.005
    meta = {p.key: p.value for p in onnx.load(str(out / "actor.onnx")).metadata_props}
    assert meta[META_CONTROL_PERIOD] == "0.005"
    for name in ("weights.bin", "weights-int16.bin"):
        assert weights_reader.read(str(out / name)).control_period_s == 0.005
    assert sorted(p.name for p in out.iterdir()) == [
        "actor.onnx",
        "export_check.json",
        "weights-int16.bin",
        "weights.bin",
    ]
    assert weights_reader.read(str(out / "weights-int16.bin")).layers[0].weight_type == 2
    for args, message in [
        (["--model", str(tmp_path / "nope.zip")], "nope.zip: no such model file"),
        (["--model", str(run_dir), "--fallback-level", "5"], "fallback_level: 5 is not one of the 5 levels"),
        (["--model", str(run_dir), "--precision", "f64"], "--precision"),
        (["--model", str(run_dir), "--obs-limit", "1,2,3"], "--obs-limit"),
        (["--model", str(run_dir), "--control-period", "0"], "--control-period"),
        (["--model", str(run_dir), "--control-period", "1.5"], "--control-period"),
        (["--model", str(run_dir), "--control-period", "fast"], "--control-period"),
    ]:
        proc = cli("export", *args, "--out", str(tmp_path / "bad"), check=False)
        assert proc.returncode == 2, proc.stderr
        assert message in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "bad").exists()
    assert "weights-int8.bin" in cli("export", "--help").stdout


def test_f32_error_bound_holds_and_is_not_vacuous() -> None:
    """The bound the f32 weights check uses: an f32 forward pass in any summation order stays
    within it of the exact (f64) result, and it stays well below the logits' own size (a worst
    case over summation orders: 3.4 % of max(1, |logit|) here, where the observed errors are
    ~1e-6; a wrong weight or bias moves a logit by far more)."""
    from mrd.export import DenseLayer, f32_error_bound

    rng = np.random.default_rng(7)
    sizes = [6, 64, 64, 64, 7]
    layers = [
        DenseLayer(
            rng.normal(0, 2 / np.sqrt(a), (b, a)).astype(np.float32),
            rng.normal(0, 0.5, b).astype(np.float32),
            k < len(sizes) - 2,
        )
        for k, (a, b) in enumerate(itertools.pairwise(sizes))
    ]
    x = rng.normal(0, 2, (2000, 6)).astype(np.float32)
    exact, fwd, rev = x.astype(np.float64), x, x
    for layer in layers:
        exact = exact @ layer.weight.T.astype(np.float64) + layer.bias
        fwd = fwd @ layer.weight.T + layer.bias  # numpy's f32 GEMM order
        rev = (rev[:, ::-1] @ layer.weight[:, ::-1].T).astype(np.float32) + layer.bias  # another order
        if layer.relu:
            exact, fwd, rev = np.maximum(exact, 0), np.maximum(fwd, 0), np.maximum(rev, 0)
    bound = f32_error_bound(layers, x)
    assert np.all(np.abs(fwd - exact) <= bound) and np.all(np.abs(rev - exact) <= bound)
    assert np.max(bound / np.maximum(1.0, np.abs(exact))) < 0.1


#: The C harness the runner's tests compile with the generated C (float/int16 records on stdin).
C_HARNESS = Path(__file__).resolve().parent.parent / "crates/policy-runner/tests/c/harness.c"


def test_int8q_file_and_generated_c_through_mrd_export(run_dir, states, tmp_path, cli) -> None:
    """`mrd export --c`: the integer-only v2 file and its C; the C, compiled on the host, gives
    the runner's integer levels on every state, and the file's decisions follow f32's."""
    out, cdir = tmp_path / "q", tmp_path / "c"
    proc = cli("export", "--model", str(run_dir), "--out", str(out), "--precision", "f32", "--c", str(cdir), "--json")
    result = json.loads(proc.stdout)
    info = result["weights"]["int8q"]
    data = (out / "weights-int8q.bin").read_bytes()
    assert data[:8] == b"MRDPOLCY" and struct.unpack_from("<H", data, 8)[0] == 2
    assert info["format_version"] == 2 and info["bytes"] == len(data)
    assert sorted(p.name for p in cdir.iterdir()) == ["mrd_policy.c", "mrd_policy.h"]
    header = (cdir / "mrd_policy.h").read_text()
    assert "#define MRD_POLICY_N_INPUTS 4" in header and "MRD_POLICY_CONTROL_PERIOD_US 2000" in header
    assert "0, 0.75, 1.5, 2.25, 3" in header
    # A barely trained policy has near-ties the integer path may break the other way; the
    # closed-loop states of the policy itself still agree almost always.
    assert info["vs_f32"]["by_source"]["closed_loop_policy"] >= 0.97, info["vs_f32"]
    levels = _core.int_policy_levels(data, np.ascontiguousarray(states, dtype=np.float64))
    f32_levels = np.argmax(weights_logits((out / "weights.bin").read_bytes(), _scaled(states)), axis=1)
    assert levels.shape == (len(states),) and np.mean(levels == f32_levels) >= 0.9

    if shutil.which("cc") is None:
        pytest.skip("no host C compiler `cc`: the generated C is not compiled")
    exe = tmp_path / "harness"
    cc_flags = ["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2"]
    subprocess.run(
        [*cc_flags, "-I", str(cdir), str(cdir / "mrd_policy.c"), str(C_HARNESS), "-o", str(exe)],
        check=True,
    )
    records = b"".join(b"\x00" + row.astype("<f4").tobytes() for row in states)
    bad = np.array([[np.nan, 0, 0, 0], [0, np.inf, 0, 0], [0, 0, 1e30, 0], [0, 0, 0, -1.0]], dtype=np.float32)
    records += b"".join(b"\x00" + row.astype("<f4").tobytes() for row in bad)
    c_out = np.frombuffer(subprocess.run([str(exe)], input=records, capture_output=True, check=True).stdout, np.uint8)
    c_levels, c_status = c_out[0::2], c_out[1::2].astype(np.int8)
    assert np.array_equal(c_levels[: len(states)], levels) and not c_status[: len(states)].any()
    # NaN, inf, beyond the limit: the fallback level 0 with status 1 (non-finite) or 2 (range).
    assert list(c_levels[len(states) :]) == [0, 0, 0, 0] and list(c_status[len(states) :]) == [1, 1, 2, 2]


def _scaled(raw):
    return (np.asarray(raw, np.float64) / np.asarray(_core.observation_scale()[:4])).astype(np.float32)


def test_the_onnx_check_bound_catches_a_wrong_export(exported) -> None:
    """The ORT-vs-torch bound (twice the f32 forward error bound) is far below what a wrong
    export does: a dropped bias or one weight with its sign flipped moves some logit past it
    (by more than 10 times). It is looser than rounding: first-layer weights rounded to f16
    stay within it."""
    from mrd.export.weights import f32_error_bound

    out, _ = exported
    graph = read_onnx_actor(out / "actor.onnx")
    x = np.random.default_rng(5).uniform(-1.0, 1.0, size=(2000, len(graph.obs_scale))).astype(np.float32)

    def logits(layers) -> np.ndarray:
        h = x.astype(np.float64)
        for layer in layers:
            h = h @ layer.weight.astype(np.float64).T + layer.bias.astype(np.float64)
            if layer.relu:
                h = np.maximum(h, 0.0)
        return h

    bound = 2 * f32_error_bound(graph.layers, x)
    exact = logits(graph.layers)

    def worst(layers) -> float:
        return float(np.max(np.abs(logits(layers) - exact) / bound))

    layers = list(graph.layers)
    no_bias = [*layers[:-1], dataclasses.replace(layers[-1], bias=np.zeros_like(layers[-1].bias))]
    w = layers[1].weight.copy()
    k = np.unravel_index(np.argmax(np.abs(w)), w.shape)
    w[k] = -w[k]
    flipped = [layers[0], dataclasses.replace(layers[1], weight=w), *layers[2:]]
    assert worst(no_bias) > 10 and worst(flipped) > 10


def test_the_exported_actor_in_the_loop_checks_its_action_count(exported, run_dir) -> None:
    """OnnxPolicy takes its action count from the exported level table; run_policy refuses it
    on a config with another number of levels, and runs it on its own."""
    from mrd.evaluate import run_policy
    from mrd.onnx_policy import OnnxPolicy

    cfg = load_train_config(run_dir / "config.toml")[1]
    policy = OnnxPolicy(exported[0] / "actor.onnx", cfg)
    assert policy.n_actions == len(LEVELS)
    assert np.isfinite(run_policy(policy, "C", (1,), 0.05, cfg).metrics["C"][0]["rms_body_acc_mps2"])
    other = {s: dict(v) for s, v in cfg.items()}
    other["env"]["current_levels_a"] = [0.0, 1.0, 2.0, 3.0]
    with pytest.raises(ConfigError, match=r"the model has 5 actions.*has 4 levels"):
        run_policy(policy, "C", (1,), 0.05, other)


def test_the_run_config_is_copied_only_when_the_export_keeps_its_levels_and_period(tmp_path) -> None:
    from mrd.export.pipeline import copy_run_config, run_config_plan

    run = tmp_path / "run"
    run.mkdir()
    (run / "model.zip").write_bytes(b"not read")
    (run / "config.toml").write_text("[env]\ncurrent_levels_a = [0.0, 3.0]\n")
    out = tmp_path / "out"
    out.mkdir()
    assert run_config_plan(run / "model.zip", out, [0.0, 1.0, 2.0], None) == "keep"  # it would contradict --levels-a
    assert run_config_plan(run / "model.zip", out, None, 0.01) == "keep"  # and --control-period
    assert run_config_plan(run, run, None, None) == "keep"  # exporting into the run dir: it is already there
    plan = run_config_plan(run, out, None, None)
    assert plan == "copy"
    copy_run_config(run, out, plan)
    assert (out / "config.toml").read_text().split("\n", 1)[1] == (run / "config.toml").read_text()
    assert run_config_plan(run, out, None, None) == "copy"  # an earlier export's copy is replaced
    # A later export with its own levels removes the copy its files would contradict.
    plan = run_config_plan(run, out, [0.0, 1.0], None)
    assert plan == "remove"
    copy_run_config(run, out, plan)
    assert not (out / "config.toml").exists()
    # A config.toml that no export wrote (another run's, the user's own) is never replaced.
    other = tmp_path / "other_run"
    other.mkdir()
    (other / "config.toml").write_text("[train]\nagent = 'A'\n")
    with pytest.raises(ConfigError, match=r"other_run/config.toml: exists and was not written by mrd export"):
        run_config_plan(run, other, None, None)
    assert run_config_plan(run, other, [0.0, 1.0], None) == "keep"
    assert (other / "config.toml").read_text() == "[train]\nagent = 'A'\n"


def test_an_export_refuses_to_replace_a_config_it_did_not_write(run_dir, tmp_path) -> None:
    out = tmp_path / "someone_elses_run"
    out.mkdir()
    (out / "config.toml").write_text("# mine\n")
    with pytest.raises(ConfigError, match="was not written by mrd export"):
        export_all(run_dir / "model.zip", out)
    assert sorted(p.name for p in out.iterdir()) == ["config.toml"]  # refused before any file was written
    assert (out / "config.toml").read_text() == "# mine\n"
