"""ISO 2631-1 comfort metrics, road-holding margins and frequency responses of recorded runs,
against analytic references of the linear passive car (issue 14). The W_k filter itself and
a_w / VDV / MTVV of sines and bursts are tested in Rust (crates/mrd-core/src/comfort.rs)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from linear_oracle import stationary_rms
from mrd import _core, default_config, simulate
from mrd.config import ConfigError
from mrd.frequency import MIN_DURATION_S, PERIOD_MEAN_KEYS, check_duration, seeded_road_m, spectra, welch
from mrd.ride_quality import COMFORT_METRICS, LIMITS, MARGIN_METRICS, comfort_band, ride_quality_text

STATIC_LOAD_N = (320.0 + 40.0) * 9.81


def _analytic_transmissibility(f_hz: np.ndarray) -> dict[str, np.ndarray]:
    """|H| from road velocity of the linear passive quarter car (MODEL.md §1, c_s = 1 500)."""
    ms, mu, ks, kt, cs = 320.0, 40.0, 22_000.0, 190_000.0, 1_500.0
    w = 2 * np.pi * f_hz
    jw = 1j * w
    a11, a12, a22 = -(w**2) * ms + jw * cs + ks, -(jw * cs + ks), -(w**2) * mu + jw * cs + ks + kt
    det = a11 * a22 - a12 * a12
    zs, zu = -a12 * kt / det, a11 * kt / det  # per unit road displacement
    return {
        "body_acc_mps2": np.abs(-(w**2) * zs / jw),
        "suspension_deflection_m": np.abs((zs - zu) / jw),
        "dynamic_tire_load_n": np.abs(kt * (zu - 1) / jw),
    }


def test_transmissibility_of_the_linear_passive_car_matches_its_frequency_response() -> None:
    r = simulate("passive", road_class="C", duration_s=200.0, seed=3, record=True)
    s = spectra(r.history, 1e-3)
    want = _analytic_transmissibility(s.frequency_hz)
    for key, h in want.items():
        coherent = s.coherence[key] > 0.9
        assert coherent.mean() > 0.9, key  # a linear car driven by one input: coherent almost everywhere
        err = np.abs(s.transmissibility[key][coherent] / h[coherent] - 1)
        assert err.max() < 0.05, (key, float(err.max()))
    assert s.frequency_hz[0] >= 0.3 and s.frequency_hz[-1] <= 30.0


def test_lift_off_probability_and_p99_match_the_gaussian_prediction_on_an_e_road() -> None:
    sigma = stationary_rms("E")["rms_dynamic_tire_load_n"]
    # F_t = k_t (z_u - z_r) > 0 unloads the tire: lift-off when it exceeds the static load.
    want = 0.5 * math.erfc(STATIC_LOAD_N / sigma / math.sqrt(2))
    runs = [simulate("passive", road_class="E", duration_s=300.0, seed=s).metrics for s in (21, 22, 23, 24)]
    got = float(np.mean([m["lift_off_probability"] for m in runs]))
    assert got == pytest.approx(want, rel=0.10)
    # |F_t| exceeds its 99th percentile 1 % of the time: z with P(|Z| > z) = 0.01 is 2.5758.
    p99 = float(np.mean([m["tire_load_p99_over_static"] for m in runs]))
    assert p99 == pytest.approx(2.5758293 * sigma / STATIC_LOAD_N, rel=0.03)
    # On the C road the same car never comes close (sigma is a quarter).
    c = simulate("passive", road_class="C", duration_s=60.0, seed=1).metrics
    assert c["lift_off_probability"] == 0.0 and c["deflection_within_80pct_fraction"] == 1.0


def test_welch_matches_scipy() -> None:
    signal = pytest.importorskip("scipy.signal")
    rng = np.random.default_rng(1)
    x = rng.normal(size=20_000)
    y = np.convolve(x, [0.5, 0.3, 0.2], mode="same") + 0.1 * rng.normal(size=x.size)
    f, pxx, _, pxy = welch(x, y, 100.0, 1024)
    f2, pxy2 = signal.csd(x, y, fs=100.0, nperseg=1024, window="hann", detrend="constant")
    _, pxx2 = signal.welch(x, fs=100.0, nperseg=1024, window="hann", detrend="constant")
    assert np.allclose(f, f2)
    assert np.allclose(pxy, pxy2, rtol=1e-9, atol=1e-14)
    assert np.allclose(pxx, pxx2, rtol=1e-9, atol=1e-14)


def test_the_analysis_samples_the_period_mean_not_the_aliasing_period_end() -> None:
    """A signal with a transient after every control instant (as a current switched every 5 ms
    puts into the body acceleration) has low-frequency content set by the transient's mean over
    the period, which the period-end sample misses: its band power is that of the continuous
    signal only when the analysis samples the period means."""
    period, sub, duration = 5e-3, 20, 64.0
    n = round(duration / period)
    rng = np.random.default_rng(3)
    t = np.arange(n * sub) * (period / sub)
    freqs, phases = rng.uniform(0.5, 25, 40), rng.uniform(0, 6.3, 40)
    smooth = sum(0.1 * np.sin(2 * np.pi * f * t + p) for f, p in zip(freqs, phases, strict=True))
    steps = np.repeat(rng.choice([-2.0, 2.0], n), sub) * np.tile(np.exp(-np.arange(sub) / (sub / 3)), n)
    y = smooth + steps
    road = np.concatenate([[0.0], np.cumsum(rng.normal(size=n)) * 1e-3])
    history = {"road_m": road}
    means = y.reshape(n, sub).mean(axis=1)
    ends = y.reshape(n, sub)[:, -1]

    def band_power(key_values: np.ndarray) -> float:
        h = dict(history)
        for key in PERIOD_MEAN_KEYS.values():
            h[key] = np.concatenate([[0.0], key_values])
        s = spectra(h, period)
        return float(np.sum(s.psd["body_acc_mps2"]) * (s.frequency_hz[1] - s.frequency_hz[0]))

    fs_fine = sub / period
    f, _, pyy, _ = welch(y, y, fs_fine, round(16.0 * fs_fine))
    band = (f >= 0.3) & (f <= 30.0)
    truth = float(np.sum(pyy[band]) * (f[1] - f[0]))
    assert band_power(means) == pytest.approx(truth, rel=0.02)
    assert abs(band_power(ends) / truth - 1) > 0.2


def test_the_agents_road_is_the_recorded_road() -> None:
    cfg = default_config()
    r = simulate("passive", road_class="D", duration_s=3.0, seed=7, config=cfg, record=True)
    warm = round(cfg["sim"]["warmup_s"] / cfg["sim"]["control_period_s"])
    z = seeded_road_m(cfg, "D", 7, warm, r.history["road_m"].size)
    assert np.array_equal(z, r.history["road_m"])


def test_short_runs_say_why_and_never_give_nan() -> None:
    short = simulate("passive", road_class="C", duration_s=2.0, seed=1)
    assert not set(COMFORT_METRICS) & set(short.metrics)
    assert set(MARGIN_METRICS) <= set(short.metrics)
    assert len(short.notes) == 1 and "at least 5 s" in short.notes[0] and "2 s" in short.notes[0]
    assert "note:" in ride_quality_text([short])
    ok = simulate("passive", road_class="C", duration_s=LIMITS["min_comfort_duration_s"], seed=1)
    assert set(COMFORT_METRICS) <= set(ok.metrics) and not ok.notes
    assert all(math.isfinite(v) for v in ok.metrics.values())
    with pytest.raises(ConfigError, match=f"at least {MIN_DURATION_S:g} s"):
        check_duration(10.0)
    with pytest.raises(ConfigError, match="recorded run: the frequency analysis"):
        spectra(simulate("passive", duration_s=10.0, seed=1, record=True).history, 1e-3)


def test_an_integration_step_too_long_for_the_weighting_is_a_note() -> None:
    # The weighting filter samples every integration substep (crates/mrd-core/src/ride_quality.rs
    # checks that against a run at the substep period), so a 20 ms control period with 0.5 ms
    # substeps has its comfort metrics.
    cfg = default_config()
    cfg["sim"].update(control_period_s=0.02, substeps=40)
    long_period = simulate("passive", road_class="C", duration_s=20.0, seed=1, config=cfg)
    assert not long_period.notes
    assert all(math.isfinite(long_period.metrics[k]) for k in (*COMFORT_METRICS, *MARGIN_METRICS))
    assert long_period.metrics["rms_weighted_body_acc_mps2"] > 0
    # A 20 ms integration step is too long for it: a note, and no comfort or margin metric.
    cfg["sim"].update(substeps=1)
    r = simulate("passive", road_class="C", duration_s=20.0, seed=1, config=cfg)
    assert not (set(COMFORT_METRICS) | set(MARGIN_METRICS)) & set(r.metrics)
    assert "control_period_s / substeps" in r.notes[0] and "W_k" in r.notes[0]


def test_closed_loop_reports_the_same_comfort_and_margins_as_simulate() -> None:
    cfg = default_config()
    loop = _core.ClosedLoop(cfg, ["C"], [4], None)
    for _ in range(loop.warmup_steps + 6000):
        loop.step(np.zeros(1, dtype=np.int64))
    got = loop.metrics()[0]
    want = simulate("mrd-min", road_class="C", duration_s=6.0, seed=4, config=cfg).metrics
    for k in (*COMFORT_METRICS, *MARGIN_METRICS):
        assert got[k] == want[k], k


def test_annex_c_band_and_bad_values() -> None:
    assert comfort_band(0.2) == "not uncomfortable"
    assert comfort_band(0.9) == "fairly uncomfortable to uncomfortable"
    assert comfort_band(3.0) == "extremely uncomfortable"
    with pytest.raises(ValueError, match="a_w_mps2"):
        comfort_band(float("nan"))
    with pytest.raises(ValueError, match="frequencies_hz"):
        _core.wk_gain(1e-3, [600.0])


def test_tables_show_the_new_columns_and_say_why_they_are_empty() -> None:
    from mrd.evaluate import _entry, tables_text

    long = [simulate(c, road_class="C", duration_s=6.0, seed=s).metrics for c in ("passive",) for s in (1, 2)]
    sky = [simulate("skyhook", road_class="C", duration_s=6.0, seed=s).metrics for s in (1, 2)]
    table = {"roads": {"C": {"passive": _entry(long, None), "skyhook": _entry(sky, long)}}, "duration_s": 6.0}
    text = tables_text(table)
    assert "a_w [m/s²] (ISO 2631-1 Annex C)" in text and "lift-off [% of time]" in text
    assert "| a_w | VDV | MTVV |" in text and "| — |" not in text and "need at least" not in text
    assert all(row.count("|") == 13 for row in text.splitlines()[2:6] if row.startswith("| C"))
    short = [simulate("passive", road_class="C", duration_s=1.0, seed=s).metrics for s in (1, 2)]
    text = tables_text({"roads": {"C": {"passive": _entry(short, None)}}, "duration_s": 1.0})
    assert "| — |" in text and "need at least 5 s" in text


def test_evaluate_frequency_refuses_short_runs(cli) -> None:
    from conftest import MODEL

    r = cli("evaluate", "--model", str(MODEL), "--frequency", "--duration", "10", "--quiet", check=False)
    assert r.returncode == 2
    assert "--duration: the frequency analysis needs at least 32 s" in r.stderr
