"""`swarm inspect`: what a recording holds: channels, an event timeline and each survivor's fate."""

from __future__ import annotations

import fnmatch
import json
from collections.abc import Iterator
from typing import Any

from mcapio.recording import Recording
from schemas.messages import (
    Alert,
    Detection,
    Event,
    FaultEvent,
    Leave,
    Liveliness,
    MembershipChange,
)
from swarm.evidence.notices import change_text, describe
from swarm.mission.outcome import Outcome, survivor_doc

# Event kinds worth a line in the timeline (mode changes are summarised by wbe_start etc.).
TIMELINE_KINDS = {
    "mode",
    "wbe_start",
    "wbe_exhausted",
    "wbe_widen",
    "hover",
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
        elif isinstance(m, FaultEvent):
            out.append({"t": m.t, "agent": "launcher", "kind": "fault", "detail": describe(m)})
        elif isinstance(m, MembershipChange):
            out.append({"t": m.t, "agent": m.uav, "kind": "membership", "detail": change_text(m)})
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
        elif isinstance(m, Leave):
            out.append(
                {
                    "t": m.t,
                    "agent": m.uav,
                    "kind": "leave",
                    "reason": m.reason,
                    "battery": round(m.battery, 3),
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
        elif m is None:
            out.append({"t": r.t, "agent": r.topic, "kind": "undecodable", "bytes": len(r.data)})
    return out


def outcome(rec: Recording) -> Outcome:
    """The mission-outcome reducer fed the recording's messages in file order."""
    out = Outcome(rec.scenario())
    for _, msg in rec.bus():
        out.take(msg)
    return out


def dropped(rec: Recording, reduced: Outcome | None = None) -> dict[str, dict[str, int]]:
    """Each agent's last `Dropped` report: what its receivers refused, per reason."""
    reduced = outcome(rec) if reduced is None else reduced
    return dict(sorted(reduced.dropped.items()))


def survivors(rec: Recording, reduced: Outcome | None = None) -> list[dict[str, Any]]:
    """Each survivor's earliest alert and earliest find, as in the launch summary."""
    reduced = outcome(rec) if reduced is None else reduced
    return [survivor_doc(s) for s in reduced.survivors()]


def report(rec: Recording) -> dict[str, Any]:
    """The `--json` document."""
    reduced = outcome(rec)
    return {
        "channels": channels(rec),
        "events": events(rec),
        "survivors": survivors(rec, reduced),
        "dropped": dropped(rec, reduced),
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
