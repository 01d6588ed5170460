"""Frequency responses of recorded runs: Welch PSDs of the three ride outputs, their
transmissibility from the road velocity, and the change against passive per ISO third-octave
band (``mrd evaluate --frequency`` and the report).

This is signal processing of the time histories that the Rust simulation records; no dynamics
are computed here. Welch's method (NumPy only): Hann window, segments of :data:`SEGMENT_S`
(frequency resolution 1/16 Hz, so that every third-octave band from 0.315 Hz up holds at least
one line), 50 % overlap, the segment mean removed, one-sided densities. The transmissibility is
the H1 estimate ``H = P_vy / P_vv`` from road velocity v to output y, with the coherence
``|P_vy|² / (P_vv P_yy)`` beside it. Band values are the RMS in each band, ``sqrt(Σ PSD Δf)``
over the lines inside its edges ``f_c 2^(±1/6)``.

**What is sampled.** Each output enters as its mean over every control period (the
``*_period_mean_*`` channels of a history), and the road as its mean velocity over the same
period (the height difference over the period: the road is linear within one). Both are the
same moving average of the continuous signals, so the transmissibility and the coherence are
those of the continuous signals. The PSDs are divided by the average's squared response
``sinc²(f T)`` (at most 0.32 dB at 30 Hz for the agents' 5 ms). The end-of-period samples are
not used: a current switched every period puts content at the control rate and its
harmonics into the outputs, which those samples fold into the analysed band, while the mean
over the period has its zeros there.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from mrd.config import ConfigError

if TYPE_CHECKING:
    from mrd.simulate import SimulationResult

Array = npt.NDArray[np.float64]

#: Welch segment length, s.
SEGMENT_S = 16.0
#: Shortest recorded run the analysis accepts, s: three half-overlapping segments.
MIN_DURATION_S = 2 * SEGMENT_S
#: Frequency range of the PSDs and transmissibilities, Hz.
FREQUENCY_RANGE_HZ = (0.3, 30.0)
#: Nominal ISO third-octave centre frequencies in the range (exact centres 10^(n/10)).
BAND_CENTRES_HZ = (
    0.315, 0.4, 0.5, 0.63, 0.8, 1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0, 10.0,
    12.5, 16.0, 20.0, 25.0,
)  # fmt: skip
#: The analysed outputs: history key -> (label, unit, display scale).
OUTPUTS: dict[str, tuple[str, str, float]] = {
    "body_acc_mps2": ("body acc.", "m/s²", 1.0),
    "suspension_deflection_m": ("deflection", "m", 1.0),
    "dynamic_tire_load_n": ("dyn. tire load", "N", 1.0),
}
#: The history channel of each output's mean over the control period, which the analysis samples.
PERIOD_MEAN_KEYS: dict[str, str] = {
    "body_acc_mps2": "body_acc_period_mean_mps2",
    "suspension_deflection_m": "suspension_deflection_period_mean_m",
    "dynamic_tire_load_n": "dynamic_tire_load_period_mean_n",
}


def band_edges_hz() -> Array:
    """``(n_bands, 2)`` lower and upper edges of :data:`BAND_CENTRES_HZ` (exact base-10
    centres 10^(n/10) times 2^(±1/6))."""
    exact = 10.0 ** (np.round(10 * np.log10(np.array(BAND_CENTRES_HZ))) / 10)
    return np.stack([exact * 2 ** (-1 / 6), exact * 2 ** (1 / 6)], axis=1)


def welch(x: Array, y: Array, fs: float, segment: int) -> tuple[Array, Array, Array, npt.NDArray[np.complex128]]:
    """One-sided Welch estimates ``(f, P_xx, P_yy, P_xy)`` of two equally long signals (periodic
    Hann window, 50 % overlap, each segment's mean removed; ``P_xy = E[conj(X) Y]``)."""
    if x.shape != y.shape or x.ndim != 1:
        raise ConfigError(f"welch: expected two 1-D signals of one length, got {x.shape} and {y.shape}")
    if x.size < segment:
        raise ConfigError(f"welch: {x.size} samples are fewer than one segment of {segment}")
    win = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(segment) / segment)  # periodic Hann
    starts = np.arange(0, x.size - segment + 1, segment // 2)
    idx = starts[:, None] + np.arange(segment)[None, :]
    xs, ys = x[idx], y[idx]
    fx = np.fft.rfft((xs - xs.mean(axis=1, keepdims=True)) * win, axis=1)
    fy = np.fft.rfft((ys - ys.mean(axis=1, keepdims=True)) * win, axis=1)
    scale = 1.0 / (fs * float((win**2).sum()))
    pxx = (np.abs(fx) ** 2).mean(axis=0) * scale
    pyy = (np.abs(fy) ** 2).mean(axis=0) * scale
    pxy = (np.conj(fx) * fy).mean(axis=0) * scale
    one_sided = np.ones(pxx.size)
    one_sided[1 : -1 if segment % 2 == 0 else None] = 2.0
    f = np.fft.rfftfreq(segment, 1.0 / fs).astype(np.float64)
    return f, (pxx * one_sided).astype(np.float64), (pyy * one_sided).astype(np.float64), pxy * one_sided


@dataclass
class Spectra:
    """The frequency analysis of one recorded run (lines within :data:`FREQUENCY_RANGE_HZ`)."""

    frequency_hz: Array
    #: Output key -> PSD, unit²/Hz.
    psd: dict[str, Array]
    #: Output key -> |H1| from road velocity (output unit per m/s).
    transmissibility: dict[str, Array]
    #: Output key -> coherence with road velocity, 0..1.
    coherence: dict[str, Array]
    #: PSD of the road velocity, (m/s)²/Hz.
    road_velocity_psd: Array

    def band_rms(self, key: str) -> Array:
        """RMS of output ``key`` in each third-octave band of :data:`BAND_CENTRES_HZ`."""
        df = float(self.frequency_hz[1] - self.frequency_hz[0])
        out = []
        for lo, hi in band_edges_hz():
            inside = (self.frequency_hz >= lo) & (self.frequency_hz < hi)
            out.append(float(np.sqrt(self.psd[key][inside].sum() * df)))
        return np.array(out)


def check_duration(recorded_s: float, what: str = "duration_s") -> None:
    """Refuse a run too short for the lowest band (a :class:`ConfigError` that says why)."""
    if not recorded_s >= MIN_DURATION_S:
        raise ConfigError(
            f"{what}: the frequency analysis needs at least {MIN_DURATION_S:g} s of recorded time (Welch segments "
            f"of {SEGMENT_S:g} s resolve the {BAND_CENTRES_HZ[0]} Hz third-octave band, three half-overlapping "
            f"segments at least); got {recorded_s:g} s"
        )


def spectra(history: Mapping[str, Array], period_s: float) -> Spectra:
    """The analysis of a recorded run: ``history`` holds ``road_m`` (the road height at the end
    of each recorded control period) and each output's mean over the same periods
    (:data:`PERIOD_MEAN_KEYS`)."""
    missing = [k for k in ("road_m", *PERIOD_MEAN_KEYS.values()) if k not in history]
    if missing:
        raise ConfigError(f"frequency analysis: the recorded run has no {', '.join(missing)}")
    road = np.asarray(history["road_m"], dtype=np.float64)
    check_duration((road.size - 1) * period_s, "recorded run")
    # Mean road velocity over each period from the second on, against each output's mean over
    # the same period.
    v = np.diff(road) / period_s
    fs = 1.0 / period_s
    segment = round(SEGMENT_S * fs)
    lo, hi = FREQUENCY_RANGE_HZ
    psd: dict[str, Array] = {}
    h: dict[str, Array] = {}
    coh: dict[str, Array] = {}
    pvv_kept: Array = np.zeros(0)
    f_kept: Array = np.zeros(0)
    for key in OUTPUTS:
        y = np.asarray(history[PERIOD_MEAN_KEYS[key]], dtype=np.float64)[1:]
        f, pvv, pyy, pvy = welch(v, y, fs, segment)
        keep = (f >= lo) & (f <= hi)
        # The moving average over one period, |sinc(f T)|², divided out of the densities (the
        # transmissibility and coherence are ratios in which it cancels).
        droop = np.sinc(f[keep] * period_s) ** 2
        f_kept, pvv_kept = f[keep], pvv[keep] / droop
        psd[key] = pyy[keep] / droop
        h[key] = np.abs(pvy[keep]) / pvv[keep]
        coh[key] = np.abs(pvy[keep]) ** 2 / (pvv[keep] * pyy[keep])
    return Spectra(f_kept, psd, h, coh, pvv_kept)


def seeded_road_m(config: Mapping[str, Any], road_class: str, seed: int, first_step: int, steps: int) -> Array:
    """The road height at the end of control periods ``first_step+1 .. first_step+steps`` of
    the ISO road ``simulate`` drives for ``seed`` (for runs whose history lacks ``road_m``:
    the agents' closed loops, which run on the same road)."""
    from mrd import _core

    period = float(config["sim"]["control_period_s"])
    speed = float(config["road"]["speed_mps"])
    total = (first_step + steps + 1) * period
    z = np.asarray(_core.road_profile(road_class, speed, total, period, seed), dtype=np.float64)
    return z[first_step + 1 : first_step + 1 + steps]


def analyse(runs: Mapping[str, SimulationResult]) -> dict[str, Spectra]:
    """:func:`spectra` of each recorded run (controller -> run)."""
    out = {}
    for name, r in runs.items():
        out[name] = spectra(r.history, float(r.config["sim"]["control_period_s"]))
    return out


def band_changes(analysis: Mapping[str, Spectra], reference: str = "passive") -> dict[str, dict[str, list[float]]]:
    """Controller -> output -> % change of the band RMS against ``reference``, per band."""
    ref = analysis[reference]
    out: dict[str, dict[str, list[float]]] = {}
    for name, s in analysis.items():
        if name == reference:
            continue
        out[name] = {}
        for key in OUTPUTS:
            pairs = zip(s.band_rms(key), ref.band_rms(key), strict=True)
            out[name][key] = [float(100 * (a / b - 1)) if b > 0 else 0.0 for a, b in pairs]
    return out


def frequency_json(analysis: Mapping[str, Spectra], reference: str = "passive") -> dict[str, Any]:
    """The JSON object of one road: band centres, every controller's band RMS and
    transmissibility at the band centres, and the change against ``reference``."""
    centres = list(BAND_CENTRES_HZ)
    out: dict[str, Any] = {"band_centres_hz": centres, "controllers": {}}
    for name, s in analysis.items():
        entry: dict[str, Any] = {}
        for key in OUTPUTS:
            entry[key] = {
                "band_rms": s.band_rms(key).tolist(),
                "transmissibility_at_centres": np.interp(centres, s.frequency_hz, s.transmissibility[key]).tolist(),
                "coherence_at_centres": np.interp(centres, s.frequency_hz, s.coherence[key]).tolist(),
            }
        out["controllers"][name] = entry
    if reference in analysis:
        out["change_vs_passive_pct"] = band_changes(analysis, reference)
    return out


def band_table_text(freq: Mapping[str, Any], road: str, key: str = "body_acc_mps2") -> str:
    """Markdown table of the band-RMS change against passive of output ``key`` on ``road``."""
    changes = freq.get("change_vs_passive_pct", {})
    centres = freq["band_centres_hz"]
    label = OUTPUTS[key][0]
    head = "| controller | " + " | ".join(f"{c:g}" for c in centres) + " |"
    lines = [
        f"Change of the {label} RMS per third-octave band against passive, % (class {road}; columns: band centre, Hz)",
        "",
        head,
        "| --- |" + " ---: |" * len(centres),
    ]
    for name, per in changes.items():
        lines.append(f"| {name} | " + " | ".join(f"{v:+.0f}" for v in per[key]) + " |")
    return "\n".join(lines)


def plot_frequency(
    analysis: Mapping[str, Spectra], road: str, speed_mps: float, seed: int, out_dir: str | Path
) -> list[Path]:
    """``psd_<road>.png`` (PSDs over transmissibilities, each output a column) and
    ``band_change_<road>.png`` (band-RMS change against passive, bars) into ``out_dir``."""
    from mrd.plotting import plot_axes, save_figure

    out = Path(out_dir)
    title = f"ISO 8608 class {road}, {speed_mps:g} m/s, road seed {seed}"
    fig, axes = plot_axes(2, len(OUTPUTS), (15.0, 8.0))
    for j, (key, (label, unit, _)) in enumerate(OUTPUTS.items()):
        for name, s in analysis.items():
            axes[0][j].loglog(s.frequency_hz, s.psd[key], label=name, lw=1)
            axes[1][j].loglog(s.frequency_hz, s.transmissibility[key], label=name, lw=1)
        axes[0][j].set_title(f"PSD of {label}")
        axes[0][j].set_ylabel(f"PSD [({unit})²/Hz]")
        axes[1][j].set_title(f"transmissibility road velocity → {label}")
        axes[1][j].set_ylabel(f"|H| [{unit}/(m/s)]")
        for ax in (axes[0][j], axes[1][j]):
            ax.set_xlabel("frequency [Hz]")
            ax.grid(True, which="both", alpha=0.3)
        axes[0][j].legend(fontsize=7)
    fig.suptitle(f"Welch PSDs and H1 transmissibilities ({SEGMENT_S:g} s Hann segments); {title}")
    paths = [out / f"psd_{road}.png"]
    save_figure(fig, paths[0])
    changes = band_changes(analysis) if "passive" in analysis else {}
    if changes:
        fig, axes2 = plot_axes(len(OUTPUTS), 1, (14.0, 10.0))
        x = np.arange(len(BAND_CENTRES_HZ))
        width = 0.8 / max(1, len(changes))
        for i, (key, (label, _, _)) in enumerate(OUTPUTS.items()):
            ax = axes2[i][0]
            for k, (name, per) in enumerate(changes.items()):
                ax.bar(x + (k - (len(changes) - 1) / 2) * width, per[key], width, label=name)
            ax.axhline(0.0, color="k", lw=0.8)
            ax.set_xticks(x, [f"{c:g}" for c in BAND_CENTRES_HZ])
            ax.set_ylabel(f"{label} band RMS vs passive [%]")
            ax.set_xlabel("third-octave band centre [Hz]")
            ax.grid(True, axis="y", alpha=0.3)
        axes2[0][0].legend(fontsize=7, ncol=4)
        fig.suptitle(f"Change against passive per third-octave band; {title}")
        paths.append(out / f"band_change_{road}.png")
        save_figure(fig, paths[1])
    return paths
