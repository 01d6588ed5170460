"""Figures. Everything is drawn with matplotlib's Agg backend and saved atomically."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
from matplotlib.figure import Figure

from mrd import _core
from mrd.io import atomic_save

if TYPE_CHECKING:
    from mrd.damper import HysteresisLoop
    from mrd.simulate import SimulationResult

_HISTORY_PANELS = [
    ("body_acc_mps2", "body acc. [m/s²]", 1.0),
    ("suspension_deflection_m", "deflection [mm]", 1e3),
    ("dynamic_tire_load_n", "dyn. tire load [N]", 1.0),
    ("damper_force_n", "damper force [N]", 1.0),
    ("current_a", "current [A]", 1.0),
]


def _save(fig: Figure, path: str | Path) -> None:
    fig.tight_layout()
    atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=130))
    plt.close(fig)


def plot_histories(results: Sequence[SimulationResult], path: str | Path, window_s: float = 10.0) -> None:
    """Time histories of the first ``window_s`` seconds of each run, one panel per signal."""
    fig, axes = plt.subplots(len(_HISTORY_PANELS), 1, figsize=(10, 11), sharex=True)
    for r in results:
        h = r.history
        t = h["t_s"] - h["t_s"][0]
        keep = t <= window_s
        for ax, (key, label, scale) in zip(axes, _HISTORY_PANELS, strict=True):
            ax.plot(t[keep], h[key][keep] * scale, lw=0.8, label=r.controller)
            ax.set_ylabel(label)
    axes[0].set_title(
        f"ISO 8608 class {results[0].road_class} road at {results[0].speed_mps:g} m/s, seed {results[0].seed}"
    )
    axes[0].legend(ncol=min(4, len(results)), fontsize=8)
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    _save(fig, path)


def welch_psd(
    x: npt.NDArray[np.float64], fs: float, segment: int
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """One-sided Welch PSD with a Hann window and 50 % overlap (for display)."""
    win = np.hanning(segment)
    step = segment // 2
    starts = range(0, x.size - segment + 1, step)
    acc = np.zeros(segment // 2 + 1)
    for s in starts:
        seg = x[s : s + segment]
        seg = (seg - seg.mean()) * win
        acc += np.abs(np.fft.rfft(seg)) ** 2
    psd = acc / len(starts) / (fs * (win**2).sum())
    psd[1:-1] *= 2
    freqs = np.fft.rfftfreq(segment, 1 / fs).astype(np.float64)
    return freqs, psd.astype(np.float64)


def plot_road(
    t_s: npt.NDArray[np.float64],
    z_m: npt.NDArray[np.float64],
    road_class: str,
    speed_mps: float,
    path: str | Path,
) -> None:
    """Profile and its spatial PSD against the ISO 8608 line."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4))
    n_show = min(z_m.size, int(20.0 / (t_s[1] - t_s[0])))
    a1.plot(t_s[:n_show], z_m[:n_show] * 1e3, lw=0.7)
    a1.set_xlabel("time [s]")
    a1.set_ylabel("road height [mm]")
    a1.set_title(f"class {road_class}, {speed_mps:g} m/s (first 20 s)")
    dt = float(t_s[1] - t_s[0])
    dx = speed_mps * dt
    seg = min(z_m.size, max(256, round(50.0 / dx)))
    n, g = welch_psd(z_m, 1.0 / dx, seg)
    keep = n > 0
    a2.loglog(n[keep], g[keep], lw=0.7, label="generated (Welch)")
    gq = _core.iso_psd_m3(road_class, n[keep])
    a2.loglog(n[keep], gq, "k--", lw=1, label="ISO 8608 $G_q(n)$")
    a2.set_xlim(0.01, min(10.0, n[-1]))
    a2.set_xlabel("spatial frequency n [cycles/m]")
    a2.set_ylabel("$G_q$ [m³]")
    a2.legend()
    a2.grid(alpha=0.3, which="both")
    _save(fig, path)


def plot_hysteresis(loops: Sequence[HysteresisLoop], amplitude_m: float, frequency_hz: float, path: str | Path) -> None:
    """Force-displacement and force-velocity loops, one curve per current."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for loop in loops:
        label = f"{loop.current_a:g} A"
        a1.plot(loop.displacement_m * 1e3, loop.force_n / 1e3, label=label)
        a2.plot(loop.velocity_mps, loop.force_n / 1e3, label=label)
    a1.set_xlabel("displacement [mm]")
    a2.set_xlabel("velocity [m/s]")
    for ax in (a1, a2):
        ax.set_ylabel("force [kN]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"MR damper model, {amplitude_m * 1e3:g} mm at {frequency_hz:g} Hz")
    _save(fig, path)


def plot_comparison(table: dict[str, dict[str, dict[str, float]]], path: str | Path) -> None:
    """Bar chart of each controller's RMS metrics relative to passive, per road class."""
    from mrd.simulate import RMS_METRICS

    roads = list(table)
    controllers = [c for c in next(iter(table.values())) if c != "passive"]
    fig, axes = plt.subplots(1, len(RMS_METRICS), figsize=(14, 4.5), sharey=True)
    width = 0.8 / len(roads)
    x = np.arange(len(controllers))
    for ax, metric in zip(axes, RMS_METRICS, strict=True):
        for i, road in enumerate(roads):
            ref = table[road]["passive"][metric]
            vals = [100 * (table[road][c][metric] / ref - 1) for c in controllers]
            ax.bar(x + i * width, vals, width, label=f"class {road}")
        ax.axhline(0, color="k", lw=0.8)
        ax.set_xticks(x + width * (len(roads) - 1) / 2, controllers, rotation=35, ha="right")
        ax.set_title(metric.removeprefix("rms_"))
        ax.grid(alpha=0.3, axis="y")
    axes[0].set_ylabel("change vs passive [%] (lower is better)")
    axes[0].legend()
    _save(fig, path)


def plot_identification(tests: Sequence[object], config: dict[str, dict[str, object]], path: str | Path) -> None:
    """Paper Figure 3: measured vs model force-displacement and force-velocity loops at each
    current, for the largest-amplitude tests at the frequency nearest 1.5 Hz."""
    from mrd.identify import RigTest, model_forces

    rig = [t for t in tests if isinstance(t, RigTest)]

    def amplitude(t: RigTest) -> float:
        return float(np.ptp(t.displacement_m)) / 2

    def frequency(t: RigTest) -> float:
        x = t.displacement_m - t.displacement_m.mean()
        spectrum = np.abs(np.fft.rfft(x))
        freqs = np.fft.rfftfreq(x.size, float(np.mean(np.diff(t.time_s))))
        return float(freqs[1 + int(np.argmax(spectrum[1:]))])

    a_max = max(amplitude(t) for t in rig)
    big = [t for t in rig if amplitude(t) > 0.8 * a_max]
    f_show = frequency(min(big, key=lambda t: abs(frequency(t) - 1.5)))
    chosen = sorted((t for t in big if abs(frequency(t) - f_show) < 0.15 * f_show), key=lambda t: t.current_a)
    forces = model_forces(chosen, config)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.6))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (t, f_all) in enumerate(zip(chosen, forces, strict=True)):
        c = colors[k % len(colors)]
        # Skip the model's start from rest (a few samples) so the loops show the steady cycle.
        keep = slice(t.time_s.size // 20, None)
        t = RigTest(
            t.test_id, t.current_a, t.time_s[keep], t.displacement_m[keep], t.velocity_mps[keep], t.force_n[keep]
        )
        f = f_all[keep]
        a1.plot(t.displacement_m * 1e3, t.force_n / 1e3, ".", ms=1.5, color=c, alpha=0.5)
        a1.plot(t.displacement_m * 1e3, f / 1e3, "-", lw=1.2, color=c, label=f"{t.current_a:g} A")
        a2.plot(t.velocity_mps, t.force_n / 1e3, ".", ms=1.5, color=c, alpha=0.5)
        a2.plot(t.velocity_mps, f / 1e3, "-", lw=1.2, color=c)
    a1.set_xlabel("displacement [mm]")
    a2.set_xlabel("velocity [m/s]")
    for ax in (a1, a2):
        ax.set_ylabel("force [kN]")
        ax.grid(alpha=0.3)
    a1.legend(title="model (lines) vs measured (dots)", fontsize=8)
    fig.suptitle(f"Identified MR damper model vs rig data, ±{a_max * 1e3:.0f} mm at {f_show:.2g} Hz")
    _save(fig, path)


def plot_skyhook_tuning(tuning: object, path: str | Path) -> None:
    """Body-acceleration RMS over passive against c_sky, per law and road."""
    from mrd.tuning import SkyhookTuning

    assert isinstance(tuning, SkyhookTuning)
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for law, per_road in tuning.relative.items():
        for road, values in per_road.items():
            ax.semilogx(tuning.gains_nspm, values, "o-", ms=3, label=f"{law}, class {road}")
        ax.axvline(tuning.best_gain_nspm[law], color="k", lw=0.6, ls=":")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("c_sky [N s/m]")
    ax.set_ylabel("RMS body acc. / passive")
    ax.set_title("Skyhook gain sweep (dotted: chosen gains)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    _save(fig, path)


def _history_panel(
    results: Sequence[SimulationResult],
    keys: Sequence[tuple[str, str, float]],
    path: str | Path,
    title: str,
    window_s: float,
) -> None:
    fig, axes = plt.subplots(len(keys), 1, figsize=(10, 2.6 * len(keys) + 0.6), sharex=True, squeeze=False)
    for r in results:
        h = r.history
        t = h["t_s"] - h["t_s"][0]
        keep = t <= window_s
        for ax, (key, label, scale) in zip(axes[:, 0], keys, strict=True):
            ax.plot(t[keep], h[key][keep] * scale, lw=0.8, label=r.controller)
            ax.set_ylabel(label)
    axes[0, 0].set_title(title)
    axes[0, 0].legend(ncol=min(5, len(results)), fontsize=8)
    axes[-1, 0].set_xlabel("time after the warm-up [s]")
    for ax in axes[:, 0]:
        ax.grid(alpha=0.3)
    _save(fig, path)


def plot_evaluation_figures(
    histories: dict[str, dict[str, SimulationResult]], road: str, out_dir: str | Path, window_s: float = 5.0
) -> list[Path]:
    """Paper Figures 8 to 11 from the recorded runs on ``road``: responses (8), damper forces
    (9), currents (10) and Agent A against Agent B (11). Returns the files written."""
    out = Path(out_dir)
    runs = {c: per[road] for c, per in histories.items() if road in per}
    agents = [c for c in runs if c.startswith("agent")]
    shown = [runs[c] for c in ("passive", "skyhook-continuous", "skyhook-ideal") if c in runs] + [
        runs[a] for a in agents
    ]
    if not shown:
        return []
    any_run = shown[0]
    where = f"class {road} road at {any_run.speed_mps:g} m/s, seed {any_run.seed}"
    files = [
        out / f"fig8_responses_{road}.png",
        out / f"fig9_damper_force_{road}.png",
        out / f"fig10_current_{road}.png",
    ]
    _history_panel(shown, _HISTORY_PANELS[:3], files[0], f"Figure 8: responses, {where}", window_s)
    _history_panel(shown, _HISTORY_PANELS[3:4], files[1], f"Figure 9: damper force, {where}", window_s)
    _history_panel(
        [r for r in shown if r.controller != "passive"],
        _HISTORY_PANELS[4:5],
        files[2],
        f"Figure 10: current, {where}",
        1.0,
    )
    if len(agents) >= 2:
        files.append(out / f"fig11_agents_{road}.png")
        _history_panel(
            [runs[a] for a in agents],
            _HISTORY_PANELS,
            files[-1],
            f"Figure 11: {' vs '.join(agents)}, {where}",
            window_s,
        )
    return files


def plot_robustness(result: dict[str, object], path: str | Path) -> None:
    """Box plots of the three RMS metrics over the perturbed plants, per controller."""
    from mrd.simulate import RMS_METRICS

    controllers: dict[str, dict[str, object]] = result["controllers"]  # type: ignore[assignment]
    names = list(controllers)
    fig, axes = plt.subplots(1, len(RMS_METRICS), figsize=(14, 4.5))
    for ax, metric in zip(axes, RMS_METRICS, strict=True):
        data = [[p[metric] for p in controllers[n]["per_plant"]] for n in names]  # type: ignore[attr-defined]
        ax.boxplot(data, tick_labels=names)
        ax.set_title(metric.removeprefix("rms_"))
        ax.tick_params(axis="x", rotation=30)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(
        f"{result['n_plants']} plants, m_s, m_u, k_s, k_t within ±20 %, class {result['road']} road "
        f"(Skyhook = {result['skyhook_law']})"
    )
    _save(fig, path)


def plot_sweep(spec: object, rows: Sequence[dict[str, Any]], out: str | Path) -> None:
    """``pareto.png`` (body-acc ratio against tire-load ratio per trial, one colour per point,
    passive at 1, 1) and ``seeds_boxplot.png`` (each point's body-acc ratio over its seeds)."""
    out = Path(out)
    pts = sorted({int(r["point"]) for r in rows})
    keys = sorted({k for r in rows for k in r if "." in k})
    first = {p: next(r for r in rows if r["point"] == p) for p in pts}
    label = {p: f"#{p} " + ", ".join(f"{k.split('.', 1)[1]}={first[p][k]}" for k in keys) for p in pts}
    cmap = plt.get_cmap("tab10" if len(pts) <= 10 else "viridis")
    fig, ax = plt.subplots(figsize=(8, 5.5))
    for i, p in enumerate(pts):
        mine = [r for r in rows if r["point"] == p]
        color = cmap(i % 10) if len(pts) <= 10 else cmap(i / max(1, len(pts) - 1))
        ax.scatter(
            [r["tire_load_ratio"] for r in mine],
            [r["body_acc_ratio"] for r in mine],
            color=color,
            label=label[p],
            s=30,
            alpha=0.8,
        )
    ax.axhline(1.0, color="0.6", lw=0.8, ls="--")
    ax.axvline(1.0, color="0.6", lw=0.8, ls="--")
    ax.scatter([1.0], [1.0], marker="x", color="k", label="passive")
    ax.set_xlabel("RMS dynamic tire load / passive")
    ax.set_ylabel("RMS body acceleration / passive")
    ax.set_title(f"Sweep: agent {getattr(spec, 'agent', '?')}, one dot per trial (lower left is better)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    _save(fig, out / "pareto.png")

    fig, ax = plt.subplots(figsize=(max(5.0, 0.7 * len(pts) + 2), 4.5))
    data = [[float(r["body_acc_ratio"]) for r in rows if r["point"] == p] for p in pts]
    ax.boxplot(data, tick_labels=[f"#{p}" for p in pts])
    for i, d in enumerate(data, 1):
        ax.scatter(np.full(len(d), i), d, s=12, color="C0", alpha=0.7, zorder=3)
    ax.axhline(1.0, color="0.6", lw=0.8, ls="--", label="passive")
    ax.set_xlabel("point (see summary.md)")
    ax.set_ylabel("RMS body acceleration / passive")
    ax.set_title("Spread over training seeds per point")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    _save(fig, out / "seeds_boxplot.png")


def plot_pareto(pareto: dict[str, Any], path: str | Path, title: str = "") -> None:
    """Body acceleration against tire load and against deflection (ratios to the linear passive
    damper, mean ± 95 % CI over road seeds), one row per road class: causal laws through the
    MR damper (filled), their ideal-damper references (hollow), agents (stars), passive and the
    MR damper at 0 A, the tuning's causal front (grey dots: the same laws at other gains), and the
    preview-optimal bound's front (the limit of any controller)."""
    from mrd.pareto import METRICS

    roads = list(pareto)
    fig, axes = plt.subplots(len(roads), 2, figsize=(13, 4.8 * len(roads)), squeeze=False)
    style = {
        "mr": {"marker": "o", "color": "C0", "s": 28},
        "front": {"marker": ".", "color": "0.55", "s": 22},
        "ideal": {"marker": "o", "facecolors": "none", "edgecolors": "C2", "s": 28},
        "agent": {"marker": "*", "color": "C3", "s": 160},
        "passive": {"marker": "X", "color": "k", "s": 70},
    }
    for row, road in enumerate(roads):
        p = pareto[road]
        for col, (k_x, label_x) in enumerate(((METRICS[2], "RMS dynamic tire load"), (METRICS[1], "RMS deflection"))):
            ax = axes[row][col]
            shown: set[str] = set()
            for name, e in p["controllers"].items():
                kind = e["kind"] if name != "mrd-min" else "passive"
                x, y = e["vs_passive"][k_x], e["vs_passive"][METRICS[0]]
                kw = dict(style.get(kind, style["mr"]))
                if name == "mrd-min":
                    kw = {"marker": "P", "color": "0.4", "s": 70}
                legend = {
                    "mr": "causal law, MR damper",
                    "front": "causal front (other gains), MR damper",
                    "ideal": "ideal-damper reference",
                    "agent": "PPO agent",
                }
                lab = "MR damper at 0 A" if name == "mrd-min" else legend.get(kind, name)
                ax.scatter([x["mean"]], [y["mean"]], label=None if lab in shown else lab, zorder=3, **kw)
                shown.add(lab)
                if kind in ("agent", "passive") or name == "mrd-min" or (kind == "mr" and name in p["front"]):
                    ax.annotate(name, (x["mean"], y["mean"]), fontsize=6.5, xytext=(4, 3), textcoords="offset points")
                if kind == "agent":
                    xe = 0 if math.isnan(x["ci95"]) else x["ci95"]
                    ye = 0 if math.isnan(y["ci95"]) else y["ci95"]
                    ax.errorbar(x["mean"], y["mean"], xerr=xe, yerr=ye, color="C3", lw=1, capsize=2, zorder=2)
            if p["bound"]:
                b = sorted(
                    (e["vs_passive"][k_x]["mean"], e["vs_passive"][METRICS[0]]["mean"], w)
                    for w, e in p["bound"].items()
                )
                ax.plot(
                    [q[0] for q in b], [q[1] for q in b], "^--", color="C1", label="preview-optimal bound", zorder=2
                )
                for q in b:
                    ax.annotate(
                        q[2], (q[0], q[1]), fontsize=6.5, color="C1", xytext=(4, -9), textcoords="offset points"
                    )
            ax.axhline(1.0, color="0.7", lw=0.7)
            ax.axvline(1.0, color="0.7", lw=0.7)
            ax.set_xlabel(f"{label_x} / passive")
            ax.set_ylabel("RMS body acceleration / passive")
            ax.set_title(f"class {road}{(', ' + title) if title else ''}: lower left is better")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="best")
    _save(fig, path)


def save_figure(fig: Figure, path: str | Path) -> None:
    """Lay out ``fig``, save it atomically at ``path`` and close it."""
    _save(fig, path)


def plot_axes(rows: int, cols: int, size_in: tuple[float, float]) -> tuple[Figure, Any]:
    """A new figure of ``size_in`` inches with a ``rows`` x ``cols`` array of axes (always 2-D)."""
    return plt.subplots(rows, cols, figsize=size_in, squeeze=False)


def plot_constraint(
    rows: Sequence[dict[str, Any]], classes: Sequence[str], targets: Sequence[float], path: str | Path
) -> None:
    """A constrained run's ``constraint.csv`` rows: per road class, the training episodes' RMS
    deflection and tire load over passive's against their targets (top), and the two Lagrange
    multipliers on a log scale (bottom), both against the training steps."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    steps = np.array([float(r["timesteps"]) for r in rows])
    for k, (metric, style) in enumerate((("deflection", "-"), ("tire_load", "--"))):
        for i, road in enumerate(classes):
            for ax, column, label in (
                (top, "ratio", f"{road} {metric.replace('_', ' ')}"),
                (bottom, "multiplier", f"{road} m_{'x' if k == 0 else 't'}"),
            ):
                values = [float(r[f"{road}_{metric}_{column}"]) for r in rows]
                ax.plot(steps, values, style, color=f"C{i}", lw=1, label=label)
        top.axhline(targets[k], color="k", ls=style, lw=0.8, alpha=0.6)
    top.set_ylabel("RMS / passive (training episodes)")
    top.legend(fontsize=7, ncol=2)
    top.grid(alpha=0.3)
    bottom.set_yscale("log")
    bottom.set_ylabel("multiplier")
    bottom.set_xlabel("training steps")
    bottom.legend(fontsize=7, ncol=2)
    bottom.grid(alpha=0.3)
    top.set_title("Lagrangian constraint: ratios to passive and multipliers per road class")
    fig.tight_layout()
    _save(fig, path)
