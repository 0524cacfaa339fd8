"""A mission's derived Foxglove channels, reduced from its bus messages.

The recorder writes them into the recording and `swarm view` serves them live
(`schemas/foxglove.py` names them). Both feed `take()` every message they see
and call `tick()` in their loop; `current()` is everything a viewer that joins
late needs at once. Pure: the caller passes wall time (for the rates), sim time
and the stamp to put on what comes out (the recorder's receive time, or the
live view's sim time), and writes or serves the bytes.
"""

from __future__ import annotations

import json
from typing import NamedTuple

import msgspec

from schemas.foxglove import (
    DERIVED_TYPES,
    ERROR,
    INFO,
    LOG_SCHEMA,
    LOG_TOPIC,
    MISSION_SCHEMA,
    MISSION_TOPIC,
    SCENE_SCHEMA,
    SCENE_TOPIC,
    SURVIVORS_SCHEMA,
    SURVIVORS_TOPIC,
    WARNING,
    Log,
    MissionStatus,
    Status,
    SurvivorRow,
    SurvivorTable,
    Time,
    scene_schema,
)
from schemas.messages import (
    MESSAGE_TYPES,
    Dropped,
    Event,
    FaultEvent,
    Liveliness,
    MembershipChange,
    Message,
)
from schemas.scenario import Scenario
from swarm.evidence.notices import change_text, describe
from swarm.mission.outcome import Outcome
from swarm.view import geo_map
from swarm.view.scene import SceneBuilder
from swarm.view.scene import encode as encode_scene
from swarm.wire import codec
from swarm.wire.keys import Keys

SCENE_PERIOD_S = 0.2
"""Wall seconds between scene updates (what changed)."""
SNAPSHOT_PERIOD_S = 5.0
"""Wall seconds between whole scenes: a recording opened or sought anywhere is whole
again within this much playback."""
STATUS_PERIOD_S = 1.0
"""Wall seconds between `/mission` rows (the coverage plot's points)."""

# Event kinds a viewer should notice: a fault, a loss, a search that ran dry.
_WARN = {"fault", "membership", "respawn", "wbe_exhausted"}
_BY_NAME: dict[str, type] = {k.__name__: k for k in MESSAGE_TYPES}
_encoder = msgspec.json.Encoder()


class Out(NamedTuple):
    """One derived message: its topic, schema name and JSON bytes."""

    topic: str
    schema: str
    data: bytes


def schema_bytes(name: str) -> bytes:
    """The JSON Schema a channel of this schema name carries: a bus message type's (named
    after the type), a derived channel's, or Foxglove's SceneUpdate. KeyError if unknown."""
    if name == SCENE_SCHEMA:
        return scene_schema()
    if name in DERIVED_TYPES:
        body = codec.schema(DERIVED_TYPES[name])
        body["title"] = name
        return json.dumps(body).encode()
    return json.dumps(codec.schema(_BY_NAME[name])).encode()


def stamp_of(ns: int) -> Time:
    sec, nsec = divmod(max(int(ns), 0), 1_000_000_000)
    return Time(sec, nsec)


class Derived:
    """The scene, the survivor table, the mission status and the log, kept up to date."""

    def __init__(self, scenario: Scenario, keys: Keys) -> None:
        self.keys = keys
        self.scene = SceneBuilder(scenario)
        self.outcome = Outcome(scenario)
        self.uav_ids = [u.id for u in scenario.uavs]
        self.up: set[str] = set()
        self._dropped: dict[str, int] = {}
        self._table: bytes | None = None
        self._next_scene = self._next_snapshot = self._next_status = -float("inf")
        # Only a geographic mission is on the map (see schemas/foxglove.py).
        frame = geo_map.frame_of(scenario)
        self.map = None if frame is None else geo_map.MapLayer(scenario, frame)

    def take(self, msg: Message, stamp_ns: int) -> list[Out]:
        """Fold one bus message in; the log lines it makes, if any."""
        self.scene.take(msg)
        self.outcome.take(msg)
        if self.map is not None:
            fixes = [Out(*o) for o in self.map.take(msg, stamp_ns)]
            if fixes:
                return fixes
        match msg:
            case Event():
                level = WARNING if msg.kind in _WARN else INFO
                text = f"t={msg.t:.1f} {msg.kind}" + (f": {msg.detail}" if msg.detail else "")
                return [self._log(stamp_ns, level, text, msg.agent)]
            case FaultEvent():
                text = f"t={msg.t:.1f} fault: {describe(msg)}"
                return [self._log(stamp_ns, WARNING, text, "launcher")]
            case MembershipChange():
                text = f"t={msg.t:.1f} membership: {change_text(msg)}"
                return [self._log(stamp_ns, WARNING, text, msg.uav)]
            case Liveliness():
                return self._liveliness(msg, stamp_ns)
            case Dropped():
                before = self._dropped.get(msg.agent, 0)
                self._dropped[msg.agent] = msg.total
                if msg.total > before:
                    counts = ", ".join(f"{k} {v}" for k, v in sorted(msg.counts.items()) if v)
                    text = f"t={msg.t:.1f} refused {msg.total} payloads so far ({counts})"
                    return [self._log(stamp_ns, WARNING, text, msg.agent)]
        return []

    def _liveliness(self, msg: Liveliness, stamp_ns: int) -> list[Out]:
        parsed = self.keys.parse(msg.key)
        if parsed is None:
            return []
        kind, ident, _ = parsed
        if kind != "uav":
            return []
        self.scene.set_alive(ident, msg.alive)
        was = ident in self.up
        (self.up.add if msg.alive else self.up.discard)(ident)
        if was == msg.alive:
            return []
        text = "token up" if msg.alive else "token gone: the team takes its area over"
        return [self._log(stamp_ns, INFO if msg.alive else ERROR, text, ident)]

    def _log(self, stamp_ns: int, level: int, text: str, name: str) -> Out:
        entry = Log(timestamp=stamp_of(stamp_ns), level=level, message=text, name=name)
        return Out(LOG_TOPIC, LOG_SCHEMA, _encoder.encode(entry))

    def tick(self, wall: float, t: float, stamp_ns: int) -> list[Out]:
        """What is due at wall time `wall` (s, any origin): a whole scene every
        SNAPSHOT_PERIOD_S, else what changed every SCENE_PERIOD_S; the survivor table
        when it changed; the mission status every STATUS_PERIOD_S."""
        t = max(t, 0.0)
        out = []
        if wall >= self._next_snapshot:
            self._next_snapshot = wall + SNAPSHOT_PERIOD_S
            self._next_scene = wall + SCENE_PERIOD_S
            out.append(self._snapshot(t, stamp_ns))
        elif wall >= self._next_scene:
            self._next_scene = wall + SCENE_PERIOD_S
            delta = self.scene.delta(stamp_ns, t)
            if delta is not None:
                out.append(Out(SCENE_TOPIC, SCENE_SCHEMA, encode_scene(delta)))
        table = self._survivor_table(t)
        if table != self._table:
            self._table = table
            out.append(Out(SURVIVORS_TOPIC, SURVIVORS_SCHEMA, table))
        if wall >= self._next_status:
            self._next_status = wall + STATUS_PERIOD_S
            out.append(self._status(t))
            if self.map is not None and self.map.dirty:
                out.append(Out(*self.map.area()))
        return out

    def current(self, t: float, stamp_ns: int) -> list[Out]:
        """The whole scene, the survivor table and the status now: for a viewer that just
        subscribed (the next scene update carries on from this one)."""
        t = max(t, 0.0)
        self._table = self._survivor_table(t)
        table = Out(SURVIVORS_TOPIC, SURVIVORS_SCHEMA, self._table)
        area = [] if self.map is None else [Out(*self.map.area())]
        return [self._snapshot(t, stamp_ns), table, self._status(t), *area]

    def _snapshot(self, t: float, stamp_ns: int) -> Out:
        return Out(SCENE_TOPIC, SCENE_SCHEMA, encode_scene(self.scene.snapshot(stamp_ns, t)))

    def _survivor_table(self, t: float) -> bytes:
        rows = []
        for s in self.outcome.survivors():
            alert = self.outcome.alerts.get(s.id)
            status: Status = "found" if s.found else "alerted" if s.alerted else "missing"
            rows.append(
                SurvivorRow(
                    id=s.id,
                    status=status,
                    observer=alert.observer if alert is not None else "",
                    t_alert=s.t_alert,
                    found_by=s.found_by or "",
                    t_found=s.t_found,
                )
            )
        # The table's t moves only when a row does, so an unchanged table is not sent again.
        changed = [r.t_found or r.t_alert or 0.0 for r in rows]
        return _encoder.encode(SurvivorTable(t=max(changed, default=0.0), survivors=rows))

    def _status(self, t: float) -> Out:
        survivors = self.outcome.survivors()
        status = MissionStatus(
            t=t,
            coverage=min(self.outcome.coverage() or 0.0, 1.0),
            found=sum(s.found for s in survivors),
            alerted=sum(s.alerted for s in survivors),
            survivors=len(survivors),
            uavs_up=len(self.up & set(self.uav_ids)),
            uavs=len(self.uav_ids),
        )
        return Out(MISSION_TOPIC, MISSION_SCHEMA, _encoder.encode(status))
