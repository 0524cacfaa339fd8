"""Junk on the bus: a mission flooded by `swarm agent noise` flies as if it were not there.

Each flood is seeded (the seed is printed). The noise agent reports the rate it sent at;
the agents' `dropped` Events in the recording show what each receiver refused, and why.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from agents.runtime.node import free_port
from mcapio import recording as fmt
from schemas.foxglove import DERIVED_TOPICS
from schemas.messages import Dropped, Start
from swarm.evidence.notices import change_text
from swarm.wire.keys import Keys
from swarm.wire.validate import sender_of
from tests.integration.conftest import (
    LAUNCH,
    copy_scenario,
    start_launch,
    verified,
    wait_for_agents,
)

from .conftest import (
    HIDE_S4,
    RESUME,
    TIME_SCALE,
    Run,
    assert_agreement,
    assert_timeout_end,
    ends_at,
    launch,
)

END = 200.0
SEED = int(os.environ.get("SWARM_TEST_SEED", "6"))
RATE = 2000.0
UAVS = {"uav1", "uav2", "uav3", "uav4", "uav5"}
SERVICES = {"launcher", "recorder"}


def found(run: Run) -> set[str]:
    return {s["id"] for s in run.doc["survivors"] if s["found"]}


def lost_events(run: Run) -> list[str]:
    out = []
    for r in run.changes():
        if r.message.lost:
            out.append(f"{r.message.uav} t={r.message.t:.1f} {change_text(r.message)}")
    return out


def last_drops(run: Run) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for r in run.rec.messages(Dropped):
        assert isinstance(r.message, Dropped)
        out[r.message.agent] = {"total": r.message.total, **r.message.counts}
    return out


def test_paper_mission_under_a_2000_msg_s_flood(tmp_path: Path) -> None:
    print(f"\nseed={SEED}")
    # Both run to the same fixed end (the sweep is over by about t=130), so that what each
    # covered and found is compared at the same time, not at whenever each happened to stop.
    path = copy_scenario(tmp_path, "paper_5uav.toml", {**RESUME, **ends_at(END)}, "noise5")
    base = launch(path, tmp_path / "base", "noise_base", *HIDE_S4)
    noisy = launch(
        path,
        tmp_path / "noisy",
        "noise_flood",
        "--noise",
        repr(RATE),
        "--noise-seed",
        str(SEED),
        *HIDE_S4,
    )
    n = noisy.doc["noise"]
    drops = last_drops(noisy)
    print(
        f"noise: {n['sent']} payloads in {n['wall_s']} s = {n['rate']} msg/s "
        f"(target {RATE:g}); by kind {n['by_kind']}"
    )
    for agent, counts in drops.items():
        print(f"  {agent:<9} dropped {counts}")
    print(f"found without noise {sorted(found(base))}, with {sorted(found(noisy))}")

    # The flood really happened, at a high rate, for the whole mission.
    assert n["sent"] >= 0.5 * RATE * n["wall_s"], n
    assert n["heard_start"], n
    # ...until the end: receivers still counted new drops in the mission's last sim seconds
    # (drop reports go out at most once a wall second, i.e. every 10 sim s here).
    last_report = max(
        r.message.t
        for r in noisy.rec.messages(Dropped)
        if isinstance(r.message, Dropped) and r.message.agent in UAVS
    )
    assert last_report >= noisy.doc["sim_time"] - 1.5 * TIME_SCALE, (last_report, noisy.doc)
    # The mission did not notice: same finds, nobody lost, everyone still up.
    assert found(noisy) == found(base) == {"s1", "s2", "s3", "s5"}
    alerted = [
        {s["id"]: s["t_alert"] for s in r.doc["survivors"] if s["alerted"]} for r in (base, noisy)
    ]
    assert alerted[0] == alerted[1], alerted
    finders = [{s["id"]: s["found_by"] for s in r.doc["survivors"]} for r in (base, noisy)]
    assert finders[0] == finders[1], finders
    wbe = [
        sorted(e.message.detail.split()[0] for e in r.events("wbe_start")) for r in (base, noisy)
    ]
    assert wbe[0] == wbe[1], wbe
    assert lost_events(base) == lost_events(noisy) == []
    assert all(u["alive"] for u in noisy.doc["uavs"])
    for run in (base, noisy):
        assert_timeout_end(run, END)
        assert run.doc["coverage"] == 1.0, run.doc["coverage"]
        assert_agreement(run, sorted(UAVS))
    # The recording shows every UAV's drop counters, with the reasons the junk was made for.
    assert UAVS | {"recorder"} <= set(drops), sorted(drops)
    for agent in UAVS | {"recorder"}:
        assert drops[agent]["total"] > 0.1 * n["sent"], (agent, drops[agent])
    reasons = set().union(*drops.values())
    assert {"decode", "wrong_type", "out_of_area", "spoofed", "unknown_sender", "size"} <= reasons
    assert {"future", "stale"} & reasons
    assert last_drops(base) == {}
    # And none of the junk made it into the recording.
    roster = {u.id for u in noisy.scenario.uavs} | {v.id for v in noisy.scenario.survivors}
    roster |= {o.id for o in noisy.scenario.observers} | SERVICES
    senders = {sender_of(r.message) for r in noisy.rec.records if r.message is not None}
    assert senders - {None} <= roster, senders - roster


def test_missions_sharing_a_mesh_and_ids_never_mix_under_noise(tmp_path: Path) -> None:
    """Mission A and B run paper_3uav (same ids) in one mesh; B is flooded. A sees none of it."""
    print(f"\nseed={SEED}")
    a, b = f"iso_quiet_{os.getpid()}", f"iso_noisy_{os.getpid()}"
    ep = f"tcp/127.0.0.1:{free_port()}"
    path = LAUNCH / "paper_3uav.toml"
    pa = start_launch(path, tmp_path / "a", a, "--listen", ep, time_scale=4.0)
    try:
        wait_for_agents(a, 11)  # 8 agents, the recorder and 2 routers
        pb = start_launch(
            path,
            tmp_path / "b",
            b,
            "--connect",
            ep,
            "--noise",
            repr(RATE),
            "--noise-seed",
            str(SEED),
            time_scale=10.0,
        )
        text_b, _ = pb.communicate(timeout=240)
        assert pb.returncode == 0, text_b
        text_a, _ = pa.communicate(timeout=240)
        assert pa.returncode == 0, text_a
    finally:
        if pa.poll() is None:
            pa.kill()
    sa = json.loads((tmp_path / "a" / "s.json").read_text())
    sb = json.loads((tmp_path / "b" / "s.json").read_text())
    verified(sa["recording"])
    verified(sb["recording"])
    print(f"B's noise: {sb['noise']}")
    print(f"A dropped {sa['dropped']}; B dropped (recorder) {sb['dropped'].get('recorder')}")
    for name, doc in (("A", sa), ("B", sb)):
        finds = [v["id"] for v in doc["survivors"] if v["found"]]
        print(
            f"{name}: {doc['end_reason']} t={doc['sim_time']} wall={doc['wall_time']} "
            f"partitions={doc['partitions']} found={finds}"
        )
    assert sb["noise"]["sent"] > 1000
    # B's receivers were flooded; A's saw nothing to drop at all.
    assert sum(c["total"] for c in sb["dropped"].values()) > sb["noise"]["sent"]
    assert sa["dropped"] == {}
    for doc in (sa, sb):
        assert [p["members"] for p in doc["partitions"]] == [["uav1", "uav2", "uav3"]]
        alerted = {s["id"]: s["found"] for s in doc["survivors"] if s["alerted"]}
        assert alerted == {"s1": True, "s2": True}, alerted
    for mission, doc in ((a, sa), (b, sb)):
        with Path(doc["recording"]).open("rb") as f:
            rec = fmt.read(f)
        prefix = Keys(mission).prefix + "/"
        topics = {r.topic for r in rec.records}
        assert all(t.startswith(prefix) or t in DERIVED_TOPICS for t in topics), topics
        starts = {r.message.epoch for r in rec.records if isinstance(r.message, Start)}
        assert len(starts) == 1, starts
