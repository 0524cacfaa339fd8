"""A scenario file from disk, with the files it names (polygons) read from beside it."""

from __future__ import annotations

from pathlib import Path

from schemas.scenario import Scenario
from swarm.mission.scenario import ScenarioError, parse


def read_scenario(path: Path) -> Scenario:
    """The scenario in file `path` (ScenarioError for a file that cannot be read)."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ScenarioError("<file>", f"cannot read {path}: {exc.strerror}") from None
    return parse(data, path.stem, read=lambda name: (path.parent / name).read_bytes())
