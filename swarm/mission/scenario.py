"""Parse and validate scenario files; every failure names its field.

`parse` takes the file's bytes (the caller reads the file), so the core stays
free of I/O and tests can feed bytes directly. Whatever the bytes, `parse`
either returns a Scenario or raises ScenarioError; a file that is not a TOML
document at all (binary, JSON, empty, too deeply nested) has the path `<file>`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import msgspec

from schemas.scenario import Fault, Scenario
from swarm.mission.errors import ScenarioError, decoding

__all__ = ["ScenarioError", "fault_overlap", "from_json", "parse", "timing", "to_json", "validate"]


# UAVs take off from their homes, and the homes are the Voronoi generators. Two homes
# nearer than this would put two airframes (a small quadrotor spans about 0.5 m) on
# one spot, and split the area along a sliver-thin border that hangs on round-off.
# It is a fixed distance, not "one grid cell": the cell may be derived from the UAVs'
# footprints (tens of metres) and the partition is well defined at any spacing above
# zero; what must not happen is two UAVs starting on top of each other.
MIN_HOME_SEPARATION = 0.5  # m

# A turning survivor's legs are computed up front, to the mission's timeout: at most this
# many (a 30-minute mission turning every 0.02 s), so that no scenario can stall its start.
MAX_TURNS = 100_000


Read = Callable[[str], bytes]
"""Reads a file a scenario names (a polygon file), by its path as written there."""


def parse(data: bytes | str, name: str = "scenario", read: Read | None = None) -> Scenario:
    """Decode and validate a scenario TOML document; `name` is the default mission id.

    A geographic scenario (one whose environment gives an `origin`) is converted to the
    local frame here, its polygon files fetched with `read` (see `swarm.mission.geo`)."""
    if isinstance(data, str):
        data = data.removeprefix("\ufeff")
    else:
        data = data.removeprefix(b"\xef\xbb\xbf")  # a UTF-8 byte-order mark
    if not data.strip():
        raise ScenarioError("<file>", "empty file, not a scenario")
    with decoding():
        raw = msgspec.toml.decode(data)
    env = raw.get("environment") if isinstance(raw, dict) else None
    if isinstance(env, dict) and "origin" in env:
        from swarm.mission.geo_scenario import to_local  # numpy and pymap3d: only for these

        raw = to_local(raw, read)
        with decoding():
            scenario = msgspec.convert(raw, type=Scenario)
    else:
        with decoding():
            scenario = msgspec.toml.decode(data, type=Scenario)
    if scenario.mission is None:
        stem = re.sub(r"[^A-Za-z0-9_-]", "_", name)[:32] or "mission"
        scenario = msgspec.structs.replace(scenario, mission=stem)
    validate(scenario)
    return scenario


def from_json(data: bytes | str) -> Scenario:
    """A scenario as `to_json` wrote it (resolved: local metres, files read), validated."""
    with decoding(what="JSON"):
        scenario = msgspec.json.decode(data, type=Scenario)
    validate(scenario)
    return scenario


def to_json(scenario: Scenario) -> bytes:
    """The scenario self-contained, for a recording or a peer that lacks its files."""
    return msgspec.json.encode(scenario)


def _fmt(p: tuple[float, float]) -> str:
    return f"({p[0]:g}, {p[1]:g})"


def _check_point(path: str, p: tuple[float, float], w: float, h: float) -> None:
    if not all(math.isfinite(v) for v in p):
        raise ScenarioError(path, f"{_fmt(p)} is not a finite position")
    if not (0.0 <= p[0] <= w and 0.0 <= p[1] <= h):
        raise ScenarioError(path, f"{_fmt(p)} is outside the {w:g} x {h:g} m environment")


def _check_unique(section: str, ids: Iterable[str], taken: dict[str, str]) -> None:
    for k, ident in enumerate(ids):
        if ident in taken:
            raise ScenarioError(
                f"{section}[{k}].id", f"duplicate id {ident!r} (also {taken[ident]})"
            )
        taken[ident] = f"{section}[{k}]"


def _check_finite(path: str, value: object) -> None:
    """Every float anywhere in the scenario must be finite (TOML allows nan and inf)."""
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ScenarioError(path, f"{value} is not a finite number")
    elif isinstance(value, msgspec.Struct):
        for name in value.__struct_fields__:
            _check_finite(f"{path}.{name}" if path else name, getattr(value, name))
    elif isinstance(value, (list, tuple)):
        for k, item in enumerate(value):
            _check_finite(f"{path}[{k}]", item)


def _check_turns(path: str, every: float, timeout: float) -> None:
    """A turning survivor's path is precomputed to the timeout: keep it a sane size."""
    if timeout / every > MAX_TURNS:
        raise ScenarioError(
            path,
            f"a turn every {every:g} s is more than {MAX_TURNS:,} turns in the "
            f"{timeout:g} s timeout",
        )


@dataclass(frozen=True)
class Timing:
    """A mission's time settings, each with one meaning and its unit in its name."""

    membership_timeout_s: float
    link_lease_s: float
    stale_window_s: float


def timing(s: Scenario) -> Timing:
    """The scenario's time settings with their defaults filled in.

    `heartbeat_timeout`, the old name, is read as the membership timeout.
    """
    member = s.membership_timeout_s or s.heartbeat_timeout or 1.0
    return Timing(
        membership_timeout_s=member,
        link_lease_s=s.link_lease_s or member,
        stale_window_s=s.stale_window_s or max(3.0 * member, 5.0),
    )


FAULT_GAP_S = 1.0
"""Wall seconds between the end of one freeze or cut of an agent and its next."""


def fault_overlap(faults: Sequence[Fault], time_scale: float) -> str | None:
    """Why two freezes or cuts of one agent overlap at this time scale (their durations
    are wall seconds), or None. One process cannot be stopped twice, or unplugged while
    stopped, with a meaning: the first heal would end both."""
    spans = sorted(
        (f.agent, f.t, f.t + f.duration * time_scale, f.kind)
        for f in faults
        if f.kind in ("freeze", "cut") and f.agent is not None
    )
    # Faults fire and heal on the launcher's tick: keep them a wall second apart.
    gap = FAULT_GAP_S * time_scale
    for (a, t0, t1, k0), (b, u0, _, k1) in zip(spans, spans[1:], strict=False):
        if a == b and u0 < t1 + gap:
            return (
                f"{k1} {b}@{u0:g} starts before {k0} {a}@{t0:g} ends (t={t1:g} at time "
                f"scale {time_scale:g}) and {FAULT_GAP_S:g} s wall more: one freeze or cut "
                "of an agent at a time"
            )
    return None


def validate(s: Scenario) -> None:
    """Check what the types alone cannot: finiteness, positions in the area, ids, references."""
    _check_finite("", s)
    if s.heartbeat_timeout is not None and s.membership_timeout_s is not None:
        raise ScenarioError(
            "heartbeat_timeout", "is the old name of membership_timeout_s: give only one"
        )
    if s.detection is not None and None not in (s.detection.pd, s.detection.sweep_width):
        raise ScenarioError("detection", "give pd or sweep_width, not both")
    env = s.environment
    w, h = env.width, env.height
    if env.cell is not None and env.cell > max(w, h):
        raise ScenarioError("environment.cell", f"{env.cell:g} m is larger than the environment")
    if env.area or env.no_fly:
        # Only here: survivors and observers load scenarios too, and stay without shapely.
        from swarm.mission.areas import check_areas

        check_areas(s)
    taken: dict[str, str] = {}
    _check_unique("uavs", (u.id for u in s.uavs), taken)
    _check_unique("survivors", (v.id for v in s.survivors), taken)
    _check_unique("observers", (o.id for o in s.observers), taken)
    for k, u in enumerate(s.uavs):
        _check_point(f"uavs[{k}].home", u.home, w, h)
        for j, other in enumerate(s.uavs[:k]):
            gap = math.dist(u.home, other.home)
            if gap < MIN_HOME_SEPARATION:
                where = "is also" if gap == 0 else f"is {gap:.3g} m from"
                raise ScenarioError(
                    f"uavs[{k}].home",
                    f"{_fmt(u.home)} {where} uavs[{j}].home {_fmt(other.home)}; "
                    f"homes must be at least {MIN_HOME_SEPARATION:g} m apart",
                )
    for k, v in enumerate(s.survivors):
        _check_point(f"survivors[{k}].start", v.start, w, h)
        if v.turn_deg > 0:
            _check_turns(f"survivors[{k}].turn_every", v.turn_every, s.timeout)
    mc = s.montecarlo
    if mc is not None and mc.survivor_turn_every is not None:
        _check_turns("montecarlo.survivor_turn_every", mc.survivor_turn_every, s.timeout)
    elif mc is not None and mc.survivor_turn_deg:  # drawn survivors turn on their own legs
        for k, v in enumerate(s.survivors):
            _check_turns(f"survivors[{k}].turn_every", v.turn_every, s.timeout)
    survivor_ids = {v.id for v in s.survivors}
    for k, o in enumerate(s.observers):
        _check_point(f"observers[{k}].position", o.position, w, h)
        for a, alert in enumerate(o.alerts):
            if alert.survivor not in survivor_ids:
                raise ScenarioError(
                    f"observers[{k}].alerts[{a}].survivor", f"unknown survivor {alert.survivor!r}"
                )
    agent_ids = {u.id for u in s.uavs} | {o.id for o in s.observers} | survivor_ids
    _check_sites(s, agent_ids)
    site_ids = {site.id for site in s.sites}
    for k, f in enumerate(s.faults):
        if f.kind == "split":
            _check_split(f"faults[{k}]", f, site_ids)
            continue
        if f.agent not in agent_ids:
            raise ScenarioError(f"faults[{k}].agent", f"unknown agent {f.agent!r}")
        if f.kind in ("freeze", "cut") and f.duration <= 0:
            raise ScenarioError(f"faults[{k}].duration", f"a {f.kind} needs a duration > 0")
        if f.kind == "kill" and f.duration != 0:
            raise ScenarioError(
                f"faults[{k}].duration", "a kill takes no duration (a freeze or cut does)"
            )


def _check_sites(s: Scenario, agent_ids: set[str]) -> None:
    """Unique site ids; each agent pinned to at most one site, and known."""
    seen: dict[str, int] = {}
    placed: dict[str, int] = {}
    for k, site in enumerate(s.sites):
        if site.id in seen:
            raise ScenarioError(f"sites[{k}].id", f"{site.id!r} is also sites[{seen[site.id]}]")
        seen[site.id] = k
        for a, ident in enumerate(site.agents):
            if ident not in agent_ids:
                raise ScenarioError(f"sites[{k}].agents[{a}]", f"unknown agent {ident!r}")
            if ident in placed:
                raise ScenarioError(
                    f"sites[{k}].agents[{a}]", f"{ident!r} is at sites[{placed[ident]}] already"
                )
            placed[ident] = k
    if s.link:
        try:
            netem_args(s.link)
        except ValueError as exc:
            raise ScenarioError("link", str(exc)) from None


def _check_split(where: str, f: Fault, site_ids: set[str]) -> None:
    """A split lasts, names no agent, and has sides of known sites, each on one side."""
    if f.duration <= 0:
        raise ScenarioError(f"{where}.duration", "a split needs a duration > 0")
    if f.agent is not None:
        raise ScenarioError(f"{where}.agent", "a split cuts sites apart: give `sides`, no agent")
    if not site_ids:
        raise ScenarioError(f"{where}.kind", "a split needs [[sites]] (or --sites K)")
    if f.sides and len(f.sides) < 2:
        raise ScenarioError(f"{where}.sides", "a split needs at least two sides")
    taken: set[str] = set()
    for j, side in enumerate(f.sides):
        for ident in side:
            if ident not in site_ids:
                raise ScenarioError(f"{where}.sides[{j}]", f"unknown site {ident!r}")
            if ident in taken:
                raise ScenarioError(f"{where}.sides[{j}]", f"site {ident!r} is on two sides")
            taken.add(ident)
    if f.sides and taken != site_ids:
        missing = ", ".join(sorted(site_ids - taken))
        raise ScenarioError(f"{where}.sides", f"every site must be on a side: {missing} is not")


_NETEM_WORDS = {"delay": ("time", 2), "loss": ("percent", 1), "duplicate": ("percent", 1)}
_NETEM_VALUE = {
    "time": re.compile(r"^[0-9]+(\.[0-9]+)?(us|ms|s)$"),
    "percent": re.compile(r"^[0-9]+(\.[0-9]+)?%$"),
}
_NETEM_EXAMPLE = {"time": "50ms", "percent": "5%"}


def netem_args(text: str) -> list[str]:
    """The words of a link setting in netem's terms, checked: `delay TIME [JITTER]`,
    `loss PERCENT`, `duplicate PERCENT`, each at most once; ValueError if not."""
    words = text.split()
    if not words:
        raise ValueError("empty link setting")
    seen: set[str] = set()
    k = 0
    while k < len(words):
        word = words[k]
        if word not in _NETEM_WORDS or word in seen:
            known = ", ".join(_NETEM_WORDS)
            why = "given twice" if word in seen else f"not one of {known}"
            raise ValueError(f"{word!r} is {why}")
        seen.add(word)
        kind, most = _NETEM_WORDS[word]
        n = 0
        while k + 1 + n < len(words) and n < most and _NETEM_VALUE[kind].match(words[k + 1 + n]):
            n += 1
        if n == 0:
            raise ValueError(f"{word!r} needs a value such as {_NETEM_EXAMPLE[kind]}")
        if kind == "percent" and float(words[k + 1][:-1]) > 100:
            raise ValueError(f"{word!r} {words[k + 1]}: a percentage is at most 100%")
        k += 1 + n
    return words
