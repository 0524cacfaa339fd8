"""A verdict as lines for a terminal."""

from __future__ import annotations

from swarm.evidence.verify.common import Verdict


def report_lines(verdict: Verdict) -> list[str]:
    """The verdict for a terminal: a line per violation, then what was judged."""
    lines = [v.line() for v in verdict.violations]
    bd = verdict.bounds
    lines.append(
        "verdict: "
        + ("OK, every promise holds" if verdict.ok else f"{len(verdict.violations)} violation(s)")
        + " | judged "
        + ", ".join(f"{k} {v}" for k, v in verdict.checked.items())
    )
    if verdict.unjudged:
        lines.append(
            "  not judged (the recording ended first, a change came before the bound, "
            "or the UAV was unheard): " + ", ".join(f"{k} {v}" for k, v in verdict.unjudged.items())
        )
    lines.append(
        f"  bounds: speed +{100 * bd.speed_tolerance:g}% +{bd.position_m:g} m, "
        f"alert {bd.alert_s:g} s, convergence {bd.convergence_s:g} s, "
        f"loss {bd.loss_s:g} s after a heal, stop {bd.stop_s:g} s, hear {bd.hear_s:g} s "
        f"(sim s at time scale {bd.time_scale:g})"
    )
    for sid, why in verdict.misses.items():
        lines.append(f"  {sid} not found: {why}")
    if verdict.camera_misses:
        lines.append(
            "  camera misses (passes without a find, pd < 1): "
            + ", ".join(f"{sid} {n}" for sid, n in sorted(verdict.camera_misses.items()))
        )
    if verdict.worst:
        lines.append(
            "  closest to a bound: " + ", ".join(f"{k} {v:g}" for k, v in verdict.worst.items())
        )
    for note in verdict.notes:
        lines.append(f"  {note}")
    if verdict.refused:
        lines.append(
            "  refused on the bus: " + ", ".join(f"{a} {n}" for a, n in verdict.refused.items())
        )
    return lines
