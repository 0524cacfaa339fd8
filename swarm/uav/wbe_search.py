"""Weight-Based Exploration, the paper's strategy: an alert in the own cell starts a WBE run.

The owner of an alert's last known position flies WBE's weighted order of its
own cells from there (`swarm.planners.wbe`), re-aims when a fresher report moves the LKP
to another cell, and takes the next alert after a find. A WBE run that ends
without a find is followed by wider rounds around where the survivor could have
walked since (`wbe_widen`), until it is found or the battery calls the UAV home.
"""

from __future__ import annotations

import math

import numpy as np

from schemas.messages import Alert, Message
from swarm.planners import wbe
from swarm.uav.machine import (
    UavState,
    _centres,
    _event,
    _may_go_home,
    _set_plan,
    _sweep,
    answers_at,
)
from swarm.uav.search import Search, Why, register


def _start_wbe(
    s: UavState, t: float, alert: Alert, out: list[Message], replan: bool = False
) -> None:
    if not replan:
        s.wbe_since = alert.t_seen
        out.append(
            _event(
                s,
                t,
                "wbe_start",
                f"survivor={alert.survivor} lkp=({alert.lkp[0]:.2f}, "
                f"{alert.lkp[1]:.2f}) heading={alert.heading:.3f}",
            )
        )
    order = wbe.plan(
        s.cfg.grid, alert.lkp, alert.heading, s.own, covered=s.covered_since(s.wbe_since)
    ).order
    _set_plan(
        s,
        t,
        "wbe",
        _centres(s, order),
        out,
        target=alert.survivor,
        lkp=alert.lkp,
        heading=alert.heading,
    )


def _widen(s: UavState, t: float, alert: Alert, out: list[Message]) -> bool:
    """Another pursuit round for a survivor a WBE run missed: WBE order over every cell it
    could have walked to since it was seen (one more ring each round at least), in or out of
    the own cell. False if there is nowhere to fly (the UAV is already on the only cell)."""
    k = s.rounds.get(alert.survivor, 1) + 1
    grid = s.cfg.grid
    reach = max(
        s.cfg.survivor_speed * max(0.0, t - alert.t_seen) + s.cfg.radius,
        (k - 1) * grid.cell,
    )
    ii, jj = np.meshgrid(np.arange(grid.nx), np.arange(grid.ny), indexing="ij")
    cells = np.stack([ii.ravel(), jj.ravel()], axis=1)
    xy = grid.centres_of(cells)
    near = np.hypot(xy[:, 0] - alert.lkp[0], xy[:, 1] - alert.lkp[1]) <= reach + grid.cell
    if grid.free is not None:
        near &= grid.searchable.ravel()  # a polygon area: only where there is a search
    region = list(zip(cells[near, 0].tolist(), cells[near, 1].tolist(), strict=True))
    order = wbe.plan(grid, alert.lkp, alert.heading, region).order
    waypoints = _centres(s, order)
    here = s.track.at(t)
    if all(math.dist(w, here) < 1e-9 for w in waypoints):
        return False
    s.rounds[alert.survivor] = k
    s.wbe_since = t
    out.append(_event(s, t, "wbe_widen", f"survivor={alert.survivor} round={k} reach={reach:.1f}m"))
    _set_plan(
        s,
        t,
        "wbe",
        waypoints,
        out,
        target=alert.survivor,
        lkp=alert.lkp,
        heading=alert.heading,
    )
    return True


def _pursuit(s: UavState) -> Alert | None:
    """The freshest alert in the own cell whose survivor is still missing, tried or not."""
    return _freshest(s, untried=False)


def _freshest(s: UavState, *, untried: bool) -> Alert | None:
    """The freshest alert whose LKP lies in the own cell, for a survivor not yet found (and,
    if `untried`, not searched for since that alert)."""
    best: Alert | None = None
    for sid, a in s.alerts.items():
        if sid in s.found or (untried and s.spent.get(sid, -math.inf) >= a.t_seen):
            continue
        if not answers_at(s, a.lkp):
            continue
        if best is None or a.t_seen > best.t_seen:
            best = a
    return best


def _actionable(s: UavState) -> Alert | None:
    """The freshest alert whose LKP lies in the own cell, for a survivor not yet found or tried."""
    return _freshest(s, untried=True)


def _after_target(s: UavState, t: float, out: list[Message], *, found_by_me: bool) -> None:
    """The WBE target is resolved: take the next alert, or go home, or sweep on."""
    if found_by_me and _may_go_home(s):
        _set_plan(s, t, "return", [s.cfg.home], out)
        return
    nxt = _actionable(s)
    if nxt is not None:
        _start_wbe(s, t, nxt, out)
        return
    missing = _pursuit(s)
    if missing is None or not _widen(s, t, missing, out):
        _sweep(s, t, "resume", out)


class Wbe(Search):
    """WBE: one alert at a time, from its LKP, in the own cell."""

    name = "wbe"
    mode = "wbe"

    def decide(self, s: UavState, t: float, out: list[Message], due: bool = False) -> None:
        """Switch to WBE on an alert in the own cell, or re-aim at a fresher LKP of the
        target that lies in another own cell."""
        if s.cfg.id in s.left:
            return
        if s.mode in ("lawnmower", "resume", "done"):
            alert = _actionable(s)
            if alert is not None:
                _start_wbe(s, t, alert, out)
        elif s.mode == "wbe" and s.target is not None:
            alert = s.alerts.get(s.target)
            if (
                alert is not None
                and s.plan.lkp is not None
                and s.cfg.grid.cell_of(*alert.lkp) != s.cfg.grid.cell_of(*s.plan.lkp)
                and answers_at(s, alert.lkp)
            ):
                _start_wbe(s, t, alert, out)

    def go_on(self, s: UavState, t: float, out: list[Message], why: Why) -> None:
        if why == "plan_end":  # the run was flown without a find: spent
            if s.target is not None:
                s.spent[s.target] = s.alerts[s.target].t_seen if s.target in s.alerts else t
                out.append(_event(s, t, "wbe_exhausted", f"survivor={s.target}"))
            _after_target(s, t, out, found_by_me=False)
            return
        if why == "team" and s.target is None:
            return
        alert = s.alerts.get(s.target) if s.target is not None else None
        rounds = s.rounds.get(s.target, 1) if s.target is not None else 1
        if why == "hover" and alert is not None and rounds > 1:
            s.rounds[alert.survivor] = rounds - 1  # the same round again, from here
            if not _widen(s, t, alert, out):
                _after_target(s, t, out, found_by_me=False)
        elif alert is not None and answers_at(s, alert.lkp):
            _start_wbe(s, t, alert, out, replan=True)
        else:
            _after_target(s, t, out, found_by_me=False)

    def ends_search(self, s: UavState, survivor: str) -> bool:
        return s.target == survivor

    def resolved(self, s: UavState, t: float, out: list[Message], *, found_by_me: bool) -> None:
        _after_target(s, t, out, found_by_me=found_by_me)

    def pursue(self, s: UavState, t: float, out: list[Message]) -> bool:
        missing = _pursuit(s)
        return missing is not None and _widen(s, t, missing, out)

    def keeps_searching(self, s: UavState) -> bool:
        return _pursuit(s) is not None


register(Wbe())
