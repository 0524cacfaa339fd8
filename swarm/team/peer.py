"""The sans-IO UAV peer: the state machine plus membership, coverage gossip and rejoin.

A process shell (`agents/process/uav.py`) or an in-process engine (`swarm.sim`) feeds it
wall time, sim time, checked messages and liveliness changes, and publishes what
it returns. It decides everything a UAV decides: who is alive (and whether we
were asleep ourselves), when to batch and resend coverage, and how to join a
running mission. Nothing here reads a clock or touches a socket, so a test can
freeze, cut and rejoin a UAV on the in-memory bus with a virtual clock.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from schemas.messages import (
    Coverage,
    Event,
    Heartbeat,
    MembershipChange,
    Message,
    MissionState,
    Plan,
)
from schemas.scenario import Scenario
from swarm import uav as sm
from swarm.space.coverage import mask_runs
from swarm.team.cadence import Cadence
from swarm.team.interest import Hearing
from swarm.team.membership import Membership

# Wall seconds to wait, after a token vanished, to hear whether a router's went too.
TOKEN_GRACE_S = 0.1
# Wall seconds a token lost with a router may take to come back through another router
# (its clients re-declare theirs there; measured: about 10 ms for 15 clients).
FAILOVER_GRACE_S = 2.0
# A gap between ticks longer than this (wall s) means we were stopped (SIGSTOP, a freeze):
# the UAV hovered through it. Ticks come at least every second (heartbeats, the run loop's
# longest sleep), so a loaded machine stays well inside it.
HOVER_GAP_S = 2.0
# A SIGCONT's handler runs on whichever thread the kernel picked, once it is scheduled: a
# tick may see the stop's wall gap first. A continue heard this soon (wall s) after a tick
# that hovered through a gap is that stop's, not a second one.
CONTINUE_SLACK_S = 0.1


@dataclass(frozen=True)
class PeerTiming:
    """How often a peer speaks and how it judges the others; all wall seconds.

    `membership_timeout_s=None` judges peers by liveliness tokens alone (engines that
    model no heartbeats); a period of `inf` turns that output off.
    """

    membership_timeout_s: float | None = 1.0
    # How long a vanished token must stay gone before its UAV is lost; longer if a
    # router's token went at the same time (its clients are failing over).
    token_grace_s: float = 0.0
    failover_grace_s: float = 0.0
    pose_period_s: float = 0.1
    heartbeat_period_s: float = 0.2
    coverage_period_s: float = 1.0
    # Deltas are lost across a cut: now and then send everything this UAV has covered.
    coverage_resend_s: float = 5.0
    # Starting later than this after the epoch means joining a running mission.
    late_join_s: float = 1.0
    # How long a late joiner waits for a peer's mission state before starting alone.
    join_wait_s: float = 5.0
    # A longer gap between ticks was a stop: the UAV hovered (inf: engines that skip time).
    hover_gap_s: float = math.inf
    # False: no Coverage at all, not even before "done" (an engine that reads none of it).
    say_coverage: bool = True
    # A tick with nothing to decide only says the pose (see `UavPeer._only_pose`).
    pose_only_ticks: bool = False

    def membership(self, me: str, roster: frozenset[str], wall0: float) -> Membership:
        """UAV `me`'s view of the team, judged by these timings from `wall0` on."""
        return Membership(
            me,
            roster,
            self.membership_timeout_s,
            wall0,
            token_grace=self.token_grace_s,
            failover_grace=self.failover_grace_s,
        )

    def periods(self) -> dict[str, float]:
        """The wall period of each periodic output (`swarm.team.cadence`)."""
        return {
            "pose": self.pose_period_s,
            "beat": self.heartbeat_period_s,
            "cov": self.coverage_period_s,
            "resend": self.coverage_resend_s,
        }

    @classmethod
    def for_scenario(cls, scenario: Scenario) -> PeerTiming:
        """A process's timing, behind the mission's routers.

        The routers hold the tokens and expire a frozen or cut UAV after its link
        lease (the scenario's, by default the membership timeout), so tokens alone
        tell deaths, and heartbeats only carry state and partition version: 1 Hz
        is enough for that, and 100 UAVs then cost 100 msg/s, not 500. A vanished
        token gets a moment to come back through another router if a router died.
        Coverage is never resent on a clock: the advanced publisher's cache serves a
        healed link, and a peer that comes back gets everything again (`_judge`).
        """
        del scenario  # the lease that decides lives in the link settings
        return cls(
            membership_timeout_s=None,
            token_grace_s=TOKEN_GRACE_S,
            failover_grace_s=FAILOVER_GRACE_S,
            heartbeat_period_s=1.0,
            coverage_resend_s=math.inf,
            hover_gap_s=HOVER_GAP_S,
            pose_only_ticks=True,
        )


@dataclass
class Stops:
    """Whether our process was stopped (SIGSTOP, a freeze) since the last tick: a continue
    was heard, or the wall gap since the last tick is longer than `gap_s`."""

    gap_s: float
    continued: bool = False
    # The wall time of the last tick that began after a gap (None: none yet).
    gap_seen: float | None = None

    def heard_continue(self, wall: float) -> None:
        """A SIGCONT, as heard at `wall`: a stop of its own, unless a tick just before
        began after the same stop's gap."""
        if self.gap_seen is None or not 0.0 <= wall - self.gap_seen <= CONTINUE_SLACK_S:
            self.continued = True

    def stopped(self, wall: float, last_tick: float) -> bool:
        return self.continued or wall - last_tick > self.gap_s

    def take(self, wall: float, last_tick: float) -> bool:
        """Whether a tick at `wall` comes after a stop; that stop is then taken."""
        gap = wall - last_tick > self.gap_s
        if gap:
            self.gap_seen = wall
        stopped, self.continued = self.continued or gap, False
        return stopped


@dataclass
class UavPeer:
    """One UAV's whole decision logic between the bus and its state machine."""

    cfg: sm.UavConfig
    roster: frozenset[str]
    timing: PeerTiming
    epoch_wall: float
    wall0: float
    state: sm.UavState | None = None
    members: Membership = field(init=False)
    _inbox: list[tuple[Message, float]] = field(default_factory=list)
    # Which of the cells we covered first the team has been told of (None: not joined).
    _told: NDArray[np.bool_] | None = None
    _last_tick: float = 0.0
    _join_deadline: float | None = None
    _late: bool = False
    cadence: Cadence = field(init=False)
    _seq: int = 0
    hearing: Hearing = field(init=False)
    _stops: Stops = field(init=False)
    _wake: tuple[tuple[object, ...], float] | None = None
    _steps: int = 0
    # The sim time of the last tick (pose-only ones included): what we last said we flew to.
    _posed_t: float = -math.inf
    # Starts remembered across the missions of a study (None: every start made anew).
    starts: sm.Starts | None = None

    def __post_init__(self) -> None:
        self.members = self.timing.membership(self.cfg.id, self.roster, self.wall0)
        self._stops = Stops(self.timing.hover_gap_s)
        self._last_tick = self.wall0
        self.cadence = Cadence.start(self.timing.periods(), self.wall0)
        self.hearing = Hearing(lambda: self.state)

    @classmethod
    def for_scenario(
        cls,
        scenario: Scenario,
        uid: str,
        timing: PeerTiming,
        epoch_wall: float,
        wall0: float,
        starts: sm.Starts | None = None,
    ) -> UavPeer:
        """The peer of UAV `uid` of a scenario, created at `wall0` (mission t = 0 at epoch)."""
        roster = frozenset(u.id for u in scenario.uavs)
        cfg = sm.UavConfig.from_scenario(scenario, uid)
        return cls(cfg, roster, timing, epoch_wall, wall0, starts=starts)

    @property
    def joined(self) -> bool:
        return self.state is not None

    def join(
        self, wall: float, t: float, holders: Iterable[str], states: Sequence[MissionState]
    ) -> list[Message] | None:
        """Start from who holds a token now and what the peers know; None: ask again.

        A UAV that starts into a running mission (a respawn) waits until a peer
        answers, so that it does not begin as a team of one that re-flies everything.
        """
        if self._join_deadline is None:
            # Late: created after the mission began (a respawn), not merely slow to start.
            self._late = self.wall0 - self.epoch_wall > self.timing.late_join_s
            self._join_deadline = wall + (self.timing.join_wait_s if self._late else 0.0)
        if self._late and not states and wall <= self._join_deadline:
            return None
        alive = self.members.begin(holders, wall)
        # Lazy: the state machine's own Coverage is dropped below, `flush` reads `mine`.
        self.state, out = sm.init(
            self.cfg, t, alive=alive, prior=states, lazy=True, starts=self.starts
        )
        self._told = np.zeros(self.state.mine.shape, dtype=bool)
        self._steps += 1
        self._last_tick = wall
        if self._late:
            who = ",".join(sorted(self.members.current))
            detail = f"state from {len(states)} peers, members={who}"
            out.append(Event(agent=self.cfg.id, t=t, kind="rejoin", detail=detail))
        return [m for m in out if not isinstance(m, Coverage)]

    def receive(self, msg: Message, wall: float) -> None:
        """A checked message off the bus, with its receive wall time."""
        heard = self.hearing.hears(msg)
        if heard is not None:
            self._inbox.append((heard, wall))

    def token(self, peer: str, up: bool, wall: float) -> None:
        """A peer's liveliness token appeared or vanished at `wall`."""
        self.members.queue(peer, up, wall)

    def link(self, up: bool, wall: float) -> None:
        """Whether we can reach a router at `wall`: while we cannot, we judge nobody."""
        self.members.link(up, wall)

    def continued(self, wall: float) -> None:
        """Our process was stopped and has been continued (SIGCONT), as heard at `wall`:
        however short the stop, the UAV hovered through it, and the next tick says so;
        unless a tick just before hovered through the same stop's gap."""
        self._stops.heard_continue(wall)

    def router_gone(self, wall: float) -> None:
        """A router's token vanished at `wall`."""
        self.members.router_gone(wall)

    def tick(self, wall: float, t: float) -> list[Message]:
        """Judge the team, step the state machine to t, and say what is due; joined only."""
        s = self.state
        assert s is not None, "join first"
        posed = self.tick_if_quiet(wall, t)
        if posed is not None:
            return posed
        # Stopped since the last tick: we hovered, and must not claim to have flown on.
        stopped = self._stops.take(wall, self._last_tick)
        held: list[Message] = []
        if stopped:
            # Pose-only ticks flew us on to where we last said we were: the stop began
            # there, not at the last full step.
            if self._posed_t > s.t:
                s, held = sm.step(s, sm.Inputs(), self._posed_t)
            held += sm.hover(s, t)
        self._posed_t = t
        alive, out = self._judge(wall, t)
        msgs = [m for m, _ in self._inbox]
        self._inbox.clear()
        self._steps += 1
        own = s.own
        s, stepped = sm.step(s, sm.Inputs(messages=msgs, alive=alive), t)
        if s.own is not own and not s.own <= own:
            self.hearing.grew = True
        # The state machine's own per-step Coverage is for its direct users: a peer batches.
        said = [m for m in (*held, *stepped) if not isinstance(m, Coverage)]
        if self.timing.say_coverage and any(isinstance(m, Plan) and m.mode == "done" for m in said):
            # Whoever hears "done" may judge the mission by coverage at once: send it first.
            out += self.flush(t)
        return out + said + self._periodic(wall, t)

    def tick_if_quiet(self, wall: float, t: float) -> list[Message] | None:
        """The tick at `wall` if it is a quiet one (see `quiet`), which says only where we
        are; None, having done nothing, if it is not: then call `tick`."""
        if not self.quiet(wall, t):
            return None
        assert self.state is not None
        self._last_tick, self._posed_t = wall, t
        return [sm.pose(self.state, t)] if self.cadence.due("pose", wall) else []

    @property
    def steps(self) -> int:
        """How many full steps the state machine has taken, joining included: what it
        watches, owns and plans changes only with one."""
        return self._steps

    def quiet(self, wall: float, t: float) -> bool:
        """Whether a tick at `wall` would only say where we are: it judges nobody, so it
        needs no link state, and changes nothing the shell follows."""
        return not self._stops.stopped(wall, self._last_tick) and self._only_pose(wall, t)

    def _only_pose(self, wall: float, t: float) -> bool:
        """Whether this tick can only say where we are: nothing heard, nobody to judge,
        nothing of the state machine's own before t (`next_wakeup`), and no heartbeat or
        coverage due. The next full step flies from the last one with every event at its
        time, so skipping the steps between changes nothing but how finely the flight is
        cut into swept pieces (coarser: a cell's time is its piece's end)."""
        return (
            self.timing.pose_only_ticks
            and self.state is not None
            and not self._inbox
            and not self.members.queued
            and self.members.settled
            and self.cadence.before(wall, ("beat", "cov", "resend"))
            and t < self.next_wakeup()
        )

    def _judge(self, wall: float, t: float) -> tuple[frozenset[str] | None, list[Message]]:
        """Update membership from heartbeats and tokens: the new alive set (None: same)."""
        beats = [(m.uav, received) for m, received in self._inbox if isinstance(m, Heartbeat)]
        alive, lost, back = self.members.judge(wall, self._last_tick, beats)
        self._last_tick = wall
        if back:
            # Coverage deltas sent while they could not hear us are lost: send it all again.
            self._resend()
        if alive is None:
            return None, []
        change = MembershipChange(uav=self.cfg.id, t=t, lost=lost, back=back, members=sorted(alive))
        return alive, [change]

    def _resend(self) -> None:
        if self._told is not None:
            self._told[:] = False
        self.cadence.now("cov")

    def _periodic(self, wall: float, t: float) -> list[Message]:
        """Pose, heartbeat and coverage when their wall periods are due."""
        s = self.state
        assert s is not None
        out: list[Message] = []
        due = self.cadence.due
        if due("pose", wall):
            out.append(sm.pose(s, t))
        if due("beat", wall):
            self._seq += 1
            out.append(sm.heartbeat(s, t, self._seq))
        if due("resend", wall):
            self._resend()
        if due("cov", wall) and self.timing.say_coverage:
            out += self.flush(t)
        return out

    def next_due_wall(self, coalesce: float = 0.0) -> float:
        """The wall time at which `tick` must run again (inf: never by itself).

        That is the next pose, heartbeat, coverage or full resend; and, with a membership
        timeout, half of it after the last tick, so that a quiet spell is never taken
        for our own sleep. With `coalesce`, as much later than the earliest as the last
        one due within that time, so that one tick says them all.
        """
        timeout = self.members.timeout
        also = () if timeout is None else (self._last_tick + timeout / 2.0,)
        return self.cadence.next_wall(coalesce, also)

    def flush(self, t: float | None = None) -> list[Message]:
        """Everything covered by this UAV and not yet sent, as one Coverage (or nothing)."""
        s = self.state
        if s is None or self._told is None or not (pending := s.mine & ~self._told).any():
            return []
        self._told |= pending
        return [Coverage(uav=self.cfg.id, t=s.t if t is None else t, runs=mask_runs(pending))]

    def mission_state(self, box: sm.CellBox | None = None) -> MissionState | None:
        """What this UAV knows, for a (re)starting peer (with `box`, only the coverage in
        it, for a peer whose cells grew); None before it has joined."""
        return None if self.state is None else sm.mission_state(self.state, self.state.t, box)

    def next_wakeup(self) -> float:
        """The next sim time at which the state machine changes by itself (inf: never);
        the same until it steps or hears something (pose-only ticks change nothing)."""
        s = self.state
        if s is None:
            return math.inf
        key = (s.t, s.track, s.mode, len(s.found), len(s.survivors), self._steps)
        if self._wake is None or self._wake[0] != key:
            self._wake = (key, sm.next_wakeup(s))
        return self._wake[1]


def provisional(scenario: Scenario, uid: str, starts: sm.Starts | None = None) -> UavPeer:
    """UAV `uid`'s peer as it would start with the whole team up, before any clock is
    known: what it will watch, for subscribing before the mission begins. Its start goes
    into `starts`, so that the real peer's join at the epoch is a copy of it, not made
    anew by every UAV at once."""
    timing = PeerTiming.for_scenario(scenario)
    peer = UavPeer.for_scenario(scenario, uid, timing, 0.0, 0.0, starts=starts)
    peer.join(0.0, 0.0, sorted(peer.roster), [])
    return peer
