"""The mission-outcome reducer: order-free finds and alerts, modes, coverage, the summary."""

from __future__ import annotations

import json
from pathlib import Path

import msgspec
import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.launch.progress import Tracker, summary
from mcapio.recording import RecordingWriter
from schemas.messages import (
    Alert,
    Coverage,
    Detection,
    Dropped,
    Event,
    Heartbeat,
    Leave,
    Message,
    Mode,
    Partition,
    Plan,
    Pose,
)
from schemas.scenario import Scenario
from swarm.mission.outcome import Outcome, summary_doc, survivor_doc
from swarm.mission.scenario import parse
from swarm.sim import events
from swarm.space.coverage import to_runs
from swarm.space.grid import grid_of
from swarm.tools import inspect
from swarm_cli import main as cli
from tests.unit.sim_recording import PAPER_5UAV, SimRecording, make

SCENARIO = parse(PAPER_5UAV.read_bytes(), PAPER_5UAV.stem)
UAVS = [u.id for u in SCENARIO.uavs]
SURVIVORS = [v.id for v in SCENARIO.survivors]


def alert(t_seen: float, observer: str = "obs1", survivor: str = "s1", t: float = 50.0) -> Alert:
    return Alert(
        observer=observer,
        t=t,
        survivor=survivor,
        lkp=(5.0, 5.0),
        heading=0.0,
        speed=0.5,
        t_seen=t_seen,
    )


def find(t_seen: float, uav: str = "uav1", survivor: str = "s1") -> Detection:
    return Detection(
        uav=uav, t=t_seen, survivor=survivor, position=(5.0, 5.0), t_seen=t_seen, distance=0.1
    )


def beat(uav: str, t: float, mode: Mode, distance: float = 0.0) -> Heartbeat:
    return Heartbeat(
        uav=uav,
        t=t,
        mode=mode,
        battery=1.0,
        home=(0.0, 0.0),
        partition_version="v1",
        distance=distance,
    )


def plan(uav: str, t: float, mode: Mode) -> Plan:
    return Plan(
        uav=uav, t=t, mode=mode, start=(0.0, 0.0), t_start=t, speed=1.5, waypoints=[(1.0, 1.0)]
    )


def fed(msgs: list[Message], scenario: Scenario | None = SCENARIO) -> Outcome:
    out = Outcome(scenario)
    for m in msgs:
        out.take(m)
    return out


# Few distinct times, so that ties are common.
times = st.lists(st.sampled_from([1.0, 2.5, 2.5, 4.0, 7.25]), min_size=1, max_size=6)


@given(times.flatmap(lambda ts: st.permutations(list(enumerate(ts)))))
def test_earliest_alert_wins_whatever_the_arrival_order(order: list[tuple[int, float]]) -> None:
    # Each alert's observer names its index: ties go to the first taken.
    msgs: list[Message] = [alert(t, observer=f"obs{k}") for k, t in order]
    got = fed(msgs).alerts["s1"]
    best = min(t for _, t in order)
    first = next(k for k, t in order if t == best)
    assert got.t_seen == best and got.observer == f"obs{first}"
    row = fed(msgs).survivors()[0]
    assert row.alerted and row.t_alert == best and not row.found


@given(times.flatmap(lambda ts: st.permutations(list(enumerate(ts)))))
def test_earliest_find_wins_whatever_the_arrival_order(order: list[tuple[int, float]]) -> None:
    msgs: list[Message] = [find(t, uav=f"uav{k}") for k, t in order]
    best = min(t for _, t in order)
    first = next(k for k, t in order if t == best)
    row = fed(msgs).survivors()[0]
    assert (row.found, row.found_by, row.t_found) == (True, f"uav{first}", best)


def test_a_late_arriving_earlier_alert_replaces_the_first_to_arrive() -> None:
    """The drift fixed: the launcher used to keep the first alert to arrive."""
    out = fed([alert(9.0, "obs2", t=9.0), alert(5.0, "obs1", t=9.5), alert(5.0, "obs3")])
    assert out.alerts["s1"].observer == "obs1"
    assert out.survivors()[0].t_alert == 5.0


def test_survivor_rows_follow_the_scenario_or_else_what_was_heard() -> None:
    out = fed([find(3.0, survivor="s4"), alert(1.0, survivor="s2")])
    assert [r.id for r in out.survivors()] == SURVIVORS
    bare = fed([find(3.0, survivor="zz"), alert(1.0, survivor="aa")], scenario=None)
    assert [r.id for r in bare.survivors()] == ["aa", "zz"]
    assert bare.coverage() is None


def test_coverage_is_the_union_of_runs_clipped_to_the_grid() -> None:
    grid = grid_of(SCENARIO)
    assert (grid.nx, grid.ny) == (20, 20)
    out = fed(
        [
            Coverage(uav="uav1", t=1.0, runs=[(0, 0, 9), (1, 18, 25)]),  # j 20..25 is outside
            Coverage(uav="uav2", t=2.0, runs=[(0, 5, 14), (30, 0, 3)]),  # i = 30 is outside
        ]
    )
    assert out.covered == {(0, j) for j in range(15)} | {(1, 18), (1, 19)}
    assert out.coverage() == 17 / 400
    assert fed([]).coverage() == 0.0


def test_partitions_keep_each_version_the_first_time_it_is_heard() -> None:
    def part(uav: str, t: float, version: str, members: list[str]) -> Partition:
        return Partition(uav=uav, t=t, members=members, version=version, polygon=[])

    out = fed(
        [
            part("uav1", 0.5, "a", UAVS),
            part("uav2", 0.4, "a", UAVS),
            part("uav2", 30.0, "b", UAVS[1:]),
            part("uav1", 31.0, "b", UAVS[1:]),
        ]
    )
    assert [(p.t, p.version, p.members) for p in out.partitions] == [
        (0.5, "a", UAVS),
        (30.0, "b", UAVS[1:]),
    ]


def test_dropped_keeps_each_agents_last_report_with_its_total() -> None:
    out = fed(
        [
            Dropped(agent="uav3", t=1.0, counts={"stale": 1}),
            Dropped(agent="obs1", t=2.0, counts={"decode": 4}),
            Dropped(agent="uav3", t=3.0, counts={"stale": 2, "unknown_sender": 5}),
        ]
    )
    assert out.summary(alive=()).dropped == {
        "obs1": {"total": 4, "decode": 4},
        "uav3": {"total": 7, "stale": 2, "unknown_sender": 5},
    }
    assert list(out.summary(alive=()).dropped) == ["obs1", "uav3"]


def test_all_done_asks_only_the_uavs_that_are_up() -> None:
    out = fed([beat("uav1", 10.0, "done"), beat("uav2", 10.0, "lawnmower")])
    assert out.all_done({"uav1"})
    assert not out.all_done({"uav1", "uav2"})
    assert not out.all_done({"uav1", "uav3"})  # never heard from: not done
    assert out.all_done(set())
    out.take(beat("uav2", 11.0, "done"))
    assert out.all_done({"uav1", "uav2"})


def test_end_reason_all_found_then_idle_then_timeout() -> None:
    out = fed([beat("uav1", 1.0, "lawnmower")])
    up = {"uav1"}
    assert out.end_reason(10.0, 300.0, up) is None
    assert out.end_reason(300.0, 300.0, up) == "timeout"
    out.take(beat("uav1", 20.0, "done"))
    # Idle with little covered is not "coverage complete".
    assert out.end_reason(20.0, 300.0, up) == "all_idle"
    grid = grid_of(SCENARIO)
    cells = [(i, j) for i in range(grid.nx) for j in range(grid.ny)]
    short = int(0.99 * len(cells)) - 1
    out.take(Coverage(uav="uav1", t=20.0, runs=to_runs(set(cells[:short]))))
    assert out.end_reason(20.0, 300.0, up) == "all_idle"
    out.take(Coverage(uav="uav1", t=21.0, runs=to_runs(set(cells))))
    assert out.end_reason(21.0, 300.0, up) == "coverage_complete"
    for k, sid in enumerate(SURVIVORS):
        assert not out.all_found()
        out.take(find(float(k), survivor=sid))
    assert out.all_found()
    assert out.end_reason(20.0, 300.0, up) == "all_found"
    assert out.end_reason(20.0, 300.0, up, stop_when_found=False) == "coverage_complete"
    # Not stopping early: only the timeout ends it.
    assert out.end_reason(20.0, 300.0, up, stop_early=False) is None
    assert out.end_reason(300.0, 300.0, up, stop_early=False) == "timeout"
    # No survivors at all is never "all found".
    assert not Outcome(msgspec.structs.replace(SCENARIO, survivors=[])).all_found()


def test_end_reason_no_uav_up_and_every_uav_left() -> None:
    out = fed([beat("uav1", 1.0, "lawnmower"), beat("uav2", 1.0, "lawnmower")])
    assert out.end_reason(5.0, 300.0, set()) == "all_lost"
    up = {"uav1", "uav2"}
    out.take(Leave(uav="uav1", t=3.0, battery=0.1))
    out.take(beat("uav1", 4.0, "done"))
    assert out.end_reason(5.0, 300.0, up) is None  # uav2 still searches
    out.take(Leave(uav="uav2", t=6.0, battery=0.1))
    out.take(beat("uav2", 7.0, "done"))
    assert out.end_reason(8.0, 300.0, up) == "endurance_out"
    assert [r.left_at for r in out.uavs(up)][:3] == [3.0, 6.0, None]
    # Stopping early is the scenario's choice by default.
    late = Outcome(msgspec.structs.replace(SCENARIO, stop_early=False))
    late.take(beat("uav1", 1.0, "done"))
    assert late.end_reason(5.0, 300.0, {"uav1"}) is None


def test_final_mode_follows_the_newer_of_heartbeat_and_plan() -> None:
    out = fed(
        [
            plan("uav1", 5.0, "wbe"),
            beat("uav1", 6.0, "wbe", distance=9.0),
            plan("uav1", 8.0, "return"),  # no heartbeat since: the plan says
            beat("uav2", 3.0, "lawnmower", distance=4.0),
            plan("uav2", 2.0, "lawnmower"),
            beat("uav2", 9.0, "done", distance=12.0),  # newer than its plans
            plan("uav3", 7.0, "done"),  # sim engines: plans only, by sim t
            plan("uav3", 4.0, "wbe"),
        ]
    )
    assert [out.final_mode(u) for u in UAVS] == ["return", "done", "done", None, None]
    rows = out.uavs(alive={"uav1", "uav3"}, distances={"uav3": 21.5})
    assert [(r.id, r.distance_m, r.final_mode, r.alive) for r in rows] == [
        ("uav1", 9.0, "return", True),
        ("uav2", 12.0, "done", False),
        ("uav3", 21.5, "done", True),
        ("uav4", 0.0, None, False),
        ("uav5", 0.0, None, False),
    ]


def test_messages_without_bearing_are_ignored() -> None:
    out = fed(
        [
            Pose(uav="uav1", t=1.0, x=0.0, y=0.0, z=2.0, yaw=0.0, mode="wbe"),
            Event(agent="uav1", t=1.0, kind="mode", detail="lawnmower->wbe"),
        ]
    )
    assert out.final_mode("uav1") is None and not out.found and not out.alerts


def test_summary_doc_is_the_launch_summary_key_for_key() -> None:
    out = fed(
        [
            alert(5.00049, survivor="s1"),
            find(14.48911, uav="uav1", survivor="s1"),
            beat("uav1", 37.0, "done", distance=27.41623),
            Partition(uav="uav1", t=0.0, members=UAVS, version="v1", polygon=[]),
            Coverage(uav="uav1", t=1.0, runs=[(0, 0, 2)]),
            Dropped(agent="uav2", t=3.0, counts={"stale": 2}),
        ]
    )
    doc = summary_doc(
        out,
        mission="paper_5uav",
        scenario_path=Path("launch/paper_5uav.toml"),
        time_scale=10.0,
        sim_time=37.00049,
        wall_time=4.12345,
        end_reason="coverage_complete",
        alive={"uav1"},
        recording=None,
    )
    none = {"found": False, "found_by": None, "t_found": None, "alerted": False, "t_alert": None}
    assert doc == {
        "mission": "paper_5uav",
        "scenario": "launch/paper_5uav.toml",
        "time_scale": 10.0,
        "sim_time": 37.0,
        "wall_time": 4.123,
        "end_reason": "coverage_complete",
        "survivors": [
            {
                "id": "s1",
                "found": True,
                "found_by": "uav1",
                "t_found": 14.489,
                "alerted": True,
                "t_alert": 5.0,
            },
            *({"id": s, **none} for s in SURVIVORS[1:]),
        ],
        "uavs": [
            {
                "id": "uav1",
                "distance_m": 27.416,
                "final_mode": "done",
                "alive": True,
                "left_at": None,
            },
            *(
                {"id": u, "distance_m": 0.0, "final_mode": None, "alive": False, "left_at": None}
                for u in UAVS[1:]
            ),
        ],
        "coverage": 0.0075,
        "partitions": [{"t": 0.0, "version": "v1", "members": UAVS}],
        "partition_changes": [{"t": 0.0, "uav": "uav1", "version": "v1", "members": UAVS}],
        "detections": [{"uav": "uav1", "survivor": "s1", "t_seen": 14.489, "position": [5.0, 5.0]}],
        "dropped": {"uav2": {"total": 2, "stale": 2}},
        "search_theory": doc["search_theory"],  # tests/unit/mission/test_search_theory.py
        "recording": None,
    }
    st = doc["search_theory"]
    assert st["pos"] == 0.0 and [g["uav"] for g in st["segments"]] == UAVS  # no plan flown
    assert list(doc) == [  # the launcher's order
        "mission",
        "scenario",
        "time_scale",
        "sim_time",
        "wall_time",
        "end_reason",
        "survivors",
        "uavs",
        "coverage",
        "partitions",
        "partition_changes",
        "detections",
        "dropped",
        "search_theory",
        "recording",
    ]
    assert json.loads(json.dumps(doc)) == doc


def test_partition_changes_show_each_uav_leaving_and_rejoining_a_partition() -> None:
    whole, a, b = UAVS, ["uav1", "uav3"], ["uav2"]

    def part(uav: str, t: float, members: list[str]) -> Partition:
        return Partition(uav=uav, t=t, members=members, version="+".join(members), polygon=[])

    # Heard out of order (the far side's arrive after the heal), and with repeats.
    out = fed(
        [
            part("uav1", 0.0, whole),
            part("uav1", 10.0, a),
            part("uav1", 20.0, whole),
            part("uav2", 10.5, b),
            part("uav2", 0.0, whole),
            part("uav2", 12.0, b),
            part("uav2", 20.1, whole),
        ]
    )
    got = [(c.t, c.uav, c.members) for c in out.partition_changes()]
    assert got == [
        (0.0, "uav1", whole),
        (0.0, "uav2", whole),
        (10.0, "uav1", a),
        (10.5, "uav2", b),
        (20.0, "uav1", whole),
        (20.1, "uav2", whole),
    ]
    # A version heard again is not new to `partitions`, but is a change for its UAV.
    assert [p.members for p in out.partitions] == [whole, a, b]


def test_detections_are_each_kept_once_however_often_heard() -> None:
    d1, d2 = find(14.0, "uav1", "s1"), find(15.0, "uav4", "s1")
    out = fed([d2, d1, d1, d2, find(20.0, "uav2", "s2")])
    assert [(d.uav, d.t_seen) for d in out.summary(set()).detections] == [
        ("uav1", 14.0),
        ("uav4", 15.0),
        ("uav2", 20.0),
    ]
    assert out.found["s1"] == d1


@pytest.fixture(scope="module")
def sim() -> SimRecording:
    return make()


def test_a_real_mission_gives_the_same_survivors_everywhere(
    sim: SimRecording, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Reducer, `swarm inspect --json` and the sim's own result agree on every survivor."""
    out = Outcome(SCENARIO)
    for _, msg in sim.rec.bus():
        out.take(msg)
    path = tmp_path / "sim.mcap"
    with path.open("wb") as f:
        w = RecordingWriter(f)
        w.metadata("scenario", sim.rec.metadata["scenario"])
        for r in sim.rec.records:
            w.write(r.topic, r.schema, r.data, log_ns=r.log_ns, publish_ns=r.publish_ns)
        w.finish()
    assert cli.main(["inspect", str(path), "--json"]) == 0
    ins = json.loads(capsys.readouterr().out)
    rows = out.survivors()
    assert (
        ins["survivors"]
        == inspect.survivors(sim.rec)
        == [
            {**msgspec.structs.asdict(r), "t_found": rnd(r.t_found), "t_alert": rnd(r.t_alert)}
            for r in rows
        ]
    )
    res = sim.result
    assert res.found and res.alerted  # the mission has both
    for r in rows:
        d = res.found.get(r.id)
        assert (r.found, r.found_by, r.t_found) == (
            (True, d.uav, d.t_seen) if d is not None else (False, None, None)
        )
        assert (r.alerted, r.t_alert) == (r.id in res.alerted, res.alerted.get(r.id))
    # What the sim engines will read off it: final modes, the end, coverage.
    assert {u: out.final_mode(u) for u in UAVS} == {u: s.mode for u, s in res.uavs.items()}
    assert out.end_reason(res.t_end, SCENARIO.timeout, set(res.uavs)) == res.end_reason
    assert out.coverage() == pytest.approx(res.coverage())


def rnd(v: float | None) -> float | None:
    return None if v is None else round(v, 3)


def test_four_users_of_one_recorded_mission_agree(sim: SimRecording) -> None:
    """The launch summary, `swarm inspect`, the tick engine and the event engine: one outcome."""
    tracker = Tracker(SCENARIO)
    # The launcher hears messages in arrival order, which the recording keeps.
    for key, msg in sim.rec.bus():
        tracker.take(key, msg)
    tracker.t = sim.result.t_end
    doc = summary(
        tracker, Path("paper_5uav.toml"), "paper_5uav", 10.0, 1.0, "all_found", set(), None
    )
    launch_rows = doc["survivors"]
    assert launch_rows == inspect.survivors(sim.rec)
    tick = sim.result.outcome
    assert tick is not None
    assert launch_rows == [survivor_doc(r) for r in tick.survivors()]
    assert doc["coverage"] == round(tick.coverage() or 0.0, 4)
    # The event engine runs the same peers without ticks: the same finders and alerts; times
    # differ only by the tick engine's delivery delay (a tick per hop, as in test_events).
    trial = events.run(SCENARIO)
    assert trial.outcome is not None
    for ev_row, tick_row in zip(trial.outcome.survivors(), tick.survivors(), strict=True):
        assert (ev_row.id, ev_row.found, ev_row.found_by, ev_row.alerted) == (
            tick_row.id,
            tick_row.found,
            tick_row.found_by,
            tick_row.alerted,
        )
        for a, b in ((ev_row.t_found, tick_row.t_found), (ev_row.t_alert, tick_row.t_alert)):
            assert (a is None) == (b is None)
            if a is not None and b is not None:
                assert abs(a - b) <= 1.0, (ev_row, tick_row)
    assert trial.end_reason == sim.result.end_reason
