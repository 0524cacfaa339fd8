"""Teams of 20 and 50 UAVs, as many survivors and 30 observers, each its own process, on
two routers.

Judged by the recording: no UAV ever declares a peer lost (nothing is killed, so
any loss is false), the UAVs all agree on the one partition, and every alerted
survivor is found.
"""

from __future__ import annotations

import os
from pathlib import Path

from mcapio import recording as fmt
from schemas.messages import MembershipChange, Partition
from swarm.tools.inspect import outcome

from .conftest import LAUNCH, run_launch


def _mission(n: int, tmp_path: Path, time_scale: float) -> None:
    mission = f"scale{n}_{os.getpid()}"
    doc, proc = run_launch(
        LAUNCH / f"scale_{n}uav.toml",
        tmp_path,
        "--mission",
        mission,
        "--time-scale",
        repr(time_scale),
        "--timeout",
        "300",
        "--no-report",
        timeout=900.0,
    )
    with Path(doc["recording"]).open("rb") as f:
        rec = fmt.read(f)
    lost = [m for r in rec.records if isinstance(m := r.message, MembershipChange) and m.lost]
    versions = {r.message.version for r in rec.records if isinstance(r.message, Partition)}
    rows = outcome(rec).survivors()
    alerted = [s for s in rows if s.alerted]
    missing = [s.id for s in alerted if not s.found]
    print(
        f"\n[{n} UAVs] up in {doc['setup_s']}s wall; end {doc['end_reason']} at "
        f"t={doc['sim_time']}; {len(rec.records)} messages; false losses {len(lost)}; partition "
        f"versions {len(versions)}; found {len(alerted) - len(missing)}/{len(alerted)} alerted "
        f"(last find t={max((s.t_found or 0.0) for s in alerted):.1f})"
    )
    assert not lost, lost[:5]
    assert len(versions) == 1, versions
    # The first 30 survivors have an observer each to report them; others may be seen.
    assert len(alerted) >= min(n, 30)
    assert not missing, f"alerted but not found: {missing}"


def test_20_uavs_20_survivors_30_observers_without_a_false_loss(tmp_path: Path) -> None:
    # At time scale 1 all 74 processes run for a while (the finds take about 45 s).
    _mission(20, tmp_path, 1.0)


def test_50_uavs_50_survivors_30_observers_without_a_false_loss(tmp_path: Path) -> None:
    _mission(50, tmp_path, 2.0)
