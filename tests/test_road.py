"""ISO 8608 road generation: spectrum, statistics, reproducibility, CSV round trip."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from mrd import road_profile
from mrd.config import ConfigError
from mrd.road import read_road_csv, write_road_csv
from scipy.signal import welch

GQ0 = {c: 16e-6 * 4**i for i, c in enumerate("ABCDEFGH")}


@pytest.mark.parametrize(("road", "speed"), [("C", 20.0), ("A", 10.0), ("F", 35.0)])
def test_spatial_psd_matches_iso_within_10_percent(road: str, speed: float) -> None:
    # A sampled 1/n² spectrum picks up aliases near Nyquist (≈ 12 % at 1 cycle/m with 0.2 m
    # spacing); a 2 ms period keeps that below 0.5 % at these speeds, as at the 1 ms default.
    dt = 0.002
    dx = speed * dt
    length_m = 300_000.0
    _, z = road_profile(road, speed, length_m / speed, seed=5, sample_period_s=dt)
    n, g = welch(z, fs=1.0 / dx, nperseg=int(4000.0 / dx), window="hann")
    edges = np.geomspace(0.05, 1.0, 11)
    for lo, hi in itertools.pairwise(edges):
        band = (n >= lo) & (n < hi)
        iso = GQ0[road] * (n[band] / 0.1) ** -2
        ratio = g[band].mean() / iso.mean()
        assert abs(ratio - 1) <= 0.10, f"{road} {lo:.3f}-{hi:.3f} cycles/m: ratio {ratio:.3f}"


def test_same_seed_same_bits_other_seed_differs() -> None:
    _, a = road_profile("D", 20.0, 30.0, seed=9)
    _, b = road_profile("D", 20.0, 30.0, seed=9)
    _, c = road_profile("D", 20.0, 30.0, seed=10)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, c)


def test_first_values_are_pinned() -> None:
    """The generator is portable: these bits must never change (cross-platform golden)."""
    _, z = road_profile("C", 20.0, 0.002, seed=1)
    # Golden values (recorded 2026-12-13): xoshiro256++ bits are pinned in the Rust tests
    # against an independent implementation; these pin the normal deviates and OU update.
    assert z.tolist() == [-0.002901558855573247, -0.002988825581381272, -0.0027423675393148587]


def test_bad_arguments_raise() -> None:
    with pytest.raises(ConfigError, match="road class"):
        road_profile("Z", 20.0, 1.0, seed=1)
    with pytest.raises(ConfigError, match="speed_mps"):
        road_profile("C", 80.0, 1.0, seed=1)
    with pytest.raises(ConfigError, match="sample_period_s"):
        road_profile("C", 20.0, 1.0, seed=1, sample_period_s=0.0)


def test_csv_round_trip_and_errors(tmp_path) -> None:
    t, z = road_profile("B", 20.0, 1.0, seed=2)
    p = tmp_path / "road.csv"
    write_road_csv(p, t, z)
    t2, z2 = read_road_csv(p)
    assert np.array_equal(z, z2)
    assert np.allclose(t, t2, atol=1e-6)

    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,z_m\n0.0,0.0\n0.001,abc\n")
    with pytest.raises(ConfigError, match=r"bad.csv:3: column z_m: not a number"):
        read_road_csv(bad)
    bad.write_text("t_s,z_m\n0.0,0.0\n0.0,0.1\n")
    with pytest.raises(ConfigError, match=r":3: column t_s: time does not increase"):
        read_road_csv(bad)
    bad.write_text("time,height\n0,0\n")
    with pytest.raises(ConfigError, match=r":1: expected the header"):
        read_road_csv(bad)
    bad.write_text("t_s,z_m\n0.0,nan\n0.1,0\n")
    with pytest.raises(ConfigError, match=r":2: column z_m: not finite"):
        read_road_csv(bad)


def test_one_replayed_road_is_the_same_input_at_every_control_period() -> None:
    # docs/experiments/control_period_same_road.py compares periods on one profile replayed at
    # each: on it the passive car (no controller to differ) must respond the same at 5, 2.5 and
    # 1 ms, up to the rounding of the interpolation; the seeded road of each period is another
    # draw, so there it does not.
    from mrd import _core, default_config
    from mrd.road import resample
    from mrd.simulate import simulate

    def cfg(period: float) -> dict:
        c = default_config()
        c["sim"].update(control_period_s=period, substeps=_core.substeps_for_period(period))
        return c

    t, z = road_profile("C", 20.0, 8.0, seed=3, sample_period_s=0.005)
    replayed = {
        p: simulate("passive", road_samples_m=resample(t, z, p, 7.5), duration_s=5.0, config=cfg(p))
        for p in (0.005, 0.0025, 0.001)
    }
    seeded = {p: simulate("passive", road_class="C", duration_s=5.0, seed=3, config=cfg(p)) for p in (0.005, 0.0025)}
    assert replayed[0.005].metrics == seeded[0.005].metrics  # the replay is the seeded 5 ms road
    for p in (0.0025, 0.001):
        for k in ("rms_body_acc_mps2", "rms_suspension_deflection_m", "rms_dynamic_tire_load_n"):
            assert replayed[p].metrics[k] == pytest.approx(replayed[0.005].metrics[k], rel=1e-9)
    # The seeded road at 2.5 ms is another road: more than 1 % apart in body acc.
    acc = "rms_body_acc_mps2"
    assert abs(seeded[0.0025].metrics[acc] / seeded[0.005].metrics[acc] - 1.0) > 0.01
