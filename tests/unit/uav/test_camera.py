"""A camera that can miss: passes, their seeded draws, and the same finds in every engine."""

from __future__ import annotations

import math
import os
from pathlib import Path

import msgspec
import pytest

from schemas.scenario import DetectionModel, Scenario
from swarm.mission.errors import ScenarioError
from swarm.mission.scenario import parse
from swarm.sim import events, mission
from swarm.space.motion import contact_end, passes, plan_track, stationary
from swarm.tools import search
from swarm.uav import camera

ROOT = Path(__file__).resolve().parents[3]
SEED = int(os.environ.get("SWARM_TEST_SEED", "23"))


def load(name: str) -> Scenario:
    return parse((ROOT / "launch" / f"{name}.toml").read_bytes(), name)


def test_a_pass_is_the_stretch_under_the_footprint() -> None:
    """A UAV flying along x over a survivor at (50, 0): it is within 5 m from x = 45 to 55."""
    uav = plan_track((0.0, 0.0), 0.0, [(100.0, 0.0), (0.0, 0.0)], 10.0)
    here = stationary((50.0, 0.0))
    begun, inside = passes(uav, here, 0.0, 20.0, 5.0, inside=False)
    assert begun == pytest.approx([4.5, 14.5]) and not inside
    assert contact_end(uav, here, 4.5, 20.0, 5.0) == pytest.approx(5.5)
    # Under way at t0: that pass began before, and is not counted again.
    begun, inside = passes(uav, here, 5.0, 20.0, 5.0, inside=True)
    assert begun == pytest.approx([14.5]) and not inside
    begun, inside = passes(uav, here, 0.0, 15.0, 5.0, inside=False)
    assert begun == pytest.approx([4.5, 14.5]) and inside


def test_pass_pd_and_its_draws() -> None:
    assert camera.pass_pd(None, 18.0) == 1.0
    assert camera.pass_pd(DetectionModel(pd=0.8), 18.0) == 0.8
    # Search theory: one sweep of tracks S apart with sweep width W finds 1 - exp(-W/S).
    assert camera.pass_pd(DetectionModel(sweep_width=18.0), 18.0) == pytest.approx(1 - math.e**-1)
    print(f"seed={SEED}")
    draws = [camera.detects(SEED, "uav1", "s1", k, 0.3) for k in range(4000)]
    assert draws == [camera.detects(SEED, "uav1", "s1", k, 0.3) for k in range(4000)]
    assert 0.27 < sum(draws) / len(draws) < 0.33
    other = [camera.detects(SEED, "uav2", "s1", k, 0.3) for k in range(4000)]
    assert other != draws  # each UAV, survivor and pass has a draw of its own
    assert all(camera.detects(SEED, "uav1", "s1", k, 1.0) for k in range(100))


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        ("[detection]\npd = 0.0\n", "detection.pd"),
        ("[detection]\npd = 1.5\n", "detection.pd"),
        ("[detection]\npd = 0.5\nsweep_width = 10.0\n", "detection"),
        ("[detection]\nsweep_width = -1.0\n", "detection.sweep_width"),
    ],
)
def test_a_bad_detection_model_names_its_field(edit: str, field: str) -> None:
    text = (ROOT / "launch" / "paper_3uav.toml").read_text()
    with pytest.raises(ScenarioError) as e:
        parse(text + "\n" + edit, "bad")
    assert e.value.path == field


def test_a_miss_costs_time_and_both_engines_see_the_same_passes() -> None:
    """At pd 0.5 the tick engine and the event engine find the same survivors at the same
    times (up to a tick's delivery); a survivor found at pd 1 is found no sooner at 0.5
    when the UAV flies the same way until then (a lawnmower, which ignores alerts)."""
    print(f"seed={SEED}")
    base = load("montecarlo_600m")
    later = 0
    for k in range(6):
        sure = search.draw(base, SEED, k, "lawnmower")
        sc = msgspec.structs.replace(sure, detection=DetectionModel(pd=0.5))
        jumps, ticks = events.run(sc), mission.run(sc, dt=0.25)
        assert set(jumps.found) == set(ticks.found), k
        for sid, d in ticks.found.items():
            assert jumps.found[sid].t_seen == pytest.approx(d.t_seen, abs=0.5), (k, sid)
        t_sure, t_miss = events.run(sure).time_to_find("s1"), jumps.time_to_find("s1")
        assert t_miss >= t_sure, k
        later += t_miss > t_sure
    assert later > 0  # some pass missed
