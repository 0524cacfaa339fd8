"""The event-driven engine: the same missions as the tick runner, far fewer steps."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from swarm import uav as sm
from swarm.mission.scenario import parse
from swarm.sim import events, mission
from swarm.tools import search
from swarm.world import survivor

ROOT = Path(__file__).resolve().parents[3]
SEED = int(os.environ.get("SWARM_TEST_SEED", "11"))


def load(name: str):  # type: ignore[no-untyped-def]
    return parse((ROOT / "launch" / f"{name}.toml").read_bytes(), name)


@pytest.mark.parametrize(
    "name", ["table2_18m_v06", "table2_18m_v03", "table2_20m_v06", "table2_20m_v03"]
)
def test_table2_finds_match_the_tick_runner_exactly(name: str) -> None:
    """The alert comes at t = 0, so no tick delay: both runners must agree to the digit."""
    sc = load(name)
    ticks = mission.run(sc)
    jumps = events.run(sc)
    assert set(jumps.found) == set(ticks.found) == {"s1"}
    assert jumps.found["s1"].t_seen == pytest.approx(ticks.found["s1"].t_seen, abs=1e-6)
    assert jumps.steps < 10


@pytest.mark.parametrize("name", ["paper_3uav", "paper_4uav", "paper_5uav"])
def test_team_missions_find_the_same_survivors(name: str) -> None:
    """Team missions differ only by the tick runner's delivery delay (up to a tick)."""
    sc = load(name)
    ticks = mission.run(sc)
    jumps = events.run(sc, stop_when_found=False)
    assert set(jumps.found) == set(ticks.found)
    for sid, d in ticks.found.items():
        assert jumps.found[sid].t_seen == pytest.approx(d.t_seen, abs=1.0), sid
        assert jumps.found[sid].uav == d.uav


def test_skipping_idle_steps_changes_nothing() -> None:
    """Lazy stepping (only when a UAV has input or is due) gives the same finds as stepping
    every UAV at every event, over seeded Monte-Carlo draws of both strategies."""
    print(f"seed={SEED}")
    base = load("montecarlo_600m")
    for k in range(12):
        for strategy in ("wbe", "lawnmower"):
            sc = search.draw(base, SEED, k, strategy)
            lazy = events.run(sc, t_max=1800.0)
            eager = events.run(sc, t_max=1800.0, lazy=False)
            assert lazy.time_to_find("s1") == eager.time_to_find("s1"), (k, strategy)
            assert lazy.alerted == eager.alerted
            assert lazy.steps == eager.steps
            assert lazy.distance["uav1"] == pytest.approx(eager.distance["uav1"], rel=1e-9)


def test_next_wakeup_includes_the_next_sighting() -> None:
    sc = load("table2_18m_v06")
    trial = events.run(sc, t_max=1.0)
    state = trial.uavs["uav1"]
    due = sm.next_wakeup(state)
    full = events.run(sc)
    assert due == pytest.approx(full.found["s1"].t_seen, abs=1e-9)
    assert due < state.track.t_end


def test_draws_are_seeded_and_shared_by_strategies() -> None:
    base = load("montecarlo_600m")
    a = search.draw(base, 5, 3, "wbe")
    b = search.draw(base, 5, 3, "lawnmower")
    assert a.survivors == b.survivors and a.observers == b.observers
    assert (a.strategy, b.strategy) == ("wbe", "lawnmower")
    assert search.draw(base, 5, 4, "wbe").survivors != a.survivors
    assert len(a.observers) == 30 and all(o.radius == 30.0 for o in a.observers)
    v = a.survivors[0]
    assert 0 <= v.start[0] <= 600 and 0 <= v.start[1] <= 600 and v.speed in (0.6, 2.0)


def test_draws_are_those_of_one_uniform_at_a_time() -> None:
    """The observers' positions are drawn at once: the same numbers, and the same seed after
    them, as drawing x and y one by one."""
    import numpy as np

    base = load("montecarlo_600m")
    env = base.environment
    for k in range(20):
        rng = np.random.default_rng([SEED, k])
        assert base.montecarlo is not None
        # The survivor's start, bearing and speed come first.
        rng.uniform(0, env.width), rng.uniform(0, env.height), rng.uniform(0, 360)
        rng.integers(len(base.montecarlo.survivor_speeds))
        xy = [
            (float(rng.uniform(0, env.width)), float(rng.uniform(0, env.height))) for _ in range(30)
        ]
        sc = search.draw(base, SEED, k, "wbe")
        assert [o.position for o in sc.observers] == xy
        assert sc.seed == int(rng.integers(2**31))


def test_summary_rows() -> None:
    base = load("montecarlo_600m")
    results = search.run(base, 6, ["wbe", "lawnmower"], seed=SEED, jobs=1)
    rows = search.summarise(results, ["wbe", "lawnmower"])
    assert [r["strategy"] for r in rows] == ["wbe", "lawnmower"]
    for r in rows:
        assert r["trials"] == 6
        assert 0.0 <= r["found_fraction"] <= 1.0
        assert r["median_time"] <= r["p90_time"] or math.isinf(r["p90_time"])
    assert rows[1]["median_vs_lawnmower"] == 1.0


def test_default_draws_and_trials_are_what_they_were() -> None:
    """With the noise and turn settings at their defaults, a draw and a trial are bit for bit
    what they were before those settings existed (values from before them)."""
    base = load("montecarlo_600m")
    d = search.draw(base, 5, 3, "wbe")
    v = d.survivors[0]
    assert (v.start, v.bearing_deg, v.speed, d.seed) == (
        (427.0949194633187, 26.988518743674362),
        230.07371996222858,
        0.6,
        838960876,
    )
    assert d.observers[0].position == (15.72427759403665, 91.64618895844663)
    assert d.observers[29].position == (271.4622094932668, 425.91484738676775)
    assert v.turn_deg == 0.0 and all(o.noise_m == o.noise_deg == 0.0 for o in d.observers)
    got = [(r.time, r.distance, r.events) for r in search.run(base, 2, ["wbe"], seed=2026)]
    assert got == [
        (30.873421394628327, 370.48105673554005, 34),
        (446.78815347569673, 5361.457841708362, 45),
    ]


@pytest.mark.parametrize("name", ["montecarlo_600m_noisy", "montecarlo_600m_turning"])
def test_draws_apply_the_tables_noise_and_turns_to_the_same_situation(name: str) -> None:
    """The noisy and turning studies draw the plain study's situations, then add noise to
    every observer and turns to every survivor."""
    plain, hard = load("montecarlo_600m"), load(name)
    mc = hard.montecarlo
    assert mc is not None
    for k in range(5):
        a, b = search.draw(plain, 5, k, "wbe"), search.draw(hard, 5, k, "wbe")
        assert a.seed == b.seed
        assert [(o.position, o.radius) for o in a.observers] == [
            (o.position, o.radius) for o in b.observers
        ]
        assert [(v.start, v.bearing_deg, v.speed) for v in a.survivors] == [
            (v.start, v.bearing_deg, v.speed) for v in b.survivors
        ]
        for o in b.observers:
            assert (o.noise_m, o.noise_deg) == (mc.observer_noise_m, mc.observer_noise_deg)
        for v in b.survivors:
            assert v.turn_deg == (mc.survivor_turn_deg or 0.0)
            assert v.turn_every == (mc.survivor_turn_every or 10.0)


def test_noisy_observers_report_off_the_truth() -> None:
    base = load("montecarlo_600m_noisy")
    seen = 0
    for k in range(12):
        sc = search.draw(base, SEED, k, "wbe")
        trial = events.run(sc, t_max=1800.0)
        assert trial.outcome is not None
        truth = survivor.tracks(sc, 1800.0)
        for sid, a in trial.outcome.alerts.items():
            seen += 1
            assert math.dist(a.lkp, truth[sid].at(a.t_seen)) > 1e-6
    assert seen >= 3


def test_turning_trials_skip_idle_steps_exactly() -> None:
    """Lazy stepping gives the same finds with turning survivors as eager stepping."""
    base = load("montecarlo_600m_turning")
    for k in range(6):
        for strategy in ("wbe", "lawnmower"):
            sc = search.draw(base, SEED, k, strategy)
            lazy = events.run(sc, t_max=1800.0)
            eager = events.run(sc, t_max=1800.0, lazy=False)
            assert lazy.time_to_find("s1") == eager.time_to_find("s1"), (k, strategy)
            assert lazy.steps == eager.steps
            # every turn before the end was an event
            turns = [b for b in survivor.tracks(sc, 1800.0)["s1"].times[1:] if b < lazy.t_end]
            assert lazy.steps > len(turns)
