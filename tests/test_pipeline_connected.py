"""The pipeline is connected: a damper identified by `mrd identify` is what `mrd train
--config damper.toml` trains on (the run's config.toml, which evaluation and export read)."""

from __future__ import annotations

import tomllib

import pytest

pytest.importorskip("stable_baselines3")

from mrd.config import default_config
from mrd.identify import PARAMETER_NAMES
from mrd.rigdata import SHIPPED_FILE, shipped_rig_csv
from mrd.train import load_train_config


def test_train_on_an_identified_damper(tmp_path, cli) -> None:
    # A short identification on part of the rig data: a damper that differs from the default.
    with shipped_rig_csv(SHIPPED_FILE) as path:
        lines = path.read_text().splitlines()
    small = tmp_path / "small.csv"
    small.write_text("\n".join([lines[0]] + [ln for ln in lines[1:] if ln.split(",")[0] in {"40", "44"}]) + "\n")
    damper_toml = tmp_path / "damper.toml"
    cli("identify", "--data", str(small), "--budget", "100", "--population", "10", "--seed", "5",
        "--out", str(damper_toml), "--quiet")  # fmt: skip
    identified = tomllib.loads(damper_toml.read_text())["damper"]
    default = default_config()["damper"]
    assert any(identified[k] != default[k] for k in PARAMETER_NAMES), "the test needs a non-default damper"

    out = tmp_path / "run"
    cli("train", "--agent", "A", "--recipe", "ppo", "--timesteps", "512", "--num-envs", "2", "--seed", "1",
        "--config", str(damper_toml), "--out", str(out), "--quiet")  # fmt: skip
    _, env_cfg = load_train_config(out / "config.toml")
    assert all(env_cfg["damper"][k] == identified[k] for k in PARAMETER_NAMES)
    # The evaluation reads the plant from the run, so it sees the identified damper too.
    from mrd.evaluate import evaluation_config

    ev_cfg = evaluation_config([out / "model.zip"])
    assert all(ev_cfg["damper"][k] == identified[k] for k in PARAMETER_NAMES)
