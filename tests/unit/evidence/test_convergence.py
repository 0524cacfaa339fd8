"""The launcher's live convergence measure (swarm/evidence/convergence.py)."""

from __future__ import annotations

import pytest

from swarm.evidence.convergence import Convergence
from swarm.planners.partition import version_of


def test_convergence_waits_for_every_member() -> None:
    c = Convergence(time_scale=2.0)
    c.expect("kill uav3", 10.0, [{"uav1", "uav2"}])
    v = version_of(["uav1", "uav2"])
    c.saw("uav1", v, 9.0)  # before the fault: does not count
    c.saw("uav1", "other", 10.1)
    c.saw("uav1", v, 10.2)
    assert c.summary()[0]["converged_s"] is None
    c.saw("uav2", v, 11.0)
    (s,) = c.summary()
    assert s["members"] == ["uav1", "uav2"] and s["version"] == v
    assert s["converged_sim_s"] == pytest.approx(1.0) and s["converged_s"] == pytest.approx(0.5)


def test_convergence_of_a_split_wants_each_side_on_its_own_partition() -> None:
    c = Convergence()
    c.expect("split site1|site2", 8.0, [{"uav1", "uav3"}, {"uav2"}, set()])
    whole = version_of(["uav1", "uav2", "uav3"])
    c.saw("uav1", whole, 9.0)  # the old partition: not yet
    c.saw("uav1", version_of(["uav1", "uav3"]), 10.0)
    c.saw("uav3", version_of(["uav1", "uav3"]), 11.0)
    c.saw("uav2", version_of(["uav1", "uav2"]), 11.5)  # not its side's
    assert c.summary()[0]["converged_sim_s"] is None
    c.saw("uav2", version_of(["uav2"]), 12.0)
    (s,) = c.summary()
    assert s["version"] is None and s["converged_sim_s"] == pytest.approx(4.0)
    assert [g["members"] for g in s["groups"]] == [["uav1", "uav3"], ["uav2"]]
