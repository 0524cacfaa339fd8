"""Set-up of a `swarm launch` mission: the PKI, the sites' radio, the routers, the agents.

In that order: the certificates name every host an agent may listen on, the
sites' namespaces must exist before a router is put in one, and every client
lists the routers, so they must be up (and on their final ports) first. The
launcher's own client sessions (`Startup.probe`) come from here too, since set-up
is what they check.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import zenoh

from agents.launch import topology
from agents.launch.supervisor import POLL_S, AgentProc, LaunchError, Supervisor, stop_all
from agents.launch.topology import MeshPlan, Place, SiteLayout
from agents.network import secure
from agents.network.netns import CutNet
from agents.network.radio import SiteNames
from agents.network.sites import Sites
from agents.runtime.node import Node, make_config
from swarm.wire.keys import Keys

SETUP_TIMEOUT_S = 90.0
ROUTER_PROBE_S = 2.0


@dataclass(frozen=True)
class SiteMap:
    """A mission over sites: their ids, names (addresses, namespaces), the links between
    them, and which agents run at which."""

    ids: tuple[str, ...]
    names: SiteNames
    link: str
    layout: SiteLayout


def pki_hosts(nets: Iterable[CutNet], site_map: SiteMap | None) -> tuple[str, ...]:
    """Every address an agent may listen on: loopback, both ends of each cut agent's veth,
    and each site's address and the root namespace's."""
    hosts = (topology.LOOPBACK, *(ip for n in nets for ip in (n.ns_ip, n.root_ip)))
    if site_map is not None:
        names = site_map.names
        hosts += (*(names.ip(k) for k in range(names.count)), names.ip(None))
    return hosts


def make_pki(
    tls_dir: Path,
    mission: str,
    ids: list[str],
    hosts: tuple[str, ...],
    made_before: bool,
    out: TextIO,
) -> dict[str, secure.TlsFiles]:
    """The certificates of `ids`: those in `tls_dir` if `made_before`, else a new CA's."""
    if made_before:
        # Made beforehand for every host (`swarm pki`); they name the hosts given there.
        try:
            files = secure.load_pki(tls_dir, ids)
        except FileNotFoundError as exc:
            raise LaunchError(str(exc)) from None
        print(f"secure: mutual TLS, the certificates in {tls_dir}", file=out)
        return files
    files = secure.make_pki(tls_dir, mission, ids, hosts)
    print(
        f"secure: mutual TLS, a new CA and {len(ids)} certificates in {tls_dir}",
        file=out,
    )
    return files


def start_sites(
    site_map: SiteMap, seed: int, mission_s: float, log_path: Path, out: TextIO
) -> Sites:
    """Start the radio that joins the sites (they live as long as it does) and say where
    each site is and how many agents run there; `mission_s`: the mission's wall seconds."""
    names, ids, link, layout = site_map.names, site_map.ids, site_map.link, site_map.layout
    # Orphaned agents carry on to the mission's end: the radio waits that long for them.
    orphan_deadline = SETUP_TIMEOUT_S + mission_s + 30.0
    sites = Sites.start(names, ids, link, seed, orphan_deadline, log_path)
    per_site = ", ".join(
        f"{site} ({names.ip(k)}, netns {names.ns(k)}): {len(layout.agents_at(k))} agents"
        for k, site in enumerate(ids)
    )
    print(f"sites: {per_site}" + (f"; links: {link}" if link else ""), file=out)
    return sites


@dataclass
class Startup:
    """Starts the mission's processes, the routers first, and waits until each is up; the
    launcher's client sessions through the routers.

    `plan` is the live plan: a router that loses its port in set-up moves, and
    every process's command is redone from the moved plan by `remake`.
    """

    sup: Supervisor
    plan: MeshPlan
    keys: Keys
    stop: threading.Event
    ports: Callable[[], int]
    # The process of a place as it would be started now (its command, its endpoint).
    remake: Callable[[Place], AgentProc]
    lease_s: float
    # The launcher's TLS settings (None: plain TCP); set once the PKI is made.
    tls: dict[str, Any] | None = None

    def routers(self) -> list[AgentProc]:
        return [p for p in self.sup.procs if p.kind == "router"]

    def start_routers(self) -> None:
        """Start the routers and wait until each holds its token, seen through a client of
        it alone. One that dies first (its port was taken) moves to a new port; nobody else
        has started, so every command is redone and the routers start again (the others
        dialled the old port)."""
        routers = self.routers()
        for r in routers:
            r.start()
        deadline = time.monotonic() + SETUP_TIMEOUT_S
        while not self.stop.is_set():
            dead = [r for r in routers if not r.alive()]
            if not dead and all(self.router_up(r) for r in routers):
                return
            # Again: asking the routers takes up to a probe timeout each, time to die in.
            dead = [r for r in routers if not r.alive()]
            if dead:
                self._move_router(dead[0], routers)
            if time.monotonic() > deadline:
                raise LaunchError(f"routers not up after {SETUP_TIMEOUT_S:.0f}s")
            time.sleep(POLL_S)

    def _move_router(self, r: AgentProc, routers: list[AgentProc]) -> None:
        """Move `r` to a new port, redo every command and start the routers again."""
        if r.restarts >= self.sup.setup_restarts:
            raise LaunchError(f"router {r.ident} exited in set-up (see {r.log_path})")
        r.restarts += 1
        stop_all(routers)
        self.plan = topology.moved(self.plan, r.ident, self.ports())
        for q in self.sup.procs:
            fresh = self.remake(self.plan.place(q.ident))
            q.endpoint, q.cmd = fresh.endpoint, fresh.cmd
        for q in routers:
            q.start()

    def router_up(self, r: AgentProc) -> bool:
        """Whether `r` answers as this mission's router (a squatter on its port does not)."""
        try:
            with self.probe([r.endpoint], ROUTER_PROBE_S) as probe:
                return bool(probe.alive(self.keys.alive("router", r.ident), timeout_s=1.0))
        except zenoh.ZError:
            return False

    def start_agents(
        self, want: set[str], external: tuple[str, ...], mission: str, log_dir: Path, out: TextIO
    ) -> None:
        """Start every other agent, then wait until every id in `want` (external agents'
        too) has its token, and until every router holds them all."""
        n = len(self.sup.procs)
        print(f"launching {n} agents of {mission} (logs in {log_dir})", file=out)
        self.sup.start_waves()
        if external:
            outside = ", ".join(sorted(set(external)))
            print(f"waiting for external agents: {outside}", file=out)
        # Python start-up is ~1 s of CPU per agent: big teams on 2 cores need longer.
        # If stopped meanwhile, the mission's loop ends at once as interrupted.
        if self.sup.wait_up(want, SETUP_TIMEOUT_S + 1.0 * n):
            self.wait_heard(want, SETUP_TIMEOUT_S)

    def open_node(self) -> Node:
        """The launcher's own client session, through every router."""
        return self.probe(list(self.plan.router_endpoints()))

    def probe(self, routers: list[str], timeout_s: float | None = None) -> Node:
        """A client session of the launcher's, through `routers`."""
        conf = make_config(
            [], routers, lease_s=self.lease_s, tls=self.tls, connect_timeout_s=timeout_s
        )
        return Node(conf)

    def wait_heard(self, want: set[str], timeout_s: float) -> None:
        """Wait until every router holds the token of every id in `want`, checked from a
        client of each.

        An agent declares its subscribers before its token, on the one link to its
        router, and a router passes declarations on in order; so a router that holds
        the token knows the subscribers too. Once every router holds every token,
        whatever anyone publishes reaches everyone who listens: only then does the
        Start go out.
        """
        deadline = time.monotonic() + timeout_s
        for r in self.routers():
            if not r.alive():
                continue  # a router that died in set-up: the mission goes on without it
            try:
                probe = self.probe([r.endpoint], ROUTER_PROBE_S)
            except zenoh.ZError as exc:
                if not r.alive():
                    continue
                raise LaunchError(f"router at {r.endpoint} does not answer: {exc}") from exc
            with probe:
                while not self.stop.is_set() and r.alive():
                    held = {k.rsplit("/", 1)[-1] for k in probe.alive(self.keys.all_alive)}
                    if want <= held:
                        break
                    if time.monotonic() > deadline:
                        missing = sorted(want - held)
                        raise LaunchError(f"router at {r.endpoint} lacks the tokens of {missing}")
                    time.sleep(POLL_S)
