"""`swarm agent noise`: flood a mission's keys with seeded junk at a given rate.

A test and benchmark tool, not part of a mission: it holds no liveliness token
and no certificate of its own. It listens to the mission so that it can replay
real messages once they are stale, and prints what it sent as JSON at the end.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Sequence

from agents.runtime.common import AgentContext, Clock, Inbox, follow_start, linger, orphan_done
from swarm.wire.noise import KINDS, Captured, Noise
from swarm.wire.validate import Limits

TICK_S = 0.01
# Catch up at most this much after a stall, so a frozen flooder does not burst.
MAX_BURST_S = 0.1
CAPTURE = 5000


def main(
    ctx: AgentContext,
    stop: threading.Event,
    rate: float,
    seed: int,
    kinds: Sequence[str] = KINDS,
    duration: float | None = None,
) -> int:
    """Send `rate` payloads per wall second until stopped (or for `duration` wall s)."""
    k = ctx.keys
    limits = Limits.for_scenario(ctx.scenario, ctx.time_scale)
    noise = Noise(ctx.scenario, k, seed=seed, kinds=kinds, limits=limits)
    clock = Clock(ctx.epoch, ctx.time_scale)
    inbox = Inbox.for_mission(ctx, clock)
    captured: deque[Captured] = deque(maxlen=CAPTURE)
    sent: Counter[str] = Counter()
    errors = 0
    with ctx.open() as node:
        follow_start(node, k, clock, inbox)

        def on_sample(key: str, payload: bytes) -> None:
            # Only real traffic is worth replaying: our own junk fails the check.
            msg = inbox.accept(key, payload)
            if msg is not None:
                captured.append((float(getattr(msg, "t", 0.0)), key, payload))

        node.subscribe(k.all, on_sample)
        wall0 = time.monotonic()
        done = 0
        while not stop.is_set() and not orphan_done(ctx.parent, clock, linger(ctx)):
            now = time.monotonic()
            elapsed = now - wall0
            if duration is not None and elapsed >= duration:
                break
            target = int(rate * elapsed)
            # Behind after a stall (or a slow put): skip the backlog rather than burst.
            done = max(done, target - int(rate * MAX_BURST_S))
            t_now = clock.now_or_none()
            snapshot = list(captured) if target > done and "replay" in kinds else []
            while done < target:
                kind = noise.rng.choice(list(noise.kinds))
                key, payload = noise.make(kind, t_now, snapshot)
                try:
                    node.put(key, payload)
                    sent[kind] += 1
                except Exception:  # noqa: BLE001 - a refused put is counted, not fatal
                    errors += 1
                done += 1
            stop.wait(TICK_S)
        wall = time.monotonic() - wall0
    total = sum(sent.values())
    report = {
        "mission": k.mission,
        "seed": seed,
        "target_rate": rate,
        "sent": total,
        "wall_s": round(wall, 3),
        "rate": round(total / wall, 1) if wall > 0 else 0.0,
        "by_kind": dict(sorted(sent.items())),
        "put_errors": errors,
        "captured_for_replay": len(captured),
        "heard_start": clock.epoch is not None,
    }
    print(json.dumps(report), flush=True)
    print(
        f"noise: {total} payloads in {wall:.1f} s ({report['rate']} msg/s, seed {seed})",
        file=sys.stderr,
    )
    return 0
