"""The strategy interface (`swarm.uav.search`): one registered Search per strategy a scenario
may name, each searching in a mode of its own, and the state machine leaving every
decision beyond the sweep to it."""

from __future__ import annotations

from pathlib import Path
from typing import get_args

import msgspec
import pytest

from schemas.messages import Alert, Mode, Plan
from schemas.scenario import Strategy
from swarm.mission.scenario import parse
from swarm.sim import mission
from swarm.tools import search as search_tool
from swarm.uav import SEARCHES, Search, search_of
from swarm.uav.search import register

ROOT = Path(__file__).resolve().parents[3]
SHARED_MODES = {"lawnmower", "resume", "return", "done"}


def test_every_strategy_a_scenario_may_name_has_one_search() -> None:
    assert set(get_args(Strategy)) == set(SEARCHES) == set(search_tool.STRATEGIES)
    for name, search in SEARCHES.items():
        assert search.name == name
        assert search_of(name) is search


def test_a_strategy_that_searches_flies_a_mode_of_its_own() -> None:
    modes = [s.mode for s in SEARCHES.values() if s.mode is not None]
    assert len(modes) == len(set(modes))
    assert set(modes) <= set(get_args(Mode)) - SHARED_MODES
    # The two that search answer alerts; the lawnmower has no mode of its own and ignores them.
    assert {n for n, s in SEARCHES.items() if s.answers_alerts} == {"wbe", "pmap"}
    assert search_of("lawnmower").mode is None


def test_a_name_is_registered_once() -> None:
    class Again(Search):
        name = "wbe"

    with pytest.raises(ValueError, match="registered twice"):
        register(Again())
    assert type(search_of("wbe")).__name__ == "Wbe"


@pytest.mark.parametrize("strategy", sorted(get_args(Strategy)))
def test_the_paper_mission_flies_only_the_shared_modes_and_the_strategys_own(
    strategy: str,
) -> None:
    """The 5-UAV paper mission on the tick engine: every plan is in a shared mode or the
    strategy's own; the searching strategies answer its alerts in their mode, and the
    lawnmower, which ignores them, never leaves the sweep."""
    base = parse((ROOT / "launch" / "paper_5uav.toml").read_bytes(), "paper_5uav")
    sc = msgspec.structs.replace(base, strategy=strategy)
    r = mission.run(sc, dt=0.5, keep_log=True)
    assert r.log is not None
    plans = [m for _, m in r.log if isinstance(m, Plan)]
    own = search_of(strategy).mode
    assert {p.mode for p in plans} <= SHARED_MODES | ({own} if own else set())
    assert any(isinstance(m, Alert) for _, m in r.log)
    if own is not None:
        assert any(p.mode == own for p in plans)
    assert r.found, f"{strategy} found no one"
