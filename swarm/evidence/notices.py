"""The typed notices of faults (`FaultEvent`, the launcher's) and of membership changes
(`MembershipChange`, a UAV's): the one line of text each says to people, and the one
reader of older recordings, which carried them as words in an Event's detail.

Pure: no clock, no I/O.
"""

from __future__ import annotations

from typing import Literal, cast, get_args

from schemas.messages import Event, FaultAction, FaultEvent, MembershipChange

_ACTIONS = frozenset(get_args(FaultAction))


def describe(f: FaultEvent) -> str:
    """One line for people: the words older recordings carried ("freeze uav2 3")."""
    match f.action:
        case "resume":
            return f"resume {f.agent}" + (f" {f.ends}" if f.ends else "")
        case "heal":
            return "heal split"
        case "split":
            sides = "|".join(",".join(side) for side in f.sides)
            uavs = "|".join(",".join(side) for side in f.uavs)
            return f"split {sides} {f.duration:g}" + (f" uavs={uavs}" if f.uavs else "")
        case _:
            return f"{f.action} {f.agent} {f.duration:g}"


def change_text(m: MembershipChange) -> str:
    """ "lost=uav2 back=uav3 members=uav1,uav3": the words older recordings carried."""
    parts = [f"lost={','.join(m.lost)}"] if m.lost else []
    if m.back:
        parts.append(f"back={','.join(m.back)}")
    return " ".join([*parts, f"members={','.join(m.members)}"])


def legacy(e: Event) -> FaultEvent | MembershipChange | None:
    """The notice an older recording's Event carried (a launcher's kind "fault", a UAV's
    kind "membership"), or None if it carried none."""
    if e.kind == "membership":
        return change_from_event(e)
    return from_event(e)


def change_from_event(e: Event) -> MembershipChange | None:
    """The change an older recording's membership Event said in its words."""
    if e.kind != "membership":
        return None
    said = {k: v for k, _, v in (w.partition("=") for w in e.detail.split() if "=" in w)}

    def ids(name: str) -> list[str]:
        return [x for x in said.get(name, "").split(",") if x]

    return MembershipChange(
        uav=e.agent, t=e.t, lost=ids("lost"), back=ids("back"), members=ids("members")
    )


def resume(t: float, agent: str, kind: str) -> FaultEvent:
    """The notice that the freeze or cut (`kind`) of `agent` ends at sim time t."""
    ends: Literal["freeze", "cut"] = "freeze" if kind == "freeze" else "cut"
    return FaultEvent(t=t, action="resume", agent=agent, ends=ends)


def from_event(e: Event) -> FaultEvent | None:
    """The notice an older recording's launcher Event (kind "fault") carried, or None if it
    is none: "kill ID D", "died ID D", "freeze ID D", "cut ID D", "resume ID [KIND]",
    "split A,B|C D [uavs=U1,U2|U3]", "heal split"."""
    if e.agent != "launcher" or e.kind != "fault":
        return None
    words = e.detail.split()
    if not words or words[0] not in _ACTIONS:
        return None
    action, rest = words[0], words[1:]
    try:
        if action == "heal":
            return FaultEvent(t=e.t, action="heal")
        if action == "split" and rest:
            groups = {k: v for k, _, v in (w.partition("=") for w in rest[1:] if "=" in w)}
            plain = [w for w in rest[1:] if "=" not in w]
            return FaultEvent(
                t=e.t,
                action="split",
                duration=float(plain[0]) if plain else 0.0,
                sides=_groups(rest[0]),
                uavs=_groups(groups.get("uavs", "")),
            )
        if action == "resume" and rest:
            ends = rest[1] if len(rest) > 1 and rest[1] in ("freeze", "cut") else None
            kind = cast(Literal["freeze", "cut"] | None, ends)
            return FaultEvent(t=e.t, action="resume", agent=rest[0], ends=kind)
        if rest and action in ("kill", "died", "freeze", "cut"):
            duration = float(rest[1]) if len(rest) > 1 else 0.0
            return FaultEvent(
                t=e.t, action=cast(FaultAction, action), agent=rest[0], duration=duration
            )
    except ValueError:
        return None
    return None


def _groups(text: str) -> list[list[str]]:
    """ "a,b|c" as [["a", "b"], ["c"]]; "" as []."""
    return [[x for x in side.split(",") if x] for side in text.split("|")] if text else []
