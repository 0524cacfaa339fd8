"""The Monte-Carlo shortcuts held to the plain path: coverage swept when read is coverage swept
every step, a remembered start is a fresh start, and batched sweeps are per-path sweeps."""

from __future__ import annotations

import math
from pathlib import Path

import hypothesis.strategies as st
import numpy as np
from hypothesis import given, settings

from schemas.messages import Alert, Coverage, SurvivorState
from swarm import uav
from swarm.mission.scenario import parse
from swarm.sim import events
from swarm.space.coverage import from_runs, swept_cells, swept_paths
from swarm.space.grid import Grid
from swarm.space.motion import plan_track
from swarm.tools import search
from swarm.uav import machine

ROOT = Path(__file__).resolve().parents[3]
GRID = Grid(60.0, 42.0, 3.0)
HOMES = {"uav1": (0.0, 0.0), "uav2": (60.0, 42.0)}


def cfg(uid: str = "uav1", strategy: str = "wbe") -> uav.UavConfig:
    return uav.UavConfig(
        id=uid,
        home=HOMES[uid],
        speed=2.0,
        altitude=2.0,
        radius=3.0 / math.sqrt(2.0),
        endurance=1800.0,
        after_find="resume",
        strategy=strategy,  # type: ignore[arg-type]
        grid=GRID,
        homes=HOMES,
        reserve=0.0,
        survivor_speed=0.5,
    )


def plain_cover(s: uav.UavState, t0: float, t1: float, at: np.ndarray) -> set[tuple[int, int]]:
    """What sweeping every step did: the piece's swept cells get its end time."""
    cells = swept_cells(s.cfg.grid, s.track.path_between(t0, t1), s.cfg.radius)
    new = {c for c in cells if not math.isfinite(at[c])}
    for c in cells:
        at[c] = max(at[c], t1)
    return new


@settings(derandomize=True, max_examples=60, deadline=None)
@given(
    st.lists(st.floats(0.01, 40.0), min_size=1, max_size=25),
    st.integers(0, 24),
    st.booleans(),
)
def test_swept_when_read_is_swept_every_step(gaps: list[float], read_at: int, shared: bool) -> None:
    """Flying a plan in pieces and sweeping when read gives the cells and times of sweeping
    each piece as it was flown: on the remembered start's track (whole legs swept once) and
    on a track of its own; with a read in between (covered_since) and at the end."""
    s, _ = uav.init(cfg(), 0.0, lazy=True, starts=uav.Starts())
    if not shared:  # a plan of its own: diagonal legs across the grid and back
        wps = [(55.0, 40.0), (1.5, 30.0), (30.0, 1.5), (58.5, 22.5), (10.0, 10.0)]
        s.track = plan_track(s.track.at(0.0), 0.0, wps, s.cfg.speed)
    assert s.legs is not None
    assert (s.legs.of(s.track, GRID, s.cfg.radius) is not None) == shared
    at = np.full(GRID.shape, -np.inf)
    newly: set[tuple[int, int]] = set(s.newly)
    at[np.isfinite(s.covered_raw)] = s.covered_raw[np.isfinite(s.covered_raw)]
    t = 0.0
    for k, gap in enumerate(gaps):
        newly |= plain_cover(s, t, t + gap, at)
        machine._advance(s, t + gap)
        t += gap
        if k == read_at:
            since = t - gap / 2
            assert s.covered_since(since) == set(zip(*np.nonzero(at >= since), strict=True))
    assert np.array_equal(s.covered_at, at)
    assert s.newly == newly
    assert {tuple(c) for c in np.argwhere(s.mine).tolist()} == newly
    assert not s.unswept


def test_lazy_and_eager_states_agree_step_by_step() -> None:
    """The same inputs to a lazy and an eager UAV: the same plans, the same coverage (times
    and first finds), and the eager one's Coverage messages add up to the lazy one's `mine`."""
    lazy, _ = uav.init(cfg(), 0.0, lazy=True)
    eager, _ = uav.init(cfg(), 0.0, lazy=False)
    said: set[tuple[int, int]] = set()
    sv = SurvivorState(survivor="s1", t=0.0, position=(50.0, 35.0), velocity=(-0.3, -0.1))
    peer = Coverage(uav="uav2", t=20.0, runs=[(15, 0, 13), (19, 5, 9)])
    inputs = {
        1.0: [sv],
        20.0: [peer],
        31.0: [
            Alert(
                observer="o1",
                t=31.0,
                survivor="s1",
                lkp=(40.0, 30.0),
                heading=3.5,
                speed=0.3,
                t_seen=30.5,
            )
        ],
    }
    t = 0.0
    while t < 200.0:
        t = round(t + 1.7, 6)
        msgs = next((m for k, m in inputs.items() if t - 1.7 < k <= t), [])
        _, out_l = uav.step(lazy, uav.Inputs(messages=msgs), t)
        _, out_e = uav.step(eager, uav.Inputs(messages=msgs), t)
        assert [m for m in out_l if not isinstance(m, Coverage)] == [
            m for m in out_e if not isinstance(m, Coverage)
        ]
        assert not any(isinstance(m, Coverage) for m in out_l)
        for m in out_e:
            if isinstance(m, Coverage):
                said |= from_runs(m.runs)
        if int(t) % 7 == 0:  # read now and then, as a peer's flush would
            assert np.array_equal(lazy.covered_at, eager.covered_at)
            assert np.array_equal(lazy.mine, eager.mine)
    assert np.array_equal(lazy.covered_at, eager.covered_at)
    assert {tuple(c) for c in np.argwhere(lazy.mine).tolist()} == said
    assert lazy.own_uncovered() == eager.own_uncovered()


def test_a_remembered_start_is_a_fresh_start() -> None:
    """Two starts from the cache share nothing that changes, and equal a start made anew."""
    a, out_a = uav.init(cfg(), 0.0, lazy=True)
    starts = uav.Starts()
    b, out_b = uav.init(cfg(), 0.0, lazy=True, starts=starts)
    c, out_c = uav.init(cfg(), 0.0, lazy=True, starts=starts)
    assert len(starts.kept) == 1 and a.legs is None and b.legs is c.legs is not None
    assert out_a == out_b == out_c
    for x, y in ((a, b), (b, c)):
        assert x.covered_raw is not y.covered_raw and x.mine_raw is not y.mine_raw
        assert x.newly is not y.newly and x.alerts is not y.alerts and x.unswept is not y.unswept
        assert np.array_equal(x.covered_raw, y.covered_raw) and x.newly == y.newly
        assert (x.track, x.plan, x.own, x.mode) == (y.track, y.plan, y.own, y.mode)
    uav.step(b, uav.Inputs(), 30.0)
    assert c.t == 0.0 and not np.isfinite(c.covered_at).sum() > np.isfinite(a.covered_at).sum()
    assert np.isfinite(b.covered_at).sum() > np.isfinite(c.covered_at).sum()
    other = uav.UavConfig(**{**cfg().__dict__, "survivor_speed": 2.0})
    d, _ = uav.init(other, 0.0, lazy=True, starts=starts)
    assert d.cfg is other and len(starts.kept) == 2
    # The shared legs sweep what a start made anew sweeps cell by cell.
    uav.step(a, uav.Inputs(), 30.0)
    assert np.array_equal(a.covered_at, b.covered_at) and np.array_equal(a.mine, b.mine)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(
    st.lists(
        st.lists(st.tuples(st.floats(-5, 65), st.floats(-5, 47)), min_size=1, max_size=6),
        min_size=0,
        max_size=6,
    )
)
def test_swept_paths_is_swept_cells_path_by_path(paths: list[list[tuple[float, float]]]) -> None:
    arrays = [np.array(p, dtype=float).reshape(-1, 2) for p in paths]
    piece, flat = swept_paths(GRID, arrays, 3.0 / math.sqrt(2.0))
    for k, p in enumerate(arrays):
        got = {divmod(int(f), GRID.ny) for f in flat[piece == k]}
        assert got == swept_cells(GRID, p, 3.0 / math.sqrt(2.0))


def test_monte_carlo_finds_do_not_depend_on_coverage() -> None:
    """A Monte-Carlo trial says no Coverage: the same finds and distances as one that does."""
    base = parse((ROOT / "launch" / "montecarlo_600m.toml").read_bytes(), "montecarlo_600m")
    for k in range(8):
        for strategy in ("wbe", "lawnmower"):
            sc = search.draw(base, 7, k, strategy)
            quiet = events.run(sc, t_max=1800.0, coverage=False)
            full = events.run(sc, t_max=1800.0)
            assert quiet.time_to_find("s1") == full.time_to_find("s1"), (k, strategy)
            assert quiet.distance == full.distance and quiet.steps == full.steps
