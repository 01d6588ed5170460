"""The ISO 2631-1 comfort metrics and road-holding margins of a run, as ``simulate`` and
``ClosedLoop`` report them (computed in Rust, ``mrd_core::ride_quality``), and their text.

- ``rms_weighted_body_acc_mps2``: a_w, the W_k-weighted RMS body acceleration (ISO 2631-1:1997),
  printed with its Annex C comfort reaction;
- ``vdv_body_mps175``: the vibration dose value (fourth power), m/s^1.75;
- ``crest_factor_body``: peak |a_w(t)| / a_w;
- ``mtvv_body_mps2``: the largest 1 s running RMS (exponential averaging, tau = 1 s);
- ``lift_off_probability``: fraction of time the dynamic tire load exceeds the static wheel load
  in the unloading direction (F_t > (m_s + m_u) g);
- ``tire_load_p99_over_static``: 99th percentile of |F_t| / static load (histogram, <= 0.78 %);
- ``deflection_within_80pct_fraction``: fraction of time |x_d| <= 80 % of the 80 mm working space.

docs/model.md explains each one.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from mrd import _core

if TYPE_CHECKING:
    from mrd.simulate import SimulationResult

#: Comfort metrics (need ``LIMITS["min_comfort_duration_s"]`` of recorded time), with units.
COMFORT_METRICS: dict[str, str] = {
    "rms_weighted_body_acc_mps2": "m/s^2",
    "vdv_body_mps175": "m/s^1.75",
    "crest_factor_body": "-",
    "mtvv_body_mps2": "m/s^2",
}
#: Road-holding and working-space margins, with units.
MARGIN_METRICS: dict[str, str] = {
    "lift_off_probability": "-",
    "tire_load_p99_over_static": "-",
    "deflection_within_80pct_fraction": "-",
}
#: The constants behind them (minimum duration, working space, gravity, ...).
LIMITS: dict[str, float] = dict(_core.ride_quality_limits())


def comfort_band(a_w_mps2: float) -> str:
    """The ISO 2631-1:1997 Annex C reaction for a vertical a_w (the total value of the vertical
    axis alone, so a lower bound of the standard's vector sum)."""
    return _core.comfort_reaction(a_w_mps2)


def ride_quality_text(results: Sequence[SimulationResult]) -> str:
    """The comfort and margin table of ``mrd simulate``, with the notes of runs that lack them."""
    w = max(15, 1 + max(len(r.controller) for r in results))
    head = (
        f"{'controller':<{w}}{'a_w [m/s2]':>11}  {'ISO 2631-1 Annex C':<44}{'VDV [m/s1.75]':>14}{'crest':>7}"
        f"{'MTVV [m/s2]':>12}{'lift-off':>10}{'p99 |Ft|/st':>12}{'|x|<=80%':>10}"
    )
    lines = [head, "-" * len(head)]
    notes: list[str] = []
    for r in results:
        m = r.metrics
        line = f"{r.controller:<{w}}"
        if "rms_weighted_body_acc_mps2" in m:
            a_w = m["rms_weighted_body_acc_mps2"]
            line += (
                f"{a_w:>11.4f}  {comfort_band(a_w):<44}{m['vdv_body_mps175']:>14.3f}{m['crest_factor_body']:>7.2f}"
                f"{m['mtvv_body_mps2']:>12.4f}"
            )
        else:
            line += f"{'—':>11}  {'':<44}{'—':>14}{'—':>7}{'—':>12}"
        if "lift_off_probability" in m:
            line += (
                f"{100 * m['lift_off_probability']:>9.2f}%{m['tire_load_p99_over_static']:>12.3f}"
                f"{100 * m['deflection_within_80pct_fraction']:>9.1f}%"
            )
        lines.append(line)
        notes += r.notes
    if notes:
        lines += ["", *(f"note: {n}" for n in dict.fromkeys(notes))]
    return "\n".join(lines)
