"""A sim run's bus log as a recording: what the recorder would have written, had the
agents run as processes.

The sim's log (`swarm.sim.mission.run(keep_log=True)`) holds everything the agents
publish but their poses, which a UAV process samples from its track itself: here they
are sampled from each UAV's plan in force. Used by the tests that need a real
recording without processes, and by `bench/scene.py`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from mcapio.recording import RecordingWriter
from schemas.messages import Message, Plan, Pose
from swarm.space.motion import track_of
from swarm.wire import codec
from swarm.wire.keys import Keys


def poses_on_plans(
    log: Iterable[tuple[float, Message]],
    altitude: Mapping[str, float],
    t_end: float,
    dt: float,
    dead: Mapping[str, float] | None = None,
) -> list[Pose]:
    """Every `dt` s from 0 to t_end, each UAV's position on its plan in force (the latest
    whose t_start has come); none of a UAV after its death (`dead`: UAV -> sim t), as a
    killed process publishes none."""
    plans: dict[str, list[Plan]] = {}
    for _, m in log:
        if isinstance(m, Plan):
            plans.setdefault(m.uav, []).append(m)
    out: list[Pose] = []
    n = int(t_end / dt + 1e-9)
    for uid, ps in plans.items():
        tracks = [track_of(p) for p in ps]
        for k in range(n + 1):
            t = k * dt
            if dead is not None and t > dead.get(uid, math.inf):
                break
            idx = max((i for i, p in enumerate(ps) if p.t_start <= t), default=0)
            x, y = tracks[idx].at(t)
            out.append(
                Pose(
                    uav=uid,
                    t=t,
                    x=x,
                    y=y,
                    z=altitude[uid],
                    yaw=tracks[idx].heading(t),
                    mode=ps[idx].mode,
                )
            )
    return out


def in_time_order(*parts: Iterable[tuple[float, Message]]) -> list[tuple[float, Message]]:
    """The parts' messages merged by time; at equal times, in the order the parts come."""
    return sorted((e for part in parts for e in part), key=lambda e: e[0])


def record(writer: RecordingWriter, keys: Keys, t: float, msg: Message, epoch_ns: int = 0) -> None:
    """One message, as the recorder writes it: on its key's channel, logged at the epoch
    plus t and published at the sender's sim time."""
    writer.write(
        keys.for_message(msg),
        type(msg).__name__,
        codec.encode(msg),
        log_ns=epoch_ns + int(round(t * 1e9)),
        publish_ns=int(round(float(getattr(msg, "t", t)) * 1e9)),
    )
