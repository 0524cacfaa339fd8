"""pmap: a particle cloud per alerted survivor, searched where most of its mass is.

Each alert seeds a cloud of where its survivor may be (`swarm.planners.pmap`), updated by
Bayes on "not found" for every flight known (this UAV's and its peers' plans),
and a UAV searches its own cells' share of the clouds' mass, re-planning when a
cloud changes; a cloud searched nearly empty is seeded again, wider. With a prior,
the unreported survivors get a cloud of their own from the observers' silence.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from schemas.messages import Alert, Message, Plan
from swarm.planners import pmap
from swarm.space.grid import cell_mask
from swarm.space.motion import track_of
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

# Widening rounds a cloud may be seeded in; the last is repeated while flight time remains.
PMAP_ROUNDS = 8


def _model(s: UavState) -> pmap.Model:
    assert s.cfg.model is not None, "pmap needs a survivor model"
    return s.cfg.model


def _pmap_sync(s: UavState, t: float) -> None:
    """Bayes on "not found" for every flight known up to t: ours and the peers' plans (and,
    for the prior, the observers' silence)."""
    tracks = [s.track, *s.peer_tracks.values()]
    for c in s.clouds.values():
        pmap.observe(c, tracks, t, s.cfg.radius, _model(s), s.cfg.pmap_params.pd)


@lru_cache(maxsize=8)
def _watch(observers: tuple[tuple[float, float, float], ...]) -> NDArray[np.float64]:
    return np.array(observers, dtype=np.float64).reshape(-1, 3)


def _pmap_seed(s: UavState, alert: Alert, t: float, round_: int = 0) -> pmap.Cloud:
    """A cloud from an alert, minus what the coverage map says was searched since, at t."""
    noise_m, noise_deg = s.cfg.observer_noise.get(alert.observer, (0.0, 0.0))
    p = s.cfg.pmap_params
    c = pmap.seed(alert, _model(s), noise_m, noise_deg, p, round_)
    pmap.observe_cells(c, s.cfg.grid, s.covered_at, _model(s), p.pd)
    pmap.propagate(c, t, _model(s))
    return c


def _pmap_clouds(s: UavState, t: float) -> bool:
    """Seed a cloud per alerted survivor still missing, take each later report into it
    (a new cloud if it cannot explain the report), drop the found ones; True if the plan
    should change: a new cloud, or a report in a new cell (at most every refresh_s)."""
    changed = False
    for sid in [k for k in s.clouds if k in s.found]:
        del s.clouds[sid]
        changed = True
    reported = len(set(s.alerts) | set(s.found))
    if "" in s.clouds and reported >= s.cfg.missing:
        del s.clouds[""]  # everyone missing has been reported: the prior is spent
        changed = True
    g = s.cfg.grid
    for sid, a in s.alerts.items():
        c = s.clouds.get(sid)
        fuse = s.cfg.pmap_params.fuse_s
        if sid in s.found or (c is not None and c.alert is not None and a.t_seen < c.heard + fuse):
            continue
        if c is not None and c.alert is not None:
            seen = c.alert
            noise_m, noise_deg = s.cfg.observer_noise.get(a.observer, (0.0, 0.0))
            if pmap.report(c, a, noise_m, noise_deg, _model(s), s.cfg.pmap_params):
                c.heard = a.t_seen
                # Re-plan on a report in a new cell, at most every refresh_s.
                if g.cell_of(*a.lkp) != g.cell_of(*seen.lkp) and (
                    a.t_seen >= c.planned + s.cfg.pmap_params.refresh_s
                ):
                    c.planned = a.t_seen
                    changed = True
                else:
                    c.alert = seen
                continue
        s.clouds[sid] = _pmap_seed(s, a, t)
        changed = True
    return changed


def _pmap_widen(s: UavState, t: float, out: list[Message]) -> None:
    """Never give up: a cloud searched nearly empty is seeded again, wider, from its alert,
    minus what was searched since; the widest round again as the survivor's reach grows."""
    _pmap_sync(s, t)
    low = s.cfg.pmap_params.low_mass
    for sid, c in list(s.clouds.items()):
        alert = c.alert
        if c.mass >= low or alert is None:
            continue
        k = c.round
        if k >= PMAP_ROUNDS:  # the widest again: the survivor's reach has grown since
            c = _pmap_seed(s, alert, t, k)
        while c.mass < low and k < PMAP_ROUNDS:
            k += 1
            c = _pmap_seed(s, alert, t, k)
        s.clouds[sid] = c
        out.append(_event(s, t, "pmap_widen", f"survivor={sid} round={k} mass={c.mass:.3f}"))


def _start_pmap(s: UavState, t: float, out: list[Message]) -> bool:
    """Plan the next stretch of the search over the own cells; False if they hold no mass."""
    if not s.clouds or s.cfg.id in s.left:
        return False
    _pmap_widen(s, t, out)
    p = s.cfg.pmap_params
    clouds = list(s.clouds.values())
    alerted = [c.alert for c in clouds if c.alert is not None]
    # Greedy: the first cells of a longer horizon are these, so only what is flown is planned.
    path = pmap.plan(
        clouds,
        s.cfg.grid,
        cell_mask(s.cfg.grid, s.own),
        s.track.at(t),
        t,
        s.cfg.speed,
        _model(s),
        p,
        steps=p.commit if alerted else p.prior_commit,
    )
    if not path.cells:
        return False
    own = cell_mask(s.cfg.grid, s.own)

    def here(x: Alert) -> float:  # the cloud's mass in the own cells now
        return float(pmap.mass_map([s.clouds[x.survivor]], s.cfg.grid, t)[own].sum())

    a = max(alerted, key=here) if len(alerted) > 1 else (alerted[0] if alerted else None)
    if s.mode != "pmap":
        who = a.survivor if a is not None else "unreported"
        out.append(_event(s, t, "pmap_start", f"survivor={who} gain={sum(path.gain):.3f}"))
    s.search_due = math.inf
    _set_plan(
        s,
        t,
        "pmap",
        _centres(s, path.cells),
        out,
        target=a.survivor if a is not None else None,
        lkp=a.lkp if a is not None else None,
        heading=a.heading if a is not None else None,
    )
    return True


def _pmap_engage(s: UavState, t: float, out: list[Message]) -> bool:
    """Whether the own cells hold enough of the mass left to search them (the owner of a
    fresh LKP always does), and if so start."""
    _pmap_widen(s, t, out)
    clouds = list(s.clouds.values())
    mm = pmap.mass_map(clouds, s.cfg.grid, t)
    own = float(mm[cell_mask(s.cfg.grid, s.own)].sum())
    lkp_here = any(c.alert is None or answers_at(s, c.alert.lkp) for c in clouds)
    share = own >= s.cfg.pmap_params.engage_share * float(mm.sum())
    return own > 0 and (share or lkp_here) and _start_pmap(s, t, out)


def _pmap_decide(s: UavState, t: float, out: list[Message], due: bool = False) -> None:
    """`pmap`'s answer to alerts, finds and the clock: search the clouds' mass in the own
    cells, re-planning when a cloud changes; a UAV not searching looks again every check_s."""
    if s.cfg.id in s.left:
        return
    changed = _pmap_clouds(s, t)
    if not s.clouds:
        s.search_due = math.inf
        return
    if s.mode == "pmap":
        if changed and not _start_pmap(s, t, out):
            _sweep(s, t, "resume", out)
    elif s.mode in ("lawnmower", "resume", "done"):
        due = due or changed or t >= s.search_due
        if due and _pmap_engage(s, t, out):
            return
        if due or not math.isfinite(s.search_due):
            s.search_due = t + s.cfg.pmap_params.check_s


def _pmap_resolved(s: UavState, t: float, out: list[Message], *, found_by_me: bool) -> None:
    """A survivor was found while searching: go home as the paper does, or go on."""
    for sid in [k for k in s.clouds if k in s.found]:
        del s.clouds[sid]
    if found_by_me and _may_go_home(s):
        _set_plan(s, t, "return", [s.cfg.home], out)
    elif not _start_pmap(s, t, out):
        _sweep(s, t, "resume", out)


def _seed_prior(s: UavState, t0: float) -> None:
    """pmap's prior of the unreported survivors, from the observers of this mission (after
    a remembered start: they are what differs between Monte-Carlo trials)."""
    cfg = s.cfg
    unreported = cfg.missing - len(set(s.alerts) | set(s.found))
    if cfg.pmap_params.prior and unreported > 0:
        s.clouds[""] = pmap.seed_prior(
            _model(s), cfg.pmap_params.prior_particles, _watch(cfg.observers), t0
        )
        s.search_due = t0 + cfg.pmap_params.prior_after_s


class Pmap(Search):
    """pmap: every alert of the team, every peer's flight, the mass in the own cells."""

    name = "pmap"
    mode = "pmap"
    hears_team = True

    def decide(self, s: UavState, t: float, out: list[Message], due: bool = False) -> None:
        _pmap_decide(s, t, out, due)

    def go_on(self, s: UavState, t: float, out: list[Message], why: Why) -> None:
        if not _start_pmap(s, t, out):
            _sweep(s, t, "resume", out)

    def ends_search(self, s: UavState, survivor: str) -> bool:
        return True  # any find changes the clouds: plan again

    def resolved(self, s: UavState, t: float, out: list[Message], *, found_by_me: bool) -> None:
        _pmap_resolved(s, t, out, found_by_me=found_by_me)

    def keeps_searching(self, s: UavState) -> bool:
        return bool(s.clouds)

    def before_plan(self, s: UavState, t: float) -> None:
        if s.clouds:
            _pmap_sync(s, t)

    def hears_plan(self, s: UavState, plan: Plan) -> None:
        if s.clouds:
            _pmap_sync(s, plan.t_start)
        s.peer_tracks[plan.uav] = track_of(plan)

    def seed(self, s: UavState, t0: float) -> None:
        _seed_prior(s, t0)


register(Pmap())
