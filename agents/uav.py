"""`swarm agent uav`: one UAV as a process, a thin shell around `swarm.uav`."""

from __future__ import annotations

import threading
import time

from agents.common import AgentContext, Clock, ErrorReporter, Inbox, follow_start, run_loop
from schemas.messages import Coverage, Message
from swarm import codec
from swarm import uav as sm
from swarm.coverage import from_runs, to_runs
from swarm.grid import Cell

POSE_PERIOD = 0.1
HEARTBEAT_PERIOD = 0.2
COVERAGE_PERIOD = 1.0


def main(ctx: AgentContext, stop: threading.Event) -> int:
    """Fly one UAV until stopped. Publishes pose 10 Hz, heartbeat 5 Hz, coverage 1 Hz (wall)."""
    k = ctx.keys
    clock = Clock(ctx.epoch, ctx.time_scale)
    inbox = Inbox()
    cfg = sm.UavConfig.from_scenario(ctx.scenario, ctx.ident)
    with ctx.open() as node:
        follow_start(node, k, clock, inbox)
        for expr in ("survivor/*/truth", "observer/*/alert", "uav/*/detection", "uav/*/coverage"):
            node.subscribe(f"{k.prefix}/{expr}", inbox.push)
        node.liveliness_token(k.alive("uav", ctx.ident))
        errors = ErrorReporter(node, k, ctx.ident, inbox)
        if not clock.wait_ready(stop):
            return 0 if stop.is_set() else 1
        state: sm.UavState | None = None
        pending: set[Cell] = set()
        last = {"pose": -1e9, "hb": -1e9, "cov": -1e9}
        seq = 0

        def send(msgs: list[Message]) -> None:
            for m in msgs:
                if isinstance(m, Coverage):
                    pending.update(from_runs(m.runs))
                else:
                    node.publish(k.for_message(m), codec.encode(m))

        def flush_coverage(t: float) -> None:
            if pending:
                cov = Coverage(uav=ctx.ident, t=t, runs=to_runs(pending))
                pending.clear()
                node.publish(k.coverage(ctx.ident), codec.encode(cov))

        def tick(t: float) -> None:
            nonlocal state, seq
            wall = time.monotonic()
            if state is None:
                state, out = sm.init(cfg, t)
                send(out)
            state, out = sm.step(state, sm.Inputs(messages=[m for _, m in inbox.drain()]), t)
            send(out)
            if wall - last["pose"] >= POSE_PERIOD * 0.99:
                last["pose"] = wall
                node.publish(k.pose(ctx.ident), codec.encode(sm.pose(state, t)))
            if wall - last["hb"] >= HEARTBEAT_PERIOD * 0.99:
                last["hb"] = wall
                seq += 1
                node.publish(k.heartbeat(ctx.ident), codec.encode(sm.heartbeat(state, t, seq)))
            if wall - last["cov"] >= COVERAGE_PERIOD:
                last["cov"] = wall
                flush_coverage(t)
            errors.tick(t)

        run_loop(stop, clock, ctx.rate, ctx.parent, tick)
        if state is not None:
            flush_coverage(state.t)
    return 0
