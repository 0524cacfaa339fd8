"""The topic table: rows round-trip, patterns match their keys, a row is all a kind needs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import msgspec
import pytest
import zenoh

from schemas.messages import MESSAGE_TYPES, Liveliness, Message, SurvivorState
from swarm.mission.scenario import parse
from swarm.wire import codec
from swarm.wire.keys import BY_KIND, TOPICS, Keys, Topic, sender_of, topic_of
from swarm.wire.validate import Rejected, Validator

ROOT = Path(__file__).resolve().parents[3]
SCENARIO = parse((ROOT / "launch" / "paper_3uav.toml").read_bytes(), "paper_3uav")
KEYS = Keys("m")


def key_of(keys: Keys, kind: str, ident: str | None) -> str:
    """A topic's key in a mission of one region."""
    return keys.key(kind, ident, "0_0" if BY_KIND[kind].regional else None)


# One roster id per role, for sender fields and for any other id field of that name.
IDS = {
    "uav": SCENARIO.uavs[0].id,
    "survivor": SCENARIO.survivors[0].id,
    "observer": SCENARIO.observers[0].id,
    "agent": "launcher",
}

# The wire as it was before the table: the table must reproduce it exactly.
WIRE = {
    "pose": "sar/m/uav/u1/pose",
    "heartbeat": "sar/m/uav/u1/heartbeat",
    "plan": "sar/m/uav/u1/plan",
    "partition": "sar/m/uav/u1/partition",
    "coverage": "sar/m/uav/u1/coverage",
    "detection": "sar/m/uav/u1/detection",
    "leave": "sar/m/uav/u1/leave",
    "membership": "sar/m/uav/u1/membership",
    "truth": "sar/m/survivor/u1/truth/0_0",
    "alert": "sar/m/observer/u1/alert/0_0",
    "event": "sar/m/event/u1",
    "dropped": "sar/m/dropped/u1",
    "state": "sar/m/state/u1",
    "start": "sar/m/control/start",
    "fault": "sar/m/control/fault",
}


def sample(row: Topic, sender: str) -> Message:
    """A valid, in-area message for a row, built from its Struct's fields alone."""
    info = msgspec.inspect.type_info(row.message)
    assert isinstance(info, msgspec.inspect.StructType)
    values = {
        f.name: sender if f.name == row.sender else _value(f.name, f.type)
        for f in info.fields
        if f.required
    }
    return msgspec.convert(values, row.message)


def _value(name: str, info: Any) -> Any:
    t = msgspec.inspect
    if isinstance(info, t.Metadata):
        return _value(name, info.type)
    if isinstance(info, t.StrType):
        return IDS.get(name, "x")
    if isinstance(info, (t.FloatType, t.IntType)):
        return 1
    if isinstance(info, t.BoolType):
        return True
    if isinstance(info, t.LiteralType):
        return info.values[0]
    if isinstance(info, t.TupleType):
        return [_value(name, x) for x in info.item_types]
    if isinstance(info, (t.ListType, t.DictType)):
        return {} if isinstance(info, t.DictType) else []
    if isinstance(info, t.UnionType):
        return _value(name, info.types[0])
    raise TypeError(f"no sample value for {name}: {info}")


def sender_id(row: Topic) -> str | None:
    return None if row.role is None else IDS[row.role]


@pytest.mark.parametrize("row", TOPICS, ids=lambda r: r.kind)
def test_every_row_round_trips(row: Topic) -> None:
    msg = sample(row, sender_id(row) or "")
    key = KEYS.for_message(msg)
    assert key == key_of(KEYS, row.kind, sender_of(msg))
    assert KEYS.lookup(key) == (row, sender_id(row))
    assert topic_of(msg) is row
    assert sender_of(msg) == sender_id(row)


@pytest.mark.parametrize("row", TOPICS, ids=lambda r: r.kind)
def test_the_validator_takes_every_row_without_naming_it(row: Topic) -> None:
    v = Validator(SCENARIO, KEYS)
    msg = sample(row, sender_id(row) or "")
    assert v.check(KEYS.for_message(msg), codec.encode(msg), 1.0) == msg
    if row.role is not None:
        stranger = msgspec.structs.replace(msg, **{row.sender or "": "nobody"})
        with pytest.raises(Rejected, match="unknown_sender"):
            v.check(KEYS.for_message(stranger), codec.encode(stranger), 1.0)


def test_the_wire_is_unchanged() -> None:
    assert {t.kind: key_of(KEYS, t.kind, None if t.role is None else "u1") for t in TOPICS} == WIRE
    assert [KEYS.pose("u1"), KEYS.heartbeat("u1"), KEYS.plan("u1"), KEYS.partition("u1")] == [
        WIRE[k] for k in ("pose", "heartbeat", "plan", "partition")
    ]
    assert [KEYS.coverage("u1"), KEYS.detection("u1"), KEYS.truth("u1"), KEYS.alert("u1")] == [
        WIRE[k] for k in ("coverage", "detection", "truth", "alert")
    ]
    assert [KEYS.event("u1"), KEYS.dropped("u1"), KEYS.state("u1"), KEYS.start, KEYS.fault] == [
        WIRE[k] for k in ("event", "dropped", "state", "start", "fault")
    ]
    assert KEYS.uav("u1", "zz") == "sar/m/uav/u1/zz"
    assert (KEYS.prefix, KEYS.all, KEYS.all_alive) == ("sar/m", "sar/m/**", "sar/m/@alive/**")
    assert KEYS.alive("uav", "u1") == "sar/m/@alive/uav/u1"
    assert KEYS.alive_all("uav") == "sar/m/@alive/uav/*"
    assert KEYS.alive_all() == "sar/m/@alive/*/*"
    assert KEYS.pattern("alert") == "sar/m/observer/*/alert/*"
    assert KEYS.patterns("event", "dropped") == ["sar/m/event/*", "sar/m/dropped/*"]


def test_parse_keeps_its_shape() -> None:
    assert KEYS.parse("sar/m/uav/u1/pose") == ("uav", "u1", "pose")
    assert KEYS.parse("sar/m/survivor/s1/truth/0_0") == ("survivor", "s1", "truth")
    assert KEYS.parse("sar/m/survivor/s1/truth") == ("survivor", "s1", "truth")  # legacy
    assert KEYS.parse("sar/m/observer/o1/alert") == ("observer", "o1", "alert")
    assert KEYS.parse("sar/m/event/launcher") == ("event", "launcher", "event")
    assert KEYS.parse("sar/m/dropped/u1") == ("dropped", "u1", "dropped")
    assert KEYS.parse("sar/m/state/u1") == ("state", "u1", "state")
    assert KEYS.parse("sar/m/@alive/uav/u1") == ("uav", "u1", "alive")
    assert KEYS.parse(KEYS.start) is None
    assert KEYS.is_alive("sar/m/@alive/uav/u1") and not KEYS.is_alive(KEYS.pose("u1"))


@pytest.mark.parametrize("row", TOPICS, ids=lambda r: r.kind)
def test_patterns_match_their_keys_and_no_others(row: Topic) -> None:
    pattern = zenoh.KeyExpr(KEYS.pattern(row.kind))
    for other in TOPICS:
        for ident in ("u1", "uav-2_x"):
            key = key_of(KEYS, other.kind, None if other.role is None else ident)
            assert pattern.intersects(zenoh.KeyExpr(key)) == (other is row), (row.kind, key)
    assert zenoh.KeyExpr(KEYS.all).intersects(zenoh.KeyExpr(key_of(KEYS, row.kind, "u1")))
    assert not zenoh.KeyExpr(KEYS.all_alive).intersects(zenoh.KeyExpr(key_of(KEYS, row.kind, "u1")))
    assert not pattern.intersects(zenoh.KeyExpr(key_of(Keys("m2"), row.kind, "u1")))


@pytest.mark.parametrize(
    "key",
    [
        "sar/other/uav/u1/pose",
        "sar/m2/uav/u1/pose",
        "sar/mm/event/u1",
        "sar/m",
        "sar/m/",
        "m/uav/u1/pose",
        "sar/m/uav/u1/nonsense",
        "sar/m/uav/u1/pose/extra",
        "sar/m/uav/u1",
        "sar/m/event/a/b",
        "sar/m/control/stop",
        "sar/m/@alive/uav/u1",
        "garbage",
        "",
    ],
)
def test_foreign_and_unknown_keys_are_rejected(key: str) -> None:
    assert KEYS.lookup(key) is None
    with pytest.raises(Rejected, match="key"):
        Validator(SCENARIO, KEYS).expected(key)


def test_every_message_type_but_liveliness_has_one_row() -> None:
    assert {t.message for t in TOPICS} == set(MESSAGE_TYPES) - {Liveliness}
    assert len(BY_KIND) == len(TOPICS)
    with pytest.raises(TypeError):
        KEYS.for_message(Liveliness(t=0.0, key="k", alive=True))
    with pytest.raises(ValueError, match="sender id"):
        KEYS.key("pose")


def test_an_ambiguous_row_is_refused_at_import() -> None:
    from schemas.messages import Pose
    from swarm.wire.keys import _checked

    good = Topic("pose2", "uav/*/pose2", Pose, "uav", "uav")
    with pytest.raises(ValueError, match="share a message type"):
        _checked((*TOPICS, good))
    for bad in (
        Topic("x", "uav/*/*/x", Liveliness, "key", "uav"),
        Topic("x", "uav/**/x", Liveliness, "key", "uav"),
        Topic("x", "uav/*/x", Liveliness, None, None),
        Topic("x", "uav/*/x", Liveliness, "nope", "uav"),
        Topic("x", "x", Liveliness, "key", "uav"),
    ):
        with pytest.raises(ValueError, match="topic x"):
            _checked((*TOPICS, bad))
    assert _checked((*TOPICS, Topic("x", "thing/*", Liveliness, "key", "agent")))[-1].kind == "x"


def test_keys_a_sender_publishes_on() -> None:
    assert KEYS.sent_by("observer", "o1") == [
        "sar/m/observer/o1/alert/*",
        "sar/m/event/o1",
        "sar/m/dropped/o1",
    ]
    assert KEYS.sent_by("agent", "recorder") == ["sar/m/event/recorder", "sar/m/dropped/recorder"]
    found = [KEYS.lookup(k) for k in KEYS.sent_by("uav", "u1")]
    assert [(f[0].kind, f[1]) for f in found if f] == [
        (t.kind, "u1") for t in TOPICS if t.role in ("uav", "agent")
    ]
    assert len(found) == 11


def test_truth_travels_in_the_region_of_its_position() -> None:
    keys = Keys.for_area("m", 600.0, 600.0)
    assert keys.region_m == 100.0 and Keys.for_area("m", 20.0, 20.0).region_m == 100.0
    msg = SurvivorState(survivor="s1", t=1.0, position=(250.0, 99.9), velocity=(0.0, 1.0))
    key = keys.for_message(msg)
    assert key == "sar/m/survivor/s1/truth/2_0"
    assert keys.lookup(key) == (BY_KIND["truth"], "s1") and keys.region_in(key) == "2_0"
    assert keys.region_in(keys.pose("u1")) is None
    assert keys.regions((150.0, 50.0, 310.0, 120.0)) == ["1_0", "2_0", "3_0", "1_1", "2_1", "3_1"]
    assert keys.regions_box((150.0, 50.0, 310.0, 120.0)) == (100.0, 0.0, 400.0, 200.0)
    assert keys.region_box("2_0") == (200.0, 0.0, 300.0, 100.0) and keys.region_box("x") is None
    sub = zenoh.KeyExpr(keys.truth_in("2_0"))
    assert sub.intersects(zenoh.KeyExpr(key))
    assert not sub.intersects(zenoh.KeyExpr(keys.truth("s1", "2_1")))
    assert zenoh.KeyExpr(keys.truth_of("s1")).intersects(zenoh.KeyExpr(key))
    assert not zenoh.KeyExpr(keys.truth_of("s2")).intersects(zenoh.KeyExpr(key))
    assert zenoh.KeyExpr(keys.pattern("truth")).intersects(zenoh.KeyExpr(key))


def test_a_truth_on_another_regions_key_is_refused() -> None:
    sc = parse(
        b'[environment]\nwidth = 600.0\nheight = 600.0\n[[uavs]]\nid = "u1"\nhome = [1.0, 1.0]\n'
        b'speed = 1.0\naltitude = 5.0\n[[survivors]]\nid = "s1"\nstart = [5.0, 5.0]\n'
        b"bearing_deg = 0.0\nspeed = 1.0\n",
        "m",
    )
    keys = Keys.for_area("m", 600.0, 600.0)
    v = Validator(sc, keys)
    msg = SurvivorState(survivor="s1", t=1.0, position=(250.0, 50.0), velocity=(0.0, 1.0))
    assert v.check(keys.for_message(msg), codec.encode(msg), 1.0) == msg
    with pytest.raises(Rejected, match="out_of_area"):
        v.check(keys.truth("s1", "0_0"), codec.encode(msg), 1.0)
    with pytest.raises(Rejected, match="key"):
        v.check(keys.truth("s1", "a_b"), codec.encode(msg), 1.0)
