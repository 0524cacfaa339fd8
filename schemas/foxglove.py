"""The derived Foxglove channel of a recording: its topic, schema name and JSON Schema."""

from __future__ import annotations

from importlib import resources

SCENE_TOPIC = "/scene"
SCENE_SCHEMA = "foxglove.SceneUpdate"


def scene_schema() -> bytes:
    """Foxglove's published JSON Schema for SceneUpdate (see schemas/json/*.VERSION)."""
    return (resources.files("schemas") / "json" / f"{SCENE_SCHEMA}.json").read_bytes()
