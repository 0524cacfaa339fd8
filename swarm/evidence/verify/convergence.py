"""Convergence: after each change, every UAV up flies the partition of exactly its group."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass

from schemas.messages import Message
from swarm.evidence.verify.common import Facts, Result, Violation, ev
from swarm.planners.partition import sort_ids, version_of

Said = list[tuple[float, str, Message]]
"""A UAV's partition versions as it said them (Partitions and Heartbeats), by sim time."""


@dataclass(frozen=True)
class _Change:
    """A change of who is up or who can hear whom, and how long it lasted."""

    t0: float
    cause: str
    # The next change (inf: none).
    t_next: float
    # When who is up is judged: once the fault took effect, before the next change does.
    at: float


def check_convergence(f: Facts) -> Result:
    """After each change, every UAV up (and not leaving) flies the partition of exactly its
    group within `convergence_s`, and keeps it until the next change; the group's
    partitions of that version, if all heard, own every cell between them."""
    out: list[Violation] = []
    skipped = 0
    n = 0
    said = _said(f)
    for change in _windows(f):
        groups = _groups_at(f, change.at)
        if groups is None:
            skipped += 1
            continue
        for group in groups:
            staying = [u for u in group if not f.left_by(u, change.at)]
            if not staying:
                continue
            k, found, unjudged = _group(f, change, staying, said)
            n += k
            out += found
            skipped += unjudged
    return n, out, skipped


def _said(f: Facts) -> dict[str, Said]:
    """Each UAV's partition versions, from its Partitions and its Heartbeats."""
    said: dict[str, Said] = defaultdict(list)
    for uid in f.specs:
        said[uid] = sorted(
            [(p.t, p.version, p) for p in f.partitions.get(uid, [])]
            + [(h.t, h.partition_version, h) for h in f.beats.get(uid, [])],
            key=lambda x: x[0],
        )
    return said


def _windows(f: Facts) -> list[_Change]:
    """Every change, with the next one's time and the moment its groups are judged at."""
    b = f.bounds
    changes = _changes(f)
    out = []
    for k, (t0, cause) in enumerate(changes):
        t_next = changes[k + 1][0] if k + 1 < len(changes) else math.inf
        at = t0 + min(b.stop_s, (t_next - t0) / 2) if cause != "start" else t0
        out.append(_Change(t0, cause, t_next, at))
    return out


def _changes(f: Facts) -> list[tuple[float, str]]:
    """Sim times at which who is up, or who can hear whom, changed (and why)."""
    out = [(0.0, "start")]
    for x in f.faults:
        if x.agent is not None and x.agent not in f.specs:
            continue
        out.append((x.t0, f"{x.kind} {x.agent or ''}".strip()))
        if math.isfinite(x.t1):
            out.append((x.t1, f"end of {x.kind} {x.agent or ''}".strip()))
    for lv in f.leaves.values():
        out.append((lv.t, f"leave {lv.uav}"))
    return sorted(out)


def _groups_at(f: Facts, t: float) -> list[tuple[str, ...]] | None:
    """The UAVs up at t (not killed, frozen or cut), by who can hear whom; None while a
    split lasts whose sides the launcher did not name by UAV."""
    up = [u for u in f.specs if not f.down(u, t)]
    split = next((x for x in f.faults if x.kind == "split" and x.t0 <= t < x.t1), None)
    if split is not None and not split.groups:
        return None
    if split is None:
        return [tuple(up)] if up else []
    return [tuple(u for u in up if u in g) for g in split.groups if any(u in g for u in up)]


def _group(f: Facts, change: _Change, staying: list[str], said: dict[str, Said]) -> Result:
    """One group after a change: each member (not leaving before the bound) on the group's
    partition in time and kept on it; the group's partitions owning every cell."""
    want = version_of(sort_ids(staying))
    out: list[Violation] = []
    skipped = 0
    n = 0
    for u in staying:
        if f.left_by(u, change.t_next) and change.t_next < change.t0 + f.bounds.convergence_s:
            continue
        n += 1
        found, unjudged = _member(f, change, u, staying, want, said[u])
        if unjudged:
            skipped += 1
        elif found is not None:
            out.append(found)
    k, whole = _owns_every_cell(f, change, staying, want)
    n += k
    if whole is not None:
        out.append(whole)
    return n, out, skipped


def _member(
    f: Facts, change: _Change, u: str, staying: list[str], want: str, said: Said
) -> tuple[Violation | None, bool]:
    """`u` adopted `want` within `convergence_s` of the change and flew no other version
    before the next change: its violation (or None), and whether it could not be judged."""
    b = f.bounds
    heard = [(t, v, m) for t, v, m in said if change.t0 <= t < change.t_next]
    adopted = next((t for t, v, _ in heard if v == want), None)
    if adopted is not None and change.cause != "start":
        f.note("convergence_s", adopted - change.t0)
    if adopted is None or adopted > change.t0 + b.convergence_s:
        return _late(f, change, u, staying, heard, adopted)
    strayed = next(((t, v, m) for t, v, m in heard if t > adopted and v != want), None)
    if strayed is None:
        return None, False
    return Violation(
        "convergence",
        u,
        strayed[0],
        f"after {change.cause} at t={change.t0:.2f}: agreed at t={adopted:.2f}, "
        f"then flew {strayed[1]} "
        f"before any change",
        [ev(strayed[2])],
    ), False


def _late(
    f: Facts, change: _Change, u: str, staying: list[str], heard: Said, adopted: float | None
) -> tuple[Violation | None, bool]:
    """`u` not on its group's partition by the deadline: a violation, unless the next change,
    the end of the history or `u` being unheard came first (then not judged)."""
    b = f.bounds
    # Heard of by nobody by the deadline while unheard (split from the
    # recorder's side, its cached partitions not recovered): not known.
    deadline = change.t0 + b.convergence_s
    blind = f.lives[u].unheard_at(deadline) and all(x[0] > deadline for x in heard)
    if change.t_next < deadline or deadline > f.t_end or blind:
        return None, True
    last = heard[-1][2] if heard else None
    return Violation(
        "convergence",
        u,
        change.t0 + b.convergence_s,
        f"after {change.cause} at t={change.t0:.2f}: not on the partition of "
        f"{','.join(sort_ids(staying))} "
        f"within {b.convergence_s:g} s"
        + (f" (adopted t={adopted:.2f})" if adopted is not None else "")
        + (f"; heard {_versions(heard)}" if heard else "; heard nothing"),
        [ev(last)] if last is not None else [],
    ), False


def _owns_every_cell(
    f: Facts, change: _Change, staying: list[str], want: str
) -> tuple[int, Violation | None]:
    """The group's partitions of `want`, if all heard before the next change, own every
    cell between them: (1 if judged else 0, its violation or None)."""
    total = int(f.grid.searchable.sum())  # every cell there is to search
    parts = {
        u: p
        for u in staying
        for p in f.partitions.get(u, [])
        if p.version == want and p.t < change.t_next
    }
    if not (len(parts) == len(staying) and staying):
        return 0, None
    cells = sum(p.cells for p in parts.values())
    if not cells or cells == total:
        return 1, None
    return 1, Violation(
        "convergence",
        staying[0],
        max(p.t for p in parts.values()),
        f"the partition of {','.join(sort_ids(staying))} owns {cells} of {total} cells",
        [ev(p) for p in parts.values()],
    )


def _versions(heard: Sequence[tuple[float, str, Message]]) -> str:
    """The versions heard, each from when it was first heard in a run (the first six)."""
    runs: list[tuple[str, float]] = []
    for t, v, _ in heard:
        if not runs or runs[-1][0] != v:
            runs.append((v, t))
    return ", ".join(f"{v} from t={t:.2f}" for v, t in runs[:6])
