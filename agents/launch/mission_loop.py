"""The main loop of `swarm launch`: hand out the clock, follow the mission, decide its end.

Each tick (`TICK_S`) it feeds the tracker what was heard, fires the faults and
respawns that are due, prints what changed, notes deaths and asks the outcome
whether the mission is over. The Start goes out once, on a cached topic that
late joiners read, and once more with the end's sim time when the mission is over
(each repeat of it woke every agent's callback: 5 a second cost 233 agents 0.1 % of
a core each).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

import msgspec

from agents.launch.faults import Injector
from agents.launch.mission_report import Ending
from agents.launch.mission_watch import Listener, Presence
from agents.launch.progress import Tracker, status_line
from agents.launch.supervisor import Supervisor
from agents.network.sites import Sites
from agents.runtime.node import Node
from schemas.messages import EventKind, FaultEvent, Start
from schemas.scenario import Scenario
from swarm.evidence.convergence import Convergence
from swarm.wire import codec
from swarm.wire.keys import Keys

TICK_S = 0.1
# The epoch comes this long after the first Start (wall s): 0.3 s plus 8 ms per agent
# (measured: 134 agents on 2 cores took 0.7 s to turn the Start into first plans).
START_LEAD_S = 0.3
START_LEAD_PER_AGENT_S = 0.008


class MainLoop:
    """Follows the mission tick by tick until it ends or is stopped; says why in `ending`."""

    def __init__(
        self,
        scenario: Scenario,
        keys: Keys,
        time_scale: float,
        t_max: float,
        stop: threading.Event,
        tracker: Tracker,
        hearing: Listener,
        presence: Presence,
        injector: Injector,
        conv: Convergence,
        ending: Ending,
        event: Callable[[float, EventKind, str], None],
        notice: Callable[[FaultEvent], None],
        recording: Path | None,
        out: TextIO,
    ) -> None:
        self.sc, self.keys, self.stop, self.tracker = scenario, keys, stop, tracker
        self.ts, self.t_max = time_scale, t_max
        self.hearing, self.presence, self.injector, self.conv = hearing, presence, injector, conv
        self.sup: Supervisor = presence.sup
        self.ending = ending
        # The launcher's publishers: of its Events (respawn) and of its fault notices.
        self._event, self._notice = event, notice
        self.recording, self.out = recording, out
        self.tty = out.isatty()
        # The sites' radio, once started (None: one host).
        self.sites: Sites | None = None
        # Wall seconds from launch until every router held every token (None: no Start).
        self.setup_s: float | None = None

    def run(self, node: Node, agents: int, wall0: float) -> None:
        """Hand out the clock (to `agents` agents, through `node`) and follow the mission
        until it ends or we are stopped; `wall0`: when the launch began (monotonic s)."""
        # Every agent gets ready between the Start and the epoch (a UAV joins and plans, a
        # survivor says where it starts): on 2 cores that takes a few ms per agent.
        epoch = time.time() + START_LEAD_S + START_LEAD_PER_AGENT_S * agents
        self.setup_s = time.monotonic() - wall0
        start = Start(t=0.0, epoch=epoch, time_scale=self.ts, t_end=self.t_max)
        self.hearing.started.on_start(start)
        cache = self.keys.cache_of(self.keys.start)
        node.publish(self.keys.start, codec.encode(start), cache=cache)
        while not self.stop.is_set():
            if self._tick(epoch):
                # Say the mission is over: every agent stops acting at once (a UAV must not
                # judge the peers we are about to stop), and those started by hand elsewhere
                # stop on their own.
                end = msgspec.structs.replace(start, t_end=self.tracker.t)
                node.publish(self.keys.start, codec.encode(end), cache=cache)
                return
            time.sleep(TICK_S)
        self.ending.end_reason = "interrupted"

    def _tick(self, epoch: float) -> bool:
        """One round of the loop; True when the mission has ended."""
        tr = self.tracker
        tr.t = max(0.0, (time.time() - epoch) * self.ts)
        self.hearing.take()
        changed = self.injector.step(tr.t, time.time())
        for p in self.sup.respawn_due(time.time(), epoch):
            tr.lines.append(f"t={tr.t:7.1f}  launcher respawns {p.ident}")
            self._event(tr.t, "respawn", p.ident)
            changed.append(f"respawn {p.ident}")
        if changed:
            self.conv.expect("; ".join(changed), tr.t, self.presence.groups())
        for line in tr.lines:
            print(("\r\x1b[K" if self.tty else "") + line, file=self.out)
        tr.lines.clear()
        if self._watch():
            return True
        if self.tty:
            alive = sum(1 for u in self.sc.uavs if u.id in self.presence.tokens)
            line = status_line(tr, len(self.sc.survivors), alive, len(self.sc.uavs))
            self.out.write("\r\x1b[K" + line)
            self.out.flush()
        return self._ended()

    def _watch(self) -> bool:
        """Note deaths; True if one ends the mission (any agent but the noise and recorder)."""
        t = self.tracker.t
        if self.sites is not None and not self.sites.alive():
            self.ending.code = 1
            self.ending.end_reason = "agent_died"
            self.ending.reason_line = f"the sites' radio died (see {self.sites.log_path})"
            return True
        respawning, died = self.sup.watch(time.time())
        for p in respawning:
            delay = self.sup.respawn_delay[p.ident]
            self.tracker.lines.append(f"t={t:7.1f}  {p.ident} died; respawn in {delay:g}s")
            # On the record as a fault, as a kill would be: its peers will say they lost it.
            self._notice(FaultEvent(t=t, action="died", agent=p.ident))
        if not died:
            return False
        dead = died[0]
        self.ending.code = 1
        if dead.kind == "noise":
            dead.expected_exit = True
            self.ending.reason_line = f"the noise agent died (see {dead.log_path})"
        elif dead.kind == "router":
            # Its clients fail over to the other routers: go on, and say so at the end.
            dead.expected_exit = True
            self.ending.reason_line = f"router {dead.ident} died unexpectedly (see {dead.log_path})"
            print(f"{dead.ident} died: its clients fail over to the other routers", file=self.out)
        elif dead.kind == "viewer":
            # Nobody needs the live view: go on, and say so at the end.
            dead.expected_exit = True
            self.ending.reason_line = f"the live view died unexpectedly (see {dead.log_path})"
            print(f"viewer died: the live view is gone (see {dead.log_path})", file=self.out)
        elif dead.kind == "recorder":
            # The swarm does not need the recorder: go on, and say so at the end.
            dead.expected_exit = True
            self.ending.reason_line = f"the recorder died unexpectedly (see {dead.log_path})"
            print(f"recorder died: {self.recording} ends at its last flush", file=self.out)
        else:
            self.ending.end_reason = "agent_died"
            self.ending.reason_line = f"agent {dead.ident} died unexpectedly (see {dead.log_path})"
            return True
        return False

    def _ended(self) -> bool:
        """Whether the outcome ends the mission; at a timeout the sim time stops at the end."""
        tr = self.tracker
        reason = tr.outcome.end_reason(tr.t, self.t_max, self.presence.up())
        if reason is None:
            return False
        self.ending.end_reason = reason
        if reason == "timeout":
            tr.t = self.t_max
        return True
