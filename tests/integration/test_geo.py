"""The flood plain on a map (`launch/flood_geo.toml`) as real processes: every survivor
found, `swarm verify` holding (the airspace promise judged on real poses), and
`swarm export` of the recording a valid map."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import geojson
import pytest
import shapely

from .conftest import LAUNCH, ROOT, run_launch, swarm_cmd, verified


@pytest.fixture(scope="module")
def flood(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    tmp = tmp_path_factory.mktemp("geo")
    doc, _ = run_launch(LAUNCH / "flood_geo.toml", tmp, "--no-report", timeout=300.0)
    return doc, tmp


def test_the_flood_plain_is_searched_and_every_promise_holds(
    flood: tuple[dict[str, Any], Path],
) -> None:
    doc, _ = flood
    assert doc["end_reason"] == "all_found", doc["end_reason"]
    verdict = verified(doc["recording"])  # run_launch verified it too: here, read the counts
    assert verdict["checked"]["airspace"] > 1000  # poses and plan legs, all judged


def test_the_export_of_the_recording_is_a_map(flood: tuple[dict[str, Any], Path]) -> None:
    doc, tmp = flood
    out = tmp / "export"
    p = subprocess.run(
        swarm_cmd("export", doc["recording"], "--out", str(out), "--png", str(out / "map.png")),
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    stem = Path(doc["recording"]).stem
    text = (out / f"{stem}.geojson").read_text()
    assert geojson.loads(text).is_valid, geojson.loads(text).errors()
    gj = json.loads(text)  # the geojson package rounds what it parses to 6 decimals
    kinds = {f["properties"]["kind"] for f in gj["features"]}
    assert {"area", "no_fly", "partition", "track", "coverage", "alert", "find"} <= kinds
    # The exported area is the file's, in the same WGS84 (to a millimetre or so).
    src = json.loads((LAUNCH / "flood_plain.geojson").read_text())["features"][0]["geometry"]
    got = next(f for f in gj["features"] if f["properties"]["kind"] == "area")["geometry"]
    a, b = shapely.geometry.shape(src), shapely.geometry.shape(got)
    assert a.symmetric_difference(b).area < 1e-12  # deg^2: well under a square metre
    assert len(list(out.glob(f"{stem}-uav*.plan"))) == 5
    assert (out / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_recording_carries_the_map_channels(flood: tuple[dict[str, Any], Path]) -> None:
    from mcapio.recording import read
    from schemas import foxglove as fx

    doc, _ = flood
    with open(doc["recording"], "rb") as f:
        rec = read(f)
    topics = {r.topic for r in rec.records}
    assert fx.MAP_AREA_TOPIC in topics
    assert {fx.map_topic("uav", f"uav{k}") for k in range(1, 6)} <= topics
    assert {fx.map_topic("survivor", f"s{k}") for k in range(1, 6)} <= topics
