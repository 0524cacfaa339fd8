"""`swarm.evidence.verify`: each promise's check catches a bad history and names it; real runs pass.

Every bad history is the clean recording of a real 5-UAV mission (the in-process sim,
`tests.unit.sim_recording`) with a few messages replaced, added or removed, re-encoded
on the key their sender would use.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec
import pytest

from mcapio.recording import RecordingWriter
from schemas.messages import (
    Alert,
    Coverage,
    Detection,
    Event,
    EventKind,
    FaultEvent,
    Heartbeat,
    Leave,
    Message,
    Partition,
    Plan,
    Pose,
    SurvivorState,
)
from schemas.scenario import Fault as SimFault
from schemas.scenario import Scenario
from swarm.evidence.history import Seen, history_of, track_of
from swarm.evidence.notices import describe
from swarm.evidence.verify import (
    PROMISES,
    Bounds,
    BoundsError,
    Verdict,
    Violation,
    check,
    check_log,
)
from swarm.mission.scenario import parse
from swarm.planners.partition import sort_ids, version_of
from swarm.sim.mission import run
from swarm.sim.result import SimResult
from swarm.tools.verify import history
from swarm.wire import codec
from swarm.wire.keys import Keys
from swarm_cli.main import main
from tests.unit.sim_recording import EPOCH_NS, PAPER_5UAV, SimRecording, make

TIME_SCALE = 10.0
"""The paper mission's time scale (the recording holds no Start message)."""


@dataclass(frozen=True)
class Mission:
    """A recorded mission as the checker takes it, with each record decoded once."""

    sim: SimRecording
    seen: list[Seen]
    msgs: list[Message]
    scenario: Scenario
    bounds: Bounds
    keys: Keys

    def check(self, seen: Sequence[Seen] | None = None) -> Verdict:
        return check(self.seen if seen is None else seen, self.scenario, self.bounds, self.keys)

    def edit(self, fn: Callable[[Message], Message | None]) -> list[Seen]:
        """The history with each message replaced by `fn(msg)` (None drops it), re-encoded
        on its sender's key when changed."""
        out: list[Seen] = []
        for s, msg in zip(self.seen, self.msgs, strict=True):
            new = fn(msg)
            if new is None:
                continue
            if new is msg:
                out.append(s)
            else:
                out.append(Seen(self.keys.for_message(new), codec.encode(new), s.log_ns))
        return out

    def added(self, seen: Sequence[Seen], *msgs: Message) -> list[Seen]:
        """`seen` with `msgs` received at their sim t (after anything received then)."""
        extra = [Seen(self.keys.for_message(m), codec.encode(m), _ns(_t(m))) for m in msgs]
        return sorted([*seen, *extra], key=lambda s: s.log_ns)

    def of(self, kind: type[Any], pred: Callable[[Any], bool] = lambda _: True) -> list[Any]:
        return [m for m in self.msgs if isinstance(m, kind) and pred(m)]

    def plan_at(self, uav: str, t: float) -> Plan:
        return [p for p in self.of(Plan, lambda p: p.uav == uav) if p.t <= t][-1]

    def truth_at(self, sid: str, t: float) -> SurvivorState:
        return [s for s in self.of(SurvivorState, lambda s: s.survivor == sid) if s.t <= t][-1]


def _t(msg: Message) -> float:
    t: float = getattr(msg, "t", 0.0)
    return t


def _ns(t: float) -> int:
    return EPOCH_NS + int(round(t * 1e9))


def mission_of(sim: SimRecording, drop: Callable[[Message], bool] = lambda _: False) -> Mission:
    seen: list[Seen] = []
    msgs: list[Message] = []
    for s in history(sim.rec):
        m = codec.decode(s.data)
        if not drop(m):
            seen.append(s)
            msgs.append(m)
    sc = sim.rec.scenario()
    assert sc is not None
    keys = Keys(sim.rec.metadata["scenario"]["mission"])
    return Mission(sim, seen, msgs, sc, Bounds.for_scenario(sc, TIME_SCALE), keys)


@pytest.fixture(scope="module")
def clean() -> Mission:
    """The paper mission, run to its end (every UAV done at t ~ 37 s)."""
    return mission_of(make())


KILL_T = 20.0


@pytest.fixture(scope="module")
def killed() -> Mission:
    """The paper mission with uav2 killed at t=20 (the sim announces it as a launcher
    fault)."""
    return mission_of(make(kills={"uav2": KILL_T}))


def of_promise(v: Verdict, promise: str) -> list[Violation]:
    return [x for x in v.violations if x.promise == promise]


def one(v: Verdict, promise: str) -> Violation:
    """The one violation of `promise` (and fail showing all of them if not exactly one)."""
    found = of_promise(v, promise)
    assert len(found) == 1, [x.line() for x in v.violations]
    return found[0]


def launcher(t: float, detail: str, kind: EventKind = "fault") -> Event:
    """A fault Event worded as `agents.launch.faults.Injector` words it."""
    return Event(agent="launcher", t=t, kind=kind, detail=detail)


def continued(plan: Plan, t: float, **changes: Any) -> Plan:
    """`plan` re-sent at t from where it has the UAV then, on the same path (a new mode or
    target changes what the UAV does, not where it flies)."""
    tr = track_of(plan)
    rest = [(float(x), float(y)) for tt, (x, y) in zip(tr.times, tr.points, strict=True) if tt > t]
    x, y = tr.at(t)
    return msgspec.structs.replace(
        plan, t=t, t_start=t, start=(float(x), float(y)), waypoints=rest, **changes
    )


# --- real runs pass ---------------------------------------------------------------------


def test_clean_recording_passes(clean: Mission) -> None:
    v = clean.check()
    assert v.ok, [x.line() for x in v.violations]
    assert set(v.checked) == set(PROMISES)
    for name in ("motion", "detection", "coverage", "alert", "convergence", "nothing_lost"):
        assert v.checked[name] > 0, name
    assert v.checked["records"] == len(clean.seen)
    assert v.faults == [] and v.misses == {}


def test_sim_bus_log_as_history_passes(clean: Mission) -> None:
    log = sorted(clean.sim.log + [(p.t, p) for p in clean.sim.poses], key=lambda e: e[0])
    v = check(history_of(log, clean.keys, EPOCH_NS), clean.scenario, clean.bounds, clean.keys)
    assert v.ok, [x.line() for x in v.violations]


def test_kill_run_passes(killed: Mission) -> None:
    v = killed.check()
    assert v.faults == [f"kill uav2 0 @ t={KILL_T:.2f}"]
    assert v.checked["loss"] == 4  # uav1, 3, 4 and 5 each lost uav2
    assert v.ok, [x.line() for x in v.violations]


def test_kill_just_before_a_find_passes() -> None:
    """uav2 killed at t=22, 1.6 s before it would have found s2: the dead UAV is not to
    blame for missing s2 (the stop_s grace after a kill is no flight to judge it by)."""
    t_kill = 22.0
    m = mission_of(make(kills={"uav2": t_kill}))
    v = m.check()
    assert v.faults == [f"kill uav2 0 @ t={t_kill:.2f}"]
    assert v.ok, [x.line() for x in v.violations]


# --- motion -----------------------------------------------------------------------------


def test_teleporting_pose(clean: Mission) -> None:
    w, h = clean.scenario.environment.width, clean.scenario.environment.height
    bad = clean.edit(
        lambda m: (
            msgspec.structs.replace(m, x=w - m.x, y=h - m.y)
            if isinstance(m, Pose) and m.uav == "uav1" and m.t == 10.0
            else m
        )
    )
    v = clean.check(bad)
    motion = of_promise(v, "motion")
    assert {x.agent for x in motion} == {"uav1"}
    # Into the far corner, then back: both steps are too long.
    assert [x.t for x in motion] == [10.0, 10.5]
    assert "m/s > speed 1.5 m/s" in motion[0].detail
    assert motion[0].evidence[1]["t"] == 10.0


SURVIVOR_T = 6.0  # s4 walks east from (15, 5) at 0.5 m/s until the edge at t=10


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"position": (17.5, 10.0)}, "moved 5.00 m in 1.000 s"),
        ({"velocity": (2.0, 0.0)}, "velocity 2.000 m/s > speed 0.5"),
        ({"position": (25.0, 5.0)}, "outside the area at (25.00, 5.00)"),
    ],
    ids=["jump", "too_fast", "outside"],
)
def test_survivor_truth_impossible(clean: Mission, change: dict[str, Any], words: str) -> None:
    bad = clean.edit(
        lambda m: (
            msgspec.structs.replace(m, **change)
            if isinstance(m, SurvivorState) and m.survivor == "s4" and m.t == SURVIVOR_T
            else m
        )
    )
    motion = of_promise(clean.check(bad), "motion")
    assert motion and {x.agent for x in motion} == {"s4"}
    hit = [x for x in motion if words in x.detail]
    assert hit, [x.line() for x in motion]
    assert hit[0].t == SURVIVOR_T


# --- detection --------------------------------------------------------------------------


def test_detection_away_from_survivor_and_uav(clean: Mission) -> None:
    (d,) = clean.of(Detection, lambda d: d.survivor == "s3")
    assert d.uav == "uav3"
    x, y = d.position
    bad = clean.edit(lambda m: msgspec.structs.replace(m, position=(x - 5.0, y)) if m == d else m)
    v = clean.check(bad)
    x_ = one(v, "detection")
    assert (x_.agent, x_.t) == ("uav3", d.t_seen)
    assert "5.00 m from where it was" in x_.detail
    assert x_.evidence[0]["survivor"] == "s3"


def test_detection_by_a_uav_far_away(clean: Mission) -> None:
    """The survivor's true position, claimed by uav1 whose plan has it at the far side."""
    (d,) = clean.of(Detection, lambda d: d.survivor == "s3")
    far = track_of(clean.plan_at("uav1", d.t_seen)).at(d.t_seen)
    assert math.dist(far, d.position) > 10.0
    bad = clean.edit(lambda m: msgspec.structs.replace(m, uav="uav1") if m == d else m)
    on_key = [codec.decode(s.data) for s in bad if s.key == clean.keys.detection("uav1")]
    assert [x.survivor for x in on_key if isinstance(x, Detection)] == ["s3", "s1"]
    v = clean.check(bad)
    x_ = one(v, "detection")
    assert (x_.agent, x_.t) == ("uav1", d.t_seen)
    assert "m from the UAV" in x_.detail and "footprint radius" in x_.detail
    assert [e["type"] for e in x_.evidence] == ["detection", "plan"]


# --- coverage ---------------------------------------------------------------------------

# uav2 mows column 0 down, then column 1 up from t ~ 7 (cell 1,16 at t=10.75, 1,17 at 11.5).
FREEZE = (8.0, 14.0)
SWEPT_WHILE_FROZEN = [(1, 16, 17)]


def _freeze_history(m: Mission, with_fault: bool) -> list[Seen]:
    """uav2 frozen over FREEZE (silent: no poses), its later claims replaced by one claim,
    after the resume, of cells its plan would have swept only while it was frozen."""
    t0, t1 = FREEZE

    def silent(msg: Message) -> Message | None:
        if isinstance(msg, Pose) and msg.uav == "uav2" and t0 < msg.t <= t1:
            return None
        if isinstance(msg, Coverage) and msg.uav == "uav2" and msg.t > t0:
            return None
        return msg

    claim = Coverage(uav="uav2", t=t1 + 1.0, runs=SWEPT_WHILE_FROZEN)
    faults = [launcher(t0, "freeze uav2 3"), launcher(t1, "resume uav2")] if with_fault else []
    return m.added(m.edit(silent), claim, *faults)


def test_coverage_claimed_during_a_freeze(clean: Mission) -> None:
    v = clean.check(_freeze_history(clean, with_fault=True))
    assert v.faults == [f"freeze uav2 3 @ t={FREEZE[0]:.2f}"]
    x_ = one(v, "coverage")
    assert (x_.agent, x_.t) == ("uav2", FREEZE[1] + 1.0)
    assert "claims 2 cell(s) its track never swept while flying: 1,16 1,17" in x_.detail


def test_same_claim_without_the_freeze_is_honest(clean: Mission) -> None:
    v = clean.check(_freeze_history(clean, with_fault=False))
    assert of_promise(v, "coverage") == [], [x.line() for x in v.violations]


def test_coverage_of_cells_never_flown_near(clean: Mission) -> None:
    bad = clean.added(clean.seen, Coverage(uav="uav2", t=20.0, runs=[(18, 1, 2)]))
    x_ = one(clean.check(bad), "coverage")
    assert (x_.agent, x_.t) == ("uav2", 20.0)
    assert "claims 2 cell(s) its track never swept while flying: 18,1 18,2" in x_.detail


def test_coverage_claimed_before_it_was_swept(clean: Mission) -> None:
    """uav2 sweeps cell 3,19 at t ~ 23; a claim at t=5 is early."""
    bad = clean.added(clean.seen, Coverage(uav="uav2", t=5.0, runs=[(3, 19, 19)]))
    x_ = one(clean.check(bad), "coverage")
    assert (x_.agent, x_.t) == ("uav2", 5.0)
    assert "claims 1 cell(s) before it swept them" in x_.detail


# --- alerts -----------------------------------------------------------------------------


def _alert(m: Mission, sid: str, t: float) -> Alert:
    """An observer's true report of survivor `sid` at t."""
    s = m.truth_at(sid, t)
    return Alert(
        observer="obs1",
        t=t,
        survivor=sid,
        lkp=s.position,
        heading=math.atan2(s.velocity[1], s.velocity[0]),
        speed=math.hypot(*s.velocity),
        t_seen=t,
    )


def test_alert_nobody_picked_up(clean: Mission) -> None:
    """s4 (never found) reported at t=15 in uav4's cell while uav4 mows: nobody searches."""
    a = _alert(clean, "s4", 15.0)
    assert clean.plan_at("uav4", 15.0).mode == "lawnmower"
    v = clean.check(clean.added(clean.seen, a))
    x_ = one(v, "alert")
    assert (x_.agent, x_.t) == ("uav4", 15.0 + clean.bounds.alert_s)
    assert "alert for s4" in x_.detail and "free (lawnmower)" in x_.detail
    assert x_.evidence[0]["type"] == "alert"


def test_alert_taken_up_by_its_owner(clean: Mission) -> None:
    a = _alert(clean, "s4", 15.0)
    search = continued(clean.plan_at("uav4", 16.0), 16.0, mode="wbe", target="s4", lkp=a.lkp)
    v = clean.check(clean.added(clean.seen, a, search))
    assert of_promise(v, "alert") == [], [x.line() for x in v.violations]


def test_alert_after_its_owner_was_killed_falls_to_the_new_owner(killed: Mission) -> None:
    """s2 (found only at t ~ 158) reported at t=22 in uav2's old cell: uav2 is dead, and the
    cell is uav5's in the partition of the four left; uav5 flies `resume`, so it is free."""
    a = _alert(killed, "s2", 22.0)
    assert killed.plan_at("uav5", 22.0).mode == "resume"
    v = killed.check(killed.added(killed.seen, a))
    x_ = one(v, "alert")
    assert (x_.agent, x_.t) == ("uav5", 22.0 + killed.bounds.alert_s)
    assert "free (resume)" in x_.detail


def test_alert_after_its_owner_was_killed_satisfied_by_the_new_owner(killed: Mission) -> None:
    a = _alert(killed, "s2", 22.0)
    search = continued(killed.plan_at("uav5", 23.0), 23.0, mode="wbe", target="s2", lkp=a.lkp)
    v = killed.check(killed.added(killed.seen, a, search))
    assert of_promise(v, "alert") == [], [x.line() for x in v.violations]


def test_alert_owner_killed_before_acting_new_owner_has_its_own_window(killed: Mission) -> None:
    """s2 reported at t=19 while uav2 (its owner, mowing) is up; uav2 is killed at t=20 before
    it acts. By the promise ("if the owner is lost, the new owner does") uav5, free in the
    new partition from t=20, has until t=20 + alert_s; it searches at t=29.5."""
    a = _alert(killed, "s2", 19.0)
    t_act = KILL_T + killed.bounds.alert_s - 0.5
    search = continued(killed.plan_at("uav5", t_act), t_act, mode="wbe", target="s2", lkp=a.lkp)
    v = killed.check(killed.added(killed.seen, a, search))
    assert of_promise(v, "alert") == [], [x.line() for x in v.violations]
    # And if nobody acts, the one to blame is the new owner, not the dead uav2.
    v = killed.check(killed.added(killed.seen, a))
    x_ = one(v, "alert")
    assert (x_.agent, x_.t) == ("uav5", KILL_T + killed.bounds.alert_s)


# --- loss -------------------------------------------------------------------------------

LOST_UAV3 = Event(
    agent="uav1", t=15.0, kind="membership", detail="lost=uav3 members=uav1,uav2,uav4,uav5"
)


def test_loss_with_no_fault(clean: Mission) -> None:
    v = clean.check(clean.added(clean.seen, LOST_UAV3))
    x_ = one(v, "loss")
    assert (x_.agent, x_.t) == ("uav1", 15.0)
    assert "lost uav3 with no fault" in x_.detail
    assert v.checked["loss"] == 1


def test_loss_explained_by_a_kill(clean: Mission) -> None:
    v = clean.check(clean.added(clean.seen, launcher(14.0, "kill uav3 0"), LOST_UAV3))
    assert of_promise(v, "loss") == []
    assert v.checked["loss"] == 1


def test_loss_not_explained_by_a_later_kill(clean: Mission) -> None:
    """A kill announced after the loss explains it only within stop_s (clocks of two hosts
    may differ by that much), not later."""
    t_kill = LOST_UAV3.t + clean.bounds.stop_s
    v = clean.check(clean.added(clean.seen, launcher(t_kill - 0.1, "kill uav3 0"), LOST_UAV3))
    assert of_promise(v, "loss") == []
    v = clean.check(clean.added(clean.seen, launcher(t_kill + 1.0, "kill uav3 0"), LOST_UAV3))
    assert one(v, "loss").agent == "uav1"


def test_loss_explained_by_a_death_the_launcher_noticed_a_moment_later(clean: Mission) -> None:
    """A respawning UAV that died by itself: the launcher's "died" fault comes up to
    NOTICE_S wall after its peers lost it."""
    died = launcher(15.0 + 0.4 * clean.bounds.time_scale, "died uav3 0")
    back = Event(agent="launcher", t=30.0, kind="respawn", detail="uav3")
    v = clean.check(clean.added(clean.seen, died, back, LOST_UAV3))
    assert of_promise(v, "loss") == [], [x.line() for x in v.violations]
    assert [f.split(" @")[0] for f in v.faults] == ["died uav3 0"]


@pytest.mark.parametrize(("late", "flagged"), [(-1.0, False), (1.0, True)])
def test_loss_after_a_freeze_heals(clean: Mission, late: float, flagged: bool) -> None:
    """A loss may still be reported up to loss_s after the freeze heals, not later."""
    t = 6.0 + clean.bounds.loss_s + late
    lost = msgspec.structs.replace(LOST_UAV3, t=t)
    faults = [launcher(5.0, "freeze uav3 1"), launcher(6.0, "resume uav3")]
    v = clean.check(clean.added(clean.seen, *faults, lost))
    losses = of_promise(v, "loss")
    assert [(x.agent, x.t) for x in losses] == ([("uav1", t)] if flagged else [])


# --- convergence ------------------------------------------------------------------------


def test_uav_that_never_agrees(clean: Mission) -> None:
    other = "ffffffffffffffff"
    bad = clean.edit(
        lambda m: (
            msgspec.structs.replace(m, partition_version=other)
            if isinstance(m, Heartbeat) and m.uav == "uav4" and m.t >= 10.0
            else m
        )
    )
    first = min(h.t for h in clean.of(Heartbeat, lambda h: h.uav == "uav4" and h.t >= 10.0))
    x_ = one(clean.check(bad), "convergence")
    assert (x_.agent, x_.t) == ("uav4", first)
    assert f"then flew {other}" in x_.detail


# --- nothing lost -----------------------------------------------------------------------


def test_survivor_under_a_footprint_never_reported(clean: Mission) -> None:
    """uav2 finds s2 at t ~ 23.6 and flies home. Without the find (and what followed from
    it: the return and done plans, the events) uav2 mows on right over s2."""
    (d,) = clean.of(Detection, lambda d: d.survivor == "s2")
    assert d.uav == "uav2"

    def unfound(m: Message) -> Message | None:
        if isinstance(m, Detection) and m.survivor == "s2":
            return None
        if isinstance(m, (Plan, Event)) and getattr(m, "uav", getattr(m, "agent", "")) == "uav2":
            return None if m.t >= d.t_seen else m
        return m

    v = clean.check(clean.edit(unfound))
    x_ = one(v, "nothing_lost")
    assert x_.agent == "uav2"
    assert d.t_seen - 1.0 <= x_.t <= d.t_seen + 1.0
    assert "s2 was inside its footprint" in x_.detail and "no find" in x_.detail


# --- records ----------------------------------------------------------------------------


def _pose(uav: str, t: float) -> Pose:
    return Pose(uav=uav, t=t, x=1.0, y=1.0, z=2.0, yaw=0.0, mode="lawnmower")


@pytest.mark.parametrize(
    ("bad", "agent", "reason"),
    [
        (lambda k: [Seen(k.pose("uav1"), b"{not json", _ns(9.0))] * 3, "uav1", "decode"),
        (
            lambda k: (
                [
                    Seen(
                        k.pose("uav1"),
                        codec.encode(
                            Heartbeat(
                                uav="uav1",
                                t=9.0,
                                mode="lawnmower",
                                battery=1.0,
                                home=(0.0, 0.0),
                                partition_version="x",
                            )
                        ),
                        _ns(9.0),
                    )
                ]
                * 2
            ),
            "uav1",
            "wrong_type",
        ),
        (
            lambda k: [Seen(k.pose("uav9"), codec.encode(_pose("uav9", 9.0)), _ns(9.0))],
            "uav9",
            "unknown_sender",
        ),
        (
            lambda k: [Seen(k.pose("uav2"), codec.encode(_pose("uav1", 9.0)), _ns(9.0))],
            "uav2",
            "spoofed",
        ),
    ],
    ids=["decode", "wrong_type", "unknown_sender", "spoofed"],
)
def test_unclean_records(
    clean: Mission, bad: Callable[[Keys], list[Seen]], agent: str, reason: str
) -> None:
    extra = bad(clean.keys)
    v = clean.check([*clean.seen, *extra])
    x_ = one(v, "records")
    assert x_.agent == agent
    assert f"{len(extra)} record(s) on {extra[0].key} refused ({reason})" in x_.detail
    assert v.checked["records"] == len(clean.seen) + len(extra)
    # A refused record is not evidence: nothing else is judged from it.
    assert [x.promise for x in v.violations] == ["records"]


# --- bounds -----------------------------------------------------------------------------


def test_bounds_scale_with_time_scale(clean: Mission) -> None:
    slow = Bounds.for_scenario(clean.scenario, 1.0)
    assert clean.bounds.alert_s == pytest.approx(TIME_SCALE * slow.alert_s)
    assert clean.bounds.convergence_s == pytest.approx(TIME_SCALE * slow.convergence_s)


@pytest.mark.parametrize(
    ("name", "value", "words"),
    [
        ("nosuch", "1", "no bound 'nosuch'"),
        ("alert_s", "soon", "alert_s='soon' is not a number"),
        ("alert_s", "-1", "alert_s='-1' must be finite"),
        ("loss_s", "inf", "loss_s='inf' must be finite"),
        ("time_scale", "0", "time_scale='0' must be finite"),
    ],
)
def test_bounds_override_refuses(clean: Mission, name: str, value: str, words: str) -> None:
    with pytest.raises(BoundsError, match=words):
        clean.bounds.override({name: value})


def test_bounds_override_changes_only_that_bound(clean: Mission) -> None:
    b = clean.bounds.override({"alert_s": "5"})
    assert b.alert_s == 5.0
    before = msgspec.structs.asdict(clean.bounds)
    after = msgspec.structs.asdict(b)
    assert {k for k in before if before[k] != after[k]} == {"alert_s"}


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("speed_tolerance", "1"),
        ("position_m", "0.5"),
        ("position_m", "2"),
        ("alert_s", "100"),
        ("convergence_s", "700"),
        ("loss_s", "300"),
        ("stop_s", "20"),
        ("hear_s", "200"),
    ],
)
def test_more_slack_keeps_a_clean_run_clean(clean: Mission, name: str, value: str) -> None:
    v = check(clean.seen, clean.scenario, clean.bounds.override({name: value}), clean.keys)
    assert v.ok, [x.line() for x in v.violations]


def test_bounds_override_is_judged_by(clean: Mission) -> None:
    """A 10 m jump in 0.5 s, judged with 20 m of position slack."""
    bad = clean.edit(
        lambda m: (
            msgspec.structs.replace(m, x=m.x + 10.0)
            if isinstance(m, Pose) and m.uav == "uav1" and m.t == 10.0
            else m
        )
    )
    assert of_promise(clean.check(bad), "motion")
    lax = clean.bounds.override({"position_m": "20"})
    assert of_promise(check(bad, clean.scenario, lax, clean.keys), "motion") == []


# --- the CLI ----------------------------------------------------------------------------


def _write(path: Path, m: Mission, seen: Sequence[Seen]) -> Path:
    """A recording file of `seen`, with the scenario metadata the recorder stores."""
    with path.open("wb") as f:
        writer = RecordingWriter(f)
        writer.metadata("scenario", dict(m.sim.rec.metadata["scenario"]))
        for s in seen:
            msg = codec.decode(s.data)
            writer.write(
                s.key,
                type(msg).__name__,
                s.data,
                log_ns=s.log_ns,
                publish_ns=int(round(_t(msg) * 1e9)),
            )
        writer.finish()
    return path


def _teleport(m: Mission) -> list[Seen]:
    return m.edit(
        lambda x: (
            msgspec.structs.replace(x, x=20.0 - x.x, y=20.0 - x.y)
            if isinstance(x, Pose) and x.uav == "uav1" and x.t == 10.0
            else x
        )
    )


def test_cli_verify_clean(
    clean: Mission, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path / "clean.mcap", clean, clean.seen)
    assert main(["verify", str(path)]) == 0
    out = capsys.readouterr().out
    assert "verdict: OK, every promise holds" in out
    assert main(["verify", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] is True and doc["violations"] == []
    assert doc["recording"] == str(path) and doc["complete"] is True
    assert doc["checked"]["records"] == len(clean.seen)


def test_cli_verify_bad(clean: Mission, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path / "bad.mcap", clean, _teleport(clean))
    assert main(["verify", str(path)]) == 1
    out = capsys.readouterr().out
    assert "motion: uav1 t=10.00:" in out and "2 violation(s)" in out
    assert main(["verify", str(path), "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] is False
    assert [(x["promise"], x["agent"]) for x in doc["violations"]] == [("motion", "uav1")] * 2
    assert doc["violations_by_promise"] == {"motion": 2}


def test_cli_verify_bounds_override(
    clean: Mission, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path / "bad.mcap", clean, _teleport(clean))
    # Mirrored across the area: up to 28 m in 0.5 s, 38 times uav1's 1.5 m/s.
    assert main(["verify", str(path), "--bounds", "speed_tolerance=50", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] is True and doc["bounds"]["speed_tolerance"] == 50.0


def test_cli_verify_not_mcap(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "junk.mcap"
    path.write_bytes(b"this is not an MCAP file\n" * 10)
    assert main(["verify", str(path)]) == 2
    assert "not a readable MCAP recording" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("arg", "words"), [("nosuch=1", "no bound 'nosuch'"), ("alert_s", "expected NAME=VALUE")]
)
def test_cli_verify_bad_bounds(
    clean: Mission, tmp_path: Path, capsys: pytest.CaptureFixture[str], arg: str, words: str
) -> None:
    path = _write(tmp_path / "clean.mcap", clean, clean.seen)
    assert main(["verify", str(path), "--bounds", arg]) == 2
    assert words in capsys.readouterr().err


# --- in-memory sim runs with faults -----------------------------------------------------


def paper_scenario() -> Scenario:
    """The paper mission, run to its timeout (not stopped when every alerted survivor is
    found), so a fault's heal and what follows are in the history."""
    sc = parse(PAPER_5UAV.read_bytes(), PAPER_5UAV.stem)
    return msgspec.structs.replace(sc, stop_early=False, timeout=120.0)


@dataclass(frozen=True)
class SimRun:
    """A `swarm.sim` run with faults, its bus log as the checker's history."""

    result: SimResult
    log: list[tuple[float, Message]]
    scenario: Scenario
    bounds: Bounds
    keys: Keys

    def check(self, log: Sequence[tuple[float, Message]] | None = None) -> Verdict:
        return check_log(self.log if log is None else log, self.scenario, SIM_TICK_S)


SIM_TICK_S = 0.25
"""`swarm.sim.mission.run`'s default tick."""


def sim_run(sc: Scenario, faults: Sequence[SimFault] = ()) -> SimRun:
    result = run(sc, dt=SIM_TICK_S, keep_log=True, faults=faults)
    assert result.log is not None
    bounds = Bounds.for_scenario(sc, sc.time_scale, SIM_TICK_S)
    return SimRun(result, list(result.log), sc, bounds, Keys(sc.mission or "mission"))


@pytest.fixture(scope="module")
def frozen_run() -> SimRun:
    """uav3 frozen at t=15 for 3 wall s (30 sim s)."""
    return sim_run(paper_scenario(), [SimFault(kind="freeze", agent="uav3", t=15.0, duration=3.0)])


@pytest.fixture(scope="module")
def cut_run() -> SimRun:
    """uav4 cut off at t=10 for 3 wall s: the sim keeps what it says then off the bus."""
    return sim_run(paper_scenario(), [SimFault(kind="cut", agent="uav4", t=10.0, duration=3.0)])


@pytest.fixture(scope="module")
def respawn_run() -> SimRun:
    """uav2 killed at t=20 and respawned (after its 1 wall s delay) as a new peer."""
    sc = paper_scenario()
    uavs = [msgspec.structs.replace(u, respawn=True) if u.id == "uav2" else u for u in sc.uavs]
    return sim_run(
        msgspec.structs.replace(sc, uavs=uavs), [SimFault(kind="kill", agent="uav2", t=20.0)]
    )


def launcher_said(r: SimRun) -> list[tuple[float, str, str]]:
    """The launcher's fault notices (in their words) and Events, in bus order."""
    return [
        (t, "fault", describe(m)) if isinstance(m, FaultEvent) else (t, m.kind, m.detail)
        for t, m in r.log
        if isinstance(m, FaultEvent) or (isinstance(m, Event) and m.agent == "launcher")
    ]


def test_freeze_run_passes(frozen_run: SimRun) -> None:
    assert launcher_said(frozen_run) == [
        (15.0, "fault", "freeze uav3 3"),
        (45.0, "fault", "resume uav3 freeze"),
    ]
    v = frozen_run.check()
    assert v.ok, [x.line() for x in v.violations]
    assert v.faults == ["freeze uav3 3 @ t=15.00"]
    assert v.checked["loss"] == 4  # each of the others lost uav3
    assert v.checked["convergence"] > 0 and v.checked["coverage"] > 0


def test_cut_run_passes_with_what_was_said_while_cut_unjudged(cut_run: SimRun) -> None:
    assert launcher_said(cut_run) == [
        (10.0, "fault", "cut uav4 3"),
        (40.0, "fault", "resume uav4 cut"),
    ]
    v = cut_run.check()
    assert v.ok, [x.line() for x in v.violations]
    assert v.faults == ["cut uav4 3 @ t=10.00"]
    # The four lost uav4, and uav4 lost the four (its Events, recovered after the heal).
    assert v.checked["loss"] == 8
    # What uav4 said while cut off reached the bus at the heal, as zenoh-ext's caches give
    # it (the last two plans, the last 16 coverage reports): here that was all of it, so
    # every claim could be judged.
    late = [
        m for t, m in cut_run.log if t == 40.0 and isinstance(m, (Plan, Coverage)) and m.t < 40.0
    ]
    assert late and all(m.uav == "uav4" and m.t > 10.0 for m in late)
    assert sum(isinstance(m, Plan) for m in late) == 2
    assert v.unjudged.get("coverage", 0) == 0


def test_kill_and_respawn_run_passes(respawn_run: SimRun) -> None:
    assert launcher_said(respawn_run) == [
        (20.0, "fault", "kill uav2 0"),
        (30.0, "respawn", "uav2"),
    ]
    v = respawn_run.check()
    assert v.ok, [x.line() for x in v.violations]
    assert v.faults == ["kill uav2 0 @ t=20.00"]
    assert v.checked["loss"] == 4
    # The respawned uav2 flies again, and is judged on it.
    assert any(isinstance(m, Plan) and m.uav == "uav2" and m.t >= 30.0 for _, m in respawn_run.log)
    assert v.checked["coverage"] > 0 and v.checked["convergence"] > 0


# --- unheard windows --------------------------------------------------------------------

# uav4 on the forward side of a split the recorder (on the base side) cannot hear across.
SPLIT = (8.0, 20.0)
SPLIT_EVENTS = (
    launcher(SPLIT[0], "split base|forward 5 uavs=uav1,uav3,uav5|uav2,uav4"),
    launcher(SPLIT[1], "heal split"),
)
# Where uav4's plan has it when it goes unheard (mowing column 18 down, near cell 18,5).
UAV4_AT_SPLIT = (18.5, 5.5)


def _unheard_uav4(m: Mission, *extra: Message, split: bool = True) -> list[Seen]:
    """The clean history with uav4's poses and plans inside SPLIT not heard, plus `extra`
    (and the split's Events, if `split`)."""

    def silent(msg: Message) -> Message | None:
        if isinstance(msg, (Pose, Plan)) and msg.uav == "uav4" and SPLIT[0] < msg.t < SPLIT[1]:
            return None
        return msg

    return m.added(m.edit(silent), *extra, *(SPLIT_EVENTS if split else ()))


# Claimed inside the split, of cells near the middle: never on uav4's own (heard) plan,
# but within its reach from where it was last heard (9 m away, 7 s after).
NEAR_CLAIM = Coverage(uav="uav4", t=15.0, runs=[(12, 12, 13)])
# Claimed just after the split starts, of cells in the far corner (21 m away, 0.5 s on).
FAR_CLAIM = Coverage(uav="uav4", t=SPLIT[0] + 0.5, runs=[(1, 18, 18)])


def test_unheard_uav4_alone_passes(clean: Mission) -> None:
    v = clean.check(_unheard_uav4(clean))
    assert v.ok, [x.line() for x in v.violations]
    assert v.faults == [f"split base|forward 5 uavs=uav1,uav3,uav5|uav2,uav4 @ t={SPLIT[0]:.2f}"]


def test_coverage_within_reach_of_an_unheard_window_is_unjudged(clean: Mission) -> None:
    assert math.dist(UAV4_AT_SPLIT, track_of(clean.plan_at("uav4", SPLIT[0])).at(SPLIT[0])) < 0.8
    v = clean.check(_unheard_uav4(clean, NEAR_CLAIM))
    assert of_promise(v, "coverage") == [], [x.line() for x in v.violations]
    assert v.unjudged.get("coverage") == 2
    assert v.ok, [x.line() for x in v.violations]


def test_coverage_unheard_without_a_fault_is_a_violation(clean: Mission) -> None:
    """The same gap in uav4's poses with no split to explain it: the evidence is missing
    for no reason, so the claims are judged by the plan heard, which never swept them."""
    v = clean.check(_unheard_uav4(clean, NEAR_CLAIM, split=False))
    x_ = one(v, "coverage")
    assert (x_.agent, x_.t) == ("uav4", NEAR_CLAIM.t)
    assert "claims 2 cell(s) its track never swept while flying: 12,12 12,13" in x_.detail
    assert "coverage" not in v.unjudged


def test_coverage_out_of_reach_of_an_unheard_window_is_a_violation(clean: Mission) -> None:
    v = clean.check(_unheard_uav4(clean, NEAR_CLAIM, FAR_CLAIM))
    x_ = one(v, "coverage")
    assert (x_.agent, x_.t) == ("uav4", FAR_CLAIM.t)
    assert "claims 1 cell(s) its track never swept while flying: 1,18" in x_.detail
    assert v.unjudged.get("coverage") == 2  # the near claim still is not judged


def _detected(uav: str, sid: str, t: float, at: tuple[float, float]) -> Detection:
    return Detection(uav=uav, t=t, survivor=sid, position=at, t_seen=t, distance=0.5)


# s3 stands at the east edge (20, 15) from t=10, s2 at the north edge (5, 20).
NEAR_FIND = _detected("uav4", "s3", 15.0, (20.0, 15.0))
FAR_FIND = _detected("uav4", "s2", SPLIT[0] + 2.5, (5.0, 20.0))


def test_detection_within_reach_of_an_unheard_window_is_unjudged(clean: Mission) -> None:
    # uav4's heard plan has it far from s3 then: without the split that is a violation.
    here = track_of(clean.plan_at("uav4", NEAR_FIND.t)).at(NEAR_FIND.t)
    assert math.dist(here, NEAR_FIND.position) > 5.0
    bare = clean.check(_unheard_uav4(clean, NEAR_FIND, split=False))
    x_ = one(bare, "detection")
    assert (x_.agent, x_.t) == ("uav4", NEAR_FIND.t) and "m from the UAV" in x_.detail
    v = clean.check(_unheard_uav4(clean, NEAR_FIND))
    assert of_promise(v, "detection") == [], [x.line() for x in v.violations]
    assert v.unjudged.get("detection") == 1


def test_detection_out_of_reach_of_an_unheard_window_is_a_violation(clean: Mission) -> None:
    assert clean.truth_at("s2", FAR_FIND.t).position == pytest.approx(FAR_FIND.position)
    v = clean.check(_unheard_uav4(clean, FAR_FIND))
    x_ = one(v, "detection")
    assert (x_.agent, x_.t) == ("uav4", FAR_FIND.t)
    assert "s2 was" in x_.detail and "m from the UAV" in x_.detail
    assert "detection" not in v.unjudged


# --- leaving ----------------------------------------------------------------------------

LEAVE_TEAM = {"uav1": (0.0, 0.0), "uav2": (0.0, 19.0), "uav3": (19.0, 19.0)}


@pytest.fixture(scope="module")
def left_run() -> SimRun:
    """Three UAVs; uav2's 40 s endurance (25% reserve) sends it home early with a Leave
    (the case of tests/integration/test_endurance.py, in process)."""
    uavs = "".join(
        f'[[uavs]]\nid = "{u}"\nhome = [{x}, {y}]\nspeed = 1.5\n'
        + ("endurance = 40.0\nreserve = 0.25\n" if u == "uav2" else "")
        for u, (x, y) in LEAVE_TEAM.items()
    )
    text = (
        'mission = "leave"\ntime_scale = 10.0\ntimeout = 400.0\n'
        f"[environment]\nwidth = 20.0\nheight = 20.0\ncell = 1.0\n{uavs}"
    )
    return sim_run(parse(text.encode(), "leave"))


def _the_leave(r: SimRun) -> Leave:
    (lv,) = [m for _, m in r.log if isinstance(m, Leave)]
    return lv


def test_leave_run_passes(left_run: SimRun) -> None:
    lv = _the_leave(left_run)
    assert lv.uav == "uav2"
    v = left_run.check()
    assert v.ok, [x.line() for x in v.violations]
    assert v.faults == []
    # The start, and the leave: uav1 and uav3 each judged on the partition of the two.
    assert v.checked["convergence"] >= 4
    two = version_of(["uav1", "uav3"])
    for u in ("uav1", "uav3"):
        assert any(
            isinstance(m, Partition) and m.uav == u and m.version == two for _, m in left_run.log
        )


def test_leave_explains_a_loss(left_run: SimRun) -> None:
    lv = _the_leave(left_run)
    lost = Event(
        agent="uav1", t=lv.t + 30.0, kind="membership", detail="lost=uav2 members=uav1,uav3"
    )
    v = left_run.check([*left_run.log, (lost.t, lost)])
    assert of_promise(v, "loss") == [] and v.checked["loss"] == 1
    assert v.ok, [x.line() for x in v.violations]
    # Without the Leave, nothing explains it.
    bare = [(t, m) for t, m in left_run.log if not isinstance(m, Leave)] + [(lost.t, lost)]
    x_ = one(left_run.check(bare), "loss")
    assert (x_.agent, x_.t) == ("uav1", lost.t) and "lost uav2 with no fault" in x_.detail


def test_convergence_after_a_leave_excludes_the_leaver(left_run: SimRun) -> None:
    """uav1 keeps the partition with uav2 in it after uav2 left: the one it must agree on
    is uav1's and uav3's."""
    lv = _the_leave(left_run)
    three = version_of(["uav1", "uav2", "uav3"])

    def keeps(m: Message) -> Message | None:
        if isinstance(m, Partition) and m.uav == "uav1" and m.t >= lv.t:
            return None
        if isinstance(m, Heartbeat) and m.uav == "uav1" and m.t >= lv.t:
            return msgspec.structs.replace(m, partition_version=three)
        return m

    bad = [(t, n) for t, m in left_run.log if (n := keeps(m)) is not None]
    x_ = one(left_run.check(bad), "convergence")
    assert (x_.agent, x_.t) == ("uav1", lv.t + left_run.bounds.convergence_s)
    assert f"after leave uav2 at t={lv.t:.2f}: not on the partition of uav1,uav3" in x_.detail
    assert f"heard {three} from t=" in x_.detail


# --- splits naming sides ----------------------------------------------------------------

SIDES = (("uav1", "uav3", "uav5"), ("uav2", "uav4"))
QUICK = {"convergence_s": "3"}
"""The clean mission ends at t ~ 37, before the real convergence bound (70 s) after any
split in it: judged with a 3 s bound, as if the heartbeats came quick enough."""


def test_split_uavs_on_the_whole_teams_partition_are_flagged(clean: Mission) -> None:
    """The clean run's UAVs never change version: told of a split into SIDES, the checker
    flags each that kept the whole team's partition, not its side's."""
    whole = version_of(sort_ids([u for side in SIDES for u in side]))
    assert {h.partition_version for h in clean.of(Heartbeat)} == {whole}
    quick = clean.bounds.override(QUICK)
    v = check(clean.added(clean.seen, *SPLIT_EVENTS), clean.scenario, quick, clean.keys)
    conv = of_promise(v, "convergence")
    assert {x.agent for x in conv} == {u for side in SIDES for u in side}
    assert all(x.t == SPLIT[0] + 3.0 for x in conv)
    for side in SIDES:
        for x in conv:
            if x.agent in side:
                assert f"not on the partition of {','.join(side)} within 3 s" in x.detail
                assert f"heard {whole} from t=" in x.detail
    assert {x.promise for x in v.violations} == {"convergence"}


def test_split_uavs_on_their_sides_partitions_pass(clean: Mission) -> None:
    """Each UAV's heartbeats during the split carry its side's version; after the heal the
    whole team's again."""
    side_of = {u: version_of(sort_ids(list(side))) for side in SIDES for u in side}

    def own_side(m: Message) -> Message:
        if isinstance(m, Heartbeat) and SPLIT[0] < m.t < SPLIT[1]:
            return msgspec.structs.replace(m, partition_version=side_of[m.uav])
        return m

    quick = clean.bounds.override(QUICK)
    v = check(clean.added(clean.edit(own_side), *SPLIT_EVENTS), clean.scenario, quick, clean.keys)
    assert v.ok, [x.line() for x in v.violations]
    assert "convergence" not in v.unjudged


# --- turning survivors ------------------------------------------------------------------


TURNING = {"turn_deg": 60.0, "turn_every": 2.0}


@pytest.fixture(scope="module")
def turning_runs() -> dict[int, SimRun]:
    """The paper mission with survivors turning every 2 s, at two seeds: honest runs (in
    process, no faults)."""
    sc = paper_scenario()
    survivors = [msgspec.structs.replace(s, **TURNING) for s in sc.survivors]
    sc = msgspec.structs.replace(sc, survivors=survivors, stop_early=True, timeout=300.0)
    return {seed: sim_run(msgspec.structs.replace(sc, seed=seed)) for seed in (0, 16)}


def test_find_a_moment_after_the_survivors_turn_is_no_miss(
    turning_runs: dict[int, SimRun],
) -> None:
    """Seed 0: s1 turns at t=10; uav1 hears of it a tick later and finds s1 at t=10.25,
    0.004 s after the first contact on its true path (`Bounds.hear_s` allows for that)."""
    r = turning_runs[0]
    finds = [m.t_seen for _, m in r.log if isinstance(m, Detection) and m.survivor == "s1"]
    assert finds == [10.25]
    v = r.check()
    assert v.checked["nothing_lost"] > 0
    assert v.ok, [x.line() for x in v.violations]


# --- false positives once found in honest runs -------------------------------------------


def test_coverage_swept_sooner_while_unheard_is_unjudged(clean: Mission) -> None:
    """uav4's heard plan sweeps cell 16,3 at t ~ 19.4; while unheard (from t=8, 2.8 m
    away) it may have flown a plan that swept it by t=10. The `early` claims are not
    exempted as the `never` ones are."""
    claim = Coverage(uav="uav4", t=10.0, runs=[(16, 3, 3)])
    bare = clean.check(_unheard_uav4(clean, claim, split=False))
    assert "claims 1 cell(s) before it swept them" in one(bare, "coverage").detail
    v = clean.check(_unheard_uav4(clean, claim))
    assert not of_promise(v, "coverage"), [x.line() for x in v.violations]
    assert v.unjudged.get("coverage") == 1


def test_two_alerts_at_once_in_one_owners_cell(turning_runs: dict[int, SimRun]) -> None:
    """Seed 16: s1's and s5's alerts (t=5) both fall in uav5's cell; uav5 searches s1 from
    t=5.25 and s5 from t=22.25, once uav1 found s1. uav5 was free only at t=5, when it
    took up the other alert."""
    r = turning_runs[16]
    searches = [(m.t, m.target) for _, m in r.log if isinstance(m, Plan) and m.uav == "uav5"]
    assert (5.25, "s1") in searches and (22.25, "s5") in searches
    v = r.check()
    assert v.ok, [x.line() for x in v.violations]


def test_split_side_the_recorder_never_heard_is_unjudged(clean: Mission) -> None:
    """A split longer than the convergence bound, the recorder on the base side: it hears
    nothing of uav2 and uav4 until the heal (poses and heartbeats are best effort, and
    their cached partitions need not be recovered). What they flew is not known; the base
    side, heard on its own side's partition, is judged."""
    side_of = {u: version_of(sort_ids(list(side))) for side in SIDES for u in side}
    far = {"uav2", "uav4"}

    def across(m: Message) -> Message | None:
        inside = SPLIT[0] < getattr(m, "t", 0.0) < SPLIT[1]
        if isinstance(m, (Pose, Plan, Heartbeat, Partition)) and m.uav in far and inside:
            return None
        if isinstance(m, Heartbeat) and inside:
            return msgspec.structs.replace(m, partition_version=side_of[m.uav])
        return m

    quick = clean.bounds.override(QUICK)
    v = check(clean.added(clean.edit(across), *SPLIT_EVENTS), clean.scenario, quick, clean.keys)
    conv = of_promise(v, "convergence")
    assert not conv, [x.line() for x in conv]
    assert v.ok, [x.line() for x in v.violations]
    assert v.unjudged.get("convergence") == len(far)


# --- why an alerted survivor was not found ----------------------------------------------


def test_a_history_cut_short_says_the_search_was_still_on(clean: Mission) -> None:
    """The recording stops at t=6: s1, alerted at t=5, is not found and nobody was over it;
    that breaks no promise, and the verdict says why."""
    v = clean.check(clean.edit(lambda m: m if getattr(m, "t", 0.0) <= 6.0 else None))
    assert v.ok, [x.line() for x in v.violations]
    assert "s1" in v.misses
    assert "the history ends (t=6.00) while" in v.misses["s1"], v.misses


def test_cli_verify_without_a_scenario_exits_2_unless_given_one(
    clean: Mission, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bare.mcap"
    with path.open("wb") as f:
        writer = RecordingWriter(f)
        for s in clean.seen:
            msg = codec.decode(s.data)
            writer.write(s.key, type(msg).__name__, s.data, s.log_ns, int(_t(msg) * 1e9))
        writer.finish()
    assert main(["verify", str(path)]) == 2
    assert "holds no scenario metadata (give --scenario F)" in capsys.readouterr().err
    # Judged by the file given, whose mission id (its stem) names the keys recorded.
    assert main(["verify", str(path), "--scenario", str(PAPER_5UAV)]) == 0, capsys.readouterr()


# --- joining ----------------------------------------------------------------------------


def _late_first_tick(m: Mission, tick: float, find: float) -> tuple[list[Seen], float]:
    """uav2 joins at the moment it found s2 (its first plan then, from where it was), has
    its first tick (pose) `tick` s later and reports s2 `find` s after the join."""
    (d,) = m.of(Detection, lambda d: d.survivor == "s2")
    t_join = d.t_seen
    joined = continued(m.plan_at("uav2", t_join - 1e-6), t_join)
    q = t_join + tick
    x, y = track_of(joined).at(q)
    pose = Pose(uav="uav2", t=q, x=x, y=y, z=2.0, yaw=0.0, mode="lawnmower")
    t_find = t_join + find
    s2 = m.truth_at("s2", t_find)
    dt = t_find - s2.t
    at = (s2.position[0] + s2.velocity[0] * dt, s2.position[1] + s2.velocity[1] * dt)

    def dropped(msg: Message) -> bool:
        mine = getattr(msg, "uav", getattr(msg, "agent", "")) == "uav2"
        return (mine and _t(msg) < t_join + 1.0) or msg == d

    kept = m.edit(lambda msg: None if dropped(msg) else msg)
    return m.added(kept, joined, pose, _detected("uav2", "s2", t_find, at)), t_join


def test_a_find_at_a_joiners_first_tick_is_no_miss(clean: Mission) -> None:
    """A UAV hears nothing until its first tick (a loaded machine's join takes a while):
    a survivor under it from its first plan, reported at its first pose, was not missed."""
    seen, _ = _late_first_tick(clean, tick=0.4, find=0.4)
    v = clean.check(seen)
    assert of_promise(v, "nothing_lost") == [], [x.line() for x in v.violations]


def test_a_find_well_after_a_joiners_first_tick_is_a_miss(clean: Mission) -> None:
    seen, t_join = _late_first_tick(clean, tick=0.1, find=0.4)
    x_ = one(clean.check(seen), "nothing_lost")
    assert x_.agent == "uav2" and t_join + 0.1 <= x_.t < t_join + 0.4
    assert "s2 was inside its footprint" in x_.detail


def _uav4_first_heard_after_the_split(m: Mission, *extra: Message, split: bool) -> list[Seen]:
    """uav4 split from the recorder before its first pose or plan: nothing of it is heard
    until the heal (a slow join on a loaded machine lets a split come first)."""

    def silent(msg: Message) -> Message | None:
        if getattr(msg, "uav", getattr(msg, "agent", "")) != "uav4":
            return msg
        if _t(msg) < SPLIT[0] or (isinstance(msg, (Pose, Plan)) and msg.t < SPLIT[1]):
            return None
        return msg

    return m.added(m.edit(silent), *extra, *(SPLIT_EVENTS if split else ()))


def test_a_uav_split_off_before_it_was_first_heard_is_unjudged_meanwhile(
    clean: Mission,
) -> None:
    bare = clean.check(_uav4_first_heard_after_the_split(clean, NEAR_FIND, split=False))
    x_ = one(bare, "detection")
    assert x_.agent == "uav4" and "no plan in force" in x_.detail
    v = clean.check(_uav4_first_heard_after_the_split(clean, NEAR_FIND, NEAR_CLAIM, split=True))
    assert of_promise(v, "detection") == [], [x.line() for x in v.violations]
    assert of_promise(v, "coverage") == [], [x.line() for x in v.violations]
    assert v.unjudged.get("detection") == 1
    assert v.unjudged.get("coverage", 0) >= 1
    # Before the split it was heard by nobody for no reason: a claim then is still judged.
    early = Coverage(uav="uav4", t=SPLIT[0] - 3.0, runs=[(19, 0, 0)])
    x_ = one(clean.check(_uav4_first_heard_after_the_split(clean, early, split=True)), "coverage")
    assert (x_.agent, x_.t) == ("uav4", early.t)
