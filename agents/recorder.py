"""`swarm agent recorder`: write every message of a mission to MCAP, plus a Foxglove `/scene`.

Callbacks only queue (key, bytes, receive time); the main loop writes. The file
is flushed twice a second, so a SIGKILLed recorder loses at most the last half
second; a clean stop writes the summary and index.
"""

from __future__ import annotations

import resource
import sys
import threading
import time
from collections import deque
from pathlib import Path

from agents.common import (
    AgentContext,
    Clock,
    ErrorReporter,
    Inbox,
    follow_start,
    linger,
    orphan_done,
    subscribe,
)
from agents.recording import RecordingWriter
from schemas.foxglove import SCENE_SCHEMA, SCENE_TOPIC
from schemas.messages import Liveliness, Start
from swarm import codec
from swarm.keys import TOPICS
from swarm.scene import SceneBuilder
from swarm.scene import encode as encode_scene

FLUSH_PERIOD = 0.5
SCENE_PERIOD = 0.2
LOOP_PERIOD = 0.05


def main(ctx: AgentContext, stop: threading.Event, out: Path, scenario_text: str) -> int:
    """Record until stopped; returns 0 after writing the summary."""
    k = ctx.keys
    queue: deque[tuple[str, bytes, int]] = deque()
    clock = Clock(ctx.epoch, ctx.time_scale)
    inbox = Inbox.for_mission(ctx, clock)
    scene = SceneBuilder(ctx.scenario)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("wb") as stream, ctx.open() as node:
        writer = RecordingWriter(stream)
        writer.metadata(
            "scenario", {"toml": scenario_text, "mission": k.mission, "recorder": ctx.ident}
        )
        writer.flush()

        def on_sample(key: str, payload: bytes) -> None:
            queue.append((key, payload, time.time_ns()))

        def on_best_effort(key: str, payload: bytes) -> None:
            if not k.cache_of(key):  # durable topics come through their own subscribers
                queue.append((key, payload, time.time_ns()))

        def on_alive(key: str, alive: bool) -> None:
            msg = Liveliness(t=time.time(), key=key, alive=alive)
            queue.append((key, codec.encode(msg), time.time_ns()))

        follow_start(node, k, clock, inbox)
        node.subscribe(k.all, on_best_effort)
        subscribe(node, k, [t.kind for t in TOPICS if t.durable], on_sample)
        node.watch_liveliness(k.all_alive, on_alive)
        node.liveliness_token(k.alive("recorder", ctx.ident))
        errors = ErrorReporter(node, k, ctx.ident, inbox)
        last_flush = last_scene = time.monotonic()

        def drain() -> None:
            while queue:
                key, data, log_ns = queue.popleft()
                # Liveliness records are made here; everything else came off the bus.
                msg = (
                    codec.decode_as(Liveliness, data)
                    if k.is_alive(key)
                    else inbox.accept(key, data)
                )
                if msg is None:
                    continue
                t = getattr(msg, "t", 0.0)
                publish_ns = 0 if isinstance(msg, Liveliness) else int(t * 1e9)
                writer.write(key, type(msg).__name__, data, log_ns, publish_ns)
                if isinstance(msg, Start):
                    if not clock.on_start(msg):
                        inbox.count("stale")
                        continue
                    inbox.retime(clock.time_scale)
                scene.take(msg)

        while not stop.is_set() and not orphan_done(ctx.parent, clock, linger(ctx)):
            drain()
            now = time.monotonic()
            t = max(clock.now(), 0.0) if clock.epoch is not None else 0.0
            if now - last_scene >= SCENE_PERIOD:
                last_scene = now
                log_ns = time.time_ns()
                writer.write(
                    SCENE_TOPIC,
                    SCENE_SCHEMA,
                    encode_scene(scene.update(log_ns, t)),
                    log_ns,
                    int(t * 1e9),
                )
            if now - last_flush >= FLUSH_PERIOD:
                last_flush = now
                writer.flush()
            errors.tick(t)
            stop.wait(LOOP_PERIOD)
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
