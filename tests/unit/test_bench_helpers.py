"""The benchmarks' shared helpers: false losses judged by a recording, and the results stamp."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from bench import losses, results_file
from schemas.messages import Event, FaultEvent, Heartbeat, Leave, Pose

ROOT = Path(__file__).resolve().parents[2]


def pose(uav: str, t: float) -> Pose:
    return Pose(uav=uav, t=t, x=1.0, y=1.0, z=5.0, yaw=0.0, mode="wbe")


def lost(reporter: str, t: float, *uavs: str) -> Event:
    detail = f"lost={','.join(uavs)} members=uav1"
    return Event(agent=reporter, t=t, kind="membership", detail=detail)


def fault(t: float, detail: str, kind: str = "fault") -> Event:
    return Event(agent="launcher", t=t, kind=kind, detail=detail)  # type: ignore[arg-type]


def flight(*uavs: str, until: float = 20.0) -> list[Any]:
    return [pose(u, t / 2) for t in range(int(2 * until) + 1) for u in uavs]


def test_a_uav_heard_after_its_loss_is_a_false_loss() -> None:
    msgs = [*flight("uav1", "uav2"), lost("uav1", 5.0, "uav2")]
    got = losses.judge(msgs, t_end=20.0)
    assert (got.total, got.false, got.explained, got.unknown) == (1, 1, 0, 0)
    assert got.false_or_none() == 1
    assert got.false_examples == [{"reporter": "uav1", "lost": "uav2", "t": 5.0, "heard_at": 5.5}]


def test_each_uav_named_is_one_loss() -> None:
    msgs = [*flight("uav1", "uav2", "uav3"), lost("uav1", 5.0, "uav2", "uav3")]
    assert losses.judge(msgs).false == 2


def test_kill_until_respawn_freeze_until_resume_and_leave_explain_a_loss() -> None:
    msgs = [
        *flight("uav1", "uav2", "uav3"),
        fault(4.0, "kill uav2 0"),
        lost("uav1", 4.2, "uav2"),
        fault(5.0, "uav2", kind="respawn"),
        fault(9.0, "freeze uav3 2"),
        lost("uav1", 10.0, "uav3"),
        fault(11.0, "resume uav3"),
        # The frozen UAV wakes and loses the others: its own fault explains that too.
        lost("uav3", 11.5, "uav1"),
        Leave(uav="uav2", t=14.0, battery=0.2),
        lost("uav1", 14.1, "uav2"),
    ]
    got = losses.judge(msgs, grace_s=2.0, t_end=20.0)
    assert (got.total, got.explained, got.false, got.unknown) == (4, 4, 0, 0)
    # Long after the respawn and the resume, a loss is false again.
    later = losses.judge([*msgs, lost("uav1", 16.0, "uav3")], grace_s=2.0)
    assert later.false == 1


def test_a_split_explains_a_loss_across_it_and_not_within_a_side() -> None:
    """The typed notices, read by the same rule as `swarm verify` (history.loss_explained)."""
    split = FaultEvent(t=8.0, action="split", duration=3.0, uavs=[["uav1"], ["uav2", "uav3"]])
    msgs = [
        *flight("uav1", "uav2", "uav3"),
        split,
        lost("uav1", 9.0, "uav2"),
        lost("uav2", 9.5, "uav3"),
        FaultEvent(t=11.0, action="heal"),
        lost("uav1", 20.0, "uav3"),
    ]
    got = losses.judge(msgs, grace_s=2.0, t_end=20.0)
    assert (got.total, got.explained, got.false, got.unknown) == (3, 1, 1, 1)
    assert got.false_examples[0]["reporter"] == "uav2"


def test_never_heard_again_is_unknown() -> None:
    msgs = [*flight("uav1"), *flight("uav2", until=5.0), lost("uav1", 6.0, "uav2")]
    got = losses.judge(msgs, t_end=20.0)
    assert (got.false, got.unknown) == (0, 1)
    assert losses.cell(got.false_or_none(), got.unknown) == "0 (+1 unknown)"


def test_zero_from_nothing_is_no_data() -> None:
    # Not one UAV in the recording: no loss could have shown.
    got = losses.judge([fault(1.0, "kill s4 0")])
    assert got.false_or_none() is None and losses.cell(got.false_or_none()) == "no data"
    assert got.doc()["false_losses"] is None
    # UAVs heard, but not near the mission's end: a zero is unproven, a count is not.
    early = flight("uav1", "uav2", until=5.0)
    assert losses.judge(early, t_end=60.0, cover_s=5.0).false_or_none() is None
    assert losses.judge(early, t_end=8.0, cover_s=5.0).false_or_none() == 0
    shown = [*early, lost("uav1", 2.0, "uav2")]
    assert losses.judge(shown, t_end=60.0).false_or_none() == 1


def test_heartbeats_count_as_heard() -> None:
    beat = Heartbeat(uav="uav2", t=9.0, mode="wbe", battery=1.0, home=(0, 0), partition_version="x")
    msgs = [*flight("uav1"), lost("uav1", 5.0, "uav2"), beat]
    assert losses.judge(msgs).false == 1


def test_stamp_records_parsed_args_and_the_real_head(tmp_path: Path) -> None:
    doc = results_file.stamp({"seconds": 4.0, "out": tmp_path / "x.json", "sizes": [1, 2]})
    assert doc["args"] == {"seconds": 4.0, "out": str(tmp_path / "x.json"), "sizes": [1, 2]}
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=False
    )
    if head.returncode != 0:
        pytest.skip("not a git checkout")
    assert doc["commit"] == head.stdout.strip()
    assert isinstance(doc["dirty"], bool)
    assert doc["dirty"] == bool(doc["dirty_files"])
    assert all(not f.startswith("bench/results/") for f in doc["dirty_files"])


def test_stamp_writes_paths_in_the_repository_relative_to_it(monkeypatch: Any) -> None:
    out = ROOT / "bench" / "results" / "x.json"
    monkeypatch.setattr(sys, "argv", ["bench/x.py", "--out", str(out), f"--at={ROOT}"])
    doc = results_file.stamp({"out": out, "scenario": str(ROOT / "launch" / "a.toml")})
    assert doc["args"] == {"out": "bench/results/x.json", "scenario": "launch/a.toml"}
    assert doc["argv"] == ["--out", "bench/results/x.json", "--at=."]
    # Outside the repository, or a folder that merely starts with its name: as given.
    assert results_file.relative("/elsewhere/x.json") == "/elsewhere/x.json"
    assert results_file.relative(f"{ROOT}-copy/x") == f"{ROOT}-copy/x"


def test_stamp_records_the_command_that_reruns_it(monkeypatch: Any) -> None:
    """A `python -m bench.x` run is recorded as that, whatever path argv[0] holds."""
    out = ROOT / "bench" / "results" / "x.json"
    argv = [str(ROOT / "bench" / "x.py"), "--out", str(out), "--link", "delay 50ms"]
    monkeypatch.setattr(sys, "argv", argv)
    monkeypatch.setattr(results_file, "main_module", lambda: "bench.x")
    doc = results_file.stamp({})
    assert doc["command"] == "python -m bench.x --out bench/results/x.json --link 'delay 50ms'"
    assert doc["argv"] == ["--out", "bench/results/x.json", "--link", "delay 50ms"]
    # Run by its path: the script as given, relative to the repository.
    assert results_file.command(argv[:3], None) == "python bench/x.py --out bench/results/x.json"
    assert results_file.command([], None) == "python"


def test_main_module_is_what_python_m_ran(monkeypatch: Any) -> None:
    """`python -m bench.scale` leaves __main__ the spec of bench.scale; a script run, none."""
    main = ModuleType("__main__")
    monkeypatch.setitem(sys.modules, "__main__", main)
    main.__spec__ = importlib.util.find_spec("bench.scale")
    assert results_file.main_module() == "bench.scale"
    main.__spec__ = importlib.util.find_spec("pytest.__main__")  # `python -m pytest`
    assert results_file.main_module() == "pytest"
    main.__spec__ = None
    assert results_file.main_module() is None


def test_write_turns_nan_and_infinity_into_null(tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "r.json"
    results_file.write(
        {"a": float("nan"), "b": [float("inf"), 1.5], "c": {"d": -float("inf")}}, out
    )
    assert json.loads(out.read_text()) == {"a": None, "b": [None, 1.5], "c": {"d": None}}
    assert "NaN" not in out.read_text() and "Infinity" not in out.read_text()
    assert results_file.show(None) == results_file.show(float("nan")) == "no data"
    assert results_file.show(0.0, ".1f", "%") == "0.0%"
