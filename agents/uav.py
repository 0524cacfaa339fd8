"""`swarm agent uav`: one UAV as a process, a thin shell around `swarm.uav`.

Membership comes from the peers' liveliness tokens and heartbeats (wall time);
a change re-partitions the area through the state machine. The UAV serves what
it knows on a queryable, and asks its peers the same when it (re)starts.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque

from agents.common import AgentContext, Clock, ErrorReporter, Inbox, follow_start, run_loop
from schemas.messages import Alert, Coverage, Detection, Event, Heartbeat, Message, MissionState
from swarm import codec
from swarm import uav as sm
from swarm.coverage import from_runs, to_runs
from swarm.grid import Cell
from swarm.membership import Membership, describe

POSE_PERIOD = 0.1
HEARTBEAT_PERIOD = 0.2
COVERAGE_PERIOD = 1.0
# Deltas are lossy across a cut: now and then send everything this UAV has covered.
COVERAGE_FULL_PERIOD = 5.0
STATE_QUERY_TIMEOUT = 1.0
# Starting later than this (wall s after the epoch) means joining a running mission.
LATE_JOIN_T = 1.0
JOIN_WAIT_S = 5.0


def main(ctx: AgentContext, stop: threading.Event) -> int:
    """Fly one UAV until stopped. Publishes pose 10 Hz, heartbeat 5 Hz, coverage 1 Hz (wall)."""
    k = ctx.keys
    clock = Clock(ctx.epoch, ctx.time_scale)
    inbox = Inbox.for_mission(ctx, clock)
    # What can change a decision now: decide at once rather than at the next tick.
    inbox.wake_on = (Alert, Detection)
    cfg = sm.UavConfig.from_scenario(ctx.scenario, ctx.ident)
    roster = frozenset(u.id for u in ctx.scenario.uavs)
    tokens: deque[tuple[str, bool, float]] = deque()
    holder: dict[str, sm.UavState] = {}
    lock = threading.Lock()
    with ctx.open() as node:
        follow_start(node, k, clock, inbox)
        for expr in (
            "survivor/*/truth",
            "observer/*/alert",
            "uav/*/detection",
            "uav/*/coverage",
            "uav/*/heartbeat",
        ):
            node.subscribe(f"{k.prefix}/{expr}", inbox.push)

        def on_token(key: str, up: bool) -> None:
            tokens.append((key.rsplit("/", 1)[-1], up, time.time()))
            inbox.wake.set()

        node.watch_liveliness(k.alive_all("uav"), on_token)

        def serve_state(key: str, payload: bytes | None) -> bytes | None:
            with lock:
                state = holder.get("s")
                return None if state is None else codec.encode(sm.mission_state(state, state.t))

        node.queryable(k.state(ctx.ident), serve_state)
        node.liveliness_token(k.alive("uav", ctx.ident))
        errors = ErrorReporter(node, k, ctx.ident, inbox)
        if not clock.wait_ready(stop):
            return 0 if stop.is_set() else 1
        members = Membership(ctx.ident, roster, ctx.scenario.heartbeat_timeout, time.time())
        pending: set[Cell] = set()
        mine: set[Cell] = set()  # everything this UAV has covered, resent to peers coming back
        last = {
            "pose": -1e9,
            "hb": -1e9,
            "cov": -1e9,
            "full": time.monotonic(),
            "tick": time.time(),
        }
        seq = 0

        def send(msgs: list[Message]) -> None:
            for m in msgs:
                if isinstance(m, Coverage):
                    cells = from_runs(m.runs)
                    pending.update(cells)
                    mine.update(cells)
                    continue
                if isinstance(m, Event):
                    print(f"t={m.t:.1f} {m.kind} {m.detail}", file=sys.stderr, flush=True)
                node.publish(k.for_message(m), codec.encode(m))

        def flush_coverage(t: float) -> None:
            if pending:
                cov = Coverage(uav=ctx.ident, t=t, runs=to_runs(pending))
                pending.clear()
                node.publish(k.coverage(ctx.ident), codec.encode(cov))

        def query_state() -> list[Message]:
            prior: list[Message] = []
            for key, payload in node.get(f"{k.prefix}/state/*", timeout_s=STATE_QUERY_TIMEOUT):
                if key == k.state(ctx.ident):
                    continue
                msg = inbox.accept(key, payload)
                if isinstance(msg, MissionState):
                    prior.append(msg)
            return prior

        def start(t: float) -> sm.UavState:
            """Join: who holds a token now, and what do the peers know already?

            A UAV that starts into a running mission (a respawn) waits until a peer
            answers, so that it does not begin as a team of one that re-flies everything.
            """
            late = t > LATE_JOIN_T * ctx.time_scale
            deadline = time.monotonic() + (JOIN_WAIT_S if late else 0.0)
            while True:
                holders = node.alive(k.alive_all("uav"), timeout_s=STATE_QUERY_TIMEOUT)
                prior = query_state()
                if prior or not late or time.monotonic() > deadline or stop.is_set():
                    break
                stop.wait(0.1)
            for key in holders:
                members.token(key.rsplit("/", 1)[-1], True)
            for peer in roster - {ctx.ident}:
                members.tokens.setdefault(peer, False)
            members.current = members.alive(time.time())
            state, out = sm.init(cfg, t, alive=members.current, prior=prior)
            if late:
                detail = (
                    f"state from {len(prior)} peers, members={','.join(sorted(members.current))}"
                )
                out.append(Event(agent=ctx.ident, t=t, kind="rejoin", detail=detail))
            send(out)
            return state

        def tick(t: float) -> None:
            nonlocal seq
            wall_now = time.time()
            if wall_now - last["tick"] > members.timeout:
                members.woke(wall_now)
            last["tick"] = wall_now
            if "s" not in holder:
                first = start(t)
                with lock:
                    holder["s"] = first
            state = holder["s"]
            stamped = inbox.drain_stamped()
            msgs = [m for _, m, _ in stamped]
            # Tokens and heartbeats in the order they arrived, with their receive times.
            for _, m, received in stamped:
                if isinstance(m, Heartbeat):
                    members.heartbeat(m.uav, received)
            while tokens:
                members.token(*tokens.popleft())
            alive, lost, back = members.update(wall_now)
            if back:
                # Coverage deltas sent while they could not hear us are lost: send it all again.
                pending.update(mine)
                last["cov"] = -1e9
            if alive is not None:
                detail = f"{describe(lost, back)} members={','.join(sorted(alive))}"
                send([Event(agent=ctx.ident, t=t, kind="membership", detail=detail)])
            with lock:
                state, out = sm.step(state, sm.Inputs(messages=msgs, alive=alive), t)
            send(out)
            wall = time.monotonic()
            if wall - last["pose"] >= POSE_PERIOD * 0.99:
                last["pose"] = wall
                node.publish(k.pose(ctx.ident), codec.encode(sm.pose(state, t)))
            if wall - last["hb"] >= HEARTBEAT_PERIOD * 0.99:
                last["hb"] = wall
                seq += 1
                node.publish(k.heartbeat(ctx.ident), codec.encode(sm.heartbeat(state, t, seq)))
            if wall - last["full"] >= COVERAGE_FULL_PERIOD:
                last["full"] = wall
                pending.update(mine)
            if wall - last["cov"] >= COVERAGE_PERIOD:
                last["cov"] = wall
                flush_coverage(t)
            errors.tick(t)

        run_loop(stop, clock, ctx.rate, ctx.parent, tick, inbox.wake)
        if "s" in holder:
            flush_coverage(holder["s"].t)
    return 0
