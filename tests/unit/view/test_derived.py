"""The derived Foxglove channels: what comes out when, and that it matches its schema."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jsonschema
import msgspec
import pytest

from schemas import foxglove as fx
from schemas.messages import Alert, Detection, Event, Liveliness, Message, Plan
from schemas.scenario import Scenario
from swarm.view import derived as dv
from swarm.wire.keys import Keys

ROOT = Path(__file__).resolve().parents[3]
NS = 1_800_000_000_000_000_000


def validators() -> dict[str, Any]:
    out = {}
    for name in (fx.SCENE_SCHEMA, *fx.DERIVED_TYPES):
        schema = json.loads(dv.schema_bytes(name))
        cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft7Validator)
        cls.check_schema(schema)
        out[name] = cls(schema)
    return out


VALID = validators()


def checked(outs: list[dv.Out]) -> list[tuple[str, Any]]:
    """(topic, decoded) of each out, each validated against its channel's schema."""
    got = []
    for o in outs:
        doc = json.loads(o.data)
        VALID[o.schema].validate(doc)
        got.append((o.topic, doc))
    return got


def test_schemas_are_named_and_the_bus_types_are_there_too() -> None:
    assert json.loads(dv.schema_bytes(fx.LOG_SCHEMA))["title"] == "foxglove.Log"
    assert json.loads(dv.schema_bytes("Pose"))["title"] == "Pose"
    assert dv.schema_bytes(fx.SCENE_SCHEMA) == fx.scene_schema()
    with pytest.raises(KeyError):
        dv.schema_bytes("NoSuchType")


def test_the_first_tick_gives_everything_then_only_what_is_due(scenario: Scenario) -> None:
    d = dv.Derived(scenario, Keys("m"))
    first = checked(d.tick(100.0, 0.0, NS))
    assert [t for t, _ in first] == [fx.SCENE_TOPIC, fx.SURVIVORS_TOPIC, fx.MISSION_TOPIC]
    assert first[0][1]["deletions"][0]["type"] == 1
    rows = first[1][1]["survivors"]
    assert [r["id"] for r in rows] == [v.id for v in scenario.survivors]
    assert {r["status"] for r in rows} == {"missing"}
    assert first[2][1] == {
        "t": 0.0,
        "coverage": 0.0,
        "found": 0,
        "alerted": 0,
        "survivors": 5,
        "uavs_up": 0,
        "uavs": 5,
    }
    # Nothing changed and nothing moved: nothing is due 0.2 s later.
    assert d.tick(100.2, 0.2, NS) == []
    # The status comes every second, a whole scene every five.
    assert [o.topic for o in d.tick(101.0, 1.0, NS)] == [fx.MISSION_TOPIC]
    assert [o.topic for o in d.tick(105.0, 5.0, NS)] == [fx.SCENE_TOPIC, fx.MISSION_TOPIC]
    snap = json.loads(d.tick(110.0, 10.0, NS)[0].data)
    assert snap["deletions"][0]["type"] == 1


def test_the_survivor_table_goes_out_when_a_row_changes(scenario: Scenario) -> None:
    d = dv.Derived(scenario, Keys("m"))
    d.tick(0.0, 0.0, NS)
    for t, y in ((5.0, 2.5), (6.0, 2.0)):
        alert = Alert(
            observer="obs1", t=t, survivor="s1", lkp=(5.0, y), heading=0.0, speed=0.5, t_seen=t
        )
        d.take(alert, NS)
    outs = dict(checked(d.tick(0.2, 6.0, NS)))
    s1 = outs[fx.SURVIVORS_TOPIC]["survivors"][0]
    assert (s1["status"], s1["observer"], s1["t_alert"]) == ("alerted", "obs1", 5.0)
    assert fx.SURVIVORS_TOPIC not in dict(checked(d.tick(0.4, 6.2, NS)))
    find = Detection(uav="uav1", t=9.0, survivor="s1", position=(5.0, 0.5), t_seen=9.0, distance=0)
    d.take(find, NS)
    outs = dict(checked(d.tick(0.6, 9.0, NS)))
    s1 = outs[fx.SURVIVORS_TOPIC]["survivors"][0]
    assert (s1["status"], s1["found_by"], s1["t_found"]) == ("found", "uav1", 9.0)
    assert outs[fx.SURVIVORS_TOPIC]["t"] == 9.0


def test_events_become_log_lines(scenario: Scenario) -> None:
    d = dv.Derived(scenario, Keys("m"))
    (mode,) = checked(d.take(Event(agent="uav1", t=5.1, kind="mode", detail="a->b"), NS + 5))
    assert mode == (
        fx.LOG_TOPIC,
        {
            "timestamp": {"sec": 1_800_000_000, "nsec": 5},
            "level": fx.INFO,
            "message": "t=5.1 mode: a->b",
            "name": "uav1",
            "file": "",
            "line": 0,
        },
    )
    (fault,) = checked(d.take(Event(agent="launcher", t=8.0, kind="fault"), NS))
    assert fault[1]["level"] == fx.WARNING and fault[1]["message"] == "t=8.0 fault"
    plan = Plan(uav="uav1", t=1.0, mode="wbe", start=(0, 0), t_start=1.0, speed=1, waypoints=[])
    assert d.take(plan, NS) == []


def test_a_uav_token_that_goes_is_logged_counted_and_drawn(scenario: Scenario) -> None:
    k = Keys("m")
    d = dv.Derived(scenario, k)
    for u in scenario.uavs:
        d.take(Liveliness(t=1.0, key=k.alive("uav", u.id), alive=True), NS)
    assert d.take(Liveliness(t=1.0, key=k.alive("recorder", "recorder"), alive=True), NS) == []
    d.take(Plan(uav="uav2", t=1.0, mode="wbe", start=(0, 0), t_start=1, speed=1, waypoints=[]), NS)
    d.tick(0.0, 1.0, NS)
    (gone,) = checked(d.take(Liveliness(t=2.0, key=k.alive("uav", "uav2"), alive=False), NS))
    assert gone[1]["level"] == fx.ERROR and gone[1]["name"] == "uav2"
    # The same news twice (a router flap seen from both routers) is one line.
    assert d.take(Liveliness(t=2.0, key=k.alive("uav", "uav2"), alive=False), NS) == []
    outs = dict(checked(d.tick(1.0, 2.0, NS)))
    assert outs[fx.MISSION_TOPIC]["uavs_up"] == 4
    assert {"type": 0, "id": "plan/uav2"} in [
        {"type": x["type"], "id": x["id"]} for x in outs[fx.SCENE_TOPIC]["deletions"]
    ]


def test_current_is_everything_a_late_viewer_needs(
    scenario: Scenario, log: list[tuple[float, Message]]
) -> None:
    d = dv.Derived(scenario, Keys("m"))
    for _, m in log:
        d.take(m, NS)
    d.tick(0.0, log[-1][0], NS)
    got = checked(d.current(log[-1][0], NS))
    assert [t for t, _ in got] == [fx.SCENE_TOPIC, fx.SURVIVORS_TOPIC, fx.MISSION_TOPIC]
    scene = got[0][1]
    assert scene["deletions"][0]["type"] == 1
    kinds = {e["id"].split("/")[0] for e in scene["entities"]}
    assert {"uav", "plan", "partition", "survivor", "alert", "detection"} <= kinds
    status = got[2][1]
    found = {m.survivor for _, m in log if isinstance(m, Detection)}
    assert found
    assert status["found"] == sum(r["status"] == "found" for r in got[1][1]["survivors"])
    assert status["found"] == len(found)
    assert 0.0 < status["coverage"] <= 1.0
    # The derived messages decode as the Structs the schemas came from.
    msgspec.json.decode(d.current(1.0, NS)[1].data, type=fx.SurvivorTable)
    msgspec.json.decode(d.current(1.0, NS)[2].data, type=fx.MissionStatus)
