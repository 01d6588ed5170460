"""``mrd reproduce``: the pipeline's main job. At this stage it compares the passive, MR
damper and Skyhook-family baselines on B, C and D roads and writes ``report.md``,
``results.json`` and the figures. Later stages (identification, PPO, export) extend it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from tqdm import tqdm

from mrd.config import Config, default_config
from mrd.io import atomic_write_text
from mrd.plotting import plot_comparison, plot_histories, plot_skyhook_tuning
from mrd.simulate import CONTROLLERS, RMS_METRICS, SimulationResult, simulate
from mrd.tuning import tune_skyhook

#: Controllers in the comparison (``constant`` is a user tool, not a baseline).
BASELINES = [c for c in CONTROLLERS if c != "constant"]


def compare(
    roads: str = "BCD",
    duration_s: float = 120.0,
    seed: int = 1,
    config: Config | None = None,
    controllers: list[str] | None = None,
    progress: bool = True,
    skyhook_gains_nspm: dict[str, float] | None = None,
) -> dict[str, dict[str, SimulationResult]]:
    """Every baseline on every road, all on the same road realisation per class (same seed).
    ``skyhook_gains_nspm`` gives a tuned ``c_sky`` per Skyhook law."""
    cfg = default_config() if config is None else config
    names = BASELINES if controllers is None else controllers
    jobs = [(r, c) for r in roads for c in names]
    out: dict[str, dict[str, SimulationResult]] = {r: {} for r in roads}
    for road, ctrl in tqdm(jobs, desc="simulating", unit="run", disable=not progress):
        c = cfg
        if skyhook_gains_nspm and ctrl in skyhook_gains_nspm:
            c = {k: dict(v) for k, v in cfg.items()}
            c["control"]["skyhook_nspm"] = skyhook_gains_nspm[ctrl]
        out[road][ctrl] = simulate(ctrl, road_class=road, duration_s=duration_s, seed=seed, config=c, record=True)
    return out


def metrics_table(runs: dict[str, dict[str, SimulationResult]]) -> dict[str, dict[str, dict[str, float]]]:
    """``{road: {controller: metrics}}``."""
    return {road: {c: r.metrics for c, r in per.items()} for road, per in runs.items()}


def markdown_table(table: dict[str, dict[str, dict[str, float]]]) -> str:
    """The comparison as a Markdown table with % change against passive."""
    lines = [
        "| road | controller | RMS body acc. [m/s²] | Δ | RMS deflection [mm] | Δ | RMS dyn. tire load [N] | Δ |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for road, per in table.items():
        ref = per["passive"]
        for ctrl, m in per.items():
            cells = []
            for key, scale in zip(RMS_METRICS, (1.0, 1e3, 1.0), strict=True):
                delta = 100 * (m[key] / ref[key] - 1)
                cells += [f"{m[key] * scale:.4g}", "—" if ctrl == "passive" else f"{delta:+.1f} %"]
            lines.append(f"| {road} | {ctrl} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: The shipped rig data the pipeline identifies the damper from.
RIG_DATA = Path(__file__).resolve().parents[2] / "data" / "mr_damper_rig.csv"


def _identification(out: Path, cfg: Config, progress: bool) -> dict[str, Any]:
    """Identify the damper from the shipped rig data (the documented default run), check it
    against the project's default damper, and draw Figure 3."""
    from mrd.identify import PARAMETER_NAMES, identify, read_rig_csv
    from mrd.plotting import plot_identification

    tests = read_rig_csv(RIG_DATA)
    with tqdm(total=66, desc="identifying damper (MRFO)", unit="it", disable=not progress) as bar:
        result = identify(tests, "mrfo", 4000, 1, 30, cfg, progress=lambda _i, _b: bar.update(1))
    fitted = {k: dict(v) for k, v in cfg.items()}
    fitted["damper"].update(result.params)
    plot_identification(tests, fitted, out / "identification.png")
    same = all(cfg["damper"][k] == result.params[k] for k in PARAMETER_NAMES)
    return {**result.to_json(), "data": str(RIG_DATA.name), "equals_default_damper": same}


def reproduce(
    out_dir: str | Path = "report", duration_s: float = 120.0, seed: int = 1, progress: bool = True
) -> dict[str, Any]:
    """Identify the damper, run the baseline comparison and write the report; returns the
    ``results.json`` object."""
    out = Path(out_dir)
    cfg = default_config()
    ident = _identification(out, cfg, progress)
    # Tune on other road realisations than the comparison's (seeds offset by 100).
    tuning = tune_skyhook("CD", seeds=(seed + 100, seed + 101), config=cfg, progress=progress)
    plot_skyhook_tuning(tuning, out / "skyhook_tuning.png")
    runs = compare(
        "BCD",
        duration_s=duration_s,
        seed=seed,
        config=cfg,
        progress=progress,
        skyhook_gains_nspm=tuning.best_gain_nspm,
    )
    table = metrics_table(runs)
    plot_comparison(table, out / "baselines_vs_passive.png")
    for road in runs:
        shown = [runs[road][c] for c in ("passive", "mrd-max", "skyhook", "skyhook-onoff")]
        plot_histories(shown, out / f"histories_{road}.png", window_s=3.0)
    results = {
        "identification": ident,
        "skyhook_tuning": tuning.to_json(),
        "baselines": {
            "duration_s": duration_s,
            "seed": seed,
            "speed_mps": cfg["road"]["speed_mps"],
            "roads": table,
        },
        "config": cfg,
    }
    atomic_write_text(out / "results.json", json.dumps(results, indent=2) + "\n")
    report = "\n".join(
        [
            "# MR-damper suspension: identification and baseline comparison",
            "",
            "## Damper identification",
            "",
            f"MRFO ({ident['evaluations']} evaluations, seed {ident['seed']}) on the synthetic rig data "
            f"`data/{ident['data']}`: RMS force error {ident['fitness_kn'] * 1e3:.1f} N = "
            f"{100 * ident['relative_fitness']:.2f} % of the largest measured force "
            f"({ident['max_force_kn'] * 1e3:.0f} N; paper: 0.241 kN, about 4 %). The identified parameters "
            + ("are" if ident["equals_default_damper"] else "are **not**")
            + " the project's default damper.",
            "",
            "![identified model vs rig data](identification.png)",
            "",
            "## Baselines",
            "",
            "Skyhook gains were tuned first by a c_sky sweep on other road realisations (classes C and D):",
            ", ".join(f"`{law}` c_sky = {g:g} N·s/m" for law, g in tuning.best_gain_nspm.items()) + ".",
            "",
            "![Skyhook gain sweep](skyhook_tuning.png)",
            "",
            f"Each controller runs {duration_s:g} s (after {cfg['sim']['warmup_s']:g} s of warm-up) on the same",
            f"seeded ISO 8608 road realisation per class (seed {seed}) at {cfg['road']['speed_mps']:g} m/s,",
            f"control period {cfg['sim']['control_period_s'] * 1e3:g} ms. Δ is the change against passive.",
            "",
            markdown_table(table),
            "",
            "![change against passive](baselines_vs_passive.png)",
            "",
            *[f"![time histories, class {r}](histories_{r}.png)" for r in runs],
            "",
            "Every number here is in `results.json`.",
            "",
        ]
    )
    atomic_write_text(out / "report.md", report)
    return results
