"""The mission as a Foxglove 3D scene: bus messages in, `foxglove.SceneUpdate` JSON out.

The recorder and the live view feed every message they see to a `SceneBuilder`
and write its updates to a derived `/scene` channel (schema name
`foxglove.SceneUpdate`, encoding `json`), so the mission moves in Foxglove's 3D
panel. Entity ids are stable (`uav/uav1`, `plan/uav1`, ...), so an entity sent
again replaces the one before. `snapshot()` is the whole picture, led by an ALL
deletion so that nothing older survives it (what a viewer needs after a seek or
on joining); `delta()` is only what changed since the last update: plans,
partitions, alerts and finds when a newer message came, UAVs and survivors when
they moved by a quarter marker or turned, and deletions for the plan and
partition of a UAV whose liveliness token went away. Positions are rounded to
the millimetre, which keeps the JSON small.

Everything is in frame `map`: ENU metres, z up (DESIGN.md sec. 2). The JSON
follows `schemas/json/foxglove.SceneUpdate.json` (@foxglove/schemas 2.1.0):
every property of every entity and primitive is given, times are `{sec, nsec}`
and colours `{r, g, b, a}` in 0..1. Pure: no I/O, no clock reads; time comes in
as arguments.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterable, Sequence
from typing import Any

import msgspec

from schemas.messages import Alert, Detection, Message, Partition, Plan, Pose, SurvivorState
from schemas.scenario import Scenario
from swarm.space.grid import uav_radius
from swarm.space.motion import track_of
from swarm.world.survivor import track_from_state

FRAME = "map"
LINE_STRIP = 0
LINE_LOOP = 1

Json = dict[str, Any]
Rgba = tuple[float, float, float, float]

# One colour per UAV, in roster order (matplotlib's tab10, without its red and grey).
PALETTE: tuple[Rgba, ...] = (
    (0.122, 0.467, 0.706, 1.0),
    (1.000, 0.498, 0.055, 1.0),
    (0.173, 0.627, 0.173, 1.0),
    (0.580, 0.404, 0.741, 1.0),
    (0.549, 0.337, 0.294, 1.0),
    (0.890, 0.467, 0.761, 1.0),
    (0.737, 0.741, 0.133, 1.0),
    (0.090, 0.745, 0.812, 1.0),
)
AREA = (0.9, 0.9, 0.9, 1.0)
WATER = (0.25, 0.45, 0.7, 0.15)
SURVIVOR = (0.85, 0.15, 0.15, 1.0)
FOUND = (0.1, 0.8, 0.2, 1.0)
OBSERVER = (0.95, 0.85, 0.2, 1.0)
ALERT = (1.0, 0.55, 0.0, 1.0)
LABEL = (1.0, 1.0, 1.0, 1.0)

LOST = (0.5, 0.5, 0.5, 1.0)

_FONT_PX = 14.0
_LINE_PX = 2.0
MATCHING_ID = 0
DELETE_ALL = 1
# A mover is sent again once it has moved this many marker units, or turned this far.
MOVE_UNITS = 0.25
TURN_RAD = math.radians(15.0)


def stamp(log_ns: int) -> Json:
    """A Foxglove time `{sec, nsec}` from integer nanoseconds since the UNIX epoch."""
    if log_ns < 0:
        raise ValueError(f"log_ns must be >= 0, got {log_ns}")
    sec, nsec = divmod(int(log_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def encode(update: Json) -> bytes:
    """Compact JSON bytes of a SceneUpdate, as recorded under MCAP's `json` encoding."""
    return msgspec.json.encode(update)


def _vec(x: float, y: float, z: float) -> Json:
    return {"x": round(float(x), 3), "y": round(float(y), 3), "z": round(float(z), 3)}


def _color(c: Rgba, alpha: float | None = None) -> Json:
    r, g, b, a = c
    return {"r": r, "g": g, "b": b, "a": a if alpha is None else alpha}


def _pose(x: float = 0.0, y: float = 0.0, z: float = 0.0, yaw: float = 0.0) -> Json:
    """Position and a rotation of `yaw` about +z (identity orientation points along +x)."""
    half = 0.5 * float(yaw)
    return {
        "position": _vec(x, y, z),
        "orientation": {
            "x": 0.0,
            "y": 0.0,
            "z": round(math.sin(half), 6),
            "w": round(math.cos(half), 6),
        },
    }


def _sphere(x: float, y: float, z: float, d: float, c: Rgba) -> Json:
    return {"pose": _pose(x, y, z), "size": _vec(d, d, d), "color": _color(c)}


def _cube(x: float, y: float, z: float, size: tuple[float, float, float], c: Rgba) -> Json:
    return {"pose": _pose(x, y, z), "size": _vec(*size), "color": _color(c)}


def _cylinder(x: float, y: float, z: float, d: float, h: float, c: Rgba) -> Json:
    return {
        "pose": _pose(x, y, z),
        "size": _vec(d, d, h),
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": _color(c),
    }


def _arrow(x: float, y: float, z: float, yaw: float, length: float, width: float, c: Rgba) -> Json:
    return {
        "pose": _pose(x, y, z, yaw),
        "shaft_length": round(0.7 * length, 3),
        "shaft_diameter": round(width, 3),
        "head_length": round(0.3 * length, 3),
        "head_diameter": round(2.0 * width, 3),
        "color": _color(c),
    }


def _line(points: Iterable[tuple[float, float]], z: float, c: Rgba, kind: int = LINE_STRIP) -> Json:
    return {
        "type": kind,
        "pose": _pose(),
        "thickness": _LINE_PX,
        "scale_invariant": True,
        "points": [_vec(x, y, z) for x, y in points],
        "color": _color(c),
        "colors": [],
        "indices": [],
    }


def _text(x: float, y: float, z: float, text: str, c: Rgba = LABEL) -> Json:
    return {
        "pose": _pose(x, y, z),
        "billboard": True,
        "font_size": _FONT_PX,
        "scale_invariant": True,
        "color": _color(c),
        "text": text,
    }


def _open_ring(polygon: Sequence[tuple[float, float]]) -> list[tuple[float, float]]:
    """A polygon's vertices without the repeated closing point (a LINE_LOOP closes itself)."""
    pts = [(float(x), float(y)) for x, y in polygon]
    if len(pts) > 1 and pts[0] == pts[-1]:
        pts.pop()
    return pts


def _entity(
    eid: str,
    ts: Json,
    kind: str,
    *,
    arrows: Sequence[Json] = (),
    cubes: Sequence[Json] = (),
    spheres: Sequence[Json] = (),
    cylinders: Sequence[Json] = (),
    lines: Sequence[Json] = (),
    texts: Sequence[Json] = (),
    metadata: Sequence[tuple[str, str]] = (),
) -> Json:
    """A SceneEntity with every property the schema lists; lifetime 0 means until replaced."""
    return {
        "timestamp": ts,
        "frame_id": FRAME,
        "id": eid,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [{"key": k, "value": v} for k, v in (("kind", kind), *metadata)],
        "arrows": list(arrows),
        "cubes": list(cubes),
        "spheres": list(spheres),
        "cylinders": list(cylinders),
        "lines": list(lines),
        "triangles": [],
        "texts": list(texts),
        "models": [],
    }


def _newer(old: Any, new: Any) -> bool:
    return old is None or new.t >= old.t


def _deletion(ts: Json, eid: str = "", kind: int = MATCHING_ID) -> Json:
    return {"timestamp": ts, "type": kind, "id": eid}


class _Fleet:
    """The UAVs: the latest Pose, Plan and Partition of each, and which are lost; drawn
    as UAVs (with their footprints), homes, plans and partitions in each UAV's colour."""

    def __init__(self, scenario: Scenario, unit: float) -> None:
        self.unit = unit
        self.uav_ids = [u.id for u in scenario.uavs]
        self.homes = {u.id: (float(u.home[0]), float(u.home[1])) for u in scenario.uavs}
        self.altitudes = {u.id: float(u.altitude) for u in scenario.uavs}
        self.radii = {u.id: uav_radius(u) for u in scenario.uavs}
        self.poses: dict[str, Pose] = {}
        self.plans: dict[str, Plan] = {}
        self.partitions: dict[str, Partition] = {}
        # UAVs whose liveliness token went away (and has not come back).
        self.lost: set[str] = set()

    def colour(self, uav: str) -> Rgba:
        """The UAV's colour: its roster position, else a stable hash of its id."""
        k = self.uav_ids.index(uav) if uav in self.uav_ids else zlib.crc32(uav.encode())
        return PALETTE[k % len(PALETTE)]

    def take(self, msg: Pose | Plan | Partition) -> str | None:
        """Keep msg if it is newer than what is held; the id of an entity it changed."""
        match msg:
            case Pose():
                if _newer(self.poses.get(msg.uav), msg):
                    self.poses[msg.uav] = msg
            case Plan():
                if _newer(self.plans.get(msg.uav), msg):
                    self.plans[msg.uav] = msg
                    return f"plan/{msg.uav}"
            case Partition():
                if _newer(self.partitions.get(msg.uav), msg):
                    self.partitions[msg.uav] = msg
                    return f"partition/{msg.uav}"
        return None

    def position(self, uav: str, t: float) -> tuple[float, float, float, float, str]:
        """(x, y, z, yaw, mode): the latest Pose, else dead-reckoned from the Plan, else home."""
        pose = self.poses.get(uav)
        if pose is not None:
            return pose.x, pose.y, pose.z, pose.yaw, pose.mode
        z = self.altitudes.get(uav, 0.0)
        plan = self.plans.get(uav)
        if plan is not None:
            track = track_of(plan)
            x, y = track.at(t)
            return x, y, z, track.heading(t), plan.mode
        x, y = self.homes.get(uav, (0.0, 0.0))
        return x, y, z, 0.0, "idle"

    def homes_drawn(self, ts: Json) -> list[Json]:
        u = self.unit
        out = []
        for uid in self.uav_ids:
            x, y = self.homes[uid]
            out.append(
                _entity(
                    f"home/{uid}",
                    ts,
                    "home",
                    cubes=[_cube(x, y, 0.05 * u, (0.8 * u, 0.8 * u, 0.1 * u), self.colour(uid))],
                )
            )
        return out

    def uavs(self, ts: Json, t: float) -> list[Json]:
        u = self.unit
        out = []
        for uid in sorted(set(self.uav_ids) | set(self.poses) | set(self.plans)):
            x, y, z, yaw, mode = self.position(uid, t)
            lost = uid in self.lost
            c = LOST if lost else self.colour(uid)
            r = self.radii.get(uid, 0.0)
            # The footprint as a flat translucent disc: one primitive, not a 48-point ring.
            disc = [_cylinder(x, y, 0.02, 2.0 * r, 0.01, (c[0], c[1], c[2], 0.2))]
            out.append(
                _entity(
                    f"uav/{uid}",
                    ts,
                    "uav",
                    spheres=[_sphere(x, y, z, 0.6 * u, c)],
                    arrows=[_arrow(x, y, z, yaw, 1.2 * u, 0.1 * u, c)],
                    cylinders=disc if r > 0 and not lost else [],
                    texts=[_text(x, y, z + 0.8 * u, f"{uid} {'lost' if lost else mode}")],
                    metadata=[("mode", mode), ("alive", "false" if lost else "true")],
                )
            )
        return out

    def partitions_drawn(self, ts: Json, ids: set[str] | None = None) -> list[Json]:
        return [
            _entity(
                f"partition/{uid}",
                ts,
                "partition",
                lines=[_line(_open_ring(p.polygon), 0.05, self.colour(uid), LINE_LOOP)]
                if p.polygon
                else [],
                metadata=[("version", p.version), ("cells", str(p.cells))],
            )
            for uid, p in sorted(self.partitions.items())
            if uid not in self.lost and _wanted(f"partition/{uid}", ids)
        ]

    def plans_drawn(self, ts: Json, ids: set[str] | None = None) -> list[Json]:
        out = []
        for uid, p in sorted(self.plans.items()):
            if uid in self.lost or not _wanted(f"plan/{uid}", ids):
                continue
            z = self.altitudes.get(uid, 0.0)
            c = self.colour(uid)
            out.append(
                _entity(
                    f"plan/{uid}",
                    ts,
                    "plan",
                    lines=[_line([p.start, *p.waypoints], z, (c[0], c[1], c[2], 0.6))],
                    metadata=[("mode", p.mode), ("target", p.target or "")],
                )
            )
        return out


class _Ground:
    """The survivors: the latest SurvivorState and Alert of each and its first find; drawn
    as survivors (green once found), alerts' last known positions and finds."""

    def __init__(self, scenario: Scenario, unit: float) -> None:
        self.unit = unit
        self.width = scenario.environment.width
        self.height = scenario.environment.height
        self.survivors: dict[str, SurvivorState] = {}
        self.alerts: dict[str, Alert] = {}
        self.detections: dict[str, Detection] = {}

    def take(self, msg: SurvivorState | Alert | Detection) -> str | None:
        """Keep msg if it is newer than what is held; the id of an entity it changed."""
        match msg:
            case SurvivorState():
                if _newer(self.survivors.get(msg.survivor), msg):
                    self.survivors[msg.survivor] = msg
            case Alert():
                if _newer(self.alerts.get(msg.survivor), msg):
                    old = self.alerts.get(msg.survivor)
                    self.alerts[msg.survivor] = msg
                    if old is None or (old.lkp, old.heading) != (msg.lkp, msg.heading):
                        return f"alert/{msg.survivor}"
            case Detection():
                # The first find of a survivor is the one that counts.
                if msg.survivor not in self.detections:
                    self.detections[msg.survivor] = msg
                    return f"detection/{msg.survivor}"
        return None

    def position(self, survivor: str, t: float) -> tuple[float, float]:
        """Dead-reckoned from the latest SurvivorState, stopping at the area's boundary."""
        state = self.survivors[survivor]
        return track_from_state(state, self.width, self.height).at(t)

    def survivors_drawn(self, ts: Json, t: float) -> list[Json]:
        u = self.unit
        out = []
        for sid in sorted(self.survivors):
            x, y = self.position(sid, t)
            found = sid in self.detections
            out.append(
                _entity(
                    f"survivor/{sid}",
                    ts,
                    "survivor",
                    spheres=[_sphere(x, y, 0.25 * u, 0.5 * u, FOUND if found else SURVIVOR)],
                    texts=[_text(x, y, 0.9 * u, sid)],
                    metadata=[("found", "true" if found else "false")],
                )
            )
        return out

    def alerts_drawn(self, ts: Json, ids: set[str] | None = None) -> list[Json]:
        u = self.unit
        return [
            _entity(
                f"alert/{sid}",
                ts,
                "alert",
                arrows=[_arrow(a.lkp[0], a.lkp[1], 0.1 * u, a.heading, 2.0 * u, 0.15 * u, ALERT)],
                texts=[_text(a.lkp[0], a.lkp[1], 0.6 * u, f"LKP {sid} ({a.observer})", ALERT)],
                metadata=[("observer", a.observer), ("t_seen", f"{a.t_seen:g}")],
            )
            for sid, a in sorted(self.alerts.items())
            if _wanted(f"alert/{sid}", ids)
        ]

    def detections_drawn(self, ts: Json, ids: set[str] | None = None) -> list[Json]:
        u = self.unit
        out = []
        for sid, d in sorted(self.detections.items()):
            if not _wanted(f"detection/{sid}", ids):
                continue
            x, y = d.position
            out.append(
                _entity(
                    f"detection/{sid}",
                    ts,
                    "detection",
                    cylinders=[_cylinder(x, y, 0.05 * u, 1.2 * u, 0.1 * u, FOUND)],
                    texts=[_text(x, y, 1.4 * u, f"{sid} found by {d.uav} t={d.t_seen:.1f}", FOUND)],
                    metadata=[("uav", d.uav), ("t_seen", f"{d.t_seen:g}")],
                )
            )
        return out


class SceneBuilder:
    """Keeps the latest of each thing worth drawing; renders it whole or as what changed.

    The UAVs' side is `fleet`, the survivors' `ground`; this draws the area and the
    observers, and keeps what `delta()` owes.
    """

    def __init__(self, scenario: Scenario) -> None:
        env = scenario.environment
        self.width = env.width
        self.height = env.height
        # Marker sizes follow the area so a 10 m test and a 600 m study both look right.
        self.unit = max(env.width, env.height) / 40.0
        self.observers = [
            (o.id, (float(o.position[0]), float(o.position[1])), float(o.radius))
            for o in scenario.observers
        ]
        self.fleet = _Fleet(scenario, self.unit)
        self.ground = _Ground(scenario, self.unit)
        # What delta() owes: ids of entities a newer message changed, and ids to delete.
        self._dirty: set[str] = set()
        self._gone: set[str] = set()
        # Mover id -> (x, y, yaw, label) as last sent.
        self._sent: dict[str, tuple[float, float, float, str]] = {}

    def colour(self, uav: str) -> Rgba:
        """The UAV's colour: its roster position, else a stable hash of its id."""
        return self.fleet.colour(uav)

    def take(self, msg: Message) -> None:
        """Remember a message; older copies (by sender time) than what is held are dropped."""
        changed: str | None = None
        match msg:
            case Pose() | Plan() | Partition():
                changed = self.fleet.take(msg)
            case SurvivorState() | Alert() | Detection():
                changed = self.ground.take(msg)
        if changed is not None:
            self._dirty.add(changed)

    def set_alive(self, uav: str, alive: bool) -> None:
        """A UAV's liveliness token came or went: a lost UAV is drawn grey, its plan and
        partition deleted (the team takes its area over); back, they are drawn again."""
        owned = (f"plan/{uav}", f"partition/{uav}")
        lost = self.fleet.lost
        if not alive and uav not in lost:
            lost.add(uav)
            self._gone.update(owned)
            self._dirty.difference_update(owned)
        elif alive and uav in lost:
            lost.discard(uav)
            self._gone.difference_update(owned)
            self._dirty.update(owned)

    def uav_position(self, uav: str, t: float) -> tuple[float, float, float, float, str]:
        """(x, y, z, yaw, mode): the latest Pose, else dead-reckoned from the Plan, else home."""
        return self.fleet.position(uav, t)

    def survivor_position(self, survivor: str, t: float) -> tuple[float, float]:
        """Dead-reckoned from the latest SurvivorState, stopping at the area's boundary."""
        return self.ground.position(survivor, t)

    def update(self, log_ns: int, t: float) -> Json:
        """The whole current picture at sim time `t`, stamped with `log_ns`."""
        ts = stamp(log_ns)
        fleet, ground = self.fleet, self.ground
        entities = [*self._static(ts), *fleet.uavs(ts, t), *fleet.partitions_drawn(ts)]
        entities += [*fleet.plans_drawn(ts), *ground.survivors_drawn(ts, t)]
        entities += [*ground.alerts_drawn(ts), *ground.detections_drawn(ts)]
        return {"deletions": [], "entities": entities}

    def snapshot(self, log_ns: int, t: float) -> Json:
        """`update()` led by an ALL deletion; delta() then owes nothing."""
        full = self.update(log_ns, t)
        self._dirty.clear()
        self._gone.clear()
        self._sent = {e["id"]: self._signature(e) for e in full["entities"] if _moves(e["id"])}
        return {**full, "deletions": [_deletion(stamp(log_ns), kind=DELETE_ALL)]}

    def delta(self, log_ns: int, t: float) -> Json | None:
        """What changed since the last snapshot or delta; None if nothing did."""
        ts = stamp(log_ns)
        entities = [e for e in self._movers(ts, t) if self._moved(e)]
        for e in entities:
            self._sent[e["id"]] = self._signature(e)
        dirty, self._dirty = self._dirty, set()
        entities += self._changed(ts, dirty)
        deletions = [_deletion(ts, eid) for eid in sorted(self._gone)]
        self._gone.clear()
        if not entities and not deletions:
            return None
        return {"deletions": deletions, "entities": entities}

    def _movers(self, ts: Json, t: float) -> list[Json]:
        return [*self.fleet.uavs(ts, t), *self.ground.survivors_drawn(ts, t)]

    def _changed(self, ts: Json, ids: set[str]) -> list[Json]:
        out = [*self.fleet.partitions_drawn(ts, ids), *self.fleet.plans_drawn(ts, ids)]
        return [*out, *self.ground.alerts_drawn(ts, ids), *self.ground.detections_drawn(ts, ids)]

    @staticmethod
    def _signature(e: Json) -> tuple[float, float, float, str]:
        """Where a mover is, where it points, and its label (mode, found or lost)."""
        p = e["spheres"][0]["pose"]["position"]
        q = e["arrows"][0]["pose"]["orientation"] if e["arrows"] else {"z": 0.0, "w": 1.0}
        label = e["texts"][0]["text"] + repr(e["spheres"][0]["color"])
        return p["x"], p["y"], 2.0 * math.atan2(q["z"], q["w"]), label

    def _moved(self, e: Json) -> bool:
        old = self._sent.get(e["id"])
        if old is None:
            return True
        x, y, yaw, label = self._signature(e)
        turn = abs(math.remainder(yaw - old[2], 2.0 * math.pi))
        far = math.hypot(x - old[0], y - old[1]) >= MOVE_UNITS * self.unit
        return label != old[3] or far or turn >= TURN_RAD

    def _static(self, ts: Json) -> list[Json]:
        u, w, h = self.unit, self.width, self.height
        out = [
            _entity(
                "area",
                ts,
                "area",
                lines=[_line([(0, 0), (w, 0), (w, h), (0, h)], 0.0, AREA, LINE_LOOP)],
                cubes=[_cube(w / 2, h / 2, -0.01, (w, h, 0.01), WATER)],
            )
        ]
        for oid, (x, y), r in self.observers:
            # Its view as a flat translucent disc: one primitive, not a 48-point ring.
            view = [_cylinder(x, y, 0.03, 2.0 * r, 0.01, (*OBSERVER[:3], 0.12))] if r > 0 else []
            out.append(
                _entity(
                    f"observer/{oid}",
                    ts,
                    "observer",
                    cylinders=[_cylinder(x, y, 0.5 * u, 0.4 * u, u, OBSERVER), *view],
                    texts=[_text(x, y, 1.5 * u, oid, OBSERVER)],
                    metadata=[("radius", f"{r:g}")],
                )
            )
        return out + self.fleet.homes_drawn(ts)


def _wanted(eid: str, ids: set[str] | None) -> bool:
    return ids is None or eid in ids


def _moves(eid: str) -> bool:
    return eid.startswith(("uav/", "survivor/"))
