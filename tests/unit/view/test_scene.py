"""The Foxglove scene: SceneUpdates from a simulated mission, checked against Foxglove's schema."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import jsonschema
import msgspec
import pytest

from schemas.messages import (
    Alert,
    Coverage,
    Detection,
    Event,
    Heartbeat,
    Message,
    Partition,
    Plan,
    Pose,
    SurvivorState,
)
from schemas.scenario import ObserverSpec, Scenario
from swarm.space.motion import track_of
from swarm.view import scene
from swarm.world import survivor
from swarm.world.survivor import track_from_state

ROOT = Path(__file__).resolve().parents[3]
SCHEMA = json.loads((ROOT / "schemas/json/foxglove.SceneUpdate.json").read_bytes())
# The schema declares no `$schema`, so validator_for falls back to Draft 7.
VALIDATOR_CLS = jsonschema.validators.validator_for(SCHEMA, default=jsonschema.Draft7Validator)
VALIDATOR = VALIDATOR_CLS(SCHEMA)
LOG_NS = 1_700_000_000_123_456_789
# Positions go out rounded to the millimetre.
MM = 5e-4 * math.sqrt(2.0)


def feed_until(b: scene.SceneBuilder, log: list[tuple[float, Message]], t: float) -> None:
    for tm, m in log:
        if tm <= t:
            b.take(m)


def built(scenario: Scenario, log: list[tuple[float, Message]], t: float) -> dict[str, Any]:
    b = scene.SceneBuilder(scenario)
    feed_until(b, log, t)
    return b.update(LOG_NS, t)


def by_id(update: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {e["id"]: e for e in update["entities"]}


def assert_valid(update: dict[str, Any]) -> None:
    errors = sorted(VALIDATOR.iter_errors(update), key=lambda e: list(e.path))
    assert not errors, [f"{list(e.path)}: {e.message}" for e in errors[:5]]


def latest(log: list[tuple[float, Message]], kind: type, key: str, t: float) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for tm, m in log:
        if tm <= t and isinstance(m, kind):
            out[getattr(m, key)] = m
    return out


def test_schema_is_a_draft7_schema() -> None:
    assert "$schema" not in SCHEMA
    assert VALIDATOR_CLS is jsonschema.Draft7Validator
    jsonschema.Draft7Validator.check_schema(SCHEMA)


def test_every_update_of_the_mission_validates(
    scenario: Scenario, log: list[tuple[float, Message]]
) -> None:
    t_end = log[-1][0]
    b = scene.SceneBuilder(scenario)
    fed = 0
    for t in (0.0, 2.5, 5.0, 6.0, 7.5, 10.0, 15.0, 25.0, t_end, t_end + 100.0):
        while fed < len(log) and log[fed][0] <= t:
            b.take(log[fed][1])
            fed += 1
        update = b.update(LOG_NS + int(t * 1e9), t)
        assert_valid(update)
        jsonschema.Draft202012Validator(SCHEMA).validate(update)
        ids = [e["id"] for e in update["entities"]]
        assert len(ids) == len(set(ids))
        assert all(
            e["frame_id"] == "map" and e["frame_locked"] is False for e in update["entities"]
        )
        assert all(e["lifetime"] == {"sec": 0, "nsec": 0} for e in update["entities"])
    # By the end every kind of thing has been drawn.
    kinds = {e["id"].split("/")[0] for e in update["entities"]}
    assert kinds == {
        "area",
        "observer",
        "home",
        "uav",
        "partition",
        "plan",
        "survivor",
        "alert",
        "detection",
    }


def test_one_uav_entity_per_uav(scenario: Scenario, log: list[tuple[float, Message]]) -> None:
    for t in (0.0, 10.0, log[-1][0]):
        ents = by_id(built(scenario, log, t))
        uavs = {k: e for k, e in ents.items() if k.startswith("uav/")}
        assert sorted(uavs) == [f"uav/{u.id}" for u in scenario.uavs]
        homes = [k for k in ents if k.startswith("home/")]
        assert len(homes) == len(scenario.uavs)
        for u in scenario.uavs:
            e = uavs[f"uav/{u.id}"]
            assert len(e["spheres"]) == 1
            assert e["spheres"][0]["pose"]["position"]["z"] == pytest.approx(u.altitude)
            assert e["texts"][0]["text"].startswith(f"{u.id} ")


def test_uav_follows_its_plan_without_poses(
    scenario: Scenario, log: list[tuple[float, Message]]
) -> None:
    t = 10.0
    ents = by_id(built(scenario, log, t))
    plans = latest(log, Plan, "uav", t)
    for uid, p in plans.items():
        x, y = track_of(p).at(t)
        pos = ents[f"uav/{uid}"]["spheres"][0]["pose"]["position"]
        assert (pos["x"], pos["y"]) == pytest.approx((x, y), abs=MM)
        assert ents[f"uav/{uid}"]["texts"][0]["text"] == f"{uid} {p.mode}"


def test_uav_at_home_before_anything(scenario: Scenario) -> None:
    ents = by_id(scene.SceneBuilder(scenario).update(LOG_NS, 0.0))
    for u in scenario.uavs:
        pos = ents[f"uav/{u.id}"]["spheres"][0]["pose"]["position"]
        assert (pos["x"], pos["y"], pos["z"]) == pytest.approx((*u.home, u.altitude))
    assert not any(k.startswith(("survivor/", "plan/", "partition/")) for k in ents)


def test_pose_wins_and_stale_pose_is_dropped(scenario: Scenario) -> None:
    b = scene.SceneBuilder(scenario)
    b.take(Pose(uav="uav2", t=4.0, x=3.0, y=7.0, z=2.5, yaw=math.pi / 2, mode="wbe"))
    b.take(Pose(uav="uav2", t=3.0, x=9.0, y=9.0, z=1.0, yaw=0.0, mode="lawnmower"))
    update = b.update(LOG_NS, 4.0)
    assert_valid(update)
    e = by_id(update)["uav/uav2"]
    assert e["spheres"][0]["pose"]["position"] == {"x": 3.0, "y": 7.0, "z": 2.5}
    assert e["texts"][0]["text"] == "uav2 wbe"
    q = e["arrows"][0]["pose"]["orientation"]
    assert (q["z"], q["w"]) == pytest.approx((math.sin(math.pi / 4), math.cos(math.pi / 4)))


def test_partition_entities_carry_the_polygons(
    scenario: Scenario, log: list[tuple[float, Message]]
) -> None:
    t = log[-1][0]
    ents = by_id(built(scenario, log, t))
    parts = latest(log, Partition, "uav", t)
    assert len(parts) == len(scenario.uavs)
    colours = set()
    for uid, p in parts.items():
        (line,) = ents[f"partition/{uid}"]["lines"]
        assert line["type"] == scene.LINE_LOOP
        ring = list(p.polygon)
        if ring[0] == ring[-1]:
            ring = ring[:-1]  # a LINE_LOOP closes itself
        assert [(q["x"], q["y"]) for q in line["points"]] == ring
        colours.add(tuple(line["color"].values()))
    assert len(colours) == len(parts)  # one colour per UAV


def test_empty_partition_has_no_lines(scenario: Scenario) -> None:
    b = scene.SceneBuilder(scenario)
    b.take(Partition(uav="uav1", t=1.0, members=["uav1"], version="v", polygon=[]))
    update = b.update(LOG_NS, 1.0)
    assert_valid(update)
    assert by_id(update)["partition/uav1"]["lines"] == []


def test_plan_is_a_strip_through_start_and_waypoints(
    scenario: Scenario, log: list[tuple[float, Message]]
) -> None:
    t = 8.0
    ents = by_id(built(scenario, log, t))
    alt = {u.id: u.altitude for u in scenario.uavs}
    for uid, p in latest(log, Plan, "uav", t).items():
        (line,) = ents[f"plan/{uid}"]["lines"]
        assert line["type"] == scene.LINE_STRIP
        pts = [(q["x"], q["y"]) for q in line["points"]]
        assert pts == [pytest.approx(w, abs=MM) for w in [p.start, *p.waypoints]]
        assert {q["z"] for q in line["points"]} == {alt[uid]}


def test_survivors_are_dead_reckoned(scenario: Scenario, log: list[tuple[float, Message]]) -> None:
    env = scenario.environment
    truth = survivor.tracks(scenario)
    for t in (0.0, 3.3, 12.7, log[-1][0]):
        ents = by_id(built(scenario, log, t))
        states = latest(log, SurvivorState, "survivor", t)
        assert sorted(states) == sorted(truth)
        for sid, st in states.items():
            pos = ents[f"survivor/{sid}"]["spheres"][0]["pose"]["position"]
            expect = track_from_state(st, env.width, env.height).at(t)
            assert (pos["x"], pos["y"]) == pytest.approx(expect, abs=MM)
            assert (pos["x"], pos["y"]) == pytest.approx(truth[sid].at(t), abs=MM)


def test_survivor_stops_at_the_boundary(scenario: Scenario) -> None:
    b = scene.SceneBuilder(scenario)
    b.take(SurvivorState(survivor="s9", t=2.0, position=(10.0, 18.0), velocity=(0.0, 0.5)))
    pos = by_id(b.update(LOG_NS, 100.0))["survivor/s9"]["spheres"][0]["pose"]["position"]
    assert (pos["x"], pos["y"]) == pytest.approx((10.0, 20.0))
    pos = by_id(b.update(LOG_NS, 3.0))["survivor/s9"]["spheres"][0]["pose"]["position"]
    assert (pos["x"], pos["y"]) == pytest.approx((10.0, 18.5))


def test_alerts_are_arrows_along_the_heading(
    scenario: Scenario, log: list[tuple[float, Message]]
) -> None:
    t = log[-1][0]
    ents = by_id(built(scenario, log, t))
    alerts = latest(log, Alert, "survivor", t)
    assert len(alerts) == 3
    for sid, a in alerts.items():
        (arrow,) = ents[f"alert/{sid}"]["arrows"]
        p, q = arrow["pose"]["position"], arrow["pose"]["orientation"]
        assert (p["x"], p["y"]) == pytest.approx(a.lkp, abs=MM)
        assert q["x"] == q["y"] == 0.0
        # Rotating +x by the quaternion gives the heading's direction.
        yaw = 2.0 * math.atan2(q["z"], q["w"])
        assert (math.cos(yaw), math.sin(yaw)) == pytest.approx(
            (math.cos(a.heading), math.sin(a.heading)), abs=1e-5
        )


def test_detections_mark_the_find(scenario: Scenario, log: list[tuple[float, Message]]) -> None:
    t = log[-1][0]
    ents = by_id(built(scenario, log, t))
    dets = [m for _, m in log if isinstance(m, Detection)]
    assert dets
    for d in dets:
        e = ents[f"detection/{d.survivor}"]
        p = e["cylinders"][0]["pose"]["position"]
        assert (p["x"], p["y"]) == pytest.approx(d.position, abs=MM)
        assert d.uav in e["texts"][0]["text"]
        s = ents[f"survivor/{d.survivor}"]
        assert s["spheres"][0]["color"] == scene._color(scene.FOUND)


def test_observers_with_and_without_radius(scenario: Scenario) -> None:
    obs = [*scenario.observers, ObserverSpec(id="tower", position=(10.0, 10.0), radius=3.0)]
    b = scene.SceneBuilder(msgspec.structs.replace(scenario, observers=obs))
    update = b.update(LOG_NS, 0.0)
    assert_valid(update)
    ents = by_id(update)
    assert len(ents["observer/obs1"]["cylinders"]) == 1
    post, disc = ents["observer/tower"]["cylinders"]
    assert (disc["pose"]["position"]["x"], disc["pose"]["position"]["y"]) == (10.0, 10.0)
    assert disc["size"]["x"] == disc["size"]["y"] == pytest.approx(6.0)
    assert disc["color"]["a"] < 0.5


def test_area_outline(scenario: Scenario) -> None:
    (line,) = by_id(scene.SceneBuilder(scenario).update(LOG_NS, 0.0))["area"]["lines"]
    pts = {(q["x"], q["y"]) for q in line["points"]}
    assert pts == {(0.0, 0.0), (20.0, 0.0), (20.0, 20.0), (0.0, 20.0)}


def test_other_messages_are_ignored(scenario: Scenario) -> None:
    b = scene.SceneBuilder(scenario)
    before = b.update(LOG_NS, 1.0)
    b.take(Coverage(uav="uav1", t=1.0, runs=[(0, 0, 3)]))
    b.take(Event(agent="uav1", t=1.0, kind="mode", detail="wbe"))
    b.take(
        Heartbeat(
            uav="uav1", t=1.0, mode="wbe", battery=1.0, home=(0.0, 0.0), partition_version="v"
        )
    )
    assert b.update(LOG_NS, 1.0) == before


def test_ids_are_stable_across_updates(
    scenario: Scenario, log: list[tuple[float, Message]]
) -> None:
    b = scene.SceneBuilder(scenario)
    feed_until(b, log, log[-1][0])
    a, c = b.update(LOG_NS, 20.0), b.update(LOG_NS + 10**9, 30.0)
    assert [e["id"] for e in a["entities"]] == [e["id"] for e in c["entities"]]


def test_timestamps_split_into_sec_and_nsec(scenario: Scenario) -> None:
    update = scene.SceneBuilder(scenario).update(LOG_NS, 0.0)
    assert update["entities"]
    for e in update["entities"]:
        assert e["timestamp"] == {"sec": 1_700_000_000, "nsec": 123_456_789}
        assert isinstance(e["timestamp"]["sec"], int)
    assert scene.stamp(0) == {"sec": 0, "nsec": 0}
    assert scene.stamp(999_999_999) == {"sec": 0, "nsec": 999_999_999}
    assert scene.stamp(1_000_000_000) == {"sec": 1, "nsec": 0}
    with pytest.raises(ValueError):
        scene.stamp(-1)


def test_encode_is_compact_valid_json(scenario: Scenario, log: list[tuple[float, Message]]) -> None:
    update = built(scenario, log, log[-1][0])
    data = scene.encode(update)
    assert isinstance(data, bytes)
    assert b"\n" not in data and b", " not in data and b'": ' not in data
    decoded = json.loads(data)
    assert decoded == update
    assert_valid(decoded)


@pytest.mark.parametrize(
    "breakage",
    [
        "float_timestamp",
        "missing_texts",
        "color_as_list",
        "bad_line_type",
        "negative_nsec",
        "string_position",
    ],
)
def test_validator_rejects_broken_updates(scenario: Scenario, breakage: str) -> None:
    b = scene.SceneBuilder(scenario)
    b.take(
        Plan(uav="uav1", t=0.0, mode="lawnmower", start=(0, 0), t_start=0, speed=1, waypoints=[])
    )
    update = copy.deepcopy(b.update(LOG_NS, 0.0))
    assert_valid(update)
    ents = by_id(update)
    match breakage:
        case "float_timestamp":
            ents["area"]["timestamp"] = 1_700_000_000.123
        case "missing_texts":
            del ents["uav/uav1"]["texts"]
        case "color_as_list":
            ents["uav/uav1"]["spheres"][0]["color"] = [1.0, 0.0, 0.0, 1.0]
        case "bad_line_type":
            ents["plan/uav1"]["lines"][0]["type"] = 7
        case "negative_nsec":
            ents["area"]["timestamp"]["nsec"] = -1
        case "string_position":
            ents["uav/uav1"]["spheres"][0]["pose"]["position"]["x"] = "0"
    with pytest.raises(jsonschema.ValidationError):
        VALIDATOR.validate(update)


def apply(view: dict[str, dict[str, Any]], update: dict[str, Any]) -> None:
    """What Foxglove does with a SceneUpdate on one topic: deletions first, then entities."""
    for d in update["deletions"]:
        if d["type"] == scene.DELETE_ALL:
            view.clear()
        else:
            view.pop(d["id"], None)
    for e in update["entities"]:
        view[e["id"]] = e


def test_snapshot_is_the_whole_picture_led_by_an_all_deletion(
    scenario: Scenario, log: list[tuple[float, Message]]
) -> None:
    b = scene.SceneBuilder(scenario)
    feed_until(b, log, 10.0)
    snap = b.snapshot(LOG_NS, 10.0)
    assert_valid(snap)
    assert snap["deletions"] == [
        {"timestamp": scene.stamp(LOG_NS), "type": scene.DELETE_ALL, "id": ""}
    ]
    assert snap["entities"] == b.update(LOG_NS, 10.0)["entities"]
    # Nothing new and nothing moved: nothing to send.
    assert b.delta(LOG_NS + 1, 10.0) is None


def test_a_new_plan_sends_only_that_plan(scenario: Scenario) -> None:
    b = scene.SceneBuilder(scenario)
    b.snapshot(LOG_NS, 0.0)
    b.take(Plan(uav="uav2", t=1.0, mode="wbe", start=(0, 19), t_start=1.0, speed=1, waypoints=[]))
    delta = b.delta(LOG_NS, 0.0)
    assert delta is not None
    assert_valid(delta)
    # uav2 dead-reckons from its plan: it is sent too, since its label now says wbe.
    assert sorted(e["id"] for e in delta["entities"]) == ["plan/uav2", "uav/uav2"]
    assert b.delta(LOG_NS, 0.0) is None
    # An older copy of the plan changes nothing.
    b.take(
        Plan(uav="uav2", t=0.5, mode="lawnmower", start=(0, 19), t_start=0, speed=1, waypoints=[])
    )
    assert b.delta(LOG_NS, 0.0) is None


def test_movers_go_out_when_they_move_a_quarter_marker_or_turn(scenario: Scenario) -> None:
    b = scene.SceneBuilder(scenario)
    step = scene.MOVE_UNITS * b.unit

    def pose(t: float, x: float, yaw: float = 0.0, mode: str = "lawnmower") -> list[str]:
        b.take(Pose(uav="uav1", t=t, x=x, y=5.0, z=2.0, yaw=yaw, mode=mode))  # type: ignore[arg-type]
        delta = b.delta(LOG_NS, t)
        return [] if delta is None else [e["id"] for e in delta["entities"]]

    b.snapshot(LOG_NS, 0.0)
    assert pose(1.0, 5.0) == ["uav/uav1"]  # from home to (5, 5)
    assert pose(2.0, 5.0 + 0.9 * step) == []
    assert pose(3.0, 5.0 + 1.1 * step) == ["uav/uav1"]
    assert pose(4.0, 5.0 + 1.1 * step, yaw=math.radians(10)) == []
    assert pose(5.0, 5.0 + 1.1 * step, yaw=math.radians(16)) == ["uav/uav1"]
    assert pose(6.0, 5.0 + 1.1 * step, yaw=math.radians(16), mode="wbe") == ["uav/uav1"]


def test_a_lost_uav_loses_its_plan_and_partition_until_it_is_back(
    scenario: Scenario, log: list[tuple[float, Message]]
) -> None:
    b = scene.SceneBuilder(scenario)
    feed_until(b, log, 3.0)
    view: dict[str, dict[str, Any]] = {}
    apply(view, b.snapshot(LOG_NS, 3.0))
    assert {"plan/uav4", "partition/uav4"} <= view.keys()
    b.set_alive("uav4", False)
    delta = b.delta(LOG_NS + 1, 3.0)
    assert delta is not None
    assert_valid(delta)
    assert [(d["type"], d["id"]) for d in delta["deletions"]] == [
        (scene.MATCHING_ID, "partition/uav4"),
        (scene.MATCHING_ID, "plan/uav4"),
    ]
    apply(view, delta)
    assert "plan/uav4" not in view and "partition/uav4" not in view
    uav = view["uav/uav4"]
    assert uav["texts"][0]["text"] == "uav4 lost"
    assert uav["spheres"][0]["color"] == scene._color(scene.LOST)
    assert uav["cylinders"] == []
    # A snapshot while it is lost leaves them out too.
    assert "plan/uav4" not in {e["id"] for e in b.snapshot(LOG_NS + 2, 3.0)["entities"]}
    b.set_alive("uav4", True)
    back = b.delta(LOG_NS + 3, 3.0)
    assert back is not None
    assert {"plan/uav4", "partition/uav4", "uav/uav4"} <= {e["id"] for e in back["entities"]}


def test_applying_every_delta_shows_the_snapshot(
    scenario: Scenario, log: list[tuple[float, Message]]
) -> None:
    """A viewer that applies the updates in order sees, at every tick, the same entities
    as a snapshot taken then, with every mover within a quarter marker of where it is."""
    b = scene.SceneBuilder(scenario)
    truth = scene.SceneBuilder(scenario)
    view: dict[str, dict[str, Any]] = {}
    fed = 0
    t, t_end = 0.0, log[-1][0] + 2.0
    apply(view, b.snapshot(LOG_NS, t))
    sent = snap_bytes = 0
    while t < t_end:
        t += 0.2
        while fed < len(log) and log[fed][0] <= t:
            b.take(log[fed][1])
            truth.take(log[fed][1])
            fed += 1
        delta = b.delta(LOG_NS, t)
        if delta is not None:
            assert_valid(delta)
            sent += len(scene.encode(delta))
            apply(view, delta)
        whole = {e["id"]: e for e in truth.update(LOG_NS, t)["entities"]}
        snap_bytes += len(scene.encode(truth.update(LOG_NS, t)))
        assert view.keys() == whole.keys()
        for eid, e in whole.items():
            if eid.startswith(("uav/", "survivor/")):
                got = view[eid]["spheres"][0]["pose"]["position"]
                want = e["spheres"][0]["pose"]["position"]
                assert math.hypot(got["x"] - want["x"], got["y"] - want["y"]) < 0.25 * b.unit
                assert [x["text"] for x in view[eid]["texts"]] == [x["text"] for x in e["texts"]]
                assert view[eid]["spheres"][0]["color"] == e["spheres"][0]["color"]
            else:
                assert view[eid] == e
    # Deltas carry a small part of what whole scenes every tick would.
    assert sent < 0.2 * snap_bytes
