"""`swarm.verify.check_log`: in-process missions, checked in memory as recordings are.

The scale scenario (20 UAVs, 20 survivors, 30 observers on 600 m), some survivors
starting inside a UAV's footprint: the sim ticks every 0.25 s, so a UAV hears of a
survivor one tick after it appears and finds it then, not at t=0 (`tick_s`).
"""

from __future__ import annotations

import msgspec

from schemas.scenario import Fault
from swarm.scenario import parse
from swarm.sim.mission import run
from swarm.verify import check_log
from tests.unit.conftest import ROOT

SCALE_20 = ROOT / "launch" / "scale_20uav.toml"
TICK_S = 0.25


def test_a_20_uav_sim_mission_keeps_every_promise() -> None:
    sc = parse(SCALE_20.read_text(), "scale_20uav")
    res = run(sc, dt=TICK_S, keep_log=True)
    assert res.log is not None
    v = check_log(res.log, sc, TICK_S)
    assert v.ok, [x.line() for x in v.violations]
    assert v.checked["detection"] == len(res.found) > 0
    assert v.checked["alert"] > 0 and v.checked["nothing_lost"] > 0


def test_a_20_uav_sim_mission_with_kills_keeps_every_promise() -> None:
    sc = parse(SCALE_20.read_text(), "scale_20uav")
    sc = msgspec.structs.replace(sc, stop_early=False, timeout=min(sc.timeout, 120.0))
    kills = [Fault(kind="kill", agent=f"uav{k}", t=10.0 * k) for k in (2, 5, 7)]
    res = run(sc, dt=TICK_S, keep_log=True, faults=kills)
    assert res.log is not None
    v = check_log(res.log, sc, TICK_S)
    assert v.ok, [x.line() for x in v.violations]
    assert [f.split(" @")[0] for f in v.faults] == ["kill uav2 0", "kill uav5 0", "kill uav7 0"]
    # Every other UAV said it lost each of the three, and each loss was explained.
    assert v.checked["loss"] == 19 + 18 + 17
