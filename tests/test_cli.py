"""The ``mrd`` command line: JSON schema, tables, files and errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mrd import CONTROLLERS, road_profile, simulate

METRIC_KEYS = {"rms_body_acc_mps2", "rms_suspension_deflection_m", "rms_dynamic_tire_load_n"}


def test_simulate_json_schema(cli) -> None:
    out = cli(
        "simulate",
        "--controller",
        "skyhook",
        "--road",
        "C",
        "--speed",
        "20",
        "--duration",
        "5",
        "--seed",
        "1",
        "--json",
    ).stdout
    obj = json.loads(out)
    assert {"controller", "road_class", "speed_mps", "duration_s", "seed", "config", "metrics"} <= set(obj)
    assert obj["controller"] == "skyhook" and obj["road_class"] == "C" and obj["seed"] == 1
    assert obj["speed_mps"] == 20.0 and obj["duration_s"] == 5.0
    assert set(obj["config"]) == {"car", "damper", "road", "sim", "control", "env", "reward"}
    assert METRIC_KEYS <= set(obj["metrics"])
    # The CLI reports exactly what the library computes.
    lib = simulate("skyhook", road_class="C", speed_mps=20, duration_s=5, seed=1)
    assert obj["metrics"] == pytest.approx(lib.metrics, rel=0, abs=0)


def test_simulate_all_table_and_json(cli) -> None:
    table = cli("simulate", "--controller", "all", "--duration", "2").stdout
    for name in ("passive", "mrd-max", "skyhook", "skyhook-ideal", "hybrid"):
        assert name in table
    objs = json.loads(cli("simulate", "--controller", "all", "--duration", "2", "--json").stdout)
    assert isinstance(objs, list) and len(objs) == len(CONTROLLERS) == 20
    assert {o["controller"] for o in objs} == set(CONTROLLERS)


def test_simulate_plot_and_road_csv_replay(cli, tmp_path) -> None:
    png = tmp_path / "h.png"
    cli("simulate", "--controller", "skyhook", "--duration", "3", "--plot", str(png))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    road_csv = tmp_path / "road.csv"
    cli("road", "--class", "D", "--speed", "20", "--duration", "10", "--seed", "4", "--out", str(road_csv))
    replay = json.loads(
        cli("simulate", "--controller", "passive", "--duration", "5", "--road-csv", str(road_csv), "--json").stdout
    )
    # Same road through the library (samples at the control period): same metrics.
    _, z = road_profile("D", 20.0, 10.0, seed=4)
    direct = simulate("passive", duration_s=5.0, road_samples_m=z[:6001])
    for k in METRIC_KEYS:
        assert replay["metrics"][k] == pytest.approx(direct.metrics[k], rel=1e-9)
    # ...and the replay equals the generated road run with the same seed.
    gen = simulate("passive", road_class="D", duration_s=5.0, seed=4)
    assert direct.metrics == gen.metrics


def test_road_csv_format(cli, tmp_path) -> None:
    out = tmp_path / "r.csv"
    png = tmp_path / "r.png"
    cli(
        "road",
        "--class",
        "C",
        "--speed",
        "20",
        "--duration",
        "2",
        "--seed",
        "1",
        "--out",
        str(out),
        "--plot",
        str(png),
    )
    lines = out.read_text().splitlines()
    assert lines[0] == "t_s,z_m"
    assert len(lines) == 2002
    t, _z = np.loadtxt(out, delimiter=",", skiprows=1, unpack=True)
    assert np.allclose(np.diff(t), 1e-3)
    assert png.exists()


def test_damper_loops(cli, tmp_path) -> None:
    png = tmp_path / "loops.png"
    obj = json.loads(
        cli(
            "damper",
            "--current",
            "0,1,2,3",
            "--amplitude",
            "0.02",
            "--frequency",
            "1.5",
            "--plot",
            str(png),
            "--json",
        ).stdout
    )
    peaks = [obj["peak_force_n"][k] for k in ("0", "1", "2", "3")]
    assert peaks == sorted(peaks) and peaks[0] > 0
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_errors_exit_cleanly(cli, tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[car]\nsprung_mass_kg = -1\n")
    p = cli("simulate", "--config", str(bad), check=False)
    assert p.returncode == 2
    assert "bad.toml: [car] sprung_mass_kg: must be > 0" in p.stderr
    assert "Traceback" not in p.stderr
    p = cli("simulate", "--road", "Z", check=False)
    assert p.returncode == 2 and "A-H" in p.stderr
    p = cli("simulate", "--controller", "lqr", check=False)
    assert p.returncode == 2


def test_help_explains(cli) -> None:
    out = cli("--help").stdout
    for word in ("simulate", "road", "damper", "bench", "reproduce", "config"):
        assert word in out
    sim_help = cli("simulate", "--help").stdout
    assert "skyhook-ideal" in sim_help and "--road-csv" in sim_help


def test_config_command_prints_loadable_toml(cli, tmp_path) -> None:
    text = cli("config").stdout
    assert "[damper]" in text and "sprung_mass_kg = 320.0" in text
    p = tmp_path / "c.toml"
    p.write_text(text)
    cli("simulate", "--config", str(p), "--duration", "1")


def test_unwritable_output_and_bad_numbers_exit_2(cli, tmp_path) -> None:
    p = cli("road", "--duration", "1", "--out", str(tmp_path), check=False)
    assert p.returncode == 2 and "is a directory" in p.stderr and "Traceback" not in p.stderr
    for args in (
        ("simulate", "--duration", "0"),
        ("bench", "sim", "--repeats", "0"),
        ("road", "--duration", "0.0001", "--out", str(tmp_path / "r.csv")),
    ):
        p = cli(*args, check=False)
        assert p.returncode == 2 and "Traceback" not in p.stderr, args
    p = cli("damper", "--amplitude", "1e300", "--json", check=False)
    assert p.returncode == 2 and "Infinity" not in p.stdout
