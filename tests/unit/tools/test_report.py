"""`swarm report` figures, checked through their matplotlib artists on a real (in-process) run."""

from __future__ import annotations

import io
import re
from collections.abc import Iterator
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Polygon

from mcapio.recording import Recording, RecordingWriter, read
from schemas.messages import (
    Alert,
    Coverage,
    Detection,
    Event,
    Message,
    Partition,
    Plan,
    Pose,
    SurvivorState,
)
from swarm.planners import wbe
from swarm.planners.partition import compute
from swarm.space.coverage import from_runs
from swarm.space.grid import grid_of
from swarm.tools import report
from swarm.wire import codec
from swarm.wire.keys import Keys
from tests.unit.sim_recording import EPOCH_NS, PAPER_5UAV, SimRecording, make

UAVS = ["uav1", "uav2", "uav3", "uav4", "uav5"]
SURVIVORS = ["s1", "s2", "s3", "s4", "s5"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def sim() -> SimRecording:
    return make()


@pytest.fixture(scope="module")
def sim_killed() -> SimRecording:
    """uav5 dies at 6 s, before it finds s5: a second partition and a hand-over of its alert."""
    return make(kills={"uav5": 6.0})


@pytest.fixture(autouse=True)
def _close_figures() -> Iterator[None]:
    yield
    plt.close("all")


def msgs(rec: Recording, kind: type) -> list:
    return [r.message for r in rec.records if isinstance(r.message, kind)]


def lines_by_label(ax: object) -> dict[str, Line2D]:
    return {ln.get_label(): ln for ln in ax.lines}  # type: ignore[attr-defined]


def poses_of(sim: SimRecording, uav: str) -> list[Pose]:
    return sorted((p for p in sim.poses if p.uav == uav), key=lambda p: p.t)


def truth_of(rec: Recording, survivor: str) -> list[SurvivorState]:
    return sorted(
        (s for s in msgs(rec, SurvivorState) if s.survivor == survivor), key=lambda s: s.t
    )


# --------------------------------------------------------------------------- the recording


def test_recording_is_a_real_mission(sim: SimRecording) -> None:
    rec = sim.rec
    assert rec.complete and rec.error is None
    sc = rec.scenario()
    assert sc is not None and sc.mission == "paper_5uav"
    assert len(msgs(rec, Pose)) == len(sim.poses) > 0
    assert {p.uav for p in msgs(rec, Pose)} == set(UAVS)
    assert len(msgs(rec, Partition)) == 5
    assert len(msgs(rec, Alert)) == 3
    assert all(r.topic.startswith("sar/paper_5uav/") for r in rec.records)


# --------------------------------------------------------------------------- trajectories


def test_trajectories_one_line_per_agent_in_3d_and_xy(sim: SimRecording) -> None:
    fig = report.trajectories_3d(sim.rec)
    assert isinstance(fig, Figure)
    ax3 = next(a for a in fig.axes if a.name == "3d")
    ax2 = next(a for a in fig.axes if a.name == "rectilinear")
    for ax in (ax3, ax2):
        labels = [ln.get_label() for ln in ax.lines]
        assert sorted(labels) == sorted(UAVS + SURVIVORS)
        assert len(labels) == len(set(labels)) == 10


def test_trajectory_lines_follow_poses_and_truth(sim: SimRecording) -> None:
    fig = report.trajectories_3d(sim.rec)
    ax3 = next(a for a in fig.axes if a.name == "3d")
    ax2 = next(a for a in fig.axes if a.name == "rectilinear")
    l3, l2 = lines_by_label(ax3), lines_by_label(ax2)
    for uid in UAVS:
        ps = poses_of(sim, uid)
        x, y, z = (np.asarray(v) for v in l3[uid].get_data_3d())
        assert len(x) == len(ps)
        assert (x[0], y[0], z[0]) == pytest.approx((ps[0].x, ps[0].y, ps[0].z))
        assert (x[-1], y[-1], z[-1]) == pytest.approx((ps[-1].x, ps[-1].y, ps[-1].z))
        assert np.allclose(z, 2.0)
        xy = l2[uid].get_xydata()
        assert np.allclose(xy, [(p.x, p.y) for p in ps])
    sc = sim.rec.scenario()
    assert sc is not None
    starts = {v.id: v.start for v in sc.survivors}
    for sid in SURVIVORS:
        ts = truth_of(sim.rec, sid)
        x, y, z = (np.asarray(v) for v in l3[sid].get_data_3d())
        assert (x[0], y[0]) == pytest.approx(starts[sid])
        assert (x[-1], y[-1]) == pytest.approx(ts[-1].position)
        assert np.all(z == 0.0)
        assert np.allclose(l2[sid].get_xydata(), [s.position for s in ts])


def test_positions_vs_time_three_axes_ten_lines(sim: SimRecording) -> None:
    fig = report.positions_vs_time(sim.rec)
    assert len(fig.axes) == 3
    for k, ax in enumerate(fig.axes):
        ls = lines_by_label(ax)
        assert sorted(ls) == sorted(UAVS + SURVIVORS) and len(ax.lines) == 10
        ps = poses_of(sim, "uav1")
        data = ls["uav1"].get_xydata()
        assert np.allclose(data[:, 0], [p.t for p in ps])
        assert np.allclose(data[:, 1], [(p.x, p.y, p.z)[k] for p in ps])
        ts = truth_of(sim.rec, "s5")
        data = ls["s5"].get_xydata()
        assert np.allclose(data[:, 0], [s.t for s in ts])
        assert np.allclose(data[:, 1], [(s.position[0], s.position[1], 0.0)[k] for s in ts])
    assert "time" in fig.axes[-1].get_xlabel()


# --------------------------------------------------------------------------- partition map


def polygons(fig: Figure) -> dict[str, Polygon]:
    (ax,) = fig.axes
    return {p.get_label(): p for p in ax.patches if isinstance(p, Polygon)}


def gid_line(fig: Figure, gid: str) -> Line2D:
    (ax,) = fig.axes
    return next(ln for ln in ax.lines if ln.get_gid() == gid)


def test_partition_map_polygons_match_partition_messages(sim: SimRecording) -> None:
    fig = report.partition_map(sim.rec)
    polys = polygons(fig)
    (ax,) = fig.axes
    assert len([p for p in ax.patches if isinstance(p, Polygon)]) == 5
    assert sorted(polys) == UAVS
    for part in msgs(sim.rec, Partition):
        assert np.allclose(polys[part.uav].get_xy(), part.polygon)


def test_partition_map_homes_observers_lkps_finds(sim: SimRecording) -> None:
    fig = report.partition_map(sim.rec)
    sc = sim.rec.scenario()
    assert sc is not None
    assert np.allclose(gid_line(fig, "homes").get_xydata(), [u.home for u in sc.uavs])
    assert np.allclose(gid_line(fig, "observers").get_xydata(), [o.position for o in sc.observers])
    # paper_5uav's observers only send scheduled alerts (radius 0): no sight circles.
    (ax,) = fig.axes
    assert not [p for p in ax.patches if isinstance(p, Circle)]
    alerts = msgs(sim.rec, Alert)
    assert sorted(map(tuple, gid_line(fig, "lkp").get_xydata())) == sorted(a.lkp for a in alerts)
    dets = msgs(sim.rec, Detection)
    assert len(dets) == 4
    assert np.allclose(
        sorted(map(tuple, gid_line(fig, "finds").get_xydata())), sorted(d.position for d in dets)
    )


def test_partition_map_draws_observer_radii() -> None:
    text = PAPER_5UAV.read_text()
    text, n = re.subn(
        r'(\[\[observers\]\]\nid = "[^"]+"\nposition = \[[^\]]*\]\n)', r"\1radius = 3.0\n", text
    )
    assert n == 3
    sim = make(text=text)
    fig = report.partition_map(sim.rec)
    (ax,) = fig.axes
    circles = [p for p in ax.patches if isinstance(p, Circle)]
    sc = sim.rec.scenario()
    assert sc is not None
    assert len(circles) == len(sc.observers) == 3
    assert sorted(c.center for c in circles) == sorted(tuple(o.position) for o in sc.observers)
    assert all(c.get_radius() == 3.0 for c in circles)
    assert len(polygons(fig)) == 5


def test_partition_versions_after_a_kill(sim_killed: SimRecording) -> None:
    rec = sim_killed.rec
    versions = report.partition_versions(rec)
    assert len(versions) == 2
    first = polygons(report.partition_map(rec))
    assert sorted(first) == UAVS
    later = polygons(report.partition_map(rec, versions[1]))
    assert sorted(later) == ["uav1", "uav2", "uav3", "uav4"]
    for part in msgs(rec, Partition):
        if part.version == versions[1]:
            assert np.allclose(later[part.uav].get_xy(), part.polygon)


# --------------------------------------------------------------------------- WBE maps


def test_one_wbe_start_per_alerted_uav(sim: SimRecording) -> None:
    starts = report.wbe_starts(sim.rec)
    assert [(s.uav, s.n, s.target) for s in starts] == [
        ("uav1", 1, "s1"),
        ("uav3", 1, "s3"),
        ("uav5", 1, "s5"),
    ]
    events = [e for e in msgs(sim.rec, Event) if e.kind == "wbe_start"]
    assert sorted((e.agent, e.t) for e in events) == sorted((s.uav, s.t) for s in starts)
    alerts = {a.survivor: a for a in msgs(sim.rec, Alert)}
    for s in starts:
        assert s.lkp == alerts[s.target].lkp
        assert s.heading == alerts[s.target].heading
        assert s.members == tuple(UAVS)


def test_wbe_maps_mark_the_lkp_and_weigh_only_own_cells(sim: SimRecording) -> None:
    rec = sim.rec
    sc = rec.scenario()
    assert sc is not None
    grid = grid_of(sc)
    figs = report.wbe_maps(rec)
    starts = report.wbe_starts(rec)
    assert len(figs) == len(starts) == 3
    cells = {p.uav: p.cells for p in msgs(rec, Partition)}
    for fig, s in zip(figs, starts, strict=True):
        lkp_xy = grid.center(grid.cell_of(*s.lkp))
        image_axes = [ax for ax in fig.axes if ax.images]
        assert len(image_axes) == 2
        for ax in image_axes:
            (lkp,) = [ln for ln in ax.lines if ln.get_label() == "LKP"]
            assert tuple(lkp.get_xydata()[0]) == pytest.approx(lkp_xy)
        weights = np.ma.masked_invalid(image_axes[0].images[0].get_array())
        assert weights.count() == cells[s.uav]
        own = report.own_cells(rec, s)
        assert own is not None and len(own) == cells[s.uav]
        # The UAV flew this order (less what it had swept since the alert), LKP first.
        order = wbe.plan(grid, s.lkp, s.heading, own).order
        centres = [grid.center(c) for c in order]
        assert s.plan.waypoints[0] == pytest.approx(lkp_xy)
        flown = [tuple(w) for w in s.plan.waypoints]
        assert set(flown) <= set(centres)
        assert flown == [c for c in centres if c in set(flown)]


def test_wbe_start_after_a_kill_uses_the_partition_in_force(sim_killed: SimRecording) -> None:
    starts = report.wbe_starts(sim_killed.rec)
    # uav1's re-plan on the new partition (same target and LKP) is not a new start.
    assert [(s.uav, s.n, s.target) for s in starts] == [
        ("uav1", 1, "s1"),
        ("uav3", 1, "s3"),
        ("uav5", 1, "s5"),
        ("uav2", 1, "s5"),
    ]
    handed = starts[-1]
    assert handed.members == ("uav1", "uav2", "uav3", "uav4")
    sc = sim_killed.rec.scenario()
    assert sc is not None
    grid = grid_of(sc)
    expect = compute(grid, {u.id: u.home for u in sc.uavs if u.id != "uav5"}).cells_of("uav2")
    assert report.own_cells(sim_killed.rec, handed) == expect
    new_part = [
        p for p in msgs(sim_killed.rec, Partition) if p.uav == "uav2" and len(p.members) == 4
    ]
    assert len(expect) == new_part[0].cells


def scripted(messages: list[Message]) -> Recording:
    """A recording of hand-made messages, with paper_5uav's scenario."""
    buf = io.BytesIO()
    w = RecordingWriter(buf)
    w.metadata("scenario", {"toml": PAPER_5UAV.read_text(), "mission": "paper_5uav"})
    keys = Keys("paper_5uav")
    for m in messages:
        t = float(getattr(m, "t", 0.0))
        w.write(keys.for_message(m), type(m).__name__, codec.encode(m), EPOCH_NS, int(t * 1e9))
    w.finish()
    buf.seek(0)
    return read(buf)


def plan(t: float, mode: str, target: str | None = None, lkp: tuple | None = None) -> Plan:
    return Plan(
        uav="uav1",
        t=t,
        mode=mode,  # type: ignore[arg-type]
        start=(0.0, 0.0),
        t_start=t,
        speed=1.5,
        waypoints=[(1.0, 1.0)],
        target=target,
        lkp=lkp,
        heading=0.5 if lkp is not None else None,
    )


def test_wbe_start_rules_on_scripted_plans() -> None:
    a, b = (2.0, 2.0), (3.0, 4.0)
    rec = scripted(
        [
            plan(0.0, "lawnmower"),
            plan(1.0, "wbe", "s1", a),  # start 1
            plan(2.0, "wbe", "s1", a),  # re-plan (e.g. re-partition): not a start
            plan(3.0, "wbe", "s1", b),  # re-aim at a fresher LKP: start 2
            plan(4.0, "wbe", "s2", b),  # another target: start 3
            plan(5.0, "resume"),
            plan(6.0, "wbe", "s2", b),  # back to WBE after a sweep: start 4
            plan(7.0, "wbe", "s3", None),  # no LKP: ignored
        ]
    )
    starts = report.wbe_starts(rec)
    assert [(s.t, s.n, s.target, s.lkp) for s in starts] == [
        (1.0, 1, "s1", a),
        (3.0, 2, "s1", b),
        (4.0, 3, "s2", b),
        (6.0, 4, "s2", b),
    ]
    # No Partition messages: the whole roster is in force.
    assert all(s.members == tuple(UAVS) for s in starts)
    assert len(report.wbe_maps(rec)) == 4


# --------------------------------------------------------------------------- coverage


def test_coverage_line_rises_to_the_recorded_union(sim: SimRecording) -> None:
    rec = sim.rec
    fig = report.coverage_vs_time(rec)
    (ax,) = fig.axes
    (overall,) = [ln for ln in ax.lines if ln.get_gid() == "all"]
    t, f = overall.get_xydata().T
    assert np.all(np.diff(t) >= 0) and np.all(np.diff(f) >= 0)
    assert f[0] == 0.0
    union: set[tuple[int, int]] = set()
    for c in msgs(rec, Coverage):
        union |= from_runs(c.runs)
    assert f[-1] == pytest.approx(len(union) / 400)
    assert f[-1] == pytest.approx(sim.result.coverage())
    assert t[-1] == pytest.approx(sim.result.t_end)
    per_uav = sorted(ln.get_label() for ln in ax.lines if ln.get_gid() != "all")
    assert per_uav == UAVS


# --------------------------------------------------------------------------- files


def test_write_report_writes_every_figure_as_png(sim: SimRecording, tmp_path: Path) -> None:
    paths = report.write_report(sim.rec, tmp_path / "figs", "run1")
    names = [p.name for p in paths]
    assert names == [
        "run1-trajectories.png",
        "run1-positions.png",
        "run1-partition.png",
        "run1-wbe-uav1-1.png",
        "run1-wbe-uav3-1.png",
        "run1-wbe-uav5-1.png",
        "run1-coverage.png",
        "run1-poa.png",
    ]
    for p in paths:
        assert p.read_bytes()[:8] == PNG_MAGIC
        assert p.stat().st_size > 10_000
    assert plt.get_fignums() == []


def test_search_theory_of_a_recording(sim: SimRecording) -> None:
    """With a camera that never misses and a uniform prior, the cumulative POS is the
    fraction of the area swept, as the coverage line ends; the POA left sums to 1."""
    acc = report.search_theory(sim.rec)
    assert acc is not None and acc.pd == 1.0
    assert [s.uav for s in acc.segments] == UAVS
    assert sum(s.poa_before for s in acc.segments) == pytest.approx(1.0)
    assert sum(s.poa_after for s in acc.segments) == pytest.approx(1.0)
    assert acc.pos == pytest.approx(sum(s.pos for s in acc.segments))
    covered = report.coverage_series(sim.rec)
    assert acc.pos == pytest.approx(covered[1][-1], abs=0.03)
    for s in acc.segments:
        assert 0.0 <= s.pod <= 1.0
        # Searched more than the average, a segment's share of what is left falls.
        assert (s.poa_after < s.poa_before) == (s.pod > acc.pos) or s.pod == acc.pos


def test_write_report_names_later_partitions_and_handed_over_starts(
    sim_killed: SimRecording, tmp_path: Path
) -> None:
    names = [p.name for p in report.write_report(sim_killed.rec, tmp_path, "k")]
    assert "k-partition-2.png" in names
    assert "k-wbe-uav2-1.png" in names
    assert plt.get_fignums() == []


def test_report_without_scenario_metadata(tmp_path: Path) -> None:
    sim = make(with_scenario=False)
    rec = sim.rec
    assert rec.scenario() is None
    assert report.homes(rec) == {u: h for u, h in zip(UAVS, HOMES, strict=True)}
    assert len(polygons(report.partition_map(rec))) == 5
    assert report.wbe_maps(rec) == []
    names = [p.name for p in report.write_report(rec, tmp_path, "bare")]
    assert names == [
        "bare-trajectories.png",
        "bare-positions.png",
        "bare-partition.png",
        "bare-coverage.png",
    ]


def test_report_of_a_truncated_recording(sim: SimRecording, tmp_path: Path) -> None:
    """A killed recorder leaves a file cut short: the report draws what it holds."""
    buf = io.BytesIO()
    w = RecordingWriter(buf, chunk_size=4096)
    w.metadata("scenario", sim.rec.metadata["scenario"])
    for r in sim.rec.records:
        w.write(r.topic, r.schema, r.data, r.log_ns, r.publish_ns)
    w.flush()
    cut = read(io.BytesIO(buf.getvalue()[: len(buf.getvalue()) // 2]))
    assert not cut.complete and 0 < len(cut.records) < len(sim.rec.records)
    paths = report.write_report(cut, tmp_path, "cut")
    assert all(p.read_bytes()[:8] == PNG_MAGIC for p in paths)


HOMES = [(0.0, 0.0), (0.0, 19.0), (19.0, 19.0), (19.0, 0.0), (9.0, 9.0)]
