"""``mrd bench``: speed figures, printed as JSON. Timing lives here, never in tests."""

from __future__ import annotations

import platform
import time
from datetime import date
from typing import Any

from mrd.config import Config, default_config
from mrd.simulate import RMS_METRICS, simulate

#: The issue's targets.
TARGET_REALTIME_FACTOR = 2000.0
TARGET_MAX_REL_ERROR = 0.005


def bench_sim(
    controller: str = "skyhook-onoff",
    road_class: str = "C",
    duration_s: float = 200.0,
    repeats: int = 5,
    reference_duration_s: float = 30.0,
    config: Config | None = None,
) -> dict[str, Any]:
    """CPU seconds per simulated second at the default settings with the MR damper, and the
    accuracy of the same settings against an RK4 reference at a 1 µs step (same road)."""
    cfg = default_config() if config is None else config
    simulate(controller, road_class=road_class, duration_s=1.0, config=cfg)  # warm caches
    per_run = []
    for k in range(repeats):
        t0 = time.process_time()
        simulate(controller, road_class=road_class, duration_s=duration_s, seed=k + 1, config=cfg)
        per_run.append((time.process_time() - t0) / (duration_s + cfg["sim"]["warmup_s"]))
    best = min(per_run)

    ref_cfg = {k: dict(v) for k, v in cfg.items()}
    ref_cfg["sim"].update(integrator="rk4", substeps=round(cfg["sim"]["control_period_s"] / 1e-6))
    t0 = time.process_time()
    run_ref = simulate(controller, road_class="D", duration_s=reference_duration_s, seed=1, config=ref_cfg)
    t_ref = time.process_time() - t0
    t0 = time.process_time()
    run_def = simulate(controller, road_class="D", duration_s=reference_duration_s, seed=1, config=cfg)
    t_def = time.process_time() - t0
    errors = {m: run_def.metrics[m] / run_ref.metrics[m] - 1.0 for m in RMS_METRICS}
    max_err = max(abs(e) for e in errors.values())
    return {
        "benchmark": "sim",
        "date": date.today().isoformat(),
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "controller": controller,
        "road_class": road_class,
        "speed_mps": cfg["road"]["speed_mps"],
        "control_period_s": cfg["sim"]["control_period_s"],
        "substeps": cfg["sim"]["substeps"],
        "simulated_s_per_run": duration_s + cfg["sim"]["warmup_s"],
        "cpu_s_per_sim_s": best,
        "cpu_s_per_sim_s_all_runs": per_run,
        "realtime_factor": 1.0 / best,
        "target_realtime_factor": TARGET_REALTIME_FACTOR,
        "accuracy": {
            "reference": "rk4, 1 us step, same D road (seed 1)",
            "duration_s": reference_duration_s,
            "rel_error": errors,
            "max_rel_error": max_err,
            "speedup_vs_reference": t_ref / t_def,
            "target_max_rel_error": TARGET_MAX_REL_ERROR,
        },
        "meets_targets": (1.0 / best) >= TARGET_REALTIME_FACTOR and max_err <= TARGET_MAX_REL_ERROR,
    }
