"""`--kill ID@T`, `--freeze ID@T+D`, `--cut ID@T+D`, and convergence bookkeeping."""

from __future__ import annotations

import pytest

from agents.faults import Convergence, FaultSyntaxError, parse
from swarm.partition import version_of


def test_parse_forms() -> None:
    k = parse("kill", "uav2@30")
    assert (k.kind, k.agent, k.t, k.duration) == ("kill", "uav2", 30.0, 0.0)
    f = parse("freeze", "uav2@20.5+3")
    assert (f.kind, f.agent, f.t, f.duration) == ("freeze", "uav2", 20.5, 3.0)


@pytest.mark.parametrize(
    ("kind", "text"),
    [
        ("kill", "uav2"),
        ("kill", "@3"),
        ("freeze", "uav2@3"),
        ("cut", "uav2@3+0"),
        ("kill", "uav 2@3"),
        ("kill", "uav2@30+3"),
        ("freeze", "uav2@x+1"),
    ],
)
def test_bad_forms(kind: str, text: str) -> None:
    with pytest.raises(FaultSyntaxError):
        parse(kind, text)


def test_convergence_waits_for_every_member() -> None:
    c = Convergence()
    c.expect("kill uav3", 10.0, 1000.0, {"uav1", "uav2"})
    v = version_of(["uav1", "uav2"])
    c.saw("uav1", v, 999.0)  # before the fault: does not count
    c.saw("uav1", "other", 1000.1)
    c.saw("uav1", v, 1000.2)
    assert c.summary()[0]["converged_s"] is None
    c.saw("uav2", v, 1000.5)
    (s,) = c.summary()
    assert s["members"] == ["uav1", "uav2"] and s["converged_s"] == pytest.approx(0.5)
