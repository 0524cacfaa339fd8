"""The shipped Foxglove layout: well formed, and every panel reads a channel we serve."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import msgspec

from schemas import foxglove as fx

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = json.loads((ROOT / "layouts/sar-swarm.foxglove.json").read_text())
# Topic -> the Struct its messages decode as (the derived channels but /scene).
FIELDS = {
    fx.SURVIVORS_TOPIC: fx.SurvivorTable,
    fx.MISSION_TOPIC: fx.MissionStatus,
}


def leaves(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    return [*leaves(node["first"]), *leaves(node["second"])]


def field_of(path: str) -> tuple[str, str]:
    """`/topic.field` -> (topic, field)."""
    topic, _, field = path.partition(".")
    return topic, field


def test_every_panel_in_the_tree_has_a_config_and_the_reverse() -> None:
    panels = leaves(LAYOUT["layout"])
    assert sorted(panels) == sorted(LAYOUT["configById"])
    kinds = {p.split("!")[0] for p in panels}
    assert kinds == {"3D", "Plot", "Table", "RosOut", "Map"}


def test_the_3d_panel_looks_down_on_the_scene_in_map() -> None:
    cfg = LAYOUT["configById"]["3D!scene"]
    assert cfg["followTf"] == "map"
    assert cfg["cameraState"]["perspective"] is False  # 2D: down the z axis
    assert cfg["topics"] == {fx.SCENE_TOPIC: {"visible": True}}


def test_the_plot_table_and_log_read_fields_the_channels_have() -> None:
    plot = LAYOUT["configById"]["Plot!coverage"]
    topic, field = field_of(plot["paths"][0]["value"])
    assert (topic, field) == (fx.MISSION_TOPIC, "coverage")
    for p in plot["paths"]:
        topic, field = field_of(p["value"])
        assert field in {f.name for f in msgspec.structs.fields(FIELDS[topic])}
    topic, field = field_of(LAYOUT["configById"]["Table!survivors"]["topicPath"])
    assert topic == fx.SURVIVORS_TOPIC
    assert field in {f.name for f in msgspec.structs.fields(fx.SurvivorTable)}
    assert LAYOUT["configById"]["RosOut!log"]["topicToRender"] == fx.LOG_TOPIC


def test_the_map_panel_draws_the_geographic_channels() -> None:
    cfg = LAYOUT["configById"]["Map!map"]
    assert cfg["disabledTopics"] == []  # every LocationFix and GeoJSON topic shows
    assert fx.MAP_AREA_TOPIC in cfg["topicColors"]
