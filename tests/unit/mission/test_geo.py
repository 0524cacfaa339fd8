"""Geographic scenarios: the tangent-plane frame, polygon files, and their errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from pymap3d.vincenty import vdist, vreckon

from agents.runtime.scenario_file import read_scenario
from swarm.mission.geo import MAX_RANGE_M, GeoPolygon, LocalFrame, check_latlon, read_polygons
from swarm.mission.scenario import ScenarioError, from_json, parse, to_json

pytestmark = pytest.mark.unit

LAT0, LON0 = 51.98, 5.66  # a flood plain of the Rhine


def _square(lat: float, lon: float, d: float) -> list[list[float]]:
    """A closed [lon, lat] ring, d degrees a side, counter-clockwise from its SW corner."""
    return [[lon, lat], [lon + d, lat], [lon + d, lat + d], [lon, lat + d], [lon, lat]]


AREA = {
    "type": "FeatureCollection",
    "features": [
        {
            "type": "Feature",
            "properties": {"name": "plain"},
            "geometry": {
                "type": "Polygon",
                "coordinates": [
                    _square(LAT0, LON0, 0.02),
                    _square(LAT0 + 0.005, LON0 + 0.005, 0.003),
                ],
            },
        },
        {
            "type": "Feature",
            "properties": {"name": "helipad", "role": "no_fly"},
            "geometry": {
                "type": "Polygon",
                "coordinates": [_square(LAT0 + 0.015, LON0 + 0.015, 0.002)],
            },
        },
    ],
}

GEO = """
[environment]
origin = [51.99, 5.67]
area_file = "plain.geojson"
cell = 25.0

[[uavs]]
id = "uav1"
home = [51.981, 5.661]
speed = 5.0
footprint_m = 25.0

[[survivors]]
id = "s1"
start = [51.99, 5.67]
bearing_deg = 90.0
speed = 0.6
"""


def _write(tmp: Path, toml: str = GEO, area: object = AREA, name: str = "plain.geojson") -> Path:
    (tmp / name).write_text(area if isinstance(area, str) else json.dumps(area))
    f = tmp / "geo.toml"
    f.write_text(toml)
    return f


def test_local_frame_round_trips_and_keeps_distances_within_the_bound() -> None:
    frame = LocalFrame(LAT0, LON0, (120.0, -40.0))
    worst = 0.0
    for bearing in range(0, 360, 15):
        lat, lon = vreckon(LAT0, LON0, MAX_RANGE_M, bearing)
        x, y = frame.point(float(lat), float(lon))
        # The bound the loader states: 3.3 cm between plane and geodesic at 20 km.
        worst = max(worst, abs(math.hypot(x + 120.0, y - 40.0) - MAX_RANGE_M))
        back = frame.to_wgs84(x, y)
        assert abs(float(back[0]) - float(lat)) < 1e-9 and abs(float(back[1]) - float(lon)) < 1e-9
    assert worst < 0.04


def test_a_metre_east_is_a_metre_on_the_ground() -> None:
    frame = LocalFrame(LAT0, LON0)
    lat, lon = frame.to_wgs84(np.array([0.0, 1000.0]), np.array([0.0, 0.0]))
    dist, _ = vdist(lat[0], lon[0], lat[1], lon[1])
    assert abs(float(dist) - 1000.0) < 1e-3


def test_a_latitude_above_90_is_called_swapped() -> None:
    with pytest.raises(ValueError, match=r"latitude 95 .*swapped"):
        check_latlon((95.0, 5.0))
    with pytest.raises(ValueError, match="longitude 200"):
        check_latlon((5.0, 200.0))


def test_geojson_and_kml_give_the_same_polygons() -> None:
    gj = read_polygons(json.dumps(AREA).encode(), "geojson")
    ring = " ".join(f"{lon},{lat},0" for lon, lat in _square(LAT0, LON0, 0.02))
    hole = " ".join(f"{lon},{lat}" for lon, lat in _square(LAT0 + 0.005, LON0 + 0.005, 0.003))
    heli = " ".join(f"{lon},{lat}" for lon, lat in _square(LAT0 + 0.015, LON0 + 0.015, 0.002))
    kml = f"""<?xml version="1.0" encoding="UTF-8"?>
<kml xmlns="http://www.opengis.net/kml/2.2"><Document>
<Placemark><name>plain</name><Polygon>
<outerBoundaryIs><LinearRing><coordinates>{ring}</coordinates></LinearRing></outerBoundaryIs>
<innerBoundaryIs><LinearRing><coordinates>{hole}</coordinates></LinearRing></innerBoundaryIs>
</Polygon></Placemark>
<Placemark><name>helipad</name><ExtendedData><Data name="role"><value>no_fly</value></Data>
</ExtendedData><Polygon><outerBoundaryIs><LinearRing><coordinates>{heli}</coordinates>
</LinearRing></outerBoundaryIs></Polygon></Placemark>
</Document></kml>"""

    def shape(gs: list[GeoPolygon]) -> list[tuple[object, ...]]:
        return [(g.outer, g.holes, g.role, g.name) for g in gs]

    assert shape(read_polygons(kml.encode(), "kml")) == shape(gj)
    assert [g.role for g in gj] == ["area", "no_fly"]
    assert len(gj[0].holes) == 1 and gj[0].outer[0] == (LAT0, LON0)


def test_a_geographic_scenario_lands_in_local_metres(tmp_path: Path) -> None:
    sc = read_scenario(_write(tmp_path))
    env = sc.environment
    assert env.frame is not None and env.frame.origin == (51.99, 5.67)
    # 0.02 deg of latitude is about 2.2 km, of longitude at 52 N about 1.37 km.
    assert 2200 < env.height < 2250 and 1360 < env.width < 1390
    outer = shapely.Polygon(env.area[0].outer, env.area[0].holes)
    x0, y0, x1, y1 = outer.bounds
    assert (x0, y0) == (0.0, 0.0) and abs(x1 - env.width) < 1e-9 and abs(y1 - env.height) < 1e-9
    assert len(env.area[0].holes) == 1 and env.no_fly[0].name == "helipad"
    frame = LocalFrame(51.99, 5.67, env.frame.offset)
    assert np.allclose(sc.uavs[0].home, frame.point(51.981, 5.661))
    # The survivor starts on the tangent point: there, local = -offset.
    assert np.allclose(sc.survivors[0].start, [-v for v in env.frame.offset])


def test_the_loaded_scenario_travels_as_json(tmp_path: Path) -> None:
    sc = read_scenario(_write(tmp_path))
    assert from_json(to_json(sc)) == sc
    for f in sorted((Path(__file__).parents[3] / "launch").glob("*.toml")):
        plain = read_scenario(f)
        assert from_json(to_json(plain)) == plain, f.name


def test_a_rectangle_north_east_of_the_origin(tmp_path: Path) -> None:
    toml = GEO.replace('area_file = "plain.geojson"', "width = 500.0\nheight = 400.0").replace(
        "[51.981, 5.661]", "[51.991, 5.671]"
    )
    sc = read_scenario(_write(tmp_path, toml))
    assert sc.environment.frame is not None and sc.environment.frame.offset == (0.0, 0.0)
    x, y = sc.uavs[0].home
    assert 60 < x < 75 and 105 < y < 115  # 0.001 deg east and north at 52 N


BOWTIE = {
    "type": "Polygon",
    "coordinates": [
        [
            [LON0, LAT0],
            [LON0 + 0.01, LAT0 + 0.01],
            [LON0 + 0.01, LAT0],
            [LON0, LAT0 + 0.01],
            [LON0, LAT0],
        ]
    ],
}


@pytest.mark.parametrize(
    "toml,area,field,message",
    [
        (GEO, BOWTIE, "plain.geojson", "features[0]: not a valid polygon: Self-intersection"),
        (GEO.replace("[51.981, 5.661]", "[51.9955, 5.6755]"), AREA, "uavs[0].home", "helipad"),
        (GEO.replace("[51.981, 5.661]", "[95.0, 5.661]"), AREA, "uavs[0].home", "swapped"),
        (
            GEO.replace("[51.981, 5.661]", "[5.661, 51.981]"),
            AREA,
            "uavs[0].home",
            "km from the origin",
        ),
        (
            GEO.replace("origin = [51.99, 5.67]", "origin = [52.5, 5.67]"),
            AREA,
            "environment",
            "km from",
        ),
        (
            GEO.replace("origin = [51.99, 5.67]", "origin = [91.0, 5.67]"),
            AREA,
            "environment.origin[0]",
            "<= 90",
        ),
        (
            GEO.replace("cell = 25.0", "cell = 25.0\nwidth = 100.0"),
            AREA,
            "environment.width",
            "gives",
        ),
        (GEO, {"type": "Point", "coordinates": [5.0, 51.0]}, "plain.geojson", "no Polygon"),
        (GEO, "{not json", "plain.geojson", "not a JSON"),
        (GEO.replace("plain.geojson", "missing.geojson"), AREA, "missing.geojson", "cannot read"),
        (GEO.replace("plain.geojson", "plain.shp"), AREA, "plain.shp", "neither GeoJSON"),
    ],
    ids=[
        "self-intersecting",
        "home-in-no-fly",
        "latitude-95",
        "swapped-lat-lon",
        "too-large",
        "origin-out-of-range",
        "size-and-area",
        "no-polygon",
        "not-json",
        "missing-file",
        "unknown-format",
    ],
)
def test_bad_geography_names_the_field_or_file(
    tmp_path: Path, toml: str, area: object, field: str, message: str
) -> None:
    with pytest.raises(ScenarioError) as err:
        read_scenario(_write(tmp_path, toml, area))
    assert err.value.path == field, str(err.value)
    assert message in err.value.message


def test_a_geojson_latitude_out_of_range_names_its_position(tmp_path: Path) -> None:
    bad = {"type": "Polygon", "coordinates": [[[5.6, 51.9], [5.7, 99.0], [5.7, 51.9], [5.6, 51.9]]]}
    with pytest.raises(ScenarioError, match=r"plain.geojson: features\[0\].coordinates\[0\]\[1\]"):
        read_scenario(_write(tmp_path, GEO, bad))


def test_an_inline_area_is_checked_too(tmp_path: Path) -> None:
    ring = ", ".join(f"[{lat}, {lon}]" for lon, lat in BOWTIE["coordinates"][0])
    toml = GEO.replace('area_file = "plain.geojson"', f"area = [{{ outer = [{ring}] }}]")
    with pytest.raises(ScenarioError) as err:
        read_scenario(_write(tmp_path, toml))
    assert err.value.path == "environment.area[0]" and "Self-intersection" in err.value.message


def test_a_scenario_in_memory_cannot_name_files() -> None:
    with pytest.raises(ScenarioError, match="cannot name files"):
        parse(GEO)


def test_a_recording_keeps_the_loaded_scenario(tmp_path: Path) -> None:
    import io

    from mcapio.recording import RecordingWriter, read

    sc = read_scenario(_write(tmp_path))
    buf = io.BytesIO()
    writer = RecordingWriter(buf)
    # The file as written names an area file the reader does not have.
    writer.metadata("scenario", {"toml": GEO, "json": to_json(sc).decode(), "mission": "geo"})
    writer.finish()
    assert read(io.BytesIO(buf.getvalue())).scenario() == sc
