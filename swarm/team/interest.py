"""What a UAV watches of the survivors' truth: a box that holds its footprint wherever
its cell and its plan take it.

Survivors publish their truth on change, in the region of their position (see
`swarm.wire.keys.Keys.region_of`), and a UAV subscribes to the regions its box touches. A
box is convex, so a survivor's straight dead-reckoned path that leaves it never comes
back: a survivor heard inside is tracked right while inside (it publishes when it
turns and when it enters a region), and one whose last state lies outside what is
watched is forgotten, for it may have turned unheard.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import msgspec

from schemas.messages import Message, MissionState, SurvivorState
from swarm.uav import CellBox, UavState, search_of
from swarm.wire.keys import Box


def watched_box(s: UavState) -> Box:
    """The cells the UAV owns and every point of its plan, widened by its footprint and
    a grid cell."""
    cell = s.cfg.grid.cell
    xs = [p[0] for p in s.track.points]
    ys = [p[1] for p in s.track.points]
    if s.own:
        ii = [c[0] for c in s.own]
        jj = [c[1] for c in s.own]
        xs += [min(ii) * cell, (max(ii) + 1) * cell]
        ys += [min(jj) * cell, (max(jj) + 1) * cell]
    pad = s.cfg.radius + cell
    return (min(xs) - pad, min(ys) - pad, max(xs) + pad, max(ys) + pad)


def own_box(s: UavState) -> CellBox | None:
    """The cells (i0, j0, i1, j1, inclusive) around the UAV's own: what it asks the team's
    coverage of when they grew (None: it owns none)."""
    if not s.own:
        return None
    ii, jj = zip(*s.own, strict=True)
    return min(ii), min(jj), max(ii), max(jj)


def forget_outside(s: UavState, box: Box) -> None:
    """Drop the survivors whose newest state lies outside `box` (what is heard)."""
    x0, y0, x1, y1 = box
    gone = [
        sid
        for sid, path in s.survivors.items()
        if not (x0 <= path.points[0][0] <= x1 and y0 <= path.points[0][1] <= y1)
    ]
    for sid in gone:
        del s.survivors[sid]


@dataclass
class Hearing:
    """What one UAV peer watches and hears (its interest), from its state as it is now.

    Kept with what each answer was worked out from, so that the shell can ask every
    tick: the truth box (from the own cells and the plan), the neighbours whose coverage
    it follows (from the partition), the box the bus brings truth from, and whether the
    own cells grew since the team was last asked.
    """

    state: Callable[[], UavState | None]
    heard: Box | None = None
    grew: bool = False
    _watched: tuple[object, object, Box] | None = None
    _neighbours: tuple[object, frozenset[str]] | None = None

    def watched(self) -> Box | None:
        """The box of survivors' truth this UAV must hear (`watched_box`; None before it
        has joined), the same object until the own cells or the plan change."""
        s = self.state()
        if s is None:
            return None
        w = self._watched
        if w is None or w[0] is not s.own or w[1] is not s.track:
            self._watched = w = (s.own, s.track, watched_box(s))
        return w[2]

    def coverage_from(self) -> frozenset[str] | None:
        """Whose Coverage this UAV must hear as it comes: its partition's neighbours, who
        hand it cells when one of them goes (None: everyone's; pmap's clouds span the
        area). The rest of the team's it asks for when its cells grow (`ask_due`)."""
        s = self.state()
        if s is None or search_of(s.cfg.strategy).hears_team:
            return None
        n = self._neighbours
        if n is None or n[0] is not s.partition:
            self._neighbours = n = (s.partition, s.partition.neighbours(s.cfg.id))
        return n[1]

    def ask_due(self) -> bool:
        """Whether our cells grew since last asked, and the team's coverage of them (beyond
        the neighbours', which we follow) is wanted (`ask_box`); once per change."""
        due, self.grew = self.grew, False
        return due

    def ask_box(self) -> CellBox | None:
        """The cells around our own whose coverage we ask the team for (`own_box`)."""
        s = self.state()
        return None if s is None else own_box(s)

    def hears_only(self, box: Box) -> None:
        """From now on the bus brings truth from `box` alone: forget survivors outside it,
        and take no state from outside it (one from a region just left, say)."""
        self.heard = box
        s = self.state()
        if s is not None:
            forget_outside(s, box)

    def hears(self, msg: Message) -> Message | None:
        """`msg` as far as it is heard: a survivor's state outside the heard box is not,
        and a peer's mission state keeps only the survivors inside it."""
        if self.heard is None:
            return msg
        if isinstance(msg, SurvivorState):
            return msg if self._inside(msg) else None
        if isinstance(msg, MissionState):
            return msgspec.structs.replace(
                msg, survivors=[v for v in msg.survivors if self._inside(v)]
            )
        return msg

    def _inside(self, msg: SurvivorState) -> bool:
        assert self.heard is not None
        x0, y0, x1, y1 = self.heard
        return x0 <= msg.position[0] <= x1 and y0 <= msg.position[1] <= y1
