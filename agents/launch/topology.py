"""The plan of `swarm launch`: the routers, where they listen, and which router each agent uses.

Pure: the port allocator and the namespace addresses of cut agents come in as
arguments, so a test can plan a mission without sockets or processes.

Zenoh peers no longer relay for each other (1.9+), so a mission runs at least
two Zenoh routers, linked to each other, and every other agent (the launcher
included) is a client that lists every router: it talks through the first one
that answers and fails over to the next when that one dies. Agents take turns
at which router they list first, so the load is shared. Router k dials the
routers before it (each pair has one dialler). A cut agent lives in a network
namespace of its own: each router opens one more listener on the root side of
that namespace's veth, and the cut agent lists those.

A mission over sites (hosts) runs one router per site instead, on the site's
address; routers of later sites dial those of earlier ones, and every agent
lists its own site's router first and the others after it, as fallback. The
recorder runs at the first site.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

from schemas.scenario import Scenario

LOOPBACK = "127.0.0.1"
ROUTERS = 2

Ports = Callable[[], int]


class NsAddress(Protocol):
    """The two ends of a cut agent's veth pair (`agents.network.netns.CutNet` is one)."""

    @property
    def root_ip(self) -> str: ...

    @property
    def ns_ip(self) -> str: ...


@dataclass(frozen=True)
class SiteLayout:
    """Which site each agent runs at, and each site's router address."""

    ids: tuple[str, ...]
    addresses: tuple[str, ...]
    # Agent id (the recorder's too) -> index of its site.
    of: Mapping[str, int]

    def agents_at(self, k: int) -> list[str]:
        return [ident for ident, site in self.of.items() if site == k]


def layout(
    ids: Sequence[str], pinned: Mapping[str, str], agents: Sequence[tuple[str, str]]
) -> dict[str, int]:
    """Each agent's site: where the scenario pins it, else the sites in turn, kind by kind
    (so UAVs, survivors and observers each spread over all sites); the recorder at the
    first site."""
    index = {site: k for k, site in enumerate(ids)}
    out = {"recorder": 0}
    turn: dict[str, int] = {}
    for kind, ident in agents:
        if ident in pinned:
            out[ident] = index[pinned[ident]]
        else:
            out[ident] = turn.get(kind, 0) % len(ids)
            turn[kind] = turn.get(kind, 0) + 1
    return out


@dataclass(frozen=True)
class MeshOptions:
    """What shapes the mission's network besides the roster."""

    proto: str = "tcp"
    # Agents started elsewhere: no place here; they dial a router themselves.
    external: frozenset[str] = frozenset()
    # Remote routers (or endpoints) our routers link to as well.
    connect: tuple[str, ...] = ()
    # Agents to run in a namespace of their own, and its addresses.
    cut: Mapping[str, NsAddress] = field(default_factory=dict)
    record: bool = True
    # A live Foxglove view of the mission (`swarm agent viewer`), on this host.
    view: bool = False
    noise: bool = False
    # More listeners for the first router, for agents on other hosts.
    listen: tuple[str, ...] = ()
    routers: int = ROUTERS
    # One router per site, agents at their site (None: every process on this host).
    sites: SiteLayout | None = None


@dataclass(frozen=True)
class Place:
    """One process's place: a router's listeners and links, or a client's routers."""

    kind: str
    ident: str
    # What it listens on (routers only): the first is its loopback endpoint.
    listen: tuple[str, ...]
    # What it dials: for a client, the routers in the order it tries them.
    dial: tuple[str, ...]
    # For a cut agent: its namespace.
    ns: NsAddress | None = None
    # Index of the site it runs at (None: on this host).
    site: int | None = None


@dataclass(frozen=True)
class MeshPlan:
    """The routers, every agent in start order (recorder last) and the noise; the launcher
    dials `router_endpoints()`."""

    routers: tuple[Place, ...]
    agents: tuple[Place, ...]
    noise: Place | None
    options: MeshOptions

    def place(self, ident: str) -> Place:
        return next(p for p in (*self.routers, *self.agents) if p.ident == ident)

    def router_endpoints(self) -> tuple[str, ...]:
        return tuple(r.listen[0] for r in self.routers)


def roster(scenario: Scenario) -> list[tuple[str, str]]:
    """(kind, id) of every agent the scenario names, in start order."""
    return (
        [("uav", u.id) for u in scenario.uavs]
        + [("survivor", v.id) for v in scenario.survivors]
        + [("observer", o.id) for o in scenario.observers]
    )


def router_ids(n: int) -> list[str]:
    return [f"router{k + 1}" for k in range(n)]


def placed(agents: Sequence[tuple[str, str]], opts: MeshOptions) -> list[str]:
    """Ids of the clients the launcher starts, in start order (externals out; the recorder
    and the viewer, if any, last)."""
    ids = [ident for _, ident in agents if ident not in opts.external]
    return [*ids, *(["recorder"] if opts.record else []), *(["viewer"] if opts.view else [])]


def _kinds(agents: Sequence[tuple[str, str]]) -> dict[str, str]:
    """Each client's kind: the roster's, and the recorder's and viewer's own."""
    return {"recorder": "recorder", "viewer": "viewer", **{i: k for k, i in agents}}


def plan(agents: Sequence[tuple[str, str]], opts: MeshOptions, ports: Ports) -> MeshPlan:
    """Place the routers, then every client; ports are drawn routers first."""
    if opts.sites is not None:
        return _plan_sites(agents, opts, opts.sites, ports)
    if opts.routers < 1:
        raise ValueError("a mission needs at least one router")
    proto = opts.proto
    names = router_ids(opts.routers)
    own = [f"{proto}/{LOOPBACK}:{ports()}" for _ in names]
    kinds = _kinds(agents)
    clients = placed(agents, opts)
    # Each router listens on the root side of every cut agent's veth; the agent lists those.
    ns_eps = {
        ident: [f"{proto}/{opts.cut[ident].root_ip}:{ports()}" for _ in names]
        for ident in clients
        if ident in opts.cut
    }
    routers = tuple(
        Place(
            "router",
            name,
            (own[j], *(eps[j] for eps in ns_eps.values()), *(opts.listen if j == 0 else ())),
            (*own[:j], *opts.connect),
        )
        for j, name in enumerate(names)
    )
    places = [
        Place(
            kinds[ident],
            ident,
            (),
            _turn(ns_eps.get(ident, own), k),
            opts.cut.get(ident),
        )
        for k, ident in enumerate(clients)
    ]
    noise = Place("noise", "noise", (), _turn(own, len(places))) if opts.noise else None
    return MeshPlan(routers, tuple(places), noise, opts)


def _plan_sites(
    agents: Sequence[tuple[str, str]], opts: MeshOptions, sites: SiteLayout, ports: Ports
) -> MeshPlan:
    """A router per site on the site's address; each client at its site, own router first."""
    if opts.cut:
        raise ValueError("a mission over sites cuts links between sites (split), not agents")
    proto = opts.proto
    own = [f"{proto}/{addr}:{ports()}" for addr in sites.addresses]
    routers = tuple(
        Place(
            "router",
            name,
            (own[k], *(opts.listen if k == 0 else ())),
            (*own[:k], *opts.connect),
            site=k,
        )
        for k, name in enumerate(router_ids(len(own)))
    )
    kinds = _kinds(agents)
    # The viewer serves this host's loopback, so it runs here, dialling every site.
    places = tuple(
        Place(kinds[ident], ident, (), tuple(own))
        if ident == "viewer"
        else Place(kinds[ident], ident, (), _turn(own, sites.of[ident]), site=sites.of[ident])
        for ident in placed(agents, opts)
    )
    noise = Place("noise", "noise", (), tuple(own)) if opts.noise else None
    return MeshPlan(routers, places, noise, opts)


def moved(mesh: MeshPlan, router: str, port: int) -> MeshPlan:
    """The plan with `router` on a new loopback port (its old one was taken in set-up)."""
    old = mesh.place(router).listen[0]
    new = f"{old.rsplit(':', 1)[0]}:{port}"

    def swap(eps: tuple[str, ...]) -> tuple[str, ...]:
        return tuple(new if e == old else e for e in eps)

    def fix(p: Place) -> Place:
        return replace(p, listen=swap(p.listen), dial=swap(p.dial))

    return replace(
        mesh,
        routers=tuple(map(fix, mesh.routers)),
        agents=tuple(map(fix, mesh.agents)),
        noise=fix(mesh.noise) if mesh.noise is not None else None,
    )


def _turn(eps: Sequence[str], k: int) -> tuple[str, ...]:
    """The endpoints starting at the k-th: client k tries router k mod n first."""
    j = k % len(eps)
    return (*eps[j:], *eps[:j])
