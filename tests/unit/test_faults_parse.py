"""`--kill ID@T`, `--freeze ID@T+D`, `--cut ID@T+D`, `--split T+D`, and convergence
bookkeeping."""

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


def test_split_form() -> None:
    f = parse("split", "8+5")
    assert (f.kind, f.agent, f.t, f.duration, f.sides) == ("split", None, 8.0, 5.0, [])


@pytest.mark.parametrize("text", ["8", "8+0", "uav1@8+5", "8+x", "+5", "1.2.3+4"])
def test_bad_split_forms(text: str) -> None:
    with pytest.raises(FaultSyntaxError, match="--split"):
        parse("split", text)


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
