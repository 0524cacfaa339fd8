"""A real mission recording made without processes: the in-process sim, written to MCAP in memory.

The sim's bus log, a first heartbeat per UAV, and poses sampled every POSE_DT sim
seconds from each UAV's plan in force (`mcapio.sim_log`), written as the recorder
would and read back.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

from mcapio.recording import Recording, RecordingWriter, read
from mcapio.sim_log import in_time_order, poses_on_plans, record
from schemas.messages import Heartbeat, Message, Partition, Pose
from swarm.mission.scenario import parse
from swarm.sim.mission import run
from swarm.sim.result import SimResult
from swarm.wire.keys import Keys

ROOT = Path(__file__).resolve().parents[2]
PAPER_5UAV = ROOT / "launch" / "paper_5uav.toml"
EPOCH_NS = 1_700_000_000 * 10**9
POSE_DT = 0.5


@dataclass
class SimRecording:
    """The recording read back, and what went into it."""

    rec: Recording
    result: SimResult
    poses: list[Pose]
    log: list[tuple[float, Message]]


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
    poses = poses_on_plans(log, altitude, result.t_end, POSE_DT, dead=dict(kills or {}))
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
    merged = in_time_order(beats, log, [(p.t, p) for p in poses])
    keys = Keys(scenario.mission or path.stem)
    buf = io.BytesIO()
    writer = RecordingWriter(buf)
    if with_scenario:
        writer.metadata("scenario", {"toml": toml, "mission": path.stem, "path": str(path)})
    for t, msg in merged:
        record(writer, keys, t, msg, EPOCH_NS)
    writer.finish()
    buf.seek(0)
    return SimRecording(read(buf), result, poses, log)
