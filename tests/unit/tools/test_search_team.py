"""The team Monte-Carlo: draws of homes, the references, and the team summary."""

from __future__ import annotations

import math
from pathlib import Path

import msgspec
import numpy as np
import pytest

from schemas.scenario import Scenario
from swarm.mission.scenario import parse
from swarm.tools import search

ROOT = Path(__file__).resolve().parents[3]
SEED = 2031


def load(name: str) -> Scenario:
    return parse((ROOT / "launch" / f"{name}.toml").read_bytes(), name)


def small(name: str = "montecarlo_team5") -> Scenario:
    """The study with a short horizon, so that a few trials run in a second."""
    base = load(name)
    return msgspec.structs.replace(base, timeout=300.0)


def test_file_homes_stay_and_uniform_homes_are_drawn_per_trial() -> None:
    fixed = load("montecarlo_team5")
    assert fixed.montecarlo is not None and fixed.montecarlo.homes == "file"
    d = search.draw(fixed, SEED, 4, "wbe")
    assert [u.home for u in d.uavs] == [u.home for u in fixed.uavs]
    mixed = load("montecarlo_mixed")
    assert mixed.montecarlo is not None and mixed.montecarlo.homes == "uniform"
    a, b = search.draw(mixed, SEED, 0, "wbe"), search.draw(mixed, SEED, 1, "pmap")
    assert [u.home for u in a.uavs] != [u.home for u in b.uavs]
    assert [u.home for u in search.draw(mixed, SEED, 1, "wbe").uavs] == [u.home for u in b.uavs]
    env = mixed.environment
    for u in a.uavs + b.uavs:
        assert 0 <= u.home[0] <= env.width and 0 <= u.home[1] <= env.height
    # The speeds stay with their UAVs: a mixed team keeps its mix.
    assert [u.speed for u in a.uavs] == [u.speed for u in mixed.uavs]
    # Everything else is the draw it would be with fixed homes.
    fixed_mixed = msgspec.structs.replace(
        mixed, montecarlo=msgspec.structs.replace(mixed.montecarlo, homes="file")
    )
    c = search.draw(fixed_mixed, SEED, 0, "wbe")
    assert (c.survivors, c.observers, c.seed) == (a.survivors, a.observers, a.seed)


def test_with_reserve_sets_every_uav() -> None:
    base = load("montecarlo_team5")
    assert search.reserves(base) == [0.1]
    assert search.reserves(search.with_reserve(base, 0.0)) == [0.0]
    assert search.reserves(load("montecarlo_600m")) == [0.0]  # the paper's reading


def test_no_strategy_finds_a_survivor_before_the_bound() -> None:
    print(f"seed {SEED}")
    base = small()
    names = ["wbe", "lawnmower", "pmap", "oracle", "bound"]
    results = search.run(base, 4, names, SEED)
    by = {(r.trial, r.strategy): r for r in results}
    found = 0
    for k in range(4):
        low = by[k, "bound"].times
        assert len(low) == len(base.survivors) and all(math.isfinite(t) for t in low)
        for s in names[:-1]:
            got = by[k, s].times
            assert len(got) == len(low)
            for t, b in zip(got, low, strict=True):
                assert t >= b - 1e-6, (k, s, t, b)
                found += math.isfinite(t)
    assert found > 0
    # The oracle knows every path: it finds every survivor the bound says it can reach in time.
    assert all(math.isfinite(t) for k in range(4) for t in by[k, "oracle"].times)


def test_team_summary_counts_every_survivor() -> None:
    base = small()
    names = ["wbe", "lawnmower", "oracle", "bound"]
    results = search.run(base, 5, names, SEED)
    horizon = search.flight_time(base)
    summary = search.team_summary(results, names, horizon)
    assert summary["trials"] == 5 and summary["survivors_per_trial"] == 5
    rows = {r["strategy"]: r for r in summary["rows"]}
    assert list(rows) == names
    for s, r in rows.items():
        t = np.array([x.times for x in sorted(results, key=lambda x: x.trial) if x.strategy == s])
        assert r["survivors"] == 25
        fb = [r["found_by"][str(x)] for x in search.FOUND_BY]
        assert fb == sorted(fb)  # found by a later time: never fewer
        assert fb[0] == pytest.approx(float((t <= 60).mean()), abs=1e-4)
        assert r["mean_time_s"] == pytest.approx(float(np.minimum(t, horizon).mean()), abs=0.01)
        assert r["all_found"] == pytest.approx(float(np.isfinite(t).all(axis=1).mean()), abs=1e-4)
    assert rows["wbe"]["vs_wbe"]["mean_time"] == 1.0
    assert all(d["mean"] == 0.0 for d in rows["wbe"]["vs_wbe"]["found_by_diff"].values())
    # The bound is a bound: every ratio to it says no better.
    for s in ("wbe", "lawnmower", "oracle"):
        assert rows[s]["vs_bound"]["mean_time"] >= 1.0
        assert all(v is None or v <= 1.0 for v in rows[s]["vs_bound"]["found_by"].values())
    common = rows["wbe"]["mean_time_common_s"]
    assert math.isinf(common) or common <= horizon
    table = search.team_table(summary)
    assert "vs bound" in table and "vs oracle" in table and "paired against WBE" in table


def test_a_single_survivor_study_keeps_its_first_find() -> None:
    """Table 1's rows are what they were: `time` is the first (the only) find."""
    base = load("montecarlo_600m")
    r = search.run_trial(base, 5, 3, "wbe")
    assert len(r.times) == 1 and r.time == r.times[0] == r.all_time
