"""`--kill ID@T`, `--freeze ID@T+D`, `--cut ID@T+D` and `--split T+D`."""

from __future__ import annotations

import pytest

from agents.launch.faults import FaultSyntaxError, parse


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
