"""`swarm launch`: start every agent of a scenario as its own process, watch, stop, summarise.

It starts the mission's Zenoh routers first, then every agent as a client of
them, and is one more client itself. No agent needs it once the mission runs:
an agent whose launcher is gone carries on to the mission's end, so the
mission survives the death of any one process, a router's or the launcher's
included. It hands out the mission clock (a Start message with the epoch)
once every agent's liveliness token is up.

This module only wires the parts: `agents.launch.topology` plans the mesh,
`agents.launch.supervisor` runs the processes, `agents.launch.mission_setup` makes the PKI and
starts the sites' radio and the routers, `agents.launch.mission_watch` hears the agents
and says who is up, `agents.launch.mission_loop` runs the mission until it ends (with
`agents.launch.faults` injecting the faults), `agents.launch.mission_report` writes the summary
(with `agents.launch.progress`), `agents.network.sites` runs the network of a mission over sites.
"""

from __future__ import annotations

import os
import shutil
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import TextIO

import msgspec

from agents.launch import topology
from agents.launch.faults import Injector
from agents.launch.mission_loop import MainLoop
from agents.launch.mission_report import Ending, Report, Result
from agents.launch.mission_setup import SiteMap, Startup, make_pki, pki_hosts, start_sites
from agents.launch.mission_watch import Listener, Presence, site_uavs
from agents.launch.progress import Tracker
from agents.launch.supervisor import AgentProc, LaunchError, Supervisor
from agents.launch.topology import MeshOptions, MeshPlan, Place, SiteLayout
from agents.network import secure
from agents.network.netns import CutNet
from agents.network.radio import SiteNames
from agents.network.sites import Sites, SitesError
from agents.runtime.node import Node, free_port
from schemas.messages import Event, EventKind, FaultEvent
from schemas.scenario import Fault, Scenario
from swarm.evidence.convergence import Convergence
from swarm.mission.scenario import timing
from swarm.wire import codec
from swarm.wire.keys import Keys

# Scheduling priority per kind: the routers carry everyone's traffic and keep everyone's
# lease, so on a small machine they must not wait for CPU behind 200 agents (a starved
# router expires healthy clients). Raising it needs root; without, `nice` says so and
# runs the router at the default.
# The viewer yields to everyone: watching must never slow the mission.
NICENESS = {
    "router": -5,
    "recorder": 0,
    "uav": 5,
    "survivor": 5,
    "observer": 5,
    "noise": 5,
    "viewer": 10,
}


@dataclass(frozen=True)
class LaunchOptions:
    """What `swarm launch` was asked for besides the scenario (its command-line flags)."""

    time_scale: float | None = None
    out_dir: Path = Path("recordings")
    timeout: float | None = None
    summary_path: Path | None = None
    # More listeners for the first router, for agents started on other hosts.
    listen: tuple[str, ...] = ()
    # Remote routers our routers link to as well.
    connect: tuple[str, ...] = ()
    # Agents started elsewhere: wait for them instead of starting them.
    external: tuple[str, ...] = ()
    # Faults on top of the scenario's.
    faults: tuple[Fault, ...] = ()
    record: bool = True
    # Serve the mission live over the Foxglove WebSocket here ("HOST:PORT"), or not.
    view: str | None = None
    secure: bool = False
    # With `secure`: the CA and certificates made beforehand (`swarm pki`), not a new set.
    pki: Path | None = None
    noise_rate: float | None = None
    noise_seed: int | None = None
    # Run over this many sites (None: the scenario's [[sites]], if any).
    sites: int | None = None
    # netem words for the links between sites (None: the scenario's `link`).
    link: str | None = None
    # Picks a free port for each endpoint; tests pass their own.
    ports: Callable[[], int] = field(default=free_port)


@dataclass(frozen=True)
class Argv:
    """The command line of each agent process (`swarm agent KIND ...`)."""

    scenario_path: Path
    mission: str
    time_scale: float
    lease: float
    tls: Path | None
    recording: Path | None
    noise_rate: float | None
    noise_seed: int
    view: str | None = None

    @classmethod
    def of_mission(
        cls,
        scenario: Scenario,
        scenario_path: Path,
        mission: str,
        time_scale: float,
        opts: LaunchOptions,
        tls: Path | None,
        recording: Path | None,
    ) -> Argv:
        """The command lines of `scenario`'s agents in `mission`, launched with `opts`."""
        seed = scenario.seed if opts.noise_seed is None else opts.noise_seed
        return cls(
            scenario_path,
            mission,
            time_scale,
            timing(scenario).link_lease_s,
            tls,
            recording,
            opts.noise_rate,
            seed,
            opts.view,
        )

    def of(self, p: Place) -> list[str]:
        cmd = ["nice", "-n", str(NICENESS.get(p.kind, 0))] if shutil.which("nice") else []
        cmd += [sys.executable, "-m", "swarm_cli", "agent", p.kind]
        cmd += ["--scenario", str(self.scenario_path), "--id", p.ident, "--mission", self.mission]
        cmd += ["--time-scale", repr(self.time_scale)]
        cmd += ["--parent", str(os.getpid()), "--lease", repr(self.lease)]
        for ep in p.listen:
            cmd += ["--listen", ep]
        for ep in p.dial:
            cmd += ["--connect", ep]
        # The noise agent never gets a certificate: with --secure it is refused.
        if self.tls is not None and p.kind != "noise":
            cmd += ["--tls", str(self.tls)]
        if p.kind == "recorder":
            cmd += ["--out", str(self.recording)]
        elif p.kind == "viewer" and self.view is not None:
            cmd += ["--view", self.view]
        elif p.kind == "noise":
            cmd += ["--noise-rate", repr(self.noise_rate), "--seed", str(self.noise_seed)]
        return cmd


@dataclass(frozen=True)
class Spawner:
    """The process of each place: its command line, run in its namespace (a cut agent) or
    at its site, and its log."""

    argv: Argv
    nets: Mapping[str, CutNet]
    site_map: SiteMap | None
    log_dir: Path

    def proc(self, p: Place) -> AgentProc:
        net = self.nets.get(p.ident)
        cmd = self.argv.of(p)
        if p.site is not None and self.site_map is not None:
            cmd = self.site_map.names.wrap(p.site, cmd)
        log = self.log_dir / f"{p.ident}.log"
        ep = p.listen[0] if p.listen else ""
        return AgentProc(p.kind, p.ident, ep, net.wrap(cmd) if net else cmd, log, net=net)


def main(
    scenario: Scenario,
    scenario_path: Path,
    opts: LaunchOptions | None = None,
    *,
    stop: threading.Event | None = None,
    out: TextIO = sys.stdout,
) -> int:
    """Run the mission; return the exit code (0 ended, 1 set-up failed or an agent died)."""
    return run(scenario, scenario_path, opts, stop=stop, out=out).code


def run(
    scenario: Scenario,
    scenario_path: Path,
    opts: LaunchOptions | None = None,
    *,
    stop: threading.Event | None = None,
    out: TextIO = sys.stdout,
) -> Result:
    """Run the mission; return the exit code and the recording written."""
    mission = Mission(scenario, scenario_path, opts or LaunchOptions(), stop, out)
    return mission.run()


def site_ids(scenario: Scenario, opts: LaunchOptions) -> tuple[str, ...]:
    """The mission's sites: `--sites K` names them site1..siteK; else the scenario's."""
    if opts.sites is not None:
        return tuple(f"site{k + 1}" for k in range(opts.sites))
    return tuple(site.id for site in scenario.sites)


def resolve_splits(faults: list[Fault], sites: tuple[str, ...]) -> list[Fault]:
    """Splits without sides put every site on a side of its own."""
    every = [[site] for site in sites]
    return [
        msgspec.structs.replace(f, sides=every) if f.kind == "split" and not f.sides else f
        for f in faults
    ]


def plan_mesh(
    scenario: Scenario,
    opts: LaunchOptions,
    cut: set[str],
    sites: tuple[str, ...] = (),
    addresses: tuple[str, ...] = (),
) -> tuple[MeshPlan, dict[str, CutNet]]:
    """The routers and clients, and the (not yet made) namespace of each agent in `cut`;
    over `sites` (at `addresses`), a router per site instead."""
    agents = topology.roster(scenario)
    layout = None
    if sites:
        pinned = {ident: site.id for site in scenario.sites for ident in site.agents}
        layout = SiteLayout(sites, addresses, topology.layout(sites, pinned, agents))
    mesh = MeshOptions(
        proto="tls" if opts.secure else "tcp",
        external=frozenset(opts.external),
        connect=tuple(opts.connect),
        record=opts.record,
        view=opts.view is not None,
        noise=bool(opts.noise_rate),
        listen=tuple(opts.listen),
        sites=layout,
    )
    order = [ident for ident in topology.placed(agents, mesh) if ident in cut]
    nets = {ident: CutNet.named(k) for k, ident in enumerate(order)}
    return topology.plan(agents, replace(mesh, cut=nets), opts.ports), nets


class Mission:
    """One run of `swarm launch`: the plan, the processes, the faults and the tracker.

    It builds the parts and runs them in order: set-up (`agents.launch.mission_setup`), the
    main loop (`agents.launch.mission_loop`), the shutdown, the summary
    (`agents.launch.mission_report`).
    """

    def __init__(
        self,
        scenario: Scenario,
        scenario_path: Path,
        opts: LaunchOptions,
        stop: threading.Event | None,
        out: TextIO,
    ) -> None:
        self.sc, self.path, self.opts, self.out = scenario, scenario_path, opts, out
        self.stop = stop or threading.Event()
        self.name = scenario.mission or scenario_path.stem
        self.ts = opts.time_scale or scenario.time_scale
        self.t_max = opts.timeout or scenario.timeout
        env = scenario.environment
        self.keys = Keys.for_area(self.name, env.width, env.height)
        self.log_dir, self.tls_dir, self.recording = _outputs(opts, self.name)
        sites = site_ids(scenario, opts)
        link = scenario.link if opts.link is None else opts.link
        faults = resolve_splits([*scenario.faults, *opts.faults], sites)
        if any(f.kind == "split" for f in faults) and not sites:
            raise LaunchError("a split needs sites (--sites K or [[sites]])")
        names = SiteNames.choose(len(sites)) if sites else None
        addresses = tuple(names.ip(k) for k in range(names.count)) if names else ()
        plan, self.nets = plan_mesh(scenario, opts, _cut(faults), sites, addresses)
        self.site_map: SiteMap | None = None
        if names is not None and plan.options.sites is not None:
            self.site_map = SiteMap(sites, names, link, plan.options.sites)
        self.sites: Sites | None = None
        argv = Argv.of_mission(
            scenario, scenario_path, self.name, self.ts, opts, self.tls_dir, self.recording
        )
        self.spawn = Spawner(argv, self.nets, self.site_map, self.log_dir)
        self._parts(plan, faults)
        self.tty = out.isatty()
        self.alive_at_end: set[str] = set()
        self._node: Node | None = None

    def _parts(self, plan: MeshPlan, faults: list[Fault]) -> None:
        """The processes, and what starts, follows and faults them."""
        self.tokens: set[str] = set()
        self.tracker = Tracker(self.sc)
        respawn = {u.id: u.respawn_delay for u in self.sc.uavs if u.respawn}
        self.sup = Supervisor(
            [self.spawn.proc(p) for p in (*plan.routers, *plan.agents)],
            tokens=lambda: self.tokens,
            stop=self.stop,
            respawn_delay=respawn,
        )
        lease = max(timing(self.sc).link_lease_s, 2.0)
        remake = self.spawn.proc
        self.startup = Startup(self.sup, plan, self.keys, self.stop, self.opts.ports, remake, lease)
        uavs = [u.id for u in self.sc.uavs]
        self.injector = Injector.of(
            faults,
            procs=self.sup.by_id(),
            announce=self._notice,
            respawn_delay=respawn,
            schedule_respawn=self.sup.schedule_respawn,
            lines=self.tracker.lines,
            site_uavs=site_uavs(uavs, self.site_map),
        )
        self.noise = self.spawn.proc(plan.noise) if plan.noise is not None else None
        self.conv = Convergence(self.ts)
        self.hearing = Listener(self.sc, self.keys, self.ts, self.tokens, self.tracker, self.conv)
        self.presence = Presence(
            uavs, self.opts.external, self.tokens, self.sup, self.injector, self.site_map
        )
        self.ending = Ending()
        self.loop = MainLoop(
            self.sc,
            self.keys,
            self.ts,
            self.t_max,
            self.stop,
            self.tracker,
            self.hearing,
            self.presence,
            self.injector,
            self.conv,
            self.ending,
            self._event,
            self._notice,
            self.recording,
            self.out,
        )

    def _notice(self, notice: FaultEvent) -> None:
        """Say a fault (on the durable fault topic), before it acts."""
        msg = msgspec.structs.replace(notice, t=max(notice.t, 0.0))
        key = self.keys.fault
        self.node.publish(key, codec.encode(msg), cache=self.keys.cache_of(key))

    def _event(self, t: float, kind: EventKind, detail: str) -> None:
        ev = Event(agent="launcher", t=max(t, 0.0), kind=kind, detail=detail)
        key = self.keys.event("launcher")
        self.node.publish(key, codec.encode(ev), cache=self.keys.cache_of(key))

    def run(self) -> Result:
        """Set up, run until the mission ends, stop everything, summarise."""
        for net in self.nets.values():
            net.make()
        self.wall0 = time.monotonic()
        try:
            files = self._pki()
            self._start_sites()
            self.startup.tls = secure.tls_settings(files[secure.LAUNCHER]) if files else None
            self.startup.start_routers()
            self._node = self.startup.open_node()
            # Before any agent: each knows the Start's publisher before it is said once.
            self._node.declare(self.keys.start, cache=self.keys.cache_of(self.keys.start))
            self.hearing.listen(self.node)
            self._setup()
            self.loop.run(self.node, len(self._ids()), self.wall0)
            self.hearing.take_rest()
            self.alive_at_end = self.presence.alive_at_end()
        except (LaunchError, SitesError) as exc:
            self.ending.code = 1
            self.ending.end_reason = "setup_failed"
            self.ending.reason_line = str(exc)
        finally:
            self._shutdown()
        return self._finish()

    def _start_sites(self) -> None:
        """Start the radio that joins the sites, if the mission runs over sites."""
        if self.site_map is None:
            return
        log = self.log_dir / "radio.log"
        self.sites = start_sites(self.site_map, self.sc.seed, self.t_max / self.ts, log, self.out)
        self.injector.network = self.sites
        self.loop.sites = self.sites

    @property
    def node(self) -> Node:
        """The launcher's own client session (open once the routers listen)."""
        assert self._node is not None
        return self._node

    def _ids(self) -> list[str]:
        """Every agent of the mission, external ones included."""
        ids = [r.ident for r in self.startup.plan.routers]
        ids += [ident for _, ident in topology.roster(self.sc)]
        ids += ["recorder"] if self.opts.record else []
        return [*ids, "viewer"] if self.opts.view is not None else ids

    def _pki(self) -> dict[str, secure.TlsFiles]:
        if self.tls_dir is None:
            return {}
        hosts = pki_hosts(self.nets.values(), self.site_map)
        ids = [*self._ids(), secure.LAUNCHER]
        return make_pki(self.tls_dir, self.name, ids, hosts, self.opts.pki is not None, self.out)

    def _setup(self) -> None:
        """Start everyone, wait for every token (external agents' too), then the noise."""
        want = set(self._ids())
        self.startup.start_agents(want, self.opts.external, self.name, self.log_dir, self.out)
        if self.opts.view is not None:
            from agents.process.viewer import Address

            at = Address.parse(self.opts.view)
            print(f"live view: ws://{at.host}:{at.port} (Foxglove: Open connection)", file=self.out)
        if self.noise is not None:
            self.sup.add(self.noise)
            print(f"noise: flooding {self.name} at {self.opts.noise_rate:g} msg/s", file=self.out)

    def _shutdown(self) -> None:
        self.sup.thaw(self.injector.frozen)
        self.sup.stop_agents()
        for net in self.nets.values():
            net.delete()
        if self._node is not None:
            time.sleep(0.2)  # what the agents flushed on their way out (their last coverage)
            self.hearing.take_rest()
        self.sup.stop_recorder()
        if self._node is not None:
            self._node.close(timeout_s=2.0)
        self.sup.stop_routers()
        if self.sites is not None:
            self.sites.stop()

    def _finish(self) -> Result:
        """Print (and write) the summary; the exit code."""
        report = Report(
            self.tracker,
            self.path,
            self.name,
            self.ts,
            self.ending,
            self.wall0,
            self.loop.setup_s,
            self.alive_at_end,
            self.tls_dir,
            self.injector,
            self.noise,
            self.conv,
            self.sup.procs,
            self.recording,
            self.opts.summary_path,
            self.site_map,
            self.sites,
        )
        return report.finish(self.tty, self.out)


def _outputs(opts: LaunchOptions, mission: str) -> tuple[Path, Path | None, Path | None]:
    """Where the mission writes, stamped with its start: the agents' logs (made now), the
    PKI (with `secure`: the one given, else a new one) and the recording."""
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    log_dir = opts.out_dir / "logs" / f"{mission}-{stamp}"
    log_dir.mkdir(parents=True, exist_ok=True)
    tls_dir = opts.out_dir / "pki" / f"{mission}-{stamp}" if opts.secure else None
    if opts.secure and opts.pki is not None:
        tls_dir = opts.pki
    recording = opts.out_dir / f"{mission}-{stamp}.mcap" if opts.record else None
    return log_dir, tls_dir, recording


def _cut(faults: list[Fault]) -> set[str]:
    return {f.agent for f in faults if f.kind == "cut" and f.agent is not None}


def with_overrides(scenario: Scenario, mission: str | None) -> Scenario:
    return msgspec.structs.replace(scenario, mission=mission) if mission else scenario


__all__ = ["main", "run", "with_overrides", "LaunchError", "LaunchOptions", "Result"]
