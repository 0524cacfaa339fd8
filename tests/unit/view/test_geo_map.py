"""The Map panel's channels: on a geographic mission only, in WGS84, a fix a second."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from pymap3d.vincenty import vdist

from agents.runtime.scenario_file import read_scenario
from schemas import foxglove as fx
from schemas.messages import Partition, Pose, SurvivorState
from swarm.mission.scenario import parse
from swarm.view.derived import Derived
from swarm.view.geo_map import frame_of
from swarm.wire.keys import Keys

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[3]


def _pose(t: float, x: float, y: float) -> Pose:
    return Pose(uav="uav1", t=t, x=x, y=y, z=30.0, yaw=0.0, mode="lawnmower")


def test_a_geographic_mission_has_its_map() -> None:
    sc = read_scenario(ROOT / "launch" / "flood_geo.toml")
    frame = frame_of(sc)
    assert frame is not None
    d = Derived(sc, Keys("flood_geo"))
    x, y = sc.uavs[0].home
    first = d.take(_pose(0.0, x, y), 1)
    assert [o.topic for o in first] == [fx.map_topic("uav", "uav1")]
    fix = json.loads(first[0].data)
    home = sc.uavs[0].home
    assert first[0].schema == fx.LOCATION_SCHEMA
    dist, _ = vdist(fix["latitude"], fix["longitude"], 51.8946066, 5.9854734)
    assert float(dist) < 0.01, home  # the scenario file's [lat, lon] of uav1's home
    assert d.take(_pose(0.5, x, y), 2) == []  # a fix a second is enough for a map
    assert len(d.take(_pose(1.0, x + 8.0, y), 3)) == 1
    truth = SurvivorState(survivor="s1", t=0.0, position=sc.survivors[0].start, velocity=(0, 0))
    assert [o.topic for o in d.take(truth, 4)] == [fx.map_topic("survivor", "s1")]
    cell = [(0.0, 0.0), (500.0, 0.0), (500.0, 500.0), (0.0, 500.0), (0.0, 0.0)]
    d.take(Partition(uav="uav1", t=0.0, members=["uav1"], version="v", polygon=cell), 5)
    area = [o for o in d.tick(0.0, 0.0, 6) if o.topic == fx.MAP_AREA_TOPIC]
    assert len(area) == 1 and area[0].schema == fx.GEOJSON_SCHEMA
    doc = json.loads(json.loads(area[0].data)["geojson"])
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds == ["area", "no_fly", "partition"]
    # The cell is drawn as what it searches: inside the area, out of the no-fly zone.
    import shapely.geometry

    shapes = {
        f["properties"]["kind"]: shapely.geometry.shape(f["geometry"]) for f in doc["features"]
    }
    # (to the rounding of 1e-8 degree coordinates: 1e-10 deg2 is under a square metre)
    assert shapes["partition"].intersection(shapes["no_fly"]).area < 1e-10
    assert shapes["partition"].difference(shapes["area"]).area < 1e-10
    assert not [o for o in d.tick(1.5, 1.5, 7) if o.topic == fx.MAP_AREA_TOPIC]  # unchanged
    assert [o.topic for o in d.current(2.0, 8)].count(fx.MAP_AREA_TOPIC) == 1


def test_a_metric_mission_has_no_map() -> None:
    sc = parse((ROOT / "launch" / "paper_5uav.toml").read_bytes(), "paper_5uav")
    d = Derived(sc, Keys("paper_5uav"))
    outs = d.take(_pose(0.0, 1.0, 1.0), 1) + d.tick(0.0, 0.0, 2) + d.current(0.0, 3)
    assert not [o for o in outs if o.topic.startswith(fx.MAP_PREFIX)]


def test_the_map_schemas_are_served() -> None:
    from swarm.view.derived import schema_bytes

    for name in (fx.LOCATION_SCHEMA, fx.GEOJSON_SCHEMA):
        assert json.loads(schema_bytes(name))["title"] == name
