"""Every rejected scenario case gives exit code 2 and names the field, through the real CLI.

Each bad file is the valid BASE of test_scenario with one edit, run as
`python -m swarm_cli check FILE` (and a few as `swarm launch FILE --no-record`,
which must fail before it starts any process).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.unit.mission.test_scenario import BASE, edit

ROOT = Path(__file__).resolve().parents[2]

CASES = [
    # (case id, file contents, field path that stderr must name)
    ("width-zero", edit("width = 20.0", "width = 0.0"), "environment.width"),
    ("height-negative", edit("height = 20.0", "height = -3.0"), "environment.height"),
    ("cell-zero", edit("cell = 1.0", "cell = 0"), "environment.cell"),
    ("uav-speed-zero", edit("speed = 1.5", "speed = 0.0"), "uavs[0].speed"),
    ("uav-speed-negative", edit("speed = 1.7", "speed = -1.7"), "uavs[2].speed"),
    ("survivor-speed-negative", edit("speed = 0.5", "speed = -0.5"), "survivors[0].speed"),
    (
        "survivor-turn-deg-negative",
        edit("speed = 0.5", "speed = 0.5\nturn_deg = -10.0"),
        "survivors[0].turn_deg",
    ),
    ("altitude-zero", edit("altitude = 2.0", "altitude = 0.0"), "uavs[0].altitude"),
    ("timeout-negative", edit("timeout = 300.0", "timeout = -1.0"), "timeout"),
    ("fov-0", edit("fov_deg = 45.0", "fov_deg = 0.0"), "uavs[0].fov_deg"),
    ("fov-180", edit("fov_deg = 45.0", "fov_deg = 180.0"), "uavs[0].fov_deg"),
    ("fov-negative", edit("fov_deg = 45.0", "fov_deg = -5.0"), "uavs[0].fov_deg"),
    ("bearing-360", edit("bearing_deg = 180.0", "bearing_deg = 360.0"), "survivors[0].bearing_deg"),
    ("duplicate-id-uav", edit('id = "uav2"', 'id = "uav1"'), "uavs[1].id"),
    (
        "duplicate-id-across-sections",
        edit('id = "obs1"', 'id = "s1"'),
        "observers[0].id",
    ),
    ("homes-equal", edit("home = [19.0, 19.0]", "home = [0.0, 19.0]"), "uavs[2].home"),
    ("homes-too-close", edit("home = [19.0, 19.0]", "home = [0.3, 18.8]"), "uavs[2].home"),
    ("home-outside", edit("home = [0.0, 19.0]", "home = [0.0, 21.0]"), "uavs[1].home"),
    ("typo-top-level", edit("timeout = 300.0", "timout = 300.0"), "timout"),
    ("typo-nested", edit("speed = 1.6", "spead = 1.6"), "uavs[1].spead"),
    ("typo-section", edit("[environment]", "[enviroment]"), "enviroment"),
    ("wrong-type-string", edit("speed = 1.5", 'speed = "fast"'), "uavs[0].speed"),
    ("wrong-type-bool", edit("width = 20.0", "width = true"), "environment.width"),
    (
        "list-for-table",
        edit(
            "[environment]\nwidth = 20.0\nheight = 20.0\ncell = 1.0\n",
            "environment = [20.0, 20.0]\n",
        ),
        "environment",
    ),
    ("missing-field", edit("speed = 1.6\n", ""), "uavs[1].speed"),
    ("unknown-agent", edit('agent = "uav2"', 'agent = "uav9"'), "faults[0].agent"),
    ("kill-with-duration", edit('kind = "freeze"', 'kind = "kill"'), "faults[0].duration"),
    ("seed-negative", edit("timeout = 300.0", "timeout = 300.0\nseed = -4"), "seed"),
    ("nan", edit("speed = 1.5", "speed = nan"), "uavs[0].speed"),
    ("inf-in-point", edit("home = [0.0, 0.0]", "home = [inf, 0.0]"), "uavs[0].home[0]"),
    ("not-toml-garbage", bytes(range(256)) * 4, "<file>"),
    ("not-toml-text", "this is = = not [toml", "<file>"),
    ("not-toml-json", '{"environment": {"width": 20.0}}', "<file>"),
    ("not-utf8", b"\xff\xfe\x00garbage", "<file>"),
    ("empty", "", "<file>"),
]


def _write(tmp_path: Path, contents: str | bytes) -> Path:
    f = tmp_path / "bad.toml"
    if isinstance(contents, str):
        f.write_text(contents, encoding="utf-8")
    else:
        f.write_bytes(contents)
    return f


def _swarm(*argv: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "swarm_cli", *map(str, argv)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )


def _assert_rejected(p: subprocess.CompletedProcess[str], path: str) -> None:
    assert p.returncode == 2, f"exit {p.returncode}, stderr: {p.stderr!r}"
    assert f"swarm: error: {path}: " in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    assert p.stdout == ""


def test_base_passes_check(tmp_path: Path) -> None:
    p = _swarm("check", _write(tmp_path, BASE))
    assert p.returncode == 0, p.stderr
    assert "ok (mission base, 3 UAVs" in p.stdout


@pytest.mark.parametrize("contents,path", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_check_rejects_with_exit_2_and_names_the_field(
    tmp_path: Path, contents: str | bytes, path: str
) -> None:
    _assert_rejected(_swarm("check", _write(tmp_path, contents)), path)


def test_check_names_a_bad_area_file_and_exits_2(tmp_path: Path) -> None:
    from tests.unit.mission.test_geo import BOWTIE, GEO

    (tmp_path / "plain.geojson").write_text(json.dumps(BOWTIE))
    _assert_rejected(_swarm("check", _write(tmp_path, GEO)), "plain.geojson")


def test_check_rejects_a_directory_and_a_missing_file(tmp_path: Path) -> None:
    _assert_rejected(_swarm("check", tmp_path), "<file>")
    _assert_rejected(_swarm("check", tmp_path / "nope.toml"), "<file>")


@pytest.mark.parametrize(
    "contents,path",
    [
        (edit("fov_deg = 45.0", "fov_deg = 180.0"), "uavs[0].fov_deg"),
        (edit("home = [19.0, 19.0]", "home = [0.2, 19.0]"), "uavs[2].home"),
        (b"\x00\x01binary", "<file>"),
    ],
    ids=["fov-180", "homes-too-close", "not-toml"],
)
def test_launch_rejects_before_starting_anything(
    tmp_path: Path, contents: str | bytes, path: str
) -> None:
    f = _write(tmp_path, contents)
    out = tmp_path / "runs"
    p = _swarm("launch", f, "--no-record", "--no-report", "--out", out, "--time-scale", "50")
    _assert_rejected(p, path)
    assert not out.exists(), "launch created a run folder for a rejected scenario"
