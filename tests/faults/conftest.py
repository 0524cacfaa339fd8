"""Helpers for the fault-injection tests: launch a mission with faults, read back what happened.

Every run is real processes on loopback at time scale 10. What happened is judged from
the recording by sim time (each message's and Event's own `t`, never the order in which
the recorder happened to receive them), from the launcher's JSON summary, and from the
faulted processes themselves: a sampler thread reads their /proc state while the mission
runs, and the samples are judged afterwards against the recording's clock.

Fault missions set `stop_early = false` (`ends_at`): they run exactly to their timeout,
which each test puts a margin after its last fault or heal, so no mission can end before
the swarm had time to show what it does.
"""

from __future__ import annotations

import json
import os
import subprocess
import threading
import time
from collections import Counter
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from mcapio import recording as fmt
from schemas.messages import (
    Coverage,
    Event,
    FaultEvent,
    Heartbeat,
    MembershipChange,
    Partition,
    Plan,
    Pose,
    Start,
)
from schemas.scenario import Scenario
from swarm.evidence.history import Flight, parse_faults
from swarm.evidence.notices import describe
from swarm.mission.scenario import parse, timing
from swarm.planners.partition import Partition as PartitionMap
from swarm.planners.partition import compute, sort_ids, version_of
from swarm.space.coverage import from_runs, swept_cells
from swarm.space.grid import Cell, Grid, grid_of, uav_radius
from swarm.team.peer import PeerTiming
from tests.integration.conftest import (  # noqa: F401  (fixture)
    LAUNCH,
    ROOT,
    Sample,
    Sampler,
    pid_of,
    scenario_copy,
    swarm_cmd,
    verified,
)

TIME_SCALE = 10.0
RESUME = {'after_find = "return"': 'after_find = "resume"'}
# Whether the sweep finds s4 (it walks east to the edge) is a coin toss: uav4 passes it about
# 0.9 m off at t=9 with a 0.83 m footprint, a few hundredths of a second from a find. Killing
# s4's process before the clock starts (t = 0 fires before the epoch, so it never publishes
# its truth) means no UAV ever knows of it, and the finds are the same from run to run.
HIDE_S4 = ("--kill", "s4@0")

PAPER_5UAV = parse((LAUNCH / "paper_5uav.toml").read_text(), "paper_5uav")
# Wall seconds: the link lease (how long a router takes to expire a frozen or cut client)
# and the UAVs' heartbeat period (how soon the launcher hears a UAV's partition version).
LEASE_S = timing(PAPER_5UAV).link_lease_s
HEARTBEAT_S = PeerTiming.for_scenario(PAPER_5UAV).heartbeat_period_s
POSE_S = PeerTiming.for_scenario(PAPER_5UAV).pose_period_s
# How long after a fault (or heal) a mission goes on, wall s: time to notice (a lease),
# re-partition, be heard in heartbeats, and then be seen to agree.
MARGIN_S = HEARTBEAT_S + 4 * LEASE_S
# Wall-second bounds, in leases: a killed UAV's token goes at once (a tenth of a second's
# grace), a frozen or cut one's when its router's lease runs out.
KILL_SEEN_S = LEASE_S
EXPIRY_SEEN_S = 2 * LEASE_S
# After a heal, every UAV agrees once the healed one is linked again and heard in a heartbeat.
HEAL_SEEN_S = HEARTBEAT_S + 3 * LEASE_S
SETUP_S = 120.0
# States of a process that is not running: stopped by a signal, traced, dead or reaped.
STOPPED = ("T", "t")
DEAD = ("Z", "X", "gone")


def ends_at(timeout: float) -> dict[str, str]:
    """scenario_copy replacements for paper_5uav: run to exactly `timeout` sim s, no earlier."""
    return {"timeout = 300.0": f"timeout = {timeout:g}\nstop_early = false"}


def fields(detail: str) -> dict[str, str]:
    """`lost=uav2 members=uav1,uav3` as {"lost": "uav2", "members": "uav1,uav3"}."""
    return dict(tok.split("=", 1) for tok in detail.split() if "=" in tok)


@dataclass
class Run:
    """One finished launch: its summary, its console output, its recording, and what the
    sampler read of the watched processes."""

    doc: dict[str, Any]
    stdout: str
    rec: fmt.Recording
    scenario: Scenario
    samples: dict[str, list[Sample]]
    # The PID each watched agent had when the sampler began to read it.
    watched: dict[str, int]

    @property
    def grid(self) -> Grid:
        return grid_of(self.scenario)

    @property
    def ts(self) -> float:
        return float(self.doc["time_scale"])

    @cached_property
    def epoch(self) -> float:
        starts = {r.message.epoch for r in self.rec.messages(Start) if isinstance(r.message, Start)}
        assert len(starts) == 1, f"Start epochs in the recording: {starts}"
        return starts.pop()

    def sim(self, wall: float) -> float:
        """The mission's sim time at UNIX time `wall`."""
        return (wall - self.epoch) * self.ts

    def partition(self, members: list[str] | None = None) -> PartitionMap:
        homes = {u.id: u.home for u in self.scenario.uavs}
        if members is not None:
            homes = {k: v for k, v in homes.items() if k in members}
        return compute(self.grid, homes)

    def all_cells(self) -> set[Cell]:
        g = self.grid
        return {(i, j) for i in range(g.nx) for j in range(g.ny)}

    def events(self, kind: str, agent: str | None = None) -> list[fmt.Record]:
        """Events of one kind (and agent), in sim-time order."""
        hits = [
            r
            for r in self.rec.messages(Event)
            if isinstance(r.message, Event)
            and r.message.kind == kind
            and (agent is None or r.message.agent == agent)
        ]
        return sorted(hits, key=lambda r: r.message.t)

    def fault(self, detail: str) -> fmt.Record:
        """The launcher's first fault notice whose words start with `detail`."""
        hits = [
            r
            for r in self.rec.messages(FaultEvent)
            if isinstance(r.message, FaultEvent) and describe(r.message).startswith(detail)
        ]
        assert hits, f"no fault event {detail!r} in the recording"
        return hits[0]

    def changes(self, uav: str | None = None) -> list[fmt.Record]:
        """The membership changes (of one UAV), in sim-time order."""
        hits = [
            r
            for r in self.rec.messages(MembershipChange)
            if isinstance(r.message, MembershipChange) and uav in (None, r.message.uav)
        ]
        return sorted(hits, key=lambda r: r.message.t)

    def membership(self, who: str, change: str, after: float) -> dict[str, fmt.Record]:
        """Each UAV's first membership change at or after sim time `after` that says `change`
        (lost or back) of `who`. Earlier ones (a flap at start-up, an earlier fault) do not
        count: the question is how each UAV reacted to this fault."""
        out: dict[str, fmt.Record] = {}
        for r in self.changes():
            said = r.message.lost if change == "lost" else r.message.back
            if r.message.t >= after and who in said and r.message.uav not in out:
                out[r.message.uav] = r
        return out

    def reactions(self, who: str, change: str, fault: fmt.Record) -> dict[str, float]:
        """Per UAV, sim seconds from `fault` to its first "`change`=`who`" after it."""
        t0 = fault.message.t
        return {a: round(r.message.t - t0, 2) for a, r in self.membership(who, change, t0).items()}

    def said(self, uav: str, t0: float, t1: float) -> list[fmt.Record]:
        """`uav`'s poses and heartbeats with sim t in [t0, t1). Both are best-effort streams
        stamped when made: a process that is stopped, dead or unplugged makes none that
        arrive."""
        return [
            r
            for r in self.rec.records
            if isinstance(r.message, Pose | Heartbeat)
            and r.message.uav == uav
            and t0 <= r.message.t < t1
        ]

    def coverage(self, until_t: float | None = None) -> dict[str, set[Cell]]:
        """Cells each UAV reported covered (Coverage messages), optionally up to sim time t."""
        by: dict[str, set[Cell]] = {}
        for r in self.rec.messages(Coverage):
            m = r.message
            if until_t is None or m.t <= until_t:
                by.setdefault(m.uav, set()).update(from_runs(m.runs))
        return by

    def covered(self, until_t: float | None = None) -> set[Cell]:
        return set().union(*self.coverage(until_t).values())

    def covered_twice(self) -> int:
        """Cells reported covered by more than one UAV."""
        n = Counter(c for cells in self.coverage().values() for c in cells)
        return sum(1 for v in n.values() if v > 1)

    def partition_senders(self, version: str) -> set[str]:
        return {
            r.message.uav
            for r in self.rec.messages(Partition)
            if isinstance(r.message, Partition) and r.message.version == version
        }

    def last_heartbeats(self) -> dict[str, Heartbeat]:
        """Each UAV's latest heartbeat by its sim time."""
        last: dict[str, Heartbeat] = {}
        for r in self.rec.messages(Heartbeat):
            m = r.message
            if isinstance(m, Heartbeat) and (m.uav not in last or m.t > last[m.uav].t):
                last[m.uav] = m
        return last

    def last_versions(self) -> dict[str, list[str]]:
        """Each UAV's partition members as of its latest heartbeat."""
        by_version = {
            r.message.version: list(r.message.members)
            for r in self.rec.messages(Partition)
            if isinstance(r.message, Partition)
        }
        return {
            u: by_version.get(hb.partition_version, [hb.partition_version])
            for u, hb in sorted(self.last_heartbeats().items())
        }

    def poses(self, uav: str) -> list[Pose]:
        out = [m for r in self.rec.messages(Pose) if isinstance(m := r.message, Pose)]
        return sorted((m for m in out if m.uav == uav), key=lambda m: m.t)

    def plans(self, uav: str) -> list[fmt.Record]:
        """The UAV's plans in sim-time order."""
        hits = [
            r
            for r in self.rec.messages(Plan)
            if isinstance(r.message, Plan) and r.message.uav == uav
        ]
        return sorted(hits, key=lambda r: r.message.t)

    def swept_unreported(self, uav: str) -> set[Cell]:
        """Cells the UAV flew over (its recorded poses) but never reported in a Coverage."""
        pts = [(m.x, m.y) for m in self.poses(uav) if m.mode != "return"]
        if len(pts) < 2:
            return set()
        spec = next(u for u in self.scenario.uavs if u.id == uav)
        flown = swept_cells(self.grid, np.array(pts, dtype=float), uav_radius(spec))
        return flown - self.coverage().get(uav, set())

    def flown(self, uav: str) -> set[Cell]:
        """Cells the UAV's footprint swept while it flew, from its plans: its flight as
        `swarm verify` rebuilds it (`swarm.evidence.history.Flight`), stopped by a freeze or kill
        one pose period after its last pose before it. A UAV's position is a pure function
        of its plan and t, so this is the path it flew, not an approximation of it."""
        poses = self.poses(uav)
        plans = [r.message for r in self.plans(uav) if isinstance(r.message, Plan)]
        assert poses and plans, f"no poses or plans from {uav}"
        notices = [
            m for r in self.rec.messages(FaultEvent) if isinstance(m := r.message, FaultEvent)
        ]
        respawns = [
            m for r in self.events("respawn", "launcher") if isinstance(m := r.message, Event)
        ]
        faults = [
            f
            for f in parse_faults(notices, respawns, self.ts)
            if f.agent == uav or f.kind == "split"
        ]
        life = Flight(plans, poses, faults, POSE_S * self.ts)
        radius = uav_radius(next(u for u in self.scenario.uavs if u.id == uav))
        cells: set[Cell] = set()
        for a, b, track in life.flying(max(p.t for p in poses) + POSE_S * self.ts):
            cells |= swept_cells(self.grid, track.path_between(a, b), radius)
        return cells

    def convergence(self, cause: str) -> dict[str, Any]:
        hits = [c for c in self.doc["convergence"] if cause in c["cause"]]
        assert hits, f"no convergence entry for {cause!r}: {self.doc['convergence']}"
        return hits[0]

    def survivor(self, sid: str) -> dict[str, Any]:
        return next(s for s in self.doc["survivors"] if s["id"] == sid)

    def process(self, name: str) -> list[tuple[float, str]]:
        """What the sampler read of watched `name`, as (sim t, value)."""
        return [(self.sim(s.wall), s.value) for s in self.samples.get(name, [])]


class Live:
    """`swarm launch` in the background: its console lines as they come, and a sampler
    reading the state of the processes a test watches. Use as a context manager; `finish`
    waits for the end and returns the Run."""

    def __init__(self, scenario: Path, tmp: Path, name: str, *extra: str) -> None:
        self.mission = f"{name}_{os.getpid()}"
        self.scenario = scenario
        self.out = tmp / "run"
        self.summary = self.out / f"{scenario.stem}-summary.json"
        cmd = swarm_cmd(
            "launch",
            str(scenario),
            "--out",
            str(self.out),
            "--summary",
            str(self.summary),
            "--mission",
            self.mission,
            "--time-scale",
            repr(TIME_SCALE),
            "--no-report",
            *extra,
        )
        # Unbuffered, so that each console line comes when it is printed.
        self.proc = subprocess.Popen(
            [cmd[0], "-u", *cmd[1:]],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=ROOT,
        )
        self.lines: list[str] = []
        self.cond = threading.Condition()
        self.eof = False
        self.reader = threading.Thread(target=self._read, name="launch-stdout", daemon=True)
        self.reader.start()
        self.sampler = Sampler()
        self.netns: dict[str, str] = {}

    def __enter__(self) -> Live:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.sampler.close()
        if self.proc.poll() is None:
            # Ctrl-C: the launcher stops every agent it started, then itself.
            self.proc.send_signal(2)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self.cond:
                self.lines.append(line.rstrip("\n"))
                self.cond.notify_all()
        with self.cond:
            self.eof = True
            self.cond.notify_all()

    def wait_line(self, text: str, start: int = 0, timeout: float = SETUP_S) -> int:
        """Index of the first console line from `start` on that contains `text`."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                for k in range(start, len(self.lines)):
                    if text in self.lines[k]:
                        return k
                start = len(self.lines)
                left = deadline - time.monotonic()
                assert not self.eof, f"launch ended without {text!r}:\n" + "\n".join(self.lines)
                assert left > 0, f"no {text!r} in {timeout:g}s:\n" + "\n".join(self.lines)
                self.cond.wait(left)

    def watch(self, ident: str, timeout: float = SETUP_S) -> int:
        """Find agent `ident`'s process once it runs as itself, and have the sampler read it.

        The agents start during set-up, long before the mission clock (and so any fault)
        does; each test checks there are samples of it running before its fault.
        """
        deadline = time.monotonic() + timeout
        while True:
            pid = pid_of(self.mission, ident)
            # `ip netns exec` and `nice` exec the agent in place: wait until they have.
            running = pid is not None and _program(pid) not in ("ip", "nice", "")
            if running and pid is not None and self.sampler.watch_pid(ident, pid):
                return pid
            assert self.proc.poll() is None, f"launch ended before {ident} ran"
            assert time.monotonic() < deadline, f"{ident} of {self.mission} never ran"
            time.sleep(0.02)  # polling /proc: there is nothing to wait on

    def watch_link(self, ident: str) -> str:
        """For a cut agent (watched already): its network namespace, and have the sampler
        read the operstate of the namespace's root-side veth (agents.network.netns names it
        vs<tag> for namespace sar<tag>)."""
        pid = self.sampler.procs[ident][0]
        ino = os.stat(f"/proc/{pid}/ns/net").st_ino
        assert ino != os.stat("/proc/self/ns/net").st_ino, f"{ident} is in our namespace"
        names = [f.name for f in Path("/run/netns").iterdir() if f.stat().st_ino == ino]
        assert len(names) == 1 and names[0].startswith("sar"), names
        veth = "vs" + names[0].removeprefix("sar")
        self.sampler.watch_file(f"{ident}:link", Path(f"/sys/class/net/{veth}/operstate"))
        self.netns[ident] = names[0]
        return names[0]

    def finish(self, timeout: float = 300.0) -> Run:
        """Wait for the launch to end (exit code 0 asserted) and read what it left."""
        rc = self.proc.wait(timeout=timeout)
        self.reader.join(timeout=10)
        self.sampler.close()
        text = "\n".join(self.lines)
        assert rc == 0, f"launch failed ({rc}):\n{text}"
        doc: dict[str, Any] = json.loads(self.summary.read_text())
        assert doc["recording"], f"no recording:\n{text}"
        with Path(doc["recording"]).open("rb") as f:
            rec = fmt.read(f)
        # An independent check of the whole history, besides what each test asserts.
        verified(doc["recording"])
        sc = parse(self.scenario.read_text(), self.mission)
        samples = {name: self.sampler.samples(name) for name in self.sampler.taken}
        watched = {name: pid for name, (pid, _) in self.sampler.procs.items()}
        return Run(doc, text, rec, sc, samples, watched)


def _program(pid: int) -> str:
    try:
        argv0 = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0]
    except OSError:
        return ""
    return Path(argv0.decode()).name


def launch(scenario: Path, tmp: Path, name: str, *extra: str) -> Run:
    """Run a mission with a unique name and no report to its end; exit code 0 is asserted."""
    with Live(scenario, tmp, name, *extra) as live:
        return live.finish()


def _first_in(run: Run, ident: str, fault: fmt.Record, states: tuple[str, ...]) -> float:
    """The watched `ident` ran in every sample before `fault`, and was first seen in one of
    `states` within a lease after it: that sim time."""
    seen = run.process(ident)
    t0 = fault.message.t
    before = [v for t, v in seen if t < t0]
    assert before and all(v not in DEAD + STOPPED for v in before), (ident, before[-5:])
    hits = [t for t, v in seen if t >= t0 and v in states]
    assert hits, f"{ident} never entered {states} after the fault at t={t0:.2f}: {seen[-5:]}"
    assert hits[0] - t0 <= LEASE_S * run.ts, (ident, t0, hits[0])
    return hits[0]


def assert_killed(run: Run, ident: str, fault: fmt.Record, until: float = np.inf) -> float:
    """The watched process of `ident` ran before `fault`, was dead (a zombie or reaped)
    within a lease of it and stayed dead; nothing it made was heard after its death (until
    sim time `until`, a respawn). It is the process the launcher started first for `ident`.
    Returns the sim time it was first seen dead."""
    seen = run.process(ident)
    t_dead = _first_in(run, ident, fault, DEAD)
    after = [v for t, v in seen if t >= t_dead]
    assert all(v in DEAD for v in after), f"{ident} was alive again after its death: {after}"
    heard = run.said(ident, t_dead, until)
    assert not heard, f"{ident} was heard after its death at t={t_dead:.2f}: {heard[0].message}"
    # The process watched is the one the launcher started (and killed).
    assert run.doc["pids"][ident][0] == run.watched[ident], (run.doc["pids"], run.watched)
    return t_dead


def assert_stopped(run: Run, ident: str, fault: fmt.Record, resume: fmt.Record) -> float:
    """The watched process of `ident` ran before `fault`, was stopped (SIGSTOP) within a
    lease of it, stayed stopped in every sample until the launcher resumed it, ran again
    after that; and nothing it made was heard from the stop to the resume. Returns the sim
    time it was first seen stopped."""
    seen = run.process(ident)
    t1 = resume.message.t
    t_stop = _first_in(run, ident, fault, STOPPED)
    window = [(t, v) for t, v in seen if t_stop <= t < t1]
    # Seen all along (no blind spell of half a lease), and stopped in every reading.
    times = [t_stop] + [t for t, _ in window] + [t1]
    blind = max(b - a for a, b in zip(times, times[1:], strict=False))
    assert blind <= 0.5 * LEASE_S * run.ts, f"{ident} unobserved for {blind:.2f} sim s"
    states = Counter(v for _, v in window)
    assert set(states) <= set(STOPPED), f"{ident} ran while frozen: {states}"
    later = [v for t, v in seen if t >= t1]
    assert any(v not in STOPPED + DEAD for v in later), f"{ident} never ran again: {later[-5:]}"
    heard = run.said(ident, t_stop, t1)
    assert not heard, f"{ident} was heard while frozen: {heard[0].message}"
    # The process watched is the one the launcher started, and it was never restarted.
    assert run.doc["pids"][ident] == [run.watched[ident]], (run.doc["pids"], run.watched)
    return t_stop


def assert_agreement(run: Run, live: list[str]) -> None:
    """At the end every live UAV flies the partition of exactly the live set: its last
    heartbeat (by sim t, in the mission's last two heartbeat periods) carries that version."""
    want = version_of(sort_ids(live))
    last = run.last_heartbeats()
    views = run.last_versions()
    assert set(live) <= set(last), f"no heartbeat from {sorted(set(live) - set(last))}"
    end = run.doc["sim_time"]
    for u in live:
        hb = last[u]
        assert hb.t >= end - 2 * HEARTBEAT_S * run.ts, f"{u} silent since t={hb.t:.1f}"
        assert hb.partition_version == want, f"{u} ends on {views[u]}, not {sorted(live)}: {views}"


def print_common(run: Run, title: str) -> None:
    d = run.doc
    print(
        f"\n[{title}] end {d['end_reason']} at t={d['sim_time']:.1f}s sim, "
        f"{d['wall_time']:.1f}s wall, coverage {100 * d['coverage']:.1f}%, "
        f"cells covered twice {run.covered_twice()}"
    )
    for c in d["convergence"]:
        print(
            f"  convergence: {c['cause']:<28} t={c['t']:6.1f}  members={','.join(c['members'])}"
            f"  converged_s={c['converged_s']}"
        )
    found = [
        f"{s['id']}:{s['found_by']}@{s['t_found']}" + ("(alerted)" if s["alerted"] else "")
        for s in d["survivors"]
        if s["found"]
    ]
    missed = [s["id"] for s in d["survivors"] if not s["found"]]
    print(f"  survivors found: {' '.join(found) or '-'}; not found: {' '.join(missed) or '-'}")
    print(f"  final partitions: {run.last_versions()}")


def assert_timeout_end(run: Run, timeout: float) -> None:
    """The mission ran to its fixed end (stop_early = false), not to some earlier one."""
    assert run.doc["end_reason"] == "timeout", run.doc["end_reason"]
    assert run.doc["sim_time"] == timeout, run.doc["sim_time"]
