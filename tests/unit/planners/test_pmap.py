"""Probability-map search: the cloud's motion, its Bayes update, the planner, the UAV mode."""

from __future__ import annotations

import math
from pathlib import Path

import msgspec
import numpy as np
import pytest

from schemas.messages import Alert, Plan
from schemas.scenario import SurvivorSpec
from swarm import uav as uav_sm
from swarm.mission.scenario import parse
from swarm.planners import pmap
from swarm.sim import events, mission
from swarm.space.compass import bearing_from_heading
from swarm.space.grid import Grid
from swarm.space.motion import first_contact, plan_track, stationary
from swarm.uav import machine, pmap_search
from swarm.world import survivor as survivor_sm

ROOT = Path(__file__).resolve().parents[3]
SEED = 20261217
MODEL = pmap.Model(600.0, 600.0, 2.0)
GRID = Grid(600.0, 600.0, 18.0)


def _alert(lkp=(300.0, 300.0), heading=0.7, t_seen=10.0, survivor="s1") -> Alert:
    return Alert(
        observer="o1", t=t_seen, survivor=survivor, lkp=lkp, heading=heading, speed=1.0,
        t_seen=t_seen,
    )  # fmt: skip


# --------------------------------------------------------------------------- the cloud


def test_seed_is_the_same_for_every_uav_and_spread_as_told() -> None:
    a = _alert()
    c1, c2 = pmap.seed(a, MODEL, 10.0, 30.0), pmap.seed(a, MODEL, 10.0, 30.0)
    assert np.array_equal(c1.xy0, c2.xy0) and np.array_equal(c1.v, c2.v)
    assert c1.mass == pytest.approx(1.0) and c1.t == a.t_seen
    speed = np.hypot(c1.v[:, 0], c1.v[:, 1])
    assert speed.min() >= 0.0 and speed.max() <= MODEL.speed_max
    # the spreads are the observer's noise, within sampling error (1000 particles)
    assert np.std(c1.xy0[:, 0] - a.lkp[0]) == pytest.approx(10.0, rel=0.15)
    heading = np.arctan2(c1.v[:, 1], c1.v[:, 0])
    dev = np.angle(np.exp(1j * (heading - a.heading)))
    assert np.degrees(np.std(dev)) == pytest.approx(30.0, rel=0.15)
    other = pmap.seed(msgspec.structs.replace(a, t_seen=11.0), MODEL, 10.0, 30.0)
    assert not np.array_equal(other.xy0, c1.xy0)


def test_particles_move_as_survivors_do_and_stop_at_the_edge() -> None:
    """Each particle follows exactly the path `swarm.world.survivor.track` gives a survivor
    starting where it starts, with its heading and speed."""
    c = pmap.seed(_alert(lkp=(580.0, 40.0), heading=-0.3), MODEL, 5.0, 40.0)
    rng = np.random.default_rng(SEED)
    print(f"seed={SEED}")
    picks = rng.choice(len(c.w), 25, replace=False)
    pmap.propagate(c, 400.0, MODEL)
    for k in picks:
        vx, vy = c.v[k]
        spec = SurvivorSpec(
            id="p",
            start=(float(c.xy0[k, 0]), float(c.xy0[k, 1])),
            bearing_deg=bearing_from_heading(math.atan2(vy, vx)),
            speed=math.hypot(vx, vy),
        )
        path = survivor_sm.track(spec, 600.0, 600.0, t0=c.t0)
        for t in (10.0, 50.0, 200.0, 400.0):
            assert np.allclose(c.at(t)[k], path.at(t), atol=1e-6)
    xy = c.at(400.0)
    assert (xy >= -1e-9).all() and (xy <= 600.0 + 1e-9).all()
    # most of the cloud walked east-south-east into the corner at 2 m/s: many stopped
    assert (c.t_stop < 400.0).mean() > 0.3


def test_a_turning_model_turns_the_walkers_only() -> None:
    model = pmap.Model(600.0, 600.0, 2.0, turn_deg=30.0, turn_every=10.0)
    c = pmap.seed(_alert(lkp=(5.0, 300.0), heading=math.pi), model, 0.0, 0.0)
    before = np.arctan2(c.v[:, 1], c.v[:, 0])
    pmap.propagate(c, 35.0, model)
    assert c.t0 == pytest.approx(30.0) and c.next_turn == pytest.approx(40.0)
    stopped = c.xy0[:, 0] <= 1e-9  # walked west into the edge before the turn at 30 s
    assert stopped.any() and (c.v[stopped] == 0.0).all()
    after = np.arctan2(c.v[~stopped, 1], c.v[~stopped, 0])
    assert not np.allclose(after, before[~stopped])


# --------------------------------------------------------------------------- Bayes


def test_nothing_flown_near_the_cloud_keeps_all_its_mass() -> None:
    c = pmap.seed(_alert(), MODEL, 5.0, 10.0)
    far = plan_track((10.0, 10.0), c.t, [(10.0, 590.0)], 12.0)
    pmap.observe(c, [far], c.t + 40.0, 12.7, MODEL, 1.0)
    assert c.mass == pytest.approx(1.0)
    assert c.t == pytest.approx(50.0)  # seeded at t_seen = 10, flown for 40 s


@pytest.mark.parametrize("pd", [1.0, 0.8])
def test_covered_particles_lose_what_the_footprint_says(pd: float) -> None:
    """A particle loses pd of its weight exactly when the footprint (radius r around the
    UAV) passed over it, judged against the exact first contact of the two paths; the
    posterior is still a distribution (it sums to one)."""
    print(f"seed={SEED}")
    c = pmap.seed(_alert(lkp=(300.0, 300.0), heading=0.0, t_seen=0.0), MODEL, 15.0, 60.0)
    sweep = plan_track((250.0, 300.0), 0.0, [(300.0, 300.0), (300.0, 330.0), (360.0, 330.0)], 12.0)
    radius = 12.7
    t1 = 14.0
    w_before = c.w.copy()
    paths = []
    for k in range(len(c.w)):
        vx, vy = c.v[k]
        stop_t = float(min(c.t_stop[k], 1e9))
        end = c.xy0[k] + c.v[k] * min(stop_t, t1)
        paths.append(plan_track(tuple(c.xy0[k]), 0.0, [tuple(end)], math.hypot(vx, vy) or 1.0))
    pmap.observe(c, [sweep], t1, radius, MODEL, pd)
    exact = np.array(
        [
            first_contact(sweep, p if math.hypot(*c.v[k]) > 0 else stationary(tuple(c.xy0[k])),
                          0.0, t1, radius) is not None
            for k, p in enumerate(paths)
        ]
    )  # fmt: skip
    lost = c.w < w_before
    assert exact.sum() > 100  # the sweep went through the cloud
    # the chord between exact placements may differ only for particles grazing the rim
    assert (lost != exact).sum() <= 0.01 * len(c.w)
    assert np.allclose(c.w[lost], 1.0 - pd)
    assert np.allclose(c.w[~lost], 1.0)
    post = c.w / c.w.sum()
    assert post.sum() == pytest.approx(1.0)
    assert c.mass == pytest.approx(1.0 - pd * lost.mean())


def test_covered_cells_lose_mass_as_the_coverage_map_says() -> None:
    c = pmap.seed(_alert(t_seen=0.0, heading=0.0), pmap.Model(600, 600, 0.0), 20.0, 0.0)
    covered = np.full(GRID.shape, -np.inf)
    i, j = GRID.cell_of(300.0, 300.0)
    covered[i, j] = 5.0
    inside = np.array([GRID.cell_of(x, y) == (i, j) for x, y in c.at(5.0)])
    pmap.observe_cells(c, GRID, covered, pmap.Model(600, 600, 0.0), 0.9)
    assert inside.any()
    assert np.allclose(c.w[inside], 0.1) and np.allclose(c.w[~inside], 1.0)


def test_the_prior_holds_no_one_an_observer_would_have_seen() -> None:
    watch = np.array([[300.0, 300.0, 30.0], [100.0, 500.0, 30.0]])
    c = pmap.seed_prior(MODEL, 3000, watch, 0.0, key=SEED)
    print(f"seed={SEED}")
    # first_sighting agrees with sampling each particle's path finely
    ts = np.linspace(0.0, 300.0, 3001)
    for k in range(0, 3000, 97):
        pts = c.xy0[k] + c.v[k] * (np.minimum(ts, c.t_stop[k]) - c.t0)[:, None]
        d = np.hypot(pts[:, None, 0] - watch[None, :, 0], pts[:, None, 1] - watch[None, :, 1])
        hit = (d <= watch[None, :, 2]).any(axis=1)
        brute = ts[np.argmax(hit)] if hit.any() else math.inf
        got = c.seen_at[k] if c.seen_at[k] <= 300.0 else math.inf
        assert got == pytest.approx(brute, abs=0.11) or (math.isinf(got) and math.isinf(brute))
    m0 = c.mass
    pmap.observe(c, [], 120.0, 12.7, MODEL, 1.0)
    assert c.mass < m0  # walkers into the observers' view are gone by t = 120
    assert (c.w[c.seen_at <= 120.0] == 0.0).all()


# --------------------------------------------------------------------------- plan


def test_the_plan_goes_where_the_mass_will_be_and_stays_in_the_own_cells() -> None:
    a = _alert(lkp=(410.0, 300.0), heading=0.0, t_seen=0.0)
    c = pmap.seed(a, MODEL, 2.0, 2.0)
    pmap.propagate(c, 30.0, MODEL)
    own = np.ones(GRID.shape, dtype=bool)
    p = pmap.plan([c], GRID, own, (0.0, 300.0), 30.0, 12.0, MODEL)
    assert len(p.cells) == pmap.Params().horizon
    assert sum(p.gain) > 0.8  # 16 cells of an 18 m footprint hold nearly all of a 2 m/s ray
    # the first half flies east along the ray (y = 300 lies in row 16), from the LKP on
    lkp_col = GRID.cell_of(*a.lkp)[0]
    assert all(j == 16 and i >= lkp_col for i, j in p.cells[:8])
    assert [i for i, _ in p.cells[:8]] == sorted(i for i, _ in p.cells[:8])
    assert p.arrival == sorted(p.arrival)
    west = own.copy()
    west[lkp_col:, :] = False
    assert pmap.plan([c], GRID, west, (0.0, 300.0), 30.0, 12.0, MODEL).cells == []


# --------------------------------------------------------------------------- the UAV


def _scenario(name: str, **changes: object):
    sc = parse((ROOT / "launch" / name).read_bytes(), name)
    return msgspec.structs.replace(sc, **changes)


def test_a_pmap_uav_searches_an_alert_and_finds_the_survivor() -> None:
    from swarm.tools import search

    base = _scenario("montecarlo_600m.toml")
    alerted = 0
    for k in range(8):
        sc = search.draw(base, SEED, k, "pmap")
        r = events.run(sc, t_max=1800.0)
        if r.alerted:
            alerted += 1
            assert r.found, f"trial {k}: alerted at {r.alerted} but never found"
            assert r.uavs["uav1"].clouds == {}  # the find closed the cloud
    assert alerted
    print(f"seed={SEED}")


def test_peers_plans_take_their_sweeps_out_of_a_cloud() -> None:
    """A UAV applies a peer's published plan to its clouds: mass the peer has swept is not
    searched twice."""
    base = _scenario("montecarlo_600m.toml")
    two = [base.uavs[0], msgspec.structs.replace(base.uavs[0], id="uav2", home=(600.0, 600.0))]
    sc = msgspec.structs.replace(base, strategy="pmap", uavs=two, survivors=[])
    s, _ = uav_sm.init(uav_sm.UavConfig.from_scenario(sc, "uav1"), 0.0)
    alert = _alert(lkp=(300.0, 300.0), heading=0.0, t_seen=0.0)
    s.alerts["s1"] = alert
    s.clouds["s1"] = pmap_search._pmap_seed(s, alert, 0.0)
    plan = Plan(
        uav="uav2", t=0.0, mode="pmap", start=(290.0, 300.0), t_start=0.0, speed=12.0,
        waypoints=[(340.0, 300.0)],
    )  # fmt: skip
    machine._absorb(s, plan)
    pmap_search._pmap_sync(s, 5.0)
    assert s.clouds["s1"].mass < 0.1  # uav2 flew along the whole ray
    machine._repartition(s, frozenset({"uav1"}), 5.0, [])
    assert "uav2" not in s.peer_tracks  # a lost peer's plan searches nothing any more


def test_a_searched_out_cloud_is_widened_not_given_up() -> None:
    sc = _scenario("montecarlo_600m.toml", strategy="pmap", survivors=[])
    cfg = uav_sm.UavConfig.from_scenario(sc, sc.uavs[0].id)
    s, _ = uav_sm.init(cfg, 0.0)
    alert = _alert(lkp=(100.0, 100.0), t_seen=0.0)
    s.alerts["s1"] = alert
    s.clouds["s1"] = pmap_search._pmap_seed(s, alert, 0.0)
    s.clouds["s1"].w[:] = 0.0  # every particle searched away
    out: list = []
    pmap_search._pmap_widen(s, 50.0, out)
    c = s.clouds["s1"]
    assert c.round >= 1 and c.mass > pmap.Params().low_mass
    assert any(getattr(m, "kind", "") == "pmap_widen" for m in out)


def test_a_pmap_team_finds_the_paper_survivors_in_process() -> None:
    sc = _scenario("paper_5uav.toml", strategy="pmap")
    r = mission.run(sc, dt=0.5)
    assert set(r.found) == {v.id for v in sc.survivors}
    modes = {e.detail.split("->")[1].split()[0] for e in r.events if e.kind == "mode"}
    assert "pmap" in modes
