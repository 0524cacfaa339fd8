"""`swarm launch`: start every agent of a scenario as its own process, watch, stop, summarise.

It starts the mission's Zenoh routers first, then every agent as a client of
them, and is one more client itself. No agent needs it once the mission runs:
an agent whose launcher is gone carries on to the mission's end, so the
mission survives the death of any one process, a router's or the launcher's
included. It hands out the mission clock (a Start message with the epoch)
once every agent's liveliness token is up.

This module only wires the parts: `agents.topology` plans the mesh,
`agents.supervisor` runs the processes, `agents.faults` injects the faults,
`agents.progress` follows the mission and writes the summary, `agents.sites`
runs the network of a mission over sites.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

import msgspec
import zenoh

from agents import secure, topology
from agents.common import Clock, Inbox, subscribe
from agents.faults import Convergence, Injector
from agents.netns import CutNet
from agents.node import Node, free_port, make_config
from agents.progress import Tracker, closing_report, print_summary, status_line, summary
from agents.radio import SiteNames
from agents.sites import Sites, SitesError
from agents.supervisor import POLL_S, AgentProc, LaunchError, Supervisor, stop_all
from agents.topology import MeshOptions, MeshPlan, Place, SiteLayout
from schemas.messages import Event, EventKind, FaultEvent, Heartbeat, Partition, Start
from schemas.outcome import EndReason
from schemas.scenario import Fault, Scenario
from swarm import codec
from swarm.keys import Keys
from swarm.scenario import timing
from swarm.validate import Limits, Validator

SETUP_TIMEOUT_S = 90.0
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
ROUTER_PROBE_S = 2.0
START_EVERY_S = 0.2
# The epoch comes this long after the first Start (wall s): 0.3 s plus 8 ms per agent
# (measured: 134 agents on 2 cores took 0.7 s to turn the Start into first plans).
START_LEAD_S = 0.3
START_LEAD_PER_AGENT_S = 0.008
TICK_S = 0.1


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
class Result:
    """The exit code, and the recording if one was written (the CLI draws its figures)."""

    code: int
    recording: Path | None = None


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

    def of(self, p: Place) -> list[str]:
        cmd = ["nice", "-n", str(NICENESS.get(p.kind, 0))] if shutil.which("nice") else []
        cmd += [sys.executable, "-m", "swarm.cli", "agent", p.kind]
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
    """One run of `swarm launch`: the plan, the processes, the faults and the tracker."""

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
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
        self.log_dir = opts.out_dir / "logs" / f"{self.name}-{stamp}"
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.tls_dir = opts.out_dir / "pki" / f"{self.name}-{stamp}" if opts.secure else None
        if opts.secure and opts.pki is not None:
            self.tls_dir = opts.pki
        self.recording = opts.out_dir / f"{self.name}-{stamp}.mcap" if opts.record else None
        self.site_ids = site_ids(scenario, opts)
        self.link = scenario.link if opts.link is None else opts.link
        faults = resolve_splits([*scenario.faults, *opts.faults], self.site_ids)
        if any(f.kind == "split" for f in faults) and not self.site_ids:
            raise LaunchError("a split needs sites (--sites K or [[sites]])")
        self.site_names = SiteNames.choose(len(self.site_ids)) if self.site_ids else None
        names = self.site_names
        addresses = tuple(names.ip(k) for k in range(names.count)) if names else ()
        self.sites: Sites | None = None
        self.plan, self.nets = plan_mesh(scenario, opts, _cut(faults), self.site_ids, addresses)
        seed = scenario.seed if opts.noise_seed is None else opts.noise_seed
        lease = timing(scenario).link_lease_s
        self.argv = Argv(
            scenario_path,
            self.name,
            self.ts,
            lease,
            self.tls_dir,
            self.recording,
            opts.noise_rate,
            seed,
            opts.view,
        )
        self.tokens: set[str] = set()
        self.tracker = Tracker(scenario)
        respawn = {u.id: u.respawn_delay for u in scenario.uavs if u.respawn}
        self.sup = Supervisor(
            [self._proc(p) for p in (*self.plan.routers, *self.plan.agents)],
            tokens=lambda: self.tokens,
            stop=self.stop,
            respawn_delay=respawn,
        )
        self.injector = Injector.of(
            faults,
            procs=self.sup.by_id(),
            announce=self._notice,
            respawn_delay=respawn,
            schedule_respawn=self.sup.schedule_respawn,
            lines=self.tracker.lines,
            site_uavs=self._site_uavs(),
        )
        self.noise = self._proc(self.plan.noise) if self.plan.noise is not None else None
        self.conv = Convergence(self.ts)
        # The launcher is a receiver too: it checks what it hears at its sim time once started.
        self.started = Clock(None, self.ts)
        limits = Limits.for_scenario(scenario, self.ts)
        self.inbox = Inbox(Validator(scenario, self.keys, limits), self.started.now_or_none)
        self.tty = out.isatty()
        self.end_reason: EndReason = "timeout"
        self.code = 0
        self.reason_line = ""
        self.alive_at_end: set[str] = set()
        self._node: Node | None = None
        self._tls: dict[str, Any] | None = None
        self.setup_s: float | None = None

    def _proc(self, p: Place) -> AgentProc:
        net = self.nets.get(p.ident)
        cmd = self.argv.of(p)
        if p.site is not None and self.site_names is not None:
            cmd = self.site_names.wrap(p.site, cmd)
        log = self.log_dir / f"{p.ident}.log"
        ep = p.listen[0] if p.listen else ""
        return AgentProc(p.kind, p.ident, ep, net.wrap(cmd) if net else cmd, log, net=net)

    def _routers(self) -> list[AgentProc]:
        return [p for p in self.sup.procs if p.kind == "router"]

    def _start_routers(self) -> None:
        """Start the routers and wait until each holds its token, seen through a client of
        it alone. One that dies first (its port was taken) moves to a new port; nobody else
        has started, so every command is redone and the routers start again (the others
        dialled the old port)."""
        routers = self._routers()
        for r in routers:
            r.start()
        deadline = time.monotonic() + SETUP_TIMEOUT_S
        while not self.stop.is_set():
            dead = [r for r in routers if not r.alive()]
            if not dead and all(self._router_up(r) for r in routers):
                return
            # Again: asking the routers takes up to a probe timeout each, time to die in.
            dead = [r for r in routers if not r.alive()]
            if dead:
                r = dead[0]
                if r.restarts >= self.sup.setup_restarts:
                    raise LaunchError(f"router {r.ident} exited in set-up (see {r.log_path})")
                r.restarts += 1
                stop_all(routers)
                self.plan = topology.moved(self.plan, r.ident, self.opts.ports())
                for q in self.sup.procs:
                    fresh = self._proc(self.plan.place(q.ident))
                    q.endpoint, q.cmd = fresh.endpoint, fresh.cmd
                for q in routers:
                    q.start()
            if time.monotonic() > deadline:
                raise LaunchError(f"routers not up after {SETUP_TIMEOUT_S:.0f}s")
            time.sleep(POLL_S)

    def _router_up(self, r: AgentProc) -> bool:
        """Whether `r` answers as this mission's router (a squatter on its port does not)."""
        try:
            with self._probe([r.endpoint], ROUTER_PROBE_S) as probe:
                return bool(probe.alive(self.keys.alive("router", r.ident), timeout_s=1.0))
        except zenoh.ZError:
            return False

    def _notice(self, notice: FaultEvent) -> None:
        """Say a fault (on the durable fault topic), before it acts."""
        msg = msgspec.structs.replace(notice, t=max(notice.t, 0.0))
        self.node.publish(
            self.keys.fault, codec.encode(msg), cache=self.keys.cache_of(self.keys.fault)
        )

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
            self._tls = secure.tls_settings(files[secure.LAUNCHER]) if files else None
            self._start_routers()
            self._node = self._open_node()
            self._listen()
            self._setup()
            self._loop()
            self._take_rest()
            uavs = {u.id for u in self.sc.uavs}
            here = {p.ident for p in self.sup.procs if p.alive()}
            self.alive_at_end = (here | self._outside_up()) & uavs
        except (LaunchError, SitesError) as exc:
            self.code = 1
            self.end_reason = "setup_failed"
            self.reason_line = str(exc)
        finally:
            self._shutdown()
        return self._finish()

    def _start_sites(self) -> None:
        """Start the radio that joins the sites (they live as long as it does)."""
        if self.site_names is None:
            return
        # Orphaned agents carry on to the mission's end: the radio waits that long for them.
        orphan_deadline = SETUP_TIMEOUT_S + self.t_max / self.ts + 30.0
        self.sites = Sites.start(
            self.site_names,
            self.site_ids,
            self.link,
            self.sc.seed,
            orphan_deadline,
            self.log_dir / "radio.log",
        )
        self.injector.network = self.sites
        layout = self.plan.options.sites
        assert layout is not None
        names = self.site_names
        per_site = ", ".join(
            f"{site} ({names.ip(k)}, netns {names.ns(k)}): {len(layout.agents_at(k))} agents"
            for k, site in enumerate(self.site_ids)
        )
        print(f"sites: {per_site}" + (f"; links: {self.link}" if self.link else ""), file=self.out)

    @property
    def node(self) -> Node:
        """The launcher's own client session (open once the routers listen)."""
        assert self._node is not None
        return self._node

    def _ids(self) -> list[str]:
        """Every agent of the mission, external ones included."""
        ids = [r.ident for r in self.plan.routers]
        ids += [ident for _, ident in topology.roster(self.sc)]
        ids += ["recorder"] if self.opts.record else []
        return [*ids, "viewer"] if self.opts.view is not None else ids

    def _pki(self) -> dict[str, secure.TlsFiles]:
        if self.tls_dir is None:
            return {}
        nets = self.nets.values()
        hosts = (topology.LOOPBACK, *(ip for n in nets for ip in (n.ns_ip, n.root_ip)))
        if self.site_names is not None:
            names = self.site_names
            hosts += (*(names.ip(k) for k in range(names.count)), names.ip(None))
        ids = [*self._ids(), secure.LAUNCHER]
        if self.opts.pki is not None:
            # Made beforehand for every host (`swarm pki`); they name the hosts given there.
            try:
                files = secure.load_pki(self.tls_dir, ids)
            except FileNotFoundError as exc:
                raise LaunchError(str(exc)) from None
            print(f"secure: mutual TLS, the certificates in {self.tls_dir}", file=self.out)
            return files
        files = secure.make_pki(self.tls_dir, self.name, ids, hosts)
        print(
            f"secure: mutual TLS, a new CA and {len(ids)} certificates in {self.tls_dir}",
            file=self.out,
        )
        return files

    def _open_node(self) -> Node:
        return self._probe(list(self.plan.router_endpoints()))

    def _probe(self, routers: list[str], timeout_s: float | None = None) -> Node:
        """A client session of the launcher's, through `routers`."""
        lease = max(timing(self.sc).link_lease_s, 2.0)
        conf = make_config([], routers, lease_s=lease, tls=self._tls, connect_timeout_s=timeout_s)
        return Node(conf)

    def _wait_heard(self, timeout_s: float) -> None:
        """Wait until every router holds every agent's token, checked from a client of each.

        An agent declares its subscribers before its token, on the one link to its
        router, and a router passes declarations on in order; so a router that holds
        the token knows the subscribers too. Once every router holds every token,
        whatever anyone publishes reaches everyone who listens: only then does the
        Start go out.
        """
        want = set(self._ids())
        deadline = time.monotonic() + timeout_s
        for r in self._routers():
            if not r.alive():
                continue  # a router that died in set-up: the mission goes on without it
            try:
                probe = self._probe([r.endpoint], ROUTER_PROBE_S)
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

    def _listen(self) -> None:
        heard = (
            "heartbeat",
            "detection",
            "partition",
            "coverage",
            "alert",
            "event",
            "membership",
            "dropped",
            "leave",
        )
        subscribe(self.node, self.keys, heard, self.inbox.push)

        def on_alive(key: str, up: bool) -> None:
            ident = key.rsplit("/", 1)[-1]
            (self.tokens.add if up else self.tokens.discard)(ident)

        self.node.watch_liveliness(self.keys.all_alive, on_alive)
        # `swarm view --mission M` asks for the scenario here.
        text = self.path.read_bytes()
        self.node.queryable(self.keys.scenario, lambda key, payload: text)

    def _setup(self) -> None:
        """Start everyone, wait for every token (external agents' too), then the noise."""
        n = len(self.sup.procs)
        print(f"launching {n} agents of {self.name} (logs in {self.log_dir})", file=self.out)
        self.sup.start_waves()
        if self.opts.external:
            outside = ", ".join(sorted(set(self.opts.external)))
            print(f"waiting for external agents: {outside}", file=self.out)
        # Python start-up is ~1 s of CPU per agent: big teams on 2 cores need longer.
        # If stopped meanwhile, the loop below ends at once as interrupted.
        if self.sup.wait_up(set(self._ids()), SETUP_TIMEOUT_S + 1.0 * n):
            self._wait_heard(SETUP_TIMEOUT_S)
        if self.opts.view is not None:
            from agents.viewer import Address

            at = Address.parse(self.opts.view)
            print(f"live view: ws://{at.host}:{at.port} (Foxglove: Open connection)", file=self.out)
        if self.noise is not None:
            self.sup.add(self.noise)
            print(f"noise: flooding {self.name} at {self.opts.noise_rate:g} msg/s", file=self.out)

    def _loop(self) -> None:
        """Hand out the clock and follow the mission until it ends or we are stopped."""
        # Every agent gets ready between the Start and the epoch (a UAV joins and plans, a
        # survivor says where it starts): on 2 cores that takes a few ms per agent.
        epoch = time.time() + START_LEAD_S + START_LEAD_PER_AGENT_S * len(self._ids())
        self.setup_s = time.monotonic() - self.wall0
        start = Start(t=0.0, epoch=epoch, time_scale=self.ts, t_end=self.t_max)
        self.started.on_start(start)
        last_start = 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            if now - last_start >= START_EVERY_S:
                last_start = now
                self.node.publish(self.keys.start, codec.encode(start))
            if self._tick(epoch):
                # Say the mission is over: every agent stops acting at once (a UAV must not
                # judge the peers we are about to stop), and those started by hand elsewhere
                # stop on their own.
                end = msgspec.structs.replace(start, t_end=self.tracker.t)
                self.node.publish(self.keys.start, codec.encode(end))
                return
            time.sleep(TICK_S)
        self.end_reason = "interrupted"

    def _tick(self, epoch: float) -> bool:
        """One round of the loop; True when the mission has ended."""
        tr = self.tracker
        tr.t = max(0.0, (time.time() - epoch) * self.ts)
        self._take()
        changed = self.injector.step(tr.t, time.time())
        for p in self.sup.respawn_due(time.time(), epoch):
            tr.lines.append(f"t={tr.t:7.1f}  launcher respawns {p.ident}")
            self._event(tr.t, "respawn", p.ident)
            changed.append(f"respawn {p.ident}")
        if changed:
            self.conv.expect("; ".join(changed), tr.t, self._groups())
        for line in tr.lines:
            print(("\r\x1b[K" if self.tty else "") + line, file=self.out)
        tr.lines.clear()
        if self._watch():
            return True
        if self.tty:
            alive = sum(1 for u in self.sc.uavs if u.id in self.tokens)
            line = status_line(tr, len(self.sc.survivors), alive, len(self.sc.uavs))
            self.out.write("\r\x1b[K" + line)
            self.out.flush()
        return self._ended()

    def _take(self) -> None:
        for key, msg in self.inbox.drain():
            self.tracker.take(key, msg)
            if isinstance(msg, Heartbeat):
                self.conv.saw(msg.uav, msg.partition_version, msg.t)
            elif isinstance(msg, Partition):
                self.conv.saw(msg.uav, msg.version, msg.t)

    def _take_rest(self) -> None:
        for key, msg in self.inbox.drain():
            self.tracker.take(key, msg)

    def _site_uavs(self) -> dict[str, list[str]]:
        """Site id -> the UAVs that run there (empty on one host)."""
        layout = self.plan.options.sites
        if layout is None:
            return {}
        return {
            site: [u.id for u in self.sc.uavs if layout.of.get(u.id) == k]
            for k, site in enumerate(self.site_ids)
        }

    def _groups(self) -> list[set[str]]:
        """The UAVs that are up, by which of them can hear each other (split sides)."""
        up = self._up()
        sides, layout = self.injector.sides, self.plan.options.sites
        if sides is None or layout is None:
            return [up]
        index = {site: k for k, site in enumerate(self.site_ids)}
        return [{u for u in up if layout.of[u] in {index[s] for s in side}} for side in sides]

    def _up(self) -> set[str]:
        """UAVs that are running and not frozen, cut, killed or waiting to respawn, and the
        external ones (started elsewhere) whose token is up."""
        here = self.sup.running(u.id for u in self.sc.uavs)
        return (here | self._outside_up()) - self.injector.frozen

    def _outside_up(self) -> set[str]:
        """External UAVs whose liveliness token we hold: we have no process to watch."""
        return {u.id for u in self.sc.uavs if u.id in self.opts.external} & set(self.tokens)

    def _watch(self) -> bool:
        """Note deaths; True if one ends the mission (any agent but the noise and recorder)."""
        t = self.tracker.t
        if self.sites is not None and not self.sites.alive():
            self.code = 1
            self.end_reason = "agent_died"
            self.reason_line = f"the sites' radio died (see {self.sites.log_path})"
            return True
        respawning, died = self.sup.watch(time.time())
        for p in respawning:
            delay = self.sup.respawn_delay[p.ident]
            self.tracker.lines.append(f"t={t:7.1f}  {p.ident} died; respawn in {delay:g}s")
            # On the record as a fault, as a kill would be: its peers will say they lost it.
            self._notice(FaultEvent(t=t, action="died", agent=p.ident))
        if not died:
            return False
        dead = died[0]
        self.code = 1
        if dead.kind == "noise":
            dead.expected_exit = True
            self.reason_line = f"the noise agent died (see {dead.log_path})"
        elif dead.kind == "router":
            # Its clients fail over to the other routers: go on, and say so at the end.
            dead.expected_exit = True
            self.reason_line = f"router {dead.ident} died unexpectedly (see {dead.log_path})"
            print(f"{dead.ident} died: its clients fail over to the other routers", file=self.out)
        elif dead.kind == "viewer":
            # Nobody needs the live view: go on, and say so at the end.
            dead.expected_exit = True
            self.reason_line = f"the live view died unexpectedly (see {dead.log_path})"
            print(f"viewer died: the live view is gone (see {dead.log_path})", file=self.out)
        elif dead.kind == "recorder":
            # The swarm does not need the recorder: go on, and say so at the end.
            dead.expected_exit = True
            self.reason_line = f"the recorder died unexpectedly (see {dead.log_path})"
            print(f"recorder died: {self.recording} ends at its last flush", file=self.out)
        else:
            self.end_reason = "agent_died"
            self.reason_line = f"agent {dead.ident} died unexpectedly (see {dead.log_path})"
            return True
        return False

    def _ended(self) -> bool:
        tr = self.tracker
        reason = tr.outcome.end_reason(tr.t, self.t_max, self._up())
        if reason is None:
            return False
        self.end_reason = reason
        if reason == "timeout":
            tr.t = self.t_max
        return True

    def _shutdown(self) -> None:
        self.sup.thaw(self.injector.frozen)
        self.sup.stop_agents()
        for net in self.nets.values():
            net.delete()
        if self._node is not None:
            time.sleep(0.2)  # what the agents flushed on their way out (their last coverage)
            self._take_rest()
        self.sup.stop_recorder()
        if self._node is not None:
            self._node.close(timeout_s=2.0)
        self.sup.stop_routers()
        if self.sites is not None:
            self.sites.stop()

    def _finish(self) -> Result:
        """Print (and write) the summary; the exit code."""
        if self.tty:
            self.out.write("\r\x1b[K")
        if self.end_reason == "setup_failed":
            print(f"swarm launch: error: {self.reason_line}", file=sys.stderr)
            return Result(1)
        rec = self.recording if self.recording is not None and self.recording.exists() else None
        doc = self._summary(rec)
        print_summary(doc, self.out)
        if rec is not None:
            print(f"recording: {rec}", file=self.out)
        if self.opts.summary_path is not None:
            self.opts.summary_path.parent.mkdir(parents=True, exist_ok=True)
            self.opts.summary_path.write_text(json.dumps(doc, indent=2) + "\n")
        if self.reason_line:
            print(f"swarm launch: error: {self.reason_line}", file=sys.stderr)
        return Result(130 if self.end_reason == "interrupted" else self.code, rec)

    def _summary(self, rec: Path | None) -> dict[str, Any]:
        wall = time.monotonic() - self.wall0
        doc = summary(
            self.tracker,
            self.path,
            self.name,
            self.ts,
            wall,
            self.end_reason,
            self.alive_at_end,
            str(rec) if rec is not None else None,
        )
        # Wall seconds from launch until every router held every token (the Start).
        doc["setup_s"] = round(self.setup_s, 2) if self.setup_s is not None else None
        doc["faults"] = self.injector.log
        doc["secure"] = {"pki": str(self.tls_dir)} if self.tls_dir is not None else None
        doc["noise"] = closing_report(self.noise.log_path) if self.noise is not None else None
        doc["convergence"] = self.conv.summary()
        # Who ran as which process: a test can check a faulted agent's PID really stopped.
        doc["pids"] = {p.ident: list(p.pids) for p in self.sup.procs}
        doc["sites"] = self._sites_doc()
        return doc

    def _sites_doc(self) -> dict[str, Any] | None:
        """Which agents ran at which site, the links, and what the radio carried."""
        layout = self.plan.options.sites
        if layout is None or self.site_names is None:
            return None
        return {
            "sites": [
                {"id": site, "address": self.site_names.ip(k), "agents": layout.agents_at(k)}
                for k, site in enumerate(self.site_ids)
            ],
            "link": self.link,
            "radio": closing_report(self.sites.log_path, '{"radio"') if self.sites else None,
        }


def _cut(faults: list[Fault]) -> set[str]:
    return {f.agent for f in faults if f.kind == "cut" and f.agent is not None}


def with_overrides(scenario: Scenario, mission: str | None) -> Scenario:
    return msgspec.structs.replace(scenario, mission=mission) if mission else scenario


__all__ = ["main", "run", "with_overrides", "LaunchError", "LaunchOptions", "Result"]
