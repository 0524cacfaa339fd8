"""Messages round-trip through the codec, and the checked-in JSON Schemas are current."""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest

from schemas.messages import MESSAGE_TYPES, Alert, Coverage, Event, Plan, Pose
from swarm.wire import codec

ROOT = Path(__file__).resolve().parents[3]

SAMPLES = [
    Pose(uav="uav1", t=1.5, x=1.0, y=2.0, z=2.0, yaw=0.5, mode="wbe"),
    Plan(
        uav="uav1",
        t=1.0,
        mode="lawnmower",
        start=(0.0, 0.0),
        t_start=1.0,
        speed=1.5,
        waypoints=[(0.5, 0.5), (0.5, 1.5)],
    ),
    Coverage(uav="uav2", t=3.0, runs=[(1, 2, 5)]),
    Alert(
        observer="obs1", t=5.0, survivor="s1", lkp=(5.0, 2.5), heading=-1.57, speed=0.5, t_seen=5.0
    ),
    Event(agent="uav1", t=0.0, kind="mode", detail="lawnmower->wbe"),
]


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip(msg: object) -> None:
    data = codec.encode(msg)  # type: ignore[arg-type]
    assert codec.decode(data) == msg
    assert codec.decode_as(type(msg), data) == msg


def test_garbage_raises_decode_error() -> None:
    for junk in (b"", b"\xff\x00", b'{"type":"pose"}', b'{"type":"nope","uav":"a"}', b"[1,2]"):
        with pytest.raises(codec.DecodeError):
            codec.decode(junk)


def test_type_tag_is_on_the_wire() -> None:
    assert msgspec.json.decode(codec.encode(SAMPLES[0]))["type"] == "pose"


@pytest.mark.parametrize("kind", MESSAGE_TYPES, ids=lambda k: k.__name__)
def test_checked_in_schema_is_current(kind: type) -> None:
    path = ROOT / "schemas" / "json" / f"{kind.__name__}.json"
    assert path.read_text() == codec.schema_json(kind), "run `swarm schemas --out schemas/json`"


def test_schemas_have_no_top_level_ref() -> None:
    for kind in MESSAGE_TYPES:
        assert "$ref" not in codec.schema(kind)
