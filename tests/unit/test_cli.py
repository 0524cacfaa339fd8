"""`swarm plan`, `swarm schemas` and `swarm check` from the command line's point of view."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarm.cli import main
from swarm.grid import grid_of
from swarm.partition import compute
from swarm.scenario import parse

ROOT = Path(__file__).resolve().parents[2]


def test_plan_wbe_json(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(
        [
            "plan",
            "wbe",
            "--size",
            "18x18",
            "--cell",
            "1",
            "--lkp",
            "9,9",
            "--bearing",
            "135",
            "--json",
        ]
    )
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["order"][0] == [9, 9]
    assert doc["N"] == 9
    assert doc["weights"] == {"W1": 820, "W2": 91, "W3": 10, "W4": 1, "W5": 7381}
    assert len(doc["weight_map"]) == 18 and len(doc["weight_map"][0]) == 18
    assert len(doc["order"]) == 18 * 18


def test_plan_restricted_to_partition(capsys: pytest.CaptureFixture[str]) -> None:
    path = ROOT / "launch" / "paper_5uav.toml"
    rc = main(
        [
            "plan",
            "wbe",
            "--scenario",
            str(path),
            "--uav",
            "uav5",
            "--lkp",
            "9,12",
            "--bearing",
            "90",
            "--json",
        ]
    )
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    sc = parse(path.read_bytes(), "paper_5uav")
    own = compute(grid_of(sc), {u.id: u.home for u in sc.uavs}).cells_of("uav5")
    assert {tuple(c) for c in doc["order"]} == own


def test_plan_png(tmp_path: Path) -> None:
    out = tmp_path / "fig3.png"
    assert main(["plan", "wbe", "--lkp", "9,9", "--bearing", "135", "--png", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out2 = tmp_path / "lm.png"
    path = str(ROOT / "launch" / "paper_3uav.toml")
    assert main(["plan", "lawnmower", "--scenario", path, "--uav", "uav2", "--png", str(out2)]) == 0
    assert out2.stat().st_size > 1000


@pytest.mark.parametrize(
    "argv",
    [
        ["plan", "wbe", "--size", "18by18", "--lkp", "1,1"],
        ["plan", "wbe", "--lkp", "30,1"],
        ["plan", "wbe"],
        ["plan", "lawnmower", "--uav", "uav1"],
    ],
)
def test_bad_plan_input_exits_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    assert "error" in capsys.readouterr().err


def test_bad_scenario_names_field_and_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = (ROOT / "launch" / "paper_3uav.toml").read_text()
    bad = good.replace("home = [19.0, 19.0]", "home = [25.0, 3.0]")
    f = tmp_path / "bad.toml"
    f.write_text(bad)
    assert main(["check", str(f)]) == 2
    err = capsys.readouterr().err
    assert "uavs[2].home: (25, 3) is outside the 20 x 20 m environment" in err


def test_schemas_command_writes_every_type(tmp_path: Path) -> None:
    assert main(["schemas", "--out", str(tmp_path)]) == 0
    names = sorted(p.stem for p in tmp_path.glob("*.json"))
    assert "Alert" in names and "Pose" in names and len(names) == 14


PAPER_3 = str(ROOT / "launch" / "paper_3uav.toml")


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["agent", "noise", "--scenario", PAPER_3], "needs --connect"),
        (
            [
                "agent",
                "noise",
                "--scenario",
                PAPER_3,
                "--connect",
                "tcp/127.0.0.1:1",
                "--kinds",
                "x",
            ],
            "--kinds: unknown x",
        ),
        (
            ["agent", "noise", "--scenario", PAPER_3, "--connect", "tcp/127.0.0.1:1"]
            + ["--noise-rate", "0"],
            "--noise-rate must be positive",
        ),
        (["launch", PAPER_3, "--noise", "-5"], "--noise must be positive"),
    ],
)
def test_bad_noise_flags_exit_2(
    argv: list[str], fragment: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    assert fragment in capsys.readouterr().err
