"""A real mission recording made without processes: the in-process sim, written to MCAP in memory.

The sim's bus log holds everything the agents publish except poses (a UAV
agent samples those itself), so poses are synthesised here by sampling each
UAV's plan in force every `pose_dt` sim seconds, as `swarm.uav.pose` would.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

from mcapio.recording import Recording, RecordingWriter, read
from schemas.messages import Heartbeat, Message, Partition, Plan, Pose
from swarm.mission.scenario import parse
from swarm.sim.mission import run
from swarm.sim.result import SimResult
from swarm.space.motion import track_of
from swarm.wire import codec
from swarm.wire.keys import Keys

ROOT = Path(__file__).resolve().parents[2]
PAPER_5UAV = ROOT / "launch" / "paper_5uav.toml"
EPOCH_NS = 1_700_000_000 * 10**9


@dataclass
class SimRecording:
    """The recording read back, and what went into it."""

    rec: Recording
    result: SimResult
    poses: list[Pose]
    log: list[tuple[float, Message]]


def synth_poses(
    log: list[tuple[float, Message]],
    altitude: dict[str, float],
    t_end: float,
    dt: float = 0.5,
    dead: dict[str, float] | None = None,
) -> list[Pose]:
    """Every `dt` s from 0 to t_end, each UAV's position on the plan in force (latest
    t_start); none of a UAV after its death (`dead`: UAV -> sim t), as a killed process
    publishes none."""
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


def make(
    path: Path = PAPER_5UAV,
    text: str | None = None,
    with_scenario: bool = True,
    kills: dict[str, float] | None = None,
) -> SimRecording:
    """Run the scenario in `path` (or `text` in its place) and record it as the recorder would."""
    toml = path.read_text() if text is None else text
    scenario = parse(toml.encode(), path.stem)
    result = run(scenario, keep_log=True, kills=kills)
    assert result.log is not None
    log = list(result.log)
    altitude = {u.id: u.altitude for u in scenario.uavs}
    poses = synth_poses(log, altitude, result.t_end, dead=dict(kills or {}))
    first_version = next(m.version for _, m in log if isinstance(m, Partition))
    beats: list[tuple[float, Message]] = [
        (
            0.0,
            Heartbeat(
                uav=u.id,
                t=0.0,
                mode="lawnmower",
                battery=1.0,
                home=u.home,
                partition_version=first_version,
            ),
        )
        for u in scenario.uavs
    ]
    merged = sorted(beats + log + [(p.t, p) for p in poses], key=lambda e: e[0])
    keys = Keys(scenario.mission or path.stem)
    buf = io.BytesIO()
    writer = RecordingWriter(buf)
    if with_scenario:
        writer.metadata("scenario", {"toml": toml, "mission": path.stem, "path": str(path)})
    for t, msg in merged:
        writer.write(
            keys.for_message(msg),
            type(msg).__name__,
            codec.encode(msg),
            log_ns=EPOCH_NS + int(round(t * 1e9)),
            publish_ns=int(round(float(getattr(msg, "t", t)) * 1e9)),
        )
    writer.finish()
    buf.seek(0)
    return SimRecording(read(buf), result, poses, log)
