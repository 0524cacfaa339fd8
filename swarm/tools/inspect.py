"""`swarm inspect`: what a recording holds: channels, an event timeline and each survivor's fate."""

from __future__ import annotations

import fnmatch
import json
from collections.abc import Iterator
from typing import Any

from schemas.messages import Alert, Detection, Dropped, Event, Liveliness
from swarm.tools.recording import Recording

# Event kinds worth a line in the timeline (mode changes are summarised by wbe_start etc.).
TIMELINE_KINDS = {
    "mode",
    "wbe_start",
    "wbe_exhausted",
    "detection",
    "repartition",
    "membership",
    "target_found_by_peer",
    "fault",
    "rejoin",
    "respawn",
}


def channels(rec: Recording) -> list[dict[str, Any]]:
    """Per topic: schema, count, first and last sim time, and the wall rate."""
    by: dict[str, dict[str, Any]] = {}
    for r in rec.records:
        c = by.setdefault(
            r.topic,
            {
                "topic": r.topic,
                "schema": r.schema,
                "count": 0,
                "first_t": r.t,
                "last_t": r.t,
                "_w0": r.log_ns,
                "_w1": r.log_ns,
            },
        )
        c["count"] += 1
        c["first_t"] = min(c["first_t"], r.t)
        c["last_t"] = max(c["last_t"], r.t)
        c["_w0"] = min(c["_w0"], r.log_ns)
        c["_w1"] = max(c["_w1"], r.log_ns)
    out = []
    for c in sorted(by.values(), key=lambda c: c["topic"]):
        span = (c.pop("_w1") - c.pop("_w0")) / 1e9
        c["rate_hz"] = round((c["count"] - 1) / span, 2) if span > 0 else 0.0
        c["first_t"] = round(c["first_t"], 3)
        c["last_t"] = round(c["last_t"], 3)
        out.append(c)
    return out


def events(rec: Recording) -> list[dict[str, Any]]:
    """The timeline: events, first alerts, detections, and agents' starts and stops."""
    out: list[dict[str, Any]] = []
    wall0 = next((r.log_ns for r in rec.records), 0)
    alerted: set[tuple[str, str]] = set()
    for r in rec.records:
        m = r.message
        if isinstance(m, Event) and m.kind in TIMELINE_KINDS:
            out.append({"t": m.t, "agent": m.agent, "kind": m.kind, "detail": m.detail})
        elif isinstance(m, Alert) and (m.observer, m.survivor) not in alerted:
            alerted.add((m.observer, m.survivor))
            out.append(
                {
                    "t": m.t_seen,
                    "agent": m.observer,
                    "kind": "alert",
                    "survivor": m.survivor,
                    "lkp": list(m.lkp),
                    "heading": m.heading,
                }
            )
        elif isinstance(m, Detection):
            out.append(
                {
                    "t": m.t_seen,
                    "agent": m.uav,
                    "kind": "find",
                    "survivor": m.survivor,
                    "position": list(m.position),
                }
            )
        elif isinstance(m, Liveliness):
            agent = m.key.rsplit("/", 1)[-1]
            out.append(
                {
                    "t": None,
                    "wall_s": round((r.log_ns - wall0) / 1e9, 3),
                    "agent": agent,
                    "kind": "agent_start" if m.alive else "agent_stop",
                }
            )
        elif m is None and r.schema != "foxglove.SceneUpdate":
            out.append({"t": r.t, "agent": r.topic, "kind": "undecodable", "bytes": len(r.data)})
    return out


def dropped(rec: Recording) -> dict[str, dict[str, int]]:
    """Each agent's last `Dropped` report: what its receivers refused, per reason."""
    out: dict[str, dict[str, int]] = {}
    for r in rec.records:
        m = r.message
        if isinstance(m, Dropped):
            out[m.agent] = {"total": m.total, **m.counts}
    return dict(sorted(out.items()))


def survivors(rec: Recording) -> list[dict[str, Any]]:
    """Each survivor's first alert and first find, as in the launch summary."""
    found: dict[str, Detection] = {}
    alerts: dict[str, Alert] = {}
    for r in rec.records:
        m = r.message
        if isinstance(m, Detection) and (
            m.survivor not in found or m.t_seen < found[m.survivor].t_seen
        ):
            found[m.survivor] = m
        elif isinstance(m, Alert) and (
            m.survivor not in alerts or m.t_seen < alerts[m.survivor].t_seen
        ):
            alerts[m.survivor] = m
    sc = rec.scenario()
    ids = [v.id for v in sc.survivors] if sc is not None else sorted(set(found) | set(alerts))
    return [
        {
            "id": sid,
            "found": sid in found,
            "found_by": found[sid].uav if sid in found else None,
            "t_found": round(found[sid].t_seen, 3) if sid in found else None,
            "alerted": sid in alerts,
            "t_alert": round(alerts[sid].t_seen, 3) if sid in alerts else None,
        }
        for sid in ids
    ]


def report(rec: Recording) -> dict[str, Any]:
    """The `--json` document."""
    return {
        "channels": channels(rec),
        "events": events(rec),
        "survivors": survivors(rec),
        "dropped": dropped(rec),
        "messages": len(rec.records),
        "complete": rec.complete,
        "error": rec.error,
    }


def _t(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


def text(doc: dict[str, Any]) -> str:
    """The human-readable report."""
    lines = []
    if not doc["complete"]:
        lines.append(
            f"note: no summary section (the recorder did not stop cleanly); read "
            f"{doc['messages']} messages up to the cut ({doc['error'] or 'end of file'})"
        )
    lines.append(f"{'channel':<44}{'schema':<22}{'count':>7}{'first_t':>9}{'last_t':>9}{'Hz':>8}")
    for c in doc["channels"]:
        lines.append(
            f"{c['topic']:<44}{c['schema']:<22}{c['count']:>7}{c['first_t']:>9.1f}"
            f"{c['last_t']:>9.1f}{c['rate_hz']:>8.1f}"
        )
    lines.append("\nevents")
    for e in doc["events"]:
        when = f"t={e['t']:7.1f}" if e["t"] is not None else f"wall+{e['wall_s']:.1f}s"
        rest = {k: v for k, v in e.items() if k not in ("t", "agent", "kind", "wall_s")}
        extra = " ".join(f"{k}={v}" for k, v in rest.items())
        lines.append(f"  {when:<14}{e['agent']:<12}{e['kind']:<20}{extra}")
    lines.append(
        f"\n{'survivor':<10}{'alerted':>9}{'t_alert':>9}{'found':>7}{'by':>8}{'t_found':>9}"
    )
    for s in doc["survivors"]:
        lines.append(
            f"{s['id']:<10}{'yes' if s['alerted'] else 'no':>9}{_t(s['t_alert']):>9}"
            f"{'yes' if s['found'] else 'no':>7}{s['found_by'] or '-':>8}"
            f"{_t(s['t_found']):>9}"
        )
    if doc["dropped"]:
        lines.append("\ndropped payloads (receivers' counts per reason)")
        for agent, counts in doc["dropped"].items():
            reasons = " ".join(f"{k}={v}" for k, v in counts.items() if k != "total")
            lines.append(f"  {agent:<12}{counts.get('total', 0):>8}  {reasons}")
    return "\n".join(lines)


def echo(rec: Recording, pattern: str) -> Iterator[str]:
    """NDJSON lines of the messages whose topic matches the glob, with their times."""
    for r in rec.records:
        if fnmatch.fnmatchcase(r.topic, pattern):
            try:
                body = json.loads(r.data)
            except ValueError:
                body = None
            yield json.dumps(
                {
                    "topic": r.topic,
                    "log_time": r.log_ns,
                    "publish_time": r.publish_ns,
                    "message": body,
                }
            )
