"""Scenario files: every launch file parses; every kind of bad file names its field."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm.scenario import ScenarioError, parse

LAUNCH = sorted((Path(__file__).resolve().parents[2] / "launch").glob("*.toml"))

BASE = """\
mission = "base"
strategy = "wbe"
time_scale = 10.0
timeout = 300.0
heartbeat_timeout = 1.0

[environment]
width = 20.0
height = 20.0
cell = 1.0

[montecarlo]
observers = 30
observer_radius = 30.0
survivor_speeds = [0.6, 2.0]

[[uavs]]
id = "uav1"
home = [0.0, 0.0]
speed = 1.5
altitude = 2.0
fov_deg = 45.0
footprint_m = 1.2
endurance = 1800.0
after_find = "resume"
respawn_delay = 1.0

[[uavs]]
id = "uav2"
home = [0.0, 19.0]
speed = 1.6

[[uavs]]
id = "uav3"
home = [19.0, 19.0]
speed = 1.7

[[survivors]]
id = "s1"
start = [5.0, 5.0]
bearing_deg = 180.0
speed = 0.5

[[observers]]
id = "obs1"
position = [6.0, 6.0]
radius = 3.0
noise_m = 0.1
noise_deg = 2.0
alerts = [{ survivor = "s1", t = 5.0, bearing_deg = 90.0 }]

[[faults]]
kind = "freeze"
agent = "uav2"
t = 30.0
duration = 2.0
"""


def edit(*pairs: str) -> str:
    """BASE with each (old, new) text replaced; each `old` must occur exactly once."""
    text = BASE
    assert len(pairs) % 2 == 0
    for old, new in zip(pairs[::2], pairs[1::2], strict=True):
        assert text.count(old) == 1, f"{old!r} occurs {text.count(old)} times in BASE"
        text = text.replace(old, new)
    return text


def reject(text: str | bytes, name: str = "bad") -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        parse(text.encode() if isinstance(text, str) else text, name)
    return info.value


# --------------------------------------------------------------------------- good files


@pytest.mark.parametrize("path", LAUNCH, ids=[p.stem for p in LAUNCH])
def test_launch_file_parses(path):
    s = parse(path.read_bytes(), path.stem)
    assert s.mission
    assert len(s.uavs) >= 1
    w, h = s.environment.width, s.environment.height
    for u in s.uavs:
        assert 0 <= u.home[0] <= w and 0 <= u.home[1] <= h
    ids = [u.id for u in s.uavs] + [v.id for v in s.survivors] + [o.id for o in s.observers]
    assert len(ids) == len(set(ids))


def test_launch_files_exist():
    stems = {p.stem for p in LAUNCH}
    assert {"paper_3uav", "paper_4uav", "paper_5uav"} <= stems
    assert len(LAUNCH) >= 5


@pytest.mark.parametrize(
    "stem,homes",
    [
        ("paper_3uav", [(0, 0), (0, 19), (19, 19)]),
        ("paper_4uav", [(0, 0), (0, 19), (19, 19), (19, 0)]),
        ("paper_5uav", [(0, 0), (0, 19), (19, 19), (19, 0), (9, 9)]),
    ],
)
def test_paper_team_files_match_the_paper(stem, homes):
    path = next(p for p in LAUNCH if p.stem == stem)
    s = parse(path.read_bytes(), stem)
    assert (s.environment.width, s.environment.height) == (20.0, 20.0)
    assert [tuple(u.home) for u in s.uavs] == [tuple(map(float, h)) for h in homes]
    assert all(v.speed == 0.5 for v in s.survivors)
    assert all(u.altitude == 2.0 and u.fov_deg == 45.0 for u in s.uavs)


def test_base_is_valid():
    s = parse(BASE.encode(), "whatever")
    assert s.mission == "base"
    assert [u.id for u in s.uavs] == ["uav1", "uav2", "uav3"]
    assert s.uavs[1].altitude == 2.0  # defaults fill in
    assert s.observers[0].alerts[0].survivor == "s1"


def test_mission_defaults_to_the_stem():
    text = edit('mission = "base"\n', "")
    assert parse(text.encode(), "paper_3uav").mission == "paper_3uav"
    assert parse(text, "my file.v2").mission == "my_file_v2"  # str also accepted


# --------------------------------------------------------------------------- bad files

BAD = [
    # (case id, bad text, expected path, message fragment or None)
    (
        "home-outside",
        edit("home = [19.0, 19.0]", "home = [19.0, 25.0]"),
        "uavs[2].home",
        "outside the 20 x 20 m environment",
    ),
    (
        "home-negative",
        edit("home = [0.0, 19.0]", "home = [-0.5, 19.0]"),
        "uavs[1].home",
        "outside the 20 x 20 m environment",
    ),
    ("speed-negative", edit("speed = 1.5", "speed = -1.5"), "uavs[0].speed", None),
    ("speed-zero", edit("speed = 1.7", "speed = 0.0"), "uavs[2].speed", None),
    ("width-zero", edit("width = 20.0", "width = 0.0"), "environment.width", None),
    ("height-negative", edit("height = 20.0", "height = -3.0"), "environment.height", None),
    ("cell-too-big", edit("cell = 1.0", "cell = 25.0"), "environment.cell", "larger"),
    ("fov-0", edit("fov_deg = 45.0", "fov_deg = 0.0"), "uavs[0].fov_deg", None),
    ("fov-180", edit("fov_deg = 45.0", "fov_deg = 180.0"), "uavs[0].fov_deg", None),
    ("duplicate-uav-id", edit('id = "uav2"', 'id = "uav1"'), "uavs[1].id", "duplicate id 'uav1'"),
    (
        "duplicate-across-sections",
        edit('id = "s1"', 'id = "uav3"', 'survivor = "s1"', 'survivor = "uav3"'),
        "survivors[0].id",
        "duplicate",
    ),
    (
        "overlapping-homes",
        edit("home = [19.0, 19.0]", "home = [0.0, 19.0]"),
        "uavs[2].home",
        "uavs[1].home",
    ),
    ("unknown-key-typo", edit("speed = 1.6", "spead = 1.6"), "uavs[1].spead", "spead"),
    (
        "unknown-key-extra",
        edit("endurance = 1800.0", "endurance = 1800.0\nendurence = 3.0"),
        "uavs[0].endurence",
        "endurence",
    ),
    (
        "unknown-key-env",
        edit("height = 20.0", "height = 20.0\nhieght = 20.0"),
        "environment.hieght",
        "hieght",
    ),
    (
        "unknown-key-root",
        edit("timeout = 300.0", "timeout = 300.0\ntimeot = 3.0"),
        "timeot",
        "timeot",
    ),
    ("wrong-type-str", edit("speed = 1.5", 'speed = "fast"'), "uavs[0].speed", "str"),
    ("wrong-type-home", edit("start = [5.0, 5.0]", 'start = "middle"'), "survivors[0].start", None),
    (
        "home-three-coords",
        edit("home = [0.0, 0.0]", "home = [0.0, 0.0, 2.0]"),
        "uavs[0].home",
        None,
    ),
    ("not-toml", "this is = = not [toml", "<file>", None),
    ("not-utf8", b"\xff\xfe\x00garbage", "<file>", None),
    ("missing-speed", edit("speed = 1.6\n", ""), "uavs[1].speed", "speed"),
    (
        "missing-environment",
        edit("[environment]\nwidth = 20.0\nheight = 20.0\ncell = 1.0\n", ""),
        "environment",
        "environment",
    ),
    ("no-uavs", "uavs = []\n[environment]\nwidth = 20.0\nheight = 20.0\n", "uavs", None),
    (
        "survivor-outside",
        edit("start = [5.0, 5.0]", "start = [5.0, 20.5]"),
        "survivors[0].start",
        "outside the 20 x 20 m environment",
    ),
    (
        "observer-outside",
        edit("position = [6.0, 6.0]", "position = [-1.0, 6.0]"),
        "observers[0].position",
        "outside",
    ),
    (
        "alert-unknown-survivor",
        edit('survivor = "s1"', 'survivor = "s9"'),
        "observers[0].alerts[0].survivor",
        "s9",
    ),
    ("strategy-bad", edit('strategy = "wbe"', 'strategy = "greedy"'), "strategy", None),
    (
        "after-find-bad",
        edit('after_find = "resume"', 'after_find = "land"'),
        "uavs[0].after_find",
        None,
    ),
    ("fault-unknown-agent", edit('agent = "uav2"', 'agent = "uav7"'), "faults[0].agent", "uav7"),
    ("fault-kind-bad", edit('kind = "freeze"', 'kind = "explode"'), "faults[0].kind", None),
    ("freeze-no-duration", edit("duration = 2.0", "duration = 0.0"), "faults[0].duration", None),
    ("id-pattern", edit('id = "uav3"', 'id = "uav 3"'), "uavs[2].id", None),
    (
        "bearing-360",
        edit("bearing_deg = 180.0", "bearing_deg = 360.0"),
        "survivors[0].bearing_deg",
        None,
    ),
    (
        "alert-bearing-negative",
        edit("bearing_deg = 90.0", "bearing_deg = -1.0"),
        "observers[0].alerts[0].bearing_deg",
        None,
    ),
    ("survivor-speed-negative", edit("speed = 0.5", "speed = -0.5"), "survivors[0].speed", None),
    ("time-scale-zero", edit("time_scale = 10.0", "time_scale = 0.0"), "time_scale", None),
    ("speed-nan", edit("speed = 1.5", "speed = nan"), "uavs[0].speed", None),
    ("speed-inf", edit("speed = 1.5", "speed = inf"), "uavs[0].speed", None),
    ("home-nan", edit("home = [0.0, 0.0]", "home = [nan, 0.0]"), "uavs[0].home[0]", "finite"),
    ("home-inf", edit("home = [0.0, 19.0]", "home = [0.0, inf]"), "uavs[1].home[1]", None),
    ("width-inf", edit("width = 20.0", "width = inf"), "environment.width", None),
    ("timeout-nan", edit("timeout = 300.0", "timeout = nan"), "timeout", None),
]


@pytest.mark.parametrize("text,path,fragment", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_file_names_its_field(text, path, fragment):
    err = reject(text)
    assert isinstance(err, ValueError)
    assert err.path == path, f"path {err.path!r} (message: {err.message})"
    if fragment is not None:
        assert fragment in err.message
    assert str(err).startswith(f"{path}: ")


# Every float field must be finite: nan, inf and -inf are rejected, naming the field (for a
# point, the offending coordinate).
FLOAT_FIELDS = [
    ("width = 20.0", "width = {}", "environment.width"),
    ("height = 20.0", "height = {}", "environment.height"),
    ("cell = 1.0", "cell = {}", "environment.cell"),
    ("time_scale = 10.0", "time_scale = {}", "time_scale"),
    ("timeout = 300.0", "timeout = {}", "timeout"),
    ("heartbeat_timeout = 1.0", "heartbeat_timeout = {}", "heartbeat_timeout"),
    ("observer_radius = 30.0", "observer_radius = {}", "montecarlo.observer_radius"),
    (
        "survivor_speeds = [0.6, 2.0]",
        "survivor_speeds = [{}, 2.0]",
        "montecarlo.survivor_speeds[0]",
    ),
    ("speed = 1.5", "speed = {}", "uavs[0].speed"),
    ("altitude = 2.0", "altitude = {}", "uavs[0].altitude"),
    ("fov_deg = 45.0", "fov_deg = {}", "uavs[0].fov_deg"),
    ("footprint_m = 1.2", "footprint_m = {}", "uavs[0].footprint_m"),
    ("endurance = 1800.0", "endurance = {}", "uavs[0].endurance"),
    ("respawn_delay = 1.0", "respawn_delay = {}", "uavs[0].respawn_delay"),
    ("home = [0.0, 0.0]", "home = [{}, 0.0]", "uavs[0].home[0]"),
    ("start = [5.0, 5.0]", "start = [5.0, {}]", "survivors[0].start[1]"),
    ("bearing_deg = 180.0", "bearing_deg = {}", "survivors[0].bearing_deg"),
    ("speed = 0.5", "speed = {}", "survivors[0].speed"),
    ("position = [6.0, 6.0]", "position = [{}, 6.0]", "observers[0].position[0]"),
    ("radius = 3.0", "radius = {}", "observers[0].radius"),
    ("noise_m = 0.1", "noise_m = {}", "observers[0].noise_m"),
    ("noise_deg = 2.0", "noise_deg = {}", "observers[0].noise_deg"),
    ("t = 5.0,", "t = {},", "observers[0].alerts[0].t"),
    ("bearing_deg = 90.0", "bearing_deg = {}", "observers[0].alerts[0].bearing_deg"),
    ("t = 30.0", "t = {}", "faults[0].t"),
    ("duration = 2.0", "duration = {}", "faults[0].duration"),
]
NONFINITE = [
    pytest.param(edit(old, new.format(v)), path, id=f"{path}={v}")
    for old, new, path in FLOAT_FIELDS
    for v in ("nan", "inf", "-inf")
]


@pytest.mark.parametrize("text,path", NONFINITE)
def test_non_finite_value_rejected(text, path):
    err = reject(text)
    assert err.path == path, f"path {err.path!r} (message: {err.message})"


def test_error_carries_message_and_path():
    err = reject(edit("home = [19.0, 19.0]", "home = [30.0, 19.0]"))
    assert err.path == "uavs[2].home"
    assert err.message == "(30, 19) is outside the 20 x 20 m environment"
    assert str(err) == "uavs[2].home: (30, 19) is outside the 20 x 20 m environment"
