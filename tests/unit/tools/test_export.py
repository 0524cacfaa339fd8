"""`swarm export`, each file read back by an independent reader: the geojson package's
validation, fastkml, and pymavlink's waypoint loader; the QGroundControl `.plan` against
the fields QGC documents for a plan file (that check is ours)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import geojson
import numpy as np
import pytest
from fastkml import kml as fkml
from pymap3d.vincenty import vdist
from pymavlink import mavwp

from mcapio.recording import RecordingWriter
from schemas.messages import Plan
from swarm.mission.geo import LocalFrame
from swarm.tools import export
from tests.unit.sim_recording import SimRecording, make

pytestmark = pytest.mark.unit

ORIGIN = (51.98, 5.66)
ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def sim() -> SimRecording:
    return make()


@pytest.fixture(scope="module")
def files(sim: SimRecording, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The sim recording on disk, exported through the real CLI with an origin."""
    d = tmp_path_factory.mktemp("export")
    run = d / "run.mcap"
    with run.open("wb") as f:
        w = RecordingWriter(f)
        w.metadata("scenario", sim.rec.metadata["scenario"])
        for r in sim.rec.records:
            w.write(r.topic, r.schema, r.data, r.log_ns, r.publish_ns)
        w.finish()
    p = subprocess.run(
        [sys.executable, "-m", "swarm_cli", "export", str(run), "--origin", "51.98,5.66"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    return {f.name: f for f in d.iterdir()}


def test_metric_recording_needs_an_origin(sim: SimRecording) -> None:
    with pytest.raises(export.ExportError, match="--origin"):
        export.frame_of(sim.rec.scenario())


def test_geojson_is_valid_and_holds_every_kind(files: dict[str, Path], sim: SimRecording) -> None:
    doc = geojson.loads(files["run.geojson"].read_text())
    assert doc.is_valid, doc.errors()
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    for kind in ("area", "partition", "track", "coverage", "alert", "find"):
        assert kind in kinds, kind
    assert kinds.count("track") == 5 and kinds.count("find") == len(sim.result.found)
    # The area's south-west corner is the origin given: (0, 0) of the metric frame.
    area = next(f for f in doc["features"] if f["properties"]["kind"] == "area")
    lons, lats = zip(*area["geometry"]["coordinates"][0], strict=True)
    assert abs(min(lats) - ORIGIN[0]) < 1e-9 and abs(min(lons) - ORIGIN[1]) < 1e-9


def test_finds_are_where_the_sim_found_them(files: dict[str, Path], sim: SimRecording) -> None:
    doc = json.loads(files["run.geojson"].read_text())
    frame = LocalFrame(*ORIGIN)
    for f in (f for f in doc["features"] if f["properties"]["kind"] == "find"):
        lon, lat = f["geometry"]["coordinates"]
        x, y = frame.point(lat, lon)
        det = sim.result.found[f["properties"]["survivor"]]
        assert np.hypot(x - det.position[0], y - det.position[1]) < 1e-3


def test_kml_reads_back_with_fastkml(files: dict[str, Path]) -> None:
    k = fkml.KML.from_string(files["run.kml"].read_bytes())
    doc = k.features[0]
    marks = list(doc.features)
    gj = json.loads(files["run.geojson"].read_text())
    assert len(marks) == len(gj["features"])
    track = next(m for m in marks if m.name.startswith("track uav1"))
    assert track.geometry.geom_type == "LineString" and len(track.geometry.coords) > 2


def test_waypoint_files_load_with_pymavlink(files: dict[str, Path], sim: SimRecording) -> None:
    plans = export.last_plans(sim.rec)
    assert sorted(plans) == [f"uav{k}" for k in range(1, 6)]
    frame = LocalFrame(*ORIGIN)
    for uav, plan in plans.items():
        loader = mavwp.MAVWPLoader()
        n = loader.load(str(files[f"run-{uav}.waypoints"]))
        assert n == 2 + len(plan.waypoints)  # home, the plan's start, its waypoints
        last = loader.wp(n - 1)
        x, y = plan.waypoints[-1]
        lat, lon = frame.to_wgs84(x, y)
        dist, _ = vdist(last.x, last.y, float(lat), float(lon))
        assert float(dist) < 0.01
        assert last.command == export.NAV_WAYPOINT and last.frame == export.FRAME_RELATIVE_ALT


def test_qgc_plan_has_the_documented_fields(files: dict[str, Path], sim: SimRecording) -> None:
    plan = json.loads(files["run-uav1.plan"].read_text())
    assert plan["fileType"] == "Plan" and plan["version"] == 1
    assert {"groundStation", "mission", "geoFence", "rallyPoints"} <= set(plan)
    mission = plan["mission"]
    assert mission["version"] == 2 and len(mission["plannedHomePosition"]) == 3
    assert {"firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed", "items"} <= set(mission)
    ours: Plan = export.last_plans(sim.rec)["uav1"]
    assert len(mission["items"]) == 1 + len(ours.waypoints)
    for k, item in enumerate(mission["items"], 1):
        assert item["type"] == "SimpleItem" and item["doJumpId"] == k
        assert item["command"] == 16 and item["frame"] == 3 and len(item["params"]) == 7
        assert item["params"][6] == item["Altitude"] == 2.0  # the scenario's altitude


def test_export_of_a_file_that_is_not_a_recording_exits_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not mcap")
    p = subprocess.run(
        [sys.executable, "-m", "swarm_cli", "export", str(bad), "--origin", "51.98,5.66"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert p.returncode == 2 and "swarm: error:" in p.stderr and "Traceback" not in p.stderr


def test_plan_exports_a_scenario_before_any_flight(tmp_path: Path) -> None:
    import shapely

    p = subprocess.run(
        [sys.executable, "-m", "swarm_cli", "plan", "partition"]
        + ["--scenario", "launch/flood_geo.toml", "--export", str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    doc = json.loads((tmp_path / "flood_geo-plan.geojson").read_text())
    assert geojson.loads(json.dumps(doc)).is_valid
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds.count("partition") == 5 and "no_fly" in kinds
    zone = shapely.geometry.shape(
        next(f for f in doc["features"] if f["properties"]["kind"] == "no_fly")["geometry"]
    )
    for k in range(1, 6):
        plan = json.loads((tmp_path / f"flood_geo-plan-uav{k}.plan").read_text())
        items = plan["mission"]["items"]
        route = shapely.LineString([(i["params"][5], i["params"][4]) for i in items])
        assert not route.intersects(zone), f"uav{k}'s first plan crosses the no-fly zone"
        assert plan["geoFence"]["polygons"][0]["inclusion"] is False
