"""Alerts are acted on at once, from the first second, at time scale 50.

Six UAVs, four scheduled alerts at different times (the first 2 sim s after the epoch)
for survivors in four different UAVs' cells. Judged by the recording: each alert's `t`
(the observer's sim time when it sent it) against the `t` of the first WBE plan for its
LKP (the owner's sim time when it decided), both sender-stamped on one machine's clock,
converted to wall time by the time scale.
"""

from __future__ import annotations

import os
from pathlib import Path

from mcapio import recording as fmt
from schemas.messages import Alert, Plan

from .conftest import run_launch

TIME_SCALE = 50.0
# Wall seconds from an alert's publication to its owner's WBE start.
REACTION_WALL_S = 0.020
HOMES = [(10.0, 10.0), (30.0, 10.0), (50.0, 10.0), (10.0, 30.0), (30.0, 30.0), (50.0, 30.0)]
# (survivor start, its alert's sim time): in the cells of uav1, uav3, uav5 and uav6.
ALERTED = [((12.0, 8.0), 2.0), ((48.0, 12.0), 7.0), ((28.0, 32.0), 13.0), ((52.0, 28.0), 21.0)]


def scenario() -> str:
    lines = [
        'strategy = "wbe"',
        f"time_scale = {TIME_SCALE}",
        "timeout = 60.0",
        "stop_early = false",
        "[environment]",
        "width = 60.0",
        "height = 40.0",
        "cell = 2.0",
    ]
    for k, (x, y) in enumerate(HOMES, start=1):
        lines += [
            "[[uavs]]",
            f'id = "uav{k}"',
            f"home = [{x}, {y}]",
            "speed = 2.0",
            "footprint_m = 2.0",
            'after_find = "resume"',
        ]
    for k, ((x, y), t) in enumerate(ALERTED, start=1):
        lines += [
            "[[survivors]]",
            f'id = "s{k}"',
            f"start = [{x}, {y}]",
            "bearing_deg = 45.0",
            "speed = 0.3",
            "[[observers]]",
            f'id = "obs{k}"',
            f"position = [{x}, {y}]",
            f'alerts = [{{ survivor = "s{k}", t = {t} }}]',
        ]
    return "\n".join(lines) + "\n"


def test_every_alert_is_acted_on_within_20_ms_wall_at_time_scale_50(tmp_path: Path) -> None:
    path = tmp_path / "reaction.toml"
    path.write_text(scenario())
    doc, _ = run_launch(
        path, tmp_path, "--mission", f"reaction_{os.getpid()}", "--no-report", timeout=300.0
    )
    with Path(doc["recording"]).open("rb") as f:
        rec = fmt.read(f)
    alerts = [r.message for r in rec.records if isinstance(r.message, Alert)]
    plans = [r.message for r in rec.records if isinstance(r.message, Plan)]
    first = {}
    for a in sorted(alerts, key=lambda a: a.t):
        first.setdefault(a.survivor, a)
    assert len(first) == len(ALERTED), first
    reactions = {}
    for sid, a in first.items():
        starts = [p for p in plans if p.mode == "wbe" and p.lkp == a.lkp and p.t >= a.t - 1e-6]
        assert starts, f"no WBE start for {sid}'s alert at t={a.t:.3f}"
        start = min(starts, key=lambda p: p.t)
        reactions[sid] = (start.uav, (start.t - a.t) / TIME_SCALE)
    print(
        "\n[reaction at x50] "
        + ", ".join(f"{sid} by {u} {1000 * w:.1f} ms" for sid, (u, w) in sorted(reactions.items()))
    )
    late = {sid: w for sid, (_, w) in reactions.items() if w > REACTION_WALL_S}
    assert not late, f"alerts acted on later than {1000 * REACTION_WALL_S:g} ms wall: {late}"
    # Every UAV flew its plan from the epoch: its first plan is for t = 0.
    t0 = {p.uav: p.t_start for p in reversed(plans)}
    assert t0 == {f"uav{k}": 0.0 for k in range(1, len(HOMES) + 1)}, t0
