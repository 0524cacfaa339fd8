"""Typed fault and membership notices, and those older recordings carried in Event words."""

from __future__ import annotations

import math

import pytest

from schemas.messages import Event, FaultEvent, MembershipChange
from swarm.evidence.history import parse_faults
from swarm.evidence.notices import change_text, describe, from_event, legacy
from swarm.wire import codec

LEGACY = [
    "kill uav2 0",
    "died uav1 0",
    "freeze uav3 3",
    "cut uav4 2.5",
    "resume uav3 freeze",
    "resume uav4",
    "split north|south,west 5 uavs=uav1,uav2|uav3",
    "split site1|site2 4",
    "heal split",
]


def launcher(t: float, detail: str, kind: str = "fault") -> Event:
    return Event(agent="launcher", t=t, kind=kind, detail=detail)  # type: ignore[arg-type]


@pytest.mark.parametrize("detail", LEGACY)
def test_an_older_recordings_fault_words_read_as_the_notice_that_says_them(detail: str) -> None:
    notice = from_event(launcher(7.0, detail))
    assert notice is not None and notice.t == 7.0
    assert describe(notice) == detail
    # And the notice is a valid message on the wire.
    assert codec.decode(codec.encode(notice)) == notice


def test_a_split_notice_keeps_its_sides_and_uavs() -> None:
    n = from_event(launcher(8.0, "split north|south,west 5 uavs=uav1,uav2|uav3"))
    assert n == FaultEvent(
        t=8.0,
        action="split",
        duration=5.0,
        sides=[["north"], ["south", "west"]],
        uavs=[["uav1", "uav2"], ["uav3"]],
    )


@pytest.mark.parametrize(
    "event",
    [
        launcher(1.0, "respawn uav1"),
        launcher(1.0, "kill"),
        launcher(1.0, "freeze uav1 soon"),
        launcher(1.0, ""),
        launcher(1.0, "kill uav1 0", kind="mode"),
        Event(agent="uav1", t=1.0, kind="fault", detail="kill uav2 0"),
    ],
)
def test_what_is_no_fault_notice_reads_as_none(event: Event) -> None:
    assert from_event(event) is None


def test_faults_last_from_their_notice_until_what_ends_them() -> None:
    notices = [
        FaultEvent(t=5.0, action="freeze", agent="uav1", duration=3.0),
        FaultEvent(t=6.0, action="cut", agent="uav1", duration=2.0),
        FaultEvent(t=7.0, action="resume", agent="uav1", ends="cut"),
        FaultEvent(t=9.0, action="resume", agent="uav1", ends="freeze"),
        FaultEvent(t=10.0, action="kill", agent="uav2"),
        FaultEvent(t=11.0, action="split", duration=4.0, sides=[["a"], ["b"]], uavs=[["uav1"]]),
        FaultEvent(t=15.0, action="heal"),
        FaultEvent(t=20.0, action="died", agent="uav3"),
    ]
    respawns = [launcher(14.0, "uav2", kind="respawn"), launcher(2.0, "uav3", kind="respawn")]
    got = {(f.kind, f.agent): (f.t0, f.t1) for f in parse_faults(notices, respawns, 10.0)}
    assert got == {
        ("freeze", "uav1"): (5.0, 9.0),
        ("cut", "uav1"): (6.0, 7.0),
        ("kill", "uav2"): (10.0, 14.0),
        ("split", None): (11.0, 15.0),
        # Died by itself: from up to half a wall second (5 sim s here) before it was seen.
        ("kill", "uav3"): (15.0, math.inf),
    }


def test_an_older_resume_that_does_not_say_what_it_ends_ends_either() -> None:
    said = ((5.0, "freeze uav1 3"), (8.0, "resume uav1"))
    notices = [from_event(launcher(t, d)) for t, d in said]
    (f,) = parse_faults([n for n in notices if n is not None], [], 10.0)
    assert (f.kind, f.t0, f.t1) == ("freeze", 5.0, 8.0)


@pytest.mark.parametrize(
    "detail",
    ["lost=uav2 members=uav1,uav3", "back=uav2,uav3 members=uav1,uav2,uav3", "members=uav1"],
)
def test_an_older_membership_event_reads_as_the_change_it_said(detail: str) -> None:
    e = Event(agent="uav1", t=4.0, kind="membership", detail=detail)
    change = legacy(e)
    assert isinstance(change, MembershipChange) and (change.uav, change.t) == ("uav1", 4.0)
    assert change_text(change) == detail
    assert codec.decode(codec.encode(change)) == change


def test_a_change_says_whom_it_lost_and_who_came_back() -> None:
    m = MembershipChange(uav="uav1", t=1.0, lost=["uav2"], back=["uav4"], members=["uav1", "uav4"])
    assert change_text(m) == "lost=uav2 back=uav4 members=uav1,uav4"
    assert legacy(Event(agent="uav1", t=1.0, kind="mode", detail="lost=uav2")) is None
