"""The receivers' gate: real traffic passes, each kind of junk is dropped for its reason."""

from __future__ import annotations

import contextlib
import math
import os
from pathlib import Path
from typing import Any

import msgspec
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agents.runtime.common import Inbox
from schemas.messages import (
    MESSAGE_TYPES,
    Alert,
    Coverage,
    Detection,
    Dropped,
    Event,
    Heartbeat,
    MembershipChange,
    Message,
    MissionState,
    Plan,
    Pose,
    Start,
    SurvivorState,
)
from swarm import uav as sm
from swarm.mission.scenario import parse
from swarm.sim.mission import run
from swarm.wire import codec
from swarm.wire.keys import TOPICS, Keys
from swarm.wire.validate import REASONS, Limits, Rejected, Validator, sender_of

ROOT = Path(__file__).resolve().parents[3]
SCENARIO = parse((ROOT / "launch" / "paper_3uav.toml").read_bytes(), "paper_3uav")
KEYS = Keys(SCENARIO.mission or "paper_3uav")
SEED = int(os.environ.get("SWARM_TEST_SEED", "20261213"))


def validator(**limits: Any) -> Validator:
    return Validator(SCENARIO, KEYS, Limits(**limits))


def reason(v: Validator, key: str, payload: bytes, t_now: float | None = 10.0) -> str:
    with pytest.raises(Rejected) as info:
        v.check(key, payload, t_now)
    assert info.value.reason in REASONS
    return info.value.reason


def enc(msg: Message) -> bytes:
    return codec.encode(msg)


def pose(uav: str = "uav1", t: float = 10.0, x: float = 5.0, y: float = 5.0) -> Pose:
    return Pose(uav=uav, t=t, x=x, y=y, z=2.0, yaw=0.0, mode="lawnmower")


def beat(uav: str = "uav1", t: float = 10.0) -> Heartbeat:
    return Heartbeat(
        uav=uav, t=t, mode="lawnmower", battery=1.0, home=(0.0, 0.0), partition_version="v"
    )


@pytest.fixture(scope="module")
def mission_log() -> list[tuple[float, Message]]:
    result = run(SCENARIO, keep_log=True)
    assert result.log
    return result.log


def test_every_message_of_a_real_mission_passes(mission_log: list[tuple[float, Message]]) -> None:
    v = validator(**_limits_of_scenario())
    kinds = set()
    for t, msg in mission_log:
        assert v.check(KEYS.for_message(msg), enc(msg), t) == msg
        kinds.add(type(msg).__name__)
    assert {"Plan", "Partition", "Coverage", "Detection", "SurvivorState", "Alert"} <= kinds


def test_mission_state_replies_pass(mission_log: list[tuple[float, Message]]) -> None:
    cfg = sm.UavConfig.from_scenario(SCENARIO, "uav1")
    state, _ = sm.init(cfg, 0.0)
    t = 0.0
    for t, msg in mission_log[:400]:
        state, _ = sm.step(state, sm.Inputs(messages=[msg]), t)
    reply = sm.mission_state(state, t)
    assert reply.alerts or reply.survivors
    assert validator().check(KEYS.state("uav1"), enc(reply), t) == reply


def _limits_of_scenario() -> dict[str, float]:
    lim = Limits.for_scenario(SCENARIO, 1.0)
    return {"future_s": lim.future_s, "stale_s": lim.stale_s, "margin_m": lim.margin_m}


def test_size_checked_before_decoding() -> None:
    v = validator(max_bytes=100)
    assert reason(v, KEYS.pose("uav1"), b"x" * 101) == "size"
    assert v.check(KEYS.pose("uav1"), enc(pose()), 10.0) == pose()


def test_a_plan_of_a_waypoint_per_cell_of_a_large_area_passes() -> None:
    """A lawnmower over 5,000 cells (about 75 kB) is a plan, not a flood."""
    v = validator()
    wps = [(1.0 + k % 17 + 0.123456789, 1.0 + k % 13 + 0.987654321) for k in range(5000)]
    plan = Plan(
        uav="uav1", t=1.0, mode="lawnmower", start=(1.0, 1.0), t_start=1.0, speed=5.0, waypoints=wps
    )
    payload = enc(plan)
    assert len(payload) > Limits().max_bytes
    assert v.check(KEYS.plan("uav1"), payload, 1.0) == plan
    assert reason(v, KEYS.pose("uav1"), b"x" * (Limits().max_bytes + 1)) == "size"


def test_garbage_and_wrong_type() -> None:
    v = validator()
    assert reason(v, KEYS.pose("uav1"), b"\xff\x00garbage") == "decode"
    assert reason(v, KEYS.pose("uav1"), b'{"type":"pose","uav":"uav1"}') == "decode"
    assert reason(v, KEYS.pose("uav1"), enc(beat())) == "wrong_type"
    assert reason(v, KEYS.start, enc(beat())) == "wrong_type"


def test_keys_outside_the_mission_or_unknown_topics() -> None:
    v = validator()
    assert reason(v, "sar/other/uav/uav1/pose", enc(pose())) == "key"
    assert reason(v, KEYS.uav("uav1", "nonsense"), enc(pose())) == "key"


def test_senders_must_be_in_the_roster_and_match_the_key() -> None:
    v = validator()
    assert reason(v, KEYS.pose("uav9"), enc(pose("uav9"))) == "unknown_sender"
    assert reason(v, KEYS.pose("uav1"), enc(pose("uav2"))) == "spoofed"
    alert = Alert(
        observer="obs1", t=10.0, survivor="s1", lkp=(1.0, 1.0), heading=0.0, speed=0.3, t_seen=9.0
    )
    # A survivor's key cannot carry an observer's alert, nor a UAV's key a survivor's truth.
    assert reason(v, KEYS.alert("s1"), enc(alert)) == "unknown_sender"
    assert v.check(KEYS.alert("obs1"), enc(alert), 10.0) == alert
    ghost = msgspec.structs.replace(alert, survivor="s99")
    assert reason(v, KEYS.alert("obs1"), enc(ghost)) == "unknown_sender"
    # A membership change names only UAVs of the roster.
    change = MembershipChange(uav="uav1", t=10.0, lost=["uav2"], members=["uav1"])
    assert v.check(KEYS.for_message(change), enc(change), 10.0) == change
    stranger = msgspec.structs.replace(change, lost=["uav9"])
    assert reason(v, KEYS.for_message(stranger), enc(stranger)) == "unknown_sender"
    # Events may also come from the launcher and the recorder.
    ev = Event(agent="launcher", t=1.0, kind="fault", detail="kill uav1")
    assert v.check(KEYS.event("launcher"), enc(ev), 1.0) == ev
    drops = Dropped(agent="recorder", t=1.0, counts={"decode": 3, "spoofed": 1})
    assert v.check(KEYS.dropped("recorder"), enc(drops), 1.0) == drops
    with pytest.raises(Rejected) as exc:
        v.check(KEYS.event("recorder"), enc(drops), 1.0)
    assert exc.value.reason == "wrong_type"


def test_positions_outside_the_area() -> None:
    v = validator(margin_m=1.0)
    w = SCENARIO.environment.width
    assert v.check(KEYS.pose("uav1"), enc(pose(x=w + 0.5)), 10.0).x == w + 0.5
    assert reason(v, KEYS.pose("uav1"), enc(pose(x=w + 1.5))) == "out_of_area"
    assert reason(v, KEYS.pose("uav1"), enc(pose(y=-1e6))) == "out_of_area"
    plan = Plan(
        uav="uav1",
        t=10.0,
        mode="wbe",
        start=(1.0, 1.0),
        t_start=10.0,
        speed=1.0,
        waypoints=[(2.0, 2.0), (1e9, 2.0)],
    )
    assert reason(v, KEYS.plan("uav1"), enc(plan)) == "out_of_area"
    cov = Coverage(uav="uav1", t=10.0, runs=[(0, 0, 3), (10_000, 0, 0)])
    assert reason(v, KEYS.coverage("uav1"), enc(cov)) == "out_of_area"
    backwards = Coverage(uav="uav1", t=10.0, runs=[(0, 5, 3)])
    assert reason(v, KEYS.coverage("uav1"), enc(backwards)) == "out_of_area"


def test_non_finite_numbers() -> None:
    # JSON cannot carry them (msgspec refuses 1e999 and NaN): they fail to decode...
    v = validator()
    text = enc(pose()).replace(b'"x":5.0', b'"x":1e999')
    assert reason(v, KEYS.pose("uav1"), text) == "decode"
    assert reason(v, KEYS.pose("uav1"), text.replace(b"1e999", b"NaN")) == "decode"
    # ...and a message built with one (msgspec writes null) does not decode either.
    assert reason(v, KEYS.pose("uav1"), enc(pose(x=math.inf))) == "decode"


def test_time_window() -> None:
    v = validator(future_s=5.0, stale_s=30.0)
    assert reason(v, KEYS.pose("uav1"), enc(pose(t=16.0)), 10.0) == "future"
    assert reason(v, KEYS.pose("uav2"), enc(pose("uav2", t=100.0)), 169.0) == "stale"
    assert v.check(KEYS.pose("uav3"), enc(pose("uav3", t=100.0)), 129.0).t == 100.0
    # Before the receiver knows the epoch it cannot judge time: only Start gets in.
    assert reason(v, KEYS.pose("uav1"), enc(pose(t=0.0)), None) == "early"
    assert v.check(KEYS.start, enc(Start(t=0.0, epoch=1.7e9, time_scale=1.0)), None).epoch == 1.7e9
    start = Start(t=0.0, epoch=1.7e9, time_scale=10.0)
    assert v.check(KEYS.start, enc(start), 500.0) == start


def test_replayed_heartbeats_and_poses() -> None:
    v = validator()
    assert v.check(KEYS.heartbeat("uav1"), enc(beat(t=12.0)), 12.0).t == 12.0
    assert reason(v, KEYS.heartbeat("uav1"), enc(beat(t=11.0)), 12.5) == "replay"
    assert v.check(KEYS.heartbeat("uav1"), enc(beat(t=12.0)), 12.5).t == 12.0
    assert v.check(KEYS.heartbeat("uav2"), enc(beat("uav2", t=11.0)), 12.5).t == 11.0


def test_mission_state_contents_checked() -> None:
    v = validator()
    far = Detection(uav="uav2", t=5.0, survivor="s1", position=(1e5, 0.0), t_seen=5.0, distance=0)
    empty = MissionState(uav="uav1", t=9.0)
    assert v.check(KEYS.state("uav1"), enc(empty), 10.0) == empty
    bad = MissionState(uav="uav1", t=9.0, detections=[far])
    assert reason(v, KEYS.state("uav1"), enc(bad)) == "out_of_area"
    assert reason(v, KEYS.state("uav1"), enc(MissionState(uav="uav2", t=9.0))) == "spoofed"
    ghost = SurvivorState(survivor="s42", t=1.0, position=(1.0, 1.0), velocity=(0.0, 0.0))
    assert reason(v, KEYS.state("uav1"), enc(MissionState(uav="uav1", t=9, survivors=[ghost]))) == (
        "unknown_sender"
    )


# -- hostile input, property-based --------------------------------------------------

ROSTER = [u.id for u in SCENARIO.uavs] + [v.id for v in SCENARIO.survivors] + ["obs1", "x", ""]
ALL_KEYS = [
    KEYS.start,
    KEYS.uav("uav2", "zz"),
    *(
        KEYS.uav(u, topic)
        for u in ("uav1", "uav3", "uav9")
        for topic in ("pose", "heartbeat", "plan", "partition", "coverage", "detection")
    ),
    KEYS.truth("s1"),
    KEYS.truth("uav1"),
    KEYS.alert("obs1"),
    KEYS.alert("o7"),
    KEYS.event("uav2"),
    KEYS.event("launcher"),
    KEYS.dropped("uav1"),
    KEYS.state("uav1"),
    KEYS.state("q"),
    "sar/other/uav/uav1/pose",
    "garbage",
]
hostile_floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e308, -1e308, 5.0, 1e-320, 2 * math.pi + 1e-9]),
)


def hostile(info: Any) -> st.SearchStrategy[Any]:
    """Values of a msgspec type ignoring its constraints: ids, ranges and sizes all violated."""
    t = msgspec.inspect
    if isinstance(info, t.Metadata):
        return hostile(info.type)
    if isinstance(info, t.FloatType):
        return hostile_floats
    if isinstance(info, t.IntType):
        return st.integers(min_value=-(2**63), max_value=2**63 - 1)
    if isinstance(info, t.StrType):
        return st.one_of(st.sampled_from(ROSTER), st.text(max_size=40))
    if isinstance(info, t.BoolType):
        return st.booleans()
    if isinstance(info, t.LiteralType):
        return st.one_of(st.sampled_from(info.values), st.text(max_size=8))
    if isinstance(info, t.NoneType):
        return st.none()
    if isinstance(info, t.UnionType):
        return st.one_of(*(hostile(x) for x in info.types))
    if isinstance(info, t.TupleType):
        return st.tuples(*(hostile(x) for x in info.item_types))
    if isinstance(info, t.DictType):
        return st.dictionaries(hostile(info.key_type), hostile(info.value_type), max_size=4)
    if isinstance(info, t.ListType):
        return st.lists(hostile(info.item_type), max_size=6)
    if isinstance(info, t.StructType):
        return st.builds(
            info.cls, **{f.name: hostile(f.type) for f in info.fields if f.name != "type"}
        )
    raise TypeError(f"no hostile strategy for {info}")


def any_message() -> st.SearchStrategy[Any]:
    return st.one_of(*(hostile(msgspec.inspect.type_info(k)) for k in MESSAGE_TYPES))


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.binary(max_size=512), key=st.sampled_from(ALL_KEYS))
def test_arbitrary_bytes_never_escape(data: bytes, key: str) -> None:
    with contextlib.suppress(codec.DecodeError):
        codec.decode(data)
    for kind in MESSAGE_TYPES:
        with contextlib.suppress(codec.DecodeError):
            codec.decode_as(kind, data)
    with contextlib.suppress(Rejected):
        validator().check(key, data, 10.0)


@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    msg=any_message(),
    key=st.sampled_from(ALL_KEYS),
    own_key=st.booleans(),
    t_now=st.one_of(st.none(), st.floats(0, 1e4)),
)
def test_hostile_messages_are_dropped_or_sane(
    msg: Any, key: str, own_key: bool, t_now: float | None
) -> None:
    try:
        payload = codec.encode(msg)
    except (TypeError, ValueError, OverflowError):
        return  # not even encodable, so it cannot be sent
    if own_key:
        with contextlib.suppress(TypeError):
            key = KEYS.for_message(msg)
    v = validator()
    try:
        got = v.check(key, payload, t_now)
    except Rejected:
        return
    # Whatever gets through is a message of this mission that a state machine can take.
    parsed = KEYS.parse(key)
    unsigned = {KEYS.key(t.kind) for t in TOPICS if t.sender is None}  # the launcher's
    assert (parsed is None and key in unsigned) or (parsed and parsed[1] == sender_of(got))
    assert _all_finite(got)
    cfg = sm.UavConfig.from_scenario(SCENARIO, "uav1")
    state, _ = sm.init(cfg, 0.0)
    sm.step(state, sm.Inputs(messages=[got]), t_now or 0.0)


def _all_finite(value: object) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, msgspec.Struct):
        return all(_all_finite(getattr(value, f)) for f in value.__struct_fields__)
    if isinstance(value, (list, tuple)):
        return all(_all_finite(x) for x in value)
    return True


@settings(max_examples=200, deadline=None)
@given(data=st.binary(max_size=300), key=st.sampled_from(ALL_KEYS), msg=any_message())
def test_inbox_counts_and_never_raises(data: bytes, key: str, msg: Any) -> None:
    inbox = Inbox(validator(), lambda: 10.0)
    inbox.push(key, data)
    with contextlib.suppress(TypeError, ValueError, OverflowError):
        inbox.push(key, codec.encode(msg))
    assert len(inbox.items) + inbox.error_total() >= 1
    assert set(inbox.counts()) <= set(REASONS) | {"internal"}
    assert "internal" not in inbox.counts(), inbox.counts()
