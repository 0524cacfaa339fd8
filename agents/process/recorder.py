"""`swarm agent recorder`: write every message of a mission to MCAP, plus the derived channels.

A `Tap` queues (key, bytes, receive time) off zenoh's channels; the main loop
writes. The file is flushed twice a second, so a SIGKILLed recorder loses at most
the last half second; a clean stop writes the summary and index.
"""

from __future__ import annotations

import resource
import sys
import threading
import time
from pathlib import Path

from agents.runtime.common import (
    AgentContext,
    Clock,
    ErrorReporter,
    Inbox,
    Tap,
    follow_start,
    linger,
    orphan_done,
)
from mcapio.recording import RecordingWriter
from schemas.messages import Liveliness, Start
from swarm.mission.scenario import to_json
from swarm.view.derived import Derived, Out

FLUSH_PERIOD = 0.5
LOOP_PERIOD = 0.05


def main(ctx: AgentContext, stop: threading.Event, out: Path, scenario_text: str) -> int:
    """Record until stopped; returns 0 after writing the summary."""
    k = ctx.keys
    clock = Clock(ctx.epoch, ctx.time_scale)
    inbox = Inbox.for_mission(ctx, clock)
    derived = Derived(ctx.scenario, k)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("wb") as stream, ctx.open() as node:
        writer = RecordingWriter(stream)
        # The file as written, and as loaded (local metres, named files read in).
        resolved = to_json(ctx.scenario)
        writer.metadata(
            "scenario",
            {
                "toml": scenario_text,
                "json": resolved.decode(),
                "mission": k.mission,
                "recorder": ctx.ident,
            },
        )
        writer.flush()

        follow_start(node, k, clock, inbox)
        tap = Tap(node, k)
        node.liveliness_token(k.alive("recorder", ctx.ident))
        # `swarm view --mission M` learns the scenario here (or from the launcher).
        node.queryable(k.scenario, lambda key, payload: resolved)
        errors = ErrorReporter(node, k, ctx.ident, inbox)
        last_flush = time.monotonic()

        def put(outs: list[Out], log_ns: int, t: float) -> None:
            for o in outs:
                writer.write(o.topic, o.schema, o.data, log_ns, int(t * 1e9))

        def drain() -> None:
            for key, msg, data, log_ns in tap.messages(clock, inbox):
                t = getattr(msg, "t", 0.0)
                publish_ns = 0 if isinstance(msg, Liveliness) else int(t * 1e9)
                writer.write(key, type(msg).__name__, data, log_ns, publish_ns)
                if isinstance(msg, Start):
                    if not clock.on_start(msg):
                        inbox.count("stale")
                        continue
                    inbox.retime(clock.time_scale)
                put(derived.take(msg, log_ns), log_ns, max(clock.now_or_none() or 0.0, 0.0))

        while not stop.is_set() and not orphan_done(ctx.parent, clock, linger(ctx)):
            drain()
            now = time.monotonic()
            t = max(clock.now(), 0.0) if clock.epoch is not None else 0.0
            log_ns = time.time_ns()
            put(derived.tick(now, t, log_ns), log_ns, t)
            if now - last_flush >= FLUSH_PERIOD:
                last_flush = now
                writer.flush()
            errors.tick(t)
            stop.wait(LOOP_PERIOD)
        tap.close()
        drain()
        writer.finish()
    usage = resource.getrusage(resource.RUSAGE_SELF)
    print(
        f"recorder: {writer.count} messages, {writer.bytes} message bytes, "
        f"{out.stat().st_size} file bytes, {inbox.error_total()} dropped {dict(inbox.counts())}, "
        f"cpu {usage.ru_utime + usage.ru_stime:.2f} s -> {out}",
        file=sys.stderr,
    )
    return 0
