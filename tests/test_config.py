"""Bad parameters and bad config files give clear errors naming the file, section and key."""

from __future__ import annotations

import pytest
from mrd import ConfigError, default_config, load_config, simulate
from mrd.config import FIELD_DOCS, to_toml


def _write(tmp_path, text: str):
    p = tmp_path / "car.toml"
    p.write_text(text)
    return p


def test_defaults_are_complete_and_documented() -> None:
    cfg = default_config()
    assert set(cfg) == {"car", "damper", "road", "sim", "control", "env", "reward"}
    for section, table in cfg.items():
        assert set(table) == set(FIELD_DOCS[section]), section
    assert cfg["car"]["sprung_mass_kg"] == 320.0
    assert cfg["road"]["class"] == "C"


def test_round_trip_through_toml(tmp_path) -> None:
    cfg = default_config()
    cfg["car"]["sprung_mass_kg"] = 333.0
    p = _write(tmp_path, to_toml(cfg))
    assert load_config(p) == cfg


def test_partial_file_merges_onto_defaults(tmp_path) -> None:
    p = _write(tmp_path, "[car]\nsprung_mass_kg = 400\n[road]\nclass = 'D'\n")
    cfg = load_config(p)
    assert cfg["car"]["sprung_mass_kg"] == 400.0
    assert isinstance(cfg["car"]["sprung_mass_kg"], float)
    assert cfg["car"]["unsprung_mass_kg"] == 40.0
    assert cfg["road"]["class"] == "D"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[car]\nsprung_mass_kg = -1\n", r"car.toml: \[car\] sprung_mass_kg: must be > 0, got -1"),
        ("[car]\nunsprung_mass_kg = 0\n", r"\[car\] unsprung_mass_kg: must be > 0"),
        ("[car]\ntire_stiffness_npm = nan\n", r"\[car\] tire_stiffness_npm: must be a finite number"),
        ("[car]\npassive_damping_nspm = -3\n", r"\[car\] passive_damping_nspm: must be >= 0"),
        ("[car]\nsprung_mass = 300\n", r"\[car\] sprung_mass: unknown key"),
        ("[wheels]\nx = 1\n", r"unknown section \[wheels\]"),
        ("[car]\nsprung_mass_kg = 'heavy'\n", r"\[car\] sprung_mass_kg: expected a number, got str"),
        ("[car]\nsprung_mass_kg = true\n", r"\[car\] sprung_mass_kg: expected a number, got bool"),
        ("[sim]\nsubsteps = 2.5\n", r"\[sim\] substeps: expected an integer"),
        ("[sim]\nsubsteps = 0\n", r"\[sim\] substeps: is out of range"),
        ("[sim]\nintegrator = 'euler'\n", r"\[sim\] integrator: unknown scheme"),
        ("[road]\nclass = 'Q'\n", r"\[road\] class: unknown ISO 8608 road class"),
        ("[road]\nspeed_mps = 45\n", r"\[road\] speed_mps: is out of range"),
        ("[damper]\ngamma_per_m2 = 1.0\n", r"\[damper\] gamma_per_m2: is inconsistent"),
        ("[damper]\nc1_a_nspm = 0\n", r"\[damper\] c1_a_nspm: must be > 0"),
        ("[control]\nhybrid_sky_weight = 2\n", r"\[control\] hybrid_sky_weight: is out of range"),
        ("[control]\nconstant_current_a = 5\n", r"\[control\] constant_current_a: is out of range"),
        ("[car\nsprung_mass_kg = 1\n", r"car.toml: invalid TOML"),
        ("car = 3\n", r"\[car\] must be a table"),
    ],
)
def test_bad_file_is_refused_with_location(tmp_path, text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_config(_write(tmp_path, text))


def test_missing_file(tmp_path) -> None:
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_config(tmp_path / "nope.toml")


def test_bad_call_arguments() -> None:
    with pytest.raises(ConfigError, match="unknown controller 'lqr'"):
        simulate("lqr")
    with pytest.raises(ConfigError, match="seed"):
        simulate("passive", seed=-1)
    with pytest.raises(ConfigError, match="duration_s"):
        simulate("passive", duration_s=float("nan"))
    cfg = default_config()
    cfg["car"]["sprung_mass_kg"] = -5.0
    with pytest.raises(ConfigError, match=r"\[car\] sprung_mass_kg"):
        simulate("passive", config=cfg)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[env]\nwarmup_s = 1e6\n", r"\[env\] warmup_s: is out of range"),
        ("[env]\nepisode_duration_s = 0.0016\n", r"not a whole number of control periods"),
        ("[env]\nroad_classes = ''\n", r"\[env\] road_classes: must name at least one"),
        ("[env]\ncurrent_levels_a = []\n", r"\[env\] current_levels_a: is out of range"),
        ("[sim]\nsubsteps = 10000000000000000000000\n", r"\[sim\] substeps: integer out of range"),
        ("[sim]\nwarmup_s = 1e300\n", r"\[sim\] warmup_s: is out of range"),
    ],
)
def test_env_and_sim_limits_are_checked_without_running(tmp_path, text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_config(_write(tmp_path, text))


def test_non_utf8_file(tmp_path) -> None:
    p = tmp_path / "car.toml"
    p.write_bytes(b"\xff\xfe[car]\n")
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_config(p)
