"""The one interface every search strategy implements, and the table of strategies.

The UAV state machine (`swarm.uav.machine`) owns the shared modes: `lawnmower`,
`resume`, `return` and `done`, and the flight, coverage, battery and team. A
strategy owns what happens beyond the sweep: when an alert starts a search,
how that search goes on when its plan ends, the team changes or the UAV hovered,
and what comes after a find or a failed search. Its searches fly in its own mode
(`wbe`, `pmap`); the lawnmower has none and only sweeps.

A strategy is stateless: what it remembers lives on the `UavState` it is given.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Literal

from schemas.messages import Message, Mode, Plan

if TYPE_CHECKING:
    from swarm.uav.machine import UavState

# Why a search must be planned again from where the UAV is.
Why = Literal["plan_end", "team", "hover"]


class Search:
    """A search strategy. This base is the lawnmower's: it only sweeps, and every hook
    does nothing; a strategy overrides the hooks it needs."""

    name: ClassVar[str] = "lawnmower"
    # The mode its searches fly in; None: it never leaves the sweep.
    mode: ClassVar[Mode | None] = None
    # Whether it needs every peer's plan and every alert of the team, not only those of
    # the regions it watches (what the UAV process subscribes to follows).
    hears_team: ClassVar[bool] = False

    @property
    def answers_alerts(self) -> bool:
        """Whether alerts change what it does: a strategy that searches answers them (the
        lawnmower's search is the same without)."""
        return self.mode is not None

    def searching(self, s: UavState) -> bool:
        """Whether the UAV is in one of this strategy's searches."""
        return self.mode is not None and s.mode == self.mode

    def decide(self, s: UavState, t: float, out: list[Message], due: bool = False) -> None:
        """After the messages of a step, a plan's end or the start: begin, re-aim or end a
        search. `due`: the strategy's own clock (`s.search_due`) came round."""

    def go_on(self, s: UavState, t: float, out: list[Message], why: Why) -> None:
        """Its search must be planned again from here: its plan was flown to the end, the
        team's partition changed, or the UAV hovered (its process was stopped)."""

    def ends_search(self, s: UavState, survivor: str) -> bool:
        """Whether this UAV finding `survivor` ends the search under way."""
        return False

    def resolved(self, s: UavState, t: float, out: list[Message], *, found_by_me: bool) -> None:
        """The search under way is over: its survivor was found, by this UAV or a peer."""

    def pursue(self, s: UavState, t: float, out: list[Message]) -> bool:
        """The own cells are swept: search on for someone still missing; False if there
        is no one (the UAV is then done)."""
        return False

    def keeps_searching(self, s: UavState) -> bool:
        """Whether something open keeps the UAV from going home after a find."""
        return False

    def before_plan(self, s: UavState, t: float) -> None:
        """The UAV's own track is about to change at t."""

    def hears_plan(self, s: UavState, plan: Plan) -> None:
        """A peer's plan, as heard (a strategy that `hears_team` hears every peer's)."""

    def seed(self, s: UavState, t0: float) -> None:
        """The start is made (or copied from a remembered one): what the strategy sets up
        that differs between missions that start alike."""


SEARCHES: dict[str, Search] = {}


def register(search: Search) -> Search:
    """Add a strategy to the table, under its name (once)."""
    if search.name in SEARCHES:
        raise ValueError(f"strategy {search.name!r} is registered twice")
    SEARCHES[search.name] = search
    return search


def search_of(name: str) -> Search:
    """The strategy of that name (the scenario's `strategy`)."""
    return SEARCHES[name]


register(Search())
