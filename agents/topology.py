"""The mesh plan of `swarm launch`: where each agent listens and whom it dials.

Pure: the port allocator and the namespace addresses of cut agents come in as
arguments, so a test can plan a mission without sockets or processes.

UAVs dial every earlier UAV, so each pair has exactly one dialler, which
re-dials a link dropped by a freeze or a cut (two peers dialling each other at
once can leave their session split for good). Everyone else dials the last
DIAL_FANOUT agents placed before it; gossip finds the rest. The recorder dials
the first DIAL_FANOUT agents, the noise agent the launcher and the first
DIAL_FANOUT, and the launcher every agent. Zenoh ids follow the same order
(`zid_of`): a later agent has the greater id, and gossip auto-connects only from
the greater id (`greater-zid`), so gossip dials a pair from the side that dials
it anyway and no pair is ever dialled from both sides at once (zenoh #2806: a
freeze then left a pair without a link for good). A cut agent listens on its
namespace address, which its diallers dial, and dials extra listeners that the
agents it dials open on the veth's root address.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

from schemas.scenario import Scenario

# How many earlier agents each agent dials; gossip finds the rest.
DIAL_FANOUT = 3
LOOPBACK = "127.0.0.1"

Ports = Callable[[], int]


class NsAddress(Protocol):
    """The two ends of a cut agent's veth pair (`agents.netns.CutNet` is one)."""

    @property
    def root_ip(self) -> str: ...

    @property
    def ns_ip(self) -> str: ...


@dataclass(frozen=True)
class MeshOptions:
    """What shapes the mesh besides the roster."""

    proto: str = "tcp"
    # Agents started elsewhere: no place here, nobody dials them.
    external: frozenset[str] = frozenset()
    # Endpoints every agent (and the launcher) dials too: a router or remote peer.
    connect: tuple[str, ...] = ()
    # Agents to run in a namespace of their own, and its addresses.
    cut: Mapping[str, NsAddress] = field(default_factory=dict)
    record: bool = True
    noise: bool = False
    # The launcher's own listeners; empty: one on loopback.
    listen: tuple[str, ...] = ()
    # Keeps this launch's Zenoh ids apart from another mission's on the same network.
    salt: int = 1


def zid_of(position: int, salt: int, generation: int = 0) -> str:
    """The Zenoh id of the agent at `position` (1-based) in the dialling order.

    Zenoh compares ids as their little-endian bytes, so the position goes in the low
    bytes: ids sort by position, then generation (a respawn), then the per-launch
    `salt` that keeps two missions on one network apart.
    """
    key = position.to_bytes(2, "big") + generation.to_bytes(2, "big") + salt.to_bytes(12, "big")
    return format(int.from_bytes(key, "little"), "x")


def next_generation(zid: str) -> str:
    """The same place's id for a restarted process: one generation later, same order."""
    key = bytearray(int(zid, 16).to_bytes(16, "little"))
    gen = (int.from_bytes(key[2:4], "big") + 1) % 0x10000
    key[2:4] = gen.to_bytes(2, "big")
    return format(int.from_bytes(bytes(key), "little"), "x")


@dataclass(frozen=True)
class Place:
    """One agent's place in the mesh."""

    kind: str
    ident: str
    endpoint: str
    # Every endpoint it dials, the extra --connect ones included.
    dial: tuple[str, ...]
    # Root-side listeners it opens for cut agents to dial.
    listen_extra: tuple[str, ...] = ()
    # For a cut agent: its namespace and the root-side listeners it dials.
    ns: NsAddress | None = None
    root_dial: tuple[str, ...] = ()
    # Its Zenoh id: greater than the id of every agent it dials (see zid_of).
    zid: str = ""


@dataclass(frozen=True)
class MeshPlan:
    """Every agent's place in start order (recorder last), the launcher's and the noise's."""

    agents: tuple[Place, ...]
    launcher_listen: tuple[str, ...]
    launcher_dial: tuple[str, ...]
    noise: Place | None
    options: MeshOptions
    launcher_zid: str = ""

    def place(self, ident: str) -> Place:
        return next(p for p in self.agents if p.ident == ident)

    def moved(self, p: Place, alive: Sequence[str], port: int) -> Place:
        """`p` on a new port. Peers dialled its old endpoint, so it dials them (`alive`)."""
        host = p.ns.ns_ip if p.ns is not None else LOOPBACK
        extra = self.options.connect
        dial = p.root_dial or tuple(alive[:DIAL_FANOUT])
        return replace(p, endpoint=f"{self.options.proto}/{host}:{port}", dial=(*dial, *extra))


def roster(scenario: Scenario) -> list[tuple[str, str]]:
    """(kind, id) of every agent the scenario names, in start order."""
    return (
        [("uav", u.id) for u in scenario.uavs]
        + [("survivor", v.id) for v in scenario.survivors]
        + [("observer", o.id) for o in scenario.observers]
    )


def placed(agents: Sequence[tuple[str, str]], opts: MeshOptions) -> list[str]:
    """Ids of the agents the launcher starts, in start order (externals out, recorder in)."""
    ids = [ident for _, ident in agents if ident not in opts.external]
    return [*ids, "recorder"] if opts.record else ids


def plan(agents: Sequence[tuple[str, str]], opts: MeshOptions, ports: Ports) -> MeshPlan:
    """Place every agent; ports are drawn in a fixed order (UAVs first)."""
    extra = opts.connect
    ep = _endpoints(opts.proto, ports)
    uav_eps = {i: ep() for k, i in agents if k == "uav" and i not in opts.external}
    uav_ids = list(uav_eps)
    places: list[Place] = []
    for kind, ident in agents:
        if ident in opts.external:
            continue
        own = uav_eps.get(ident) or ep()
        dial = [p.endpoint for p in places[-DIAL_FANOUT:]]
        if kind == "uav":
            earlier = uav_ids[: uav_ids.index(ident)]
            dial += [uav_eps[u] for u in earlier if uav_eps[u] not in dial]
        places.append(Place(kind, ident, own, (*dial, *extra)))
    first = tuple(p.endpoint for p in places[:DIAL_FANOUT])
    if opts.record:
        places.append(Place("recorder", "recorder", ep(), (*first, *extra)))
    listen = opts.listen or (ep(),)
    noise = None
    if opts.noise:
        # It never gets a certificate: with TLS on it dials the TLS links and is refused.
        # It dials the launcher too: peers do not relay, so the Start must come directly.
        first = tuple(p.endpoint for p in places[:DIAL_FANOUT])
        noise = Place("noise", "noise", f"tcp/{LOOPBACK}:{ports()}", (*listen, *first, *extra))
    places, noise = _isolate(places, noise, opts, ports)
    dial_all = (*(p.endpoint for p in places), *extra)
    # The launcher dials everyone and the noise dials the launcher: they come last.
    places = [replace(p, zid=zid_of(k + 1, opts.salt)) for k, p in enumerate(places)]
    launcher = zid_of(len(places) + 1, opts.salt)
    if noise is not None:
        noise = replace(noise, zid=zid_of(len(places) + 2, opts.salt))
    return MeshPlan(tuple(places), listen, dial_all, noise, opts, launcher)


def _endpoints(proto: str, ports: Ports) -> Callable[[], str]:
    return lambda: f"{proto}/{LOOPBACK}:{ports()}"


def _isolate(
    places: list[Place], noise: Place | None, opts: MeshOptions, ports: Ports
) -> tuple[list[Place], Place | None]:
    """Move each cut agent to its namespace address, keeping every link it had.

    Whoever dialled the cut agent now dials its namespace address (reachable from
    the root namespace over the veth). Each agent the cut agent dialled opens a
    listener on the veth's root address, and the cut agent dials that instead
    (it cannot reach the root namespace's loopback). Each pair keeps exactly one
    dialler, as without the cut. A link between two cut agents is not kept.
    """
    out = list(places)
    for k in range(len(out)):
        p = out[k]
        ns = opts.cut.get(p.ident)
        if ns is None:
            continue
        hosts = {q.endpoint: j for j, q in enumerate(out) if q.ident not in opts.cut}
        root_dial: list[str] = []
        for e in p.dial:
            h = hosts.get(e)
            if h is None:
                continue  # an extra --connect endpoint, or another cut agent
            root = f"{opts.proto}/{ns.root_ip}:{ports()}"
            out[h] = replace(out[h], listen_extra=(*out[h].listen_extra, root))
            root_dial.append(root)
        old, new = p.endpoint, f"{opts.proto}/{ns.ns_ip}:{ports()}"
        dial = (*root_dial, *opts.connect)
        out[k] = replace(p, endpoint=new, ns=ns, root_dial=tuple(root_dial), dial=dial)
        out = [_redial(q, old, new) for q in out]
        noise = _redial(noise, old, new) if noise is not None else None
    return out, noise


def _redial(p: Place, old: str, new: str) -> Place:
    if old not in p.dial:
        return p
    return replace(p, dial=tuple(new if e == old else e for e in p.dial))
