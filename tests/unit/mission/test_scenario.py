"""Scenario files: every launch file parses; every kind of bad file names its field."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agents.runtime.scenario_file import read_scenario
from swarm.mission.scenario import MIN_HOME_SEPARATION, ScenarioError, parse

LAUNCH = sorted((Path(__file__).resolve().parents[3] / "launch").glob("*.toml"))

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
    s = read_scenario(path)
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
    (
        "turn-deg-negative",
        edit("speed = 0.5", "speed = 0.5\nturn_deg = -5.0"),
        "survivors[0].turn_deg",
        ">= 0",
    ),
    (
        "turn-deg-over-180",
        edit("speed = 0.5", "speed = 0.5\nturn_deg = 181.0"),
        "survivors[0].turn_deg",
        "<= 180",
    ),
    (
        "turn-every-zero",
        edit("speed = 0.5", "speed = 0.5\nturn_every = 0.0"),
        "survivors[0].turn_every",
        "> 0",
    ),
    (
        "turn-every-too-short",
        edit("speed = 0.5", "speed = 0.5\nturn_deg = 10.0\nturn_every = 0.001"),
        "survivors[0].turn_every",
        "turns",
    ),
    (
        "mc-noise-m-negative",
        edit("observers = 30", "observers = 30\nobserver_noise_m = -1.0"),
        "montecarlo.observer_noise_m",
        None,
    ),
    (
        "mc-noise-deg-over-180",
        edit("observers = 30", "observers = 30\nobserver_noise_deg = 200.0"),
        "montecarlo.observer_noise_deg",
        "<= 180",
    ),
    (
        "mc-turn-deg-negative",
        edit("observers = 30", "observers = 30\nsurvivor_turn_deg = -1.0"),
        "montecarlo.survivor_turn_deg",
        None,
    ),
    (
        "mc-turn-every-zero",
        edit("observers = 30", "observers = 30\nsurvivor_turn_every = 0.0"),
        "montecarlo.survivor_turn_every",
        None,
    ),
    (
        "mc-turns-on-too-short-legs",
        edit(
            "observers = 30",
            "observers = 30\nsurvivor_turn_deg = 5.0",
            "speed = 0.5",
            "speed = 0.5\nturn_every = 0.001",
        ),
        "survivors[0].turn_every",
        "turns",
    ),
    (
        "mc-turn-every-too-short",
        edit("observers = 30", "observers = 30\nsurvivor_turn_every = 0.001"),
        "montecarlo.survivor_turn_every",
        "turns",
    ),
    ("time-scale-zero", edit("time_scale = 10.0", "time_scale = 0.0"), "time_scale", None),
    ("speed-nan", edit("speed = 1.5", "speed = nan"), "uavs[0].speed", None),
    ("speed-inf", edit("speed = 1.5", "speed = inf"), "uavs[0].speed", None),
    ("home-nan", edit("home = [0.0, 0.0]", "home = [nan, 0.0]"), "uavs[0].home[0]", "finite"),
    ("home-inf", edit("home = [0.0, 19.0]", "home = [0.0, inf]"), "uavs[1].home[1]", None),
    ("width-inf", edit("width = 20.0", "width = inf"), "environment.width", None),
    ("timeout-nan", edit("timeout = 300.0", "timeout = nan"), "timeout", None),
    # sizes, speeds, durations: > 0 where 0 is meaningless
    ("cell-zero", edit("cell = 1.0", "cell = 0.0"), "environment.cell", None),
    ("cell-negative", edit("cell = 1.0", "cell = -1.0"), "environment.cell", None),
    ("altitude-zero", edit("altitude = 2.0", "altitude = 0.0"), "uavs[0].altitude", None),
    ("footprint-zero", edit("footprint_m = 1.2", "footprint_m = 0"), "uavs[0].footprint_m", None),
    ("endurance-zero", edit("endurance = 1800.0", "endurance = 0.0"), "uavs[0].endurance", None),
    (
        "respawn-delay-negative",
        edit("respawn_delay = 1.0", "respawn_delay = -1.0"),
        "uavs[0].respawn_delay",
        None,
    ),
    ("timeout-zero", edit("timeout = 300.0", "timeout = 0"), "timeout", None),
    (
        "heartbeat-timeout-zero",
        edit("heartbeat_timeout = 1.0", "heartbeat_timeout = 0.0"),
        "heartbeat_timeout",
        None,
    ),
    ("time-scale-negative", edit("time_scale = 10.0", "time_scale = -2.0"), "time_scale", None),
    (
        "observer-radius-negative",
        edit("radius = 3.0", "radius = -3.0"),
        "observers[0].radius",
        None,
    ),
    ("noise-m-negative", edit("noise_m = 0.1", "noise_m = -0.1"), "observers[0].noise_m", None),
    (
        "noise-deg-over-180",
        edit("noise_deg = 2.0", "noise_deg = 181.0"),
        "observers[0].noise_deg",
        "<= 180",
    ),
    ("alert-t-negative", edit("t = 5.0,", "t = -5.0,"), "observers[0].alerts[0].t", None),
    ("fault-t-negative", edit("t = 30.0", "t = -1.0"), "faults[0].t", None),
    ("kill-with-duration", edit('kind = "freeze"', 'kind = "kill"'), "faults[0].duration", "kill"),
    (
        "mc-observers-negative",
        edit("observers = 30", "observers = -1"),
        "montecarlo.observers",
        None,
    ),
    (
        "mc-observers-float",
        edit("observers = 30", "observers = 2.5"),
        "montecarlo.observers",
        "int",
    ),
    (
        "mc-speeds-empty",
        edit("survivor_speeds = [0.6, 2.0]", "survivor_speeds = []"),
        "montecarlo.survivor_speeds",
        None,
    ),
    (
        "mc-speed-negative",
        edit("survivor_speeds = [0.6, 2.0]", "survivor_speeds = [0.6, -2.0]"),
        "montecarlo.survivor_speeds[1]",
        None,
    ),
    (
        "seed-negative",
        edit("heartbeat_timeout = 1.0", "heartbeat_timeout = 1.0\nseed = -1"),
        "seed",
        None,
    ),
    (
        "seed-huge",
        edit("heartbeat_timeout = 1.0", "heartbeat_timeout = 1.0\nseed = 99999999999999999999"),
        "seed",
        None,
    ),
    # angles
    ("fov-negative", edit("fov_deg = 45.0", "fov_deg = -5.0"), "uavs[0].fov_deg", None),
    ("fov-over-180", edit("fov_deg = 45.0", "fov_deg = 270.0"), "uavs[0].fov_deg", None),
    (
        "bearing-negative",
        edit("bearing_deg = 180.0", "bearing_deg = -90.0"),
        "survivors[0].bearing_deg",
        None,
    ),
    # ids and homes
    (
        "duplicate-uav-observer",
        edit('id = "obs1"', 'id = "uav1"'),
        "observers[0].id",
        "also uavs[0]",
    ),
    (
        "homes-too-close",
        edit("home = [19.0, 19.0]", "home = [0.3, 18.8]"),
        "uavs[2].home",
        "from uavs[1].home (0, 19); homes must be at least 0.5 m apart",
    ),
    (
        "homes-close-to-first",
        edit("home = [0.0, 19.0]", "home = [0.2, 0.2]"),
        "uavs[1].home",
        "uavs[0].home",
    ),
    # wrong types and shapes
    ("wrong-type-bool", edit("speed = 1.6", "speed = true"), "uavs[1].speed", "bool"),
    ("wrong-type-id", edit('id = "uav2"', "id = 2"), "uavs[1].id", "int"),
    ("wrong-type-date", edit("speed = 1.6", "speed = 2024-01-01"), "uavs[1].speed", "date"),
    (
        "list-for-table",
        edit(
            "[environment]\nwidth = 20.0\nheight = 20.0\ncell = 1.0\n",
            "environment = [20.0, 20.0]\n",
        ),
        "environment",
        "array",
    ),
    (
        "table-for-list",
        BASE.replace("[[uavs]]", "[uavs]", 1).split("[[uavs]]")[0],
        "uavs",
        "object",
    ),
    ("table-for-number", edit("speed = 1.5", "speed = { value = 1.5 }"), "uavs[0].speed", None),
    (
        "unknown-key-alert",
        edit("bearing_deg = 90.0 }", "bearing_deg = 90.0, bearng = 1.0 }"),
        "observers[0].alerts[0].bearng",
        "bearng",
    ),
    ("unknown-section", BASE + "\n[enviroment]\nwidth = 1.0\n", "enviroment", "enviroment"),
    # not a TOML document at all
    ("empty", "", "<file>", "empty"),
    ("blank", " \n\t\n", "<file>", "empty"),
    ("json", json.dumps({"environment": {"width": 20.0, "height": 20.0}}), "<file>", "TOML"),
    ("garbage-bytes", bytes(range(256)), "<file>", None),
    ("nul-bytes", b"\x00" * 64, "<file>", None),
    (
        "directory-listing",
        "total 8\ndrwxr-xr-x 2 user user 4096 Jan 1 00:00 launch/\n",
        "<file>",
        None,
    ),
    ("latin-1", "description = 'caf\xe9'\n".encode("latin-1"), "<file>", "utf-8"),
    ("deep-nesting", "x = " + "[" * 5000 + "]" * 5000, "<file>", "nested"),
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


def test_homes_at_the_minimum_separation_are_fine():
    assert MIN_HOME_SEPARATION == 0.5
    s = parse(edit("home = [19.0, 19.0]", "home = [0.0, 18.5]").encode())
    assert s.uavs[2].home == (0.0, 18.5)


@pytest.mark.parametrize(
    "old,new",
    [
        ("speed = 0.5", "speed = 0.0"),  # a survivor that stays put
        ("radius = 3.0", "radius = 0.0"),  # scheduled alerts only
        ("noise_m = 0.1", "noise_m = 0.0"),
        ("noise_deg = 2.0", "noise_deg = 180.0"),
        ("respawn_delay = 1.0", "respawn_delay = 0.0"),
        ("t = 5.0,", "t = 0.0,"),
        ("observers = 30", "observers = 0"),
        ("fov_deg = 45.0", "fov_deg = 179.9"),
        ("speed = 1.5", "speed = 2"),  # an integer where a float is expected
        ("bearing_deg = 180.0", "bearing_deg = 0.0"),
        ("speed = 0.5", "speed = 0.5\nturn_deg = 0.0"),  # a straight line
        ("speed = 0.5", "speed = 0.5\nturn_deg = 180.0\nturn_every = 0.003"),  # 100,000 turns
        ("speed = 0.5", "speed = 0.5\nturn_every = 0.001"),  # no turns: any leg will do
    ],
)
def test_boundary_values_that_mean_something_are_accepted(old, new):
    parse(edit(old, new).encode())


def test_byte_order_mark_is_accepted():
    assert parse(b"\xef\xbb\xbf" + BASE.encode()).mission == "base"
    assert parse("\ufeff" + BASE).mission == "base"


def test_kill_without_duration_is_fine():
    s = parse(edit('kind = "freeze"', 'kind = "kill"', "duration = 2.0\n", ""))
    assert s.faults[0].kind == "kill" and s.faults[0].duration == 0.0


# --------------------------------------------------------------------------- properties
# Whatever the input, `parse` returns a Scenario or raises ScenarioError, nothing else.

FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _parse_or_reject(data: bytes | str) -> None:
    try:
        parse(data, "fuzz")
    except ScenarioError as exc:
        assert exc.path  # every rejection names a field, or <root>, or <file>


@FUZZ
@given(st.binary(max_size=2000))
def test_arbitrary_bytes_raise_only_scenario_error(data):
    _parse_or_reject(data)


@FUZZ
@given(st.text(max_size=2000))
def test_arbitrary_text_raises_only_scenario_error(text):
    _parse_or_reject(text)


@FUZZ
@given(st.binary(max_size=64), st.integers(0, len(BASE)), st.integers(0, 64))
def test_corrupted_base_raises_only_scenario_error(junk, at, cut):
    data = BASE.encode()
    _parse_or_reject(data[:at] + junk + data[at + cut :])


def _toml(value: object) -> str:
    """An inline TOML rendering of a JSON-like value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(str(value), repr(value))
    if isinstance(value, (int, str)):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    assert isinstance(value, dict)
    return "{" + ", ".join(f"{json.dumps(k)} = {_toml(v)}" for k, v in value.items()) + "}"


TOML_VALUES = st.recursive(
    st.booleans() | st.integers(-(2**70), 2**70) | st.floats() | st.text(max_size=10),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=8,
)
ASSIGNMENTS = [
    line.split(" = ", 1)[0]
    for line in BASE.splitlines()
    if " = " in line and not line.startswith("alerts")
]


@FUZZ
@given(st.sampled_from(sorted(set(ASSIGNMENTS))), TOML_VALUES, st.integers(0, 2))
def test_any_value_in_any_field_raises_only_scenario_error(key, value, which):
    lines = BASE.splitlines()
    hits = [k for k, line in enumerate(lines) if line.startswith(f"{key} = ")]
    k = hits[which % len(hits)]
    lines[k] = f"{key} = {_toml(value)}"
    _parse_or_reject("\n".join(lines) + "\n")


def test_time_settings_have_one_meaning_each() -> None:
    from swarm.mission.scenario import timing

    # The old name is read as the membership timeout; the lease and window follow it.
    old = timing(parse(BASE.replace("heartbeat_timeout = 1.0", "heartbeat_timeout = 2.0")))
    assert (old.membership_timeout_s, old.link_lease_s, old.stale_window_s) == (2.0, 2.0, 6.0)
    default = timing(parse(BASE.replace("heartbeat_timeout = 1.0\n", "")))
    assert (default.membership_timeout_s, default.link_lease_s, default.stale_window_s) == (
        1.0,
        1.0,
        5.0,
    )
    new = BASE.replace(
        "heartbeat_timeout = 1.0",
        "membership_timeout_s = 1.5\nlink_lease_s = 0.5\nstale_window_s = 20.0",
    )
    got = timing(parse(new))
    assert (got.membership_timeout_s, got.link_lease_s, got.stale_window_s) == (1.5, 0.5, 20.0)


def test_old_and_new_membership_timeout_together_is_an_error() -> None:
    text = BASE.replace(
        "heartbeat_timeout = 1.0", "heartbeat_timeout = 1.0\nmembership_timeout_s = 2.0"
    )
    with pytest.raises(ScenarioError) as exc:
        parse(text)
    assert exc.value.path == "heartbeat_timeout"


@pytest.mark.parametrize("field", ["membership_timeout_s", "link_lease_s", "stale_window_s"])
def test_time_settings_must_be_positive(field: str) -> None:
    with pytest.raises(ScenarioError) as exc:
        parse(BASE.replace("heartbeat_timeout = 1.0", f"{field} = 0.0"))
    assert exc.value.path == field


# --------------------------------------------------------------------------- sites, splits, link

SITES = """
[[sites]]
id = "north"
agents = ["uav1", "s1"]

[[sites]]
id = "south"
agents = ["uav2"]

[[sites]]
id = "west"
"""


def with_sites(extra: str = "", sites: str = SITES, link: str | None = None) -> str:
    """BASE (its freeze is faults[0]) with [[sites]], more tables, and a top-level `link`."""
    head = f"link = {link!r}\n" if link is not None else ""
    return head + BASE + sites + extra


def split(**fields: object) -> str:
    """One more [[faults]] table: a split at t = 8 for 5 s, with `fields` over the defaults."""
    doc: dict[str, object] = {"kind": "split", "t": 8.0, "duration": 5.0, **fields}
    lines = [f"{k} = {json.dumps(v)}" for k, v in doc.items() if v is not None]
    return "\n[[faults]]\n" + "\n".join(lines) + "\n"


def test_sites_link_and_splits_parse() -> None:
    text = with_sites(
        split(sides=[["north"], ["south", "west"]]) + split(t=20.0),
        link="delay 50ms 10ms loss 5%",
    )
    s = parse(text)
    assert [site.id for site in s.sites] == ["north", "south", "west"]
    assert s.sites[0].agents == ["uav1", "s1"] and s.sites[2].agents == []
    assert s.link == "delay 50ms 10ms loss 5%"
    assert s.faults[1].kind == "split" and s.faults[1].sides == [["north"], ["south", "west"]]
    assert s.faults[1].agent is None and s.faults[1].duration == 5.0
    assert s.faults[2].sides == []  # every site on a side of its own, at launch


SITE_BAD = [
    (
        "duplicate-site-id",
        with_sites(sites=SITES.replace('id = "west"', 'id = "north"')),
        "sites[2].id",
        "sites[0]",
    ),
    (
        "unknown-agent-at-a-site",
        with_sites(sites=SITES.replace('["uav2"]', '["uav2", "uav9"]')),
        "sites[1].agents[1]",
        "uav9",
    ),
    (
        "recorder-is-no-agent-of-the-scenario",
        with_sites(sites=SITES.replace('["uav2"]', '["recorder"]')),
        "sites[1].agents[0]",
        "recorder",
    ),
    (
        "agent-at-two-sites",
        with_sites(sites=SITES + 'agents = ["obs1", "s1"]\n'),
        "sites[2].agents[1]",
        "sites[0]",
    ),
    (
        "agent-twice-at-one-site",
        with_sites(sites=SITES.replace('["uav2"]', '["uav2", "uav2"]')),
        "sites[1].agents[1]",
        "uav2",
    ),
    ("split-without-sites", BASE + split(), "faults[1].kind", "sites"),
    (
        "split-without-sites-even-with-sides",
        BASE + split(sides=[["a"], ["b"]]),
        "faults[1].kind",
        "sites",
    ),
    ("split-with-an-agent", with_sites(split(agent="uav1")), "faults[1].agent", "sides"),
    (
        "split-with-one-side",
        with_sites(split(sides=[["north", "south"]])),
        "faults[1].sides",
        "two sides",
    ),
    (
        "split-with-an-unknown-site",
        with_sites(split(sides=[["north"], ["east"]])),
        "faults[1].sides[1]",
        "east",
    ),
    (
        "split-with-a-site-on-two-sides",
        with_sites(split(sides=[["north", "south"], ["west", "north"]])),
        "faults[1].sides[1]",
        "two sides",
    ),
    (
        "split-leaving-a-site-on-no-side",
        with_sites(split(sides=[["north"], ["south"]])),
        "faults[1].sides",
        "west is not",
    ),
    ("split-of-zero-duration", with_sites(split(duration=0.0)), "faults[1].duration", "> 0"),
    ("split-without-duration", with_sites(split(duration=None)), "faults[1].duration", "> 0"),
    (
        "second-split-is-checked-too",
        with_sites(split() + split(sides=[["north"]])),
        "faults[2].sides",
        "two sides",
    ),
    ("split-with-negative-duration", with_sites(split(duration=-1.0)), "faults[1].duration", None),
    ("link-unknown-word", with_sites(link="rate 1mbit"), "link", "rate"),
    ("link-no-value", with_sites(link="delay"), "link", "delay"),
    ("link-bad-time", with_sites(link="delay 50"), "link", "delay"),
    ("link-bad-percent", with_sites(link="loss 5"), "link", "loss"),
    ("link-over-100", with_sites(link="loss 150%"), "link", "100%"),
    ("link-word-twice", with_sites(link="loss 1% loss 2%"), "link", "twice"),
    ("link-too-many-values", with_sites(link="delay 1ms 2ms 3ms"), "link", "3ms"),
    ("link-not-a-string", "link = 5\n" + BASE + SITES, "link", None),
]


@pytest.mark.parametrize(
    "text,path,fragment", [b[1:] for b in SITE_BAD], ids=[b[0] for b in SITE_BAD]
)
def test_bad_sites_split_or_link_names_its_field(
    text: str, path: str, fragment: str | None
) -> None:
    err = reject(text)
    assert err.path == path, f"path {err.path!r} (message: {err.message})"
    if fragment is not None:
        assert fragment in err.message, err.message
