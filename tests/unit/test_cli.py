"""`swarm plan`, `swarm schemas` and `swarm check` from the command line's point of view."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from schemas.messages import MESSAGE_TYPES
from swarm.mission.scenario import parse
from swarm.planners.partition import capability_of, compute
from swarm.space.grid import grid_of
from swarm_cli.main import main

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


def test_plan_partition_json_mixed_team(capsys: pytest.CaptureFixture[str]) -> None:
    path = ROOT / "launch" / "mixed_team.toml"
    assert main(["plan", "partition", "--scenario", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    sc = parse(path.read_bytes(), "mixed_team")
    grid = grid_of(sc)
    homes = {u.id: u.home for u in sc.uavs}
    part = compute(grid, homes, {u.id: capability_of(u) for u in sc.uavs})
    assert doc["method"] == "power"
    assert doc["members"] == ["uav1", "uav2", "uav3"]
    assert doc["version"] == part.version
    assert [u["cells"] for u in doc["uavs"]] == [len(part.cells_of(m)) for m in part.members]
    assert sum(u["cells"] for u in doc["uavs"]) == grid.nx * grid.ny
    voronoi = compute(grid, homes)
    assert [u["voronoi_cells"] for u in doc["uavs"]] == [
        len(voronoi.cells_of(m)) for m in voronoi.members
    ]
    sweeps = [u["sweep_s"] for u in doc["uavs"]]
    assert doc["ratio"] == pytest.approx(max(sweeps) / min(sweeps), rel=1e-3)
    assert doc["ratio"] <= 1.25 < 2.0 < doc["voronoi_ratio"]
    assert [u["speed"] for u in doc["uavs"]] == [6.0, 12.0, 18.0]


def test_plan_partition_alive_and_equal_team(capsys: pytest.CaptureFixture[str]) -> None:
    mixed = str(ROOT / "launch" / "mixed_team.toml")
    assert main(["plan", "partition", "--scenario", mixed, "--alive", "uav1,uav3", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["members"] == ["uav1", "uav3"] and doc["ratio"] <= 1.25
    equal = str(ROOT / "launch" / "paper_5uav.toml")
    assert main(["plan", "partition", "--scenario", equal, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["method"] == "voronoi"
    assert doc["ratio"] == doc["voronoi_ratio"]
    assert all(u["cells"] == u["voronoi_cells"] for u in doc["uavs"])
    assert main(["plan", "partition", "--scenario", mixed]) == 0
    text = capsys.readouterr().out
    assert "power of 3 UAVs" in text and "slowest/fastest sweep" in text


def test_plan_partition_png(tmp_path: Path) -> None:
    out = tmp_path / "partition.png"
    path = str(ROOT / "launch" / "mixed_team.toml")
    assert main(["plan", "partition", "--scenario", path, "--png", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plan_lawnmower_flies_the_power_cell(capsys: pytest.CaptureFixture[str]) -> None:
    path = ROOT / "launch" / "mixed_team.toml"
    assert main(["plan", "lawnmower", "--scenario", str(path), "--uav", "uav1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    sc = parse(path.read_bytes(), "mixed_team")
    caps = {u.id: capability_of(u) for u in sc.uavs}
    own = compute(grid_of(sc), {u.id: u.home for u in sc.uavs}, caps).cells_of("uav1")
    assert {tuple(c) for c in doc["order"]} == own


@pytest.mark.parametrize(
    "argv",
    [
        ["plan", "partition"],
        [
            "plan",
            "partition",
            "--scenario",
            str(ROOT / "launch" / "mixed_team.toml"),
            "--alive",
            "uav1,uav9",
        ],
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
    assert names == sorted(t.__name__ for t in MESSAGE_TYPES)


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


# --------------------------------------------------------------------------- launch over sites
# Each of these is a usage error found before anything starts, and without root: the tests
# run as a user who is not root (os.geteuid patched), and a launch that got as far as
# `launcher.run` fails the test instead of running a mission.


@pytest.fixture
def not_root(monkeypatch: pytest.MonkeyPatch) -> None:
    import os

    from agents.launch import launcher

    def no_launch(*args: object, **kw: object) -> None:
        raise AssertionError("swarm launch got past its usage checks")

    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    monkeypatch.setattr(launcher, "run", no_launch)


def with_sites(tmp_path: Path, extra: str = "") -> str:
    text = (ROOT / "launch" / "paper_3uav.toml").read_text()
    text += '\n[[sites]]\nid = "a"\nagents = ["uav1"]\n\n[[sites]]\nid = "b"\n' + extra
    f = tmp_path / "sited.toml"
    f.write_text(text)
    return str(f)


LAUNCH_SITES_BAD = [
    ("split-without-sites", ["--split", "8+5"], "--split: a split cuts sites apart"),
    ("split-malformed", ["--sites", "2", "--split", "8"], "--split: expected T+D"),
    ("split-of-no-duration", ["--sites", "2", "--split", "8+0"], "--split: expected T+D"),
    ("link-without-sites", ["--link", "delay 5ms"], "--link: the links are between sites"),
    ("link-unknown-word", ["--sites", "2", "--link", "rate 1mbit"], "--link: 'rate' is not"),
    ("link-no-value", ["--sites", "2", "--link", "delay"], "--link: 'delay' needs a value"),
    ("link-over-100", ["--sites", "3", "--link", "loss 150%"], "--link: 'loss' 150%"),
    ("link-empty", ["--sites", "2", "--link", ""], "--link: empty link setting"),
    ("sites-0", ["--sites", "0"], "--sites: 1 to 200 sites, not 0"),
    ("sites-negative", ["--sites", "-3"], "--sites: 1 to 200 sites, not -3"),
    ("sites-too-many", ["--sites", "201"], "--sites: 1 to 200 sites, not 201"),
    # Refused as a usage error before any check for root: root could not run it either.
    ("cut-with-sites", ["--sites", "2", "--cut", "uav1@10+3"], "--cut: over sites"),
]


@pytest.mark.parametrize(
    "flags,fragment", [c[1:] for c in LAUNCH_SITES_BAD], ids=[c[0] for c in LAUNCH_SITES_BAD]
)
@pytest.mark.usefixtures("not_root")
def test_bad_sites_flags_exit_2_naming_the_flag(
    flags: list[str], fragment: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["launch", PAPER_3, "--no-record", *flags]) == 2
    err = capsys.readouterr().err
    assert fragment in err, err


@pytest.mark.usefixtures("not_root")
def test_sites_flag_with_a_scenario_that_has_sites_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["launch", with_sites(tmp_path), "--sites", "2"]) == 2
    err = capsys.readouterr().err
    assert "--sites: the scenario has its own 2 [[sites]]" in err, err


@pytest.mark.usefixtures("not_root")
def test_a_bad_link_over_the_scenarios_sites_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["launch", with_sites(tmp_path), "--link", "loss 5"]) == 2
    assert "--link: 'loss' needs a value" in capsys.readouterr().err


@pytest.mark.usefixtures("not_root")
def test_a_cut_in_a_scenario_with_sites_is_refused_like_the_flag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = with_sites(
        tmp_path, '\n[[faults]]\nkind = "cut"\nagent = "uav2"\nt = 10.0\nduration = 3.0\n'
    )
    assert main(["launch", f]) == 2
    err = capsys.readouterr().err
    assert "over sites" in err, err


@pytest.mark.usefixtures("not_root")
def test_good_sites_flags_reach_the_root_check(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Nothing wrong with the flags: what stops a user who is not root is the root check.
    argv = ["launch", PAPER_3, "--sites", "2", "--split", "8+5", "--link", "delay 5ms 1ms"]
    assert main(argv) == 2
    assert "--sites needs root" in capsys.readouterr().err
    assert main(["launch", with_sites(tmp_path), "--split", "8+5"]) == 2
    assert "--sites needs root" in capsys.readouterr().err


def test_cut_with_sites_is_refused_once_cuts_could_be_made(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # As root (where --cut's own check passes), --cut over sites is still a usage error.
    from agents.launch import launcher
    from agents.network import netns

    def no_launch(*args: object, **kw: object) -> None:
        raise AssertionError("swarm launch got past its usage checks")

    monkeypatch.setattr(netns, "available", lambda: None)
    monkeypatch.setattr(launcher, "run", no_launch)
    assert main(["launch", PAPER_3, "--sites", "2", "--cut", "uav1@10+3"]) == 2
    assert "--cut: over sites, cut the links between them with --split" in capsys.readouterr().err


@pytest.mark.usefixtures("not_root")
def test_a_scenario_link_without_sites_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = 'link = "delay 5ms"\n' + (ROOT / "launch" / "paper_3uav.toml").read_text()
    f = tmp_path / "linked.toml"
    f.write_text(text)
    assert main(["launch", str(f)]) == 2
    assert "link: the scenario's links are between sites" in capsys.readouterr().err


@pytest.mark.usefixtures("not_root")
def test_each_site_has_a_router_that_can_be_killed(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["launch", PAPER_3, "--kill", "router3@5"]) == 2
    assert "--kill: 'router3' is not an agent" in capsys.readouterr().err
    # Over three sites there is a router3: the flags are fine, root is what is missing.
    assert main(["launch", PAPER_3, "--sites", "3", "--kill", "router3@5"]) == 2
    assert "--sites needs root" in capsys.readouterr().err


@pytest.mark.usefixtures("not_root")
def test_secure_over_more_sites_than_the_acl_knows_is_refused(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["launch", PAPER_3, "--sites", "9", "--secure"]) == 2
    assert "--secure: the access control knows 8 routers" in capsys.readouterr().err


# --------------------------------------------------------------------------- the live view
@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["launch", PAPER_3, "--view", "localhost:http"], "--view: 'localhost:http' is not"),
        (["launch", PAPER_3, "--view", "70000"], "--view: '70000' is not [HOST:]PORT"),
        (["launch", PAPER_3, "--view", "8765", "--secure"], "not with --secure"),
        (["view", "--mission", "m"], "view needs --connect"),
        (["view", "--connect", "tcp/127.0.0.1:1"], "view needs --mission"),
        (
            ["view", "--connect", "tcp/127.0.0.1:1", "--mission", "m", "--port", "-1"],
            "--view: '127.0.0.1:-1' is not [HOST:]PORT",
        ),
    ],
)
def test_bad_view_flags_exit_2(
    argv: list[str], fragment: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    assert fragment in capsys.readouterr().err


def test_view_address_forms() -> None:
    from agents.process.viewer import Address

    assert Address.parse("8765") == Address("127.0.0.1", 8765)
    assert Address.parse("0.0.0.0:0") == Address("0.0.0.0", 0)
    assert Address.parse("[::1]:9000") == Address("::1", 9000)


def test_a_view_port_in_use_is_refused_before_anything_starts(
    capsys: pytest.CaptureFixture[str],
) -> None:
    import socket

    with socket.create_server(("127.0.0.1", 0)) as busy:
        port = busy.getsockname()[1]
        assert main(["launch", PAPER_3, "--view", str(port)]) == 2
        assert f"--view: cannot serve on 127.0.0.1:{port}" in capsys.readouterr().err


@pytest.mark.usefixtures("not_root")
def test_two_freezes_of_one_agent_that_overlap_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    # At time scale 10 the first freeze (3 wall s) lasts until t=40.
    flags = ["--time-scale", "10", "--freeze", "uav1@10+3", "--freeze", "uav1@20+3"]
    assert main(["launch", PAPER_3, "--no-record", *flags]) == 2
    err = capsys.readouterr().err
    assert "freeze uav1@20 starts before freeze uav1@10 ends (t=40" in err, err
    # Within a wall second of its end is too soon (faults fire on the launcher's tick).
    assert main(["launch", PAPER_3, "--no-record", *flags[:4], "--freeze", "uav1@45+3"]) == 2
    assert "and 1 s wall more" in capsys.readouterr().err
    # Once the first is over, or on another agent, they are fine.
    for later in (["--freeze", "uav1@51+3"], ["--freeze", "uav2@20+3"]):
        with pytest.raises(AssertionError, match="got past its usage checks"):
            main(["launch", PAPER_3, "--no-record", *flags[:4], *later])


@pytest.mark.usefixtures("not_root")
def test_verify_without_a_recording_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["launch", PAPER_3, "--no-record", "--verify"]) == 2
    assert "--verify checks the recording: not with --no-record" in capsys.readouterr().err


def test_launch_verdict_on_a_missing_recording_is_a_broken_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from swarm_cli.main import _verify_run

    gone = tmp_path / "never-written.mcap"
    assert _verify_run(gone, None) is False
    assert f"verify: {gone}: cannot read {gone}" in capsys.readouterr().out
