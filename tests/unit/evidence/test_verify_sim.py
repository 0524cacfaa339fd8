"""`swarm.evidence.verify.check_log`: in-process missions, checked in memory as recordings are.

The scale scenario (20 UAVs, 20 survivors, 30 observers on 600 m), some survivors
starting inside a UAV's footprint: the sim ticks every 0.25 s, so a UAV hears of a
survivor one tick after it appears and finds it then, not at t=0 (`tick_s`).
"""

from __future__ import annotations

import os
import random

import msgspec

from schemas.scenario import Fault, Scenario
from swarm.evidence.verify import check_log
from swarm.mission.scenario import fault_overlap, parse
from swarm.sim.mission import run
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


PAPER_5UAV = ROOT / "launch" / "paper_5uav.toml"
FUZZ_SEED = int(os.environ.get("SAR_FUZZ_SEED", "20261217"))
FUZZ_RUNS = 24


def fuzzed(seed: int) -> tuple[Scenario, list[Fault]]:
    """The paper's 5-UAV mission with turning survivors, some respawning UAVs, either
    after-find rule, and up to three kills, freezes (0.5 to 4 s wall) or cuts at random
    (no two freezes or cuts of one UAV at once)."""
    rng = random.Random(seed)
    base = parse(PAPER_5UAV.read_text(), "paper_5uav")
    survivors = [
        msgspec.structs.replace(
            v, turn_deg=rng.choice([0.0, 30.0, 60.0]), turn_every=rng.choice([2.0, 5.0])
        )
        for v in base.survivors
    ]
    uavs = [
        msgspec.structs.replace(
            u, respawn=rng.random() < 0.5, after_find=rng.choice(["resume", "return"])
        )
        for u in base.uavs
    ]
    sc = msgspec.structs.replace(
        base, survivors=survivors, uavs=uavs, seed=seed, stop_early=False, timeout=150.0
    )
    faults: list[Fault] = []
    for _ in range(rng.randint(0, 3)):
        kind = rng.choice(["kill", "freeze", "cut"])
        fault = Fault(
            kind=kind,  # type: ignore[arg-type]
            agent=rng.choice(base.uavs).id,
            t=round(rng.uniform(2.0, 100.0), 2),
            duration=0.0 if kind == "kill" else round(rng.uniform(0.5, 4.0), 2),
        )
        # One freeze or cut of an agent at a time (the launcher refuses overlaps).
        if fault_overlap([*faults, fault], sc.time_scale) is None:
            faults.append(fault)
    return sc, faults


def test_random_faults_keep_every_promise() -> None:
    """Every fuzzed mission keeps every promise (set SAR_FUZZ_SEED to try other draws)."""
    print(f"SAR_FUZZ_SEED={FUZZ_SEED}")
    broken = []
    for k in range(FUZZ_RUNS):
        sc, faults = fuzzed(FUZZ_SEED + k)
        res = run(sc, dt=TICK_S, keep_log=True, faults=faults)
        assert res.log is not None
        v = check_log(res.log, sc, TICK_S)
        if not v.ok:
            what = [(f.kind, f.agent, f.t, f.duration) for f in faults]
            broken.append(f"seed {FUZZ_SEED + k} {what}: {[x.line() for x in v.violations][:3]}")
    assert not broken, "\n".join(broken)
