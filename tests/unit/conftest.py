"""Fixtures shared by the unit tests: the paper's 5-UAV mission and its in-process run."""

from __future__ import annotations

from pathlib import Path

import pytest

from schemas.messages import Message
from schemas.scenario import Scenario
from swarm.mission.scenario import parse
from swarm.sim import mission

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    """launch/paper_5uav.toml."""
    return parse((ROOT / "launch/paper_5uav.toml").read_bytes(), "paper_5uav")


@pytest.fixture(scope="module")
def log(scenario: Scenario) -> list[tuple[float, Message]]:
    """Every message of that mission run on the tick engine, with its sim time."""
    result = mission.run(scenario, keep_log=True)
    assert result.log
    return result.log
