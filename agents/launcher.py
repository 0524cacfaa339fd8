"""`swarm launch`: start every agent of a scenario as its own process, watch, stop, summarise.

The launcher is one more Zenoh peer. It dials the agents but no agent needs
it: the agents dial each other, so the mesh survives the death of any one
process, the launcher's included. It hands out the mission clock (a Start
message with the epoch) once every agent's liveliness token is up.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

import msgspec

from agents import secure
from agents.common import Clock, Inbox
from agents.faults import Convergence, Pending
from agents.netns import CutNet
from agents.node import Node, free_port, make_config
from schemas.messages import (
    Alert,
    Coverage,
    Detection,
    Dropped,
    Event,
    EventKind,
    Heartbeat,
    Partition,
    Start,
)
from schemas.scenario import Fault, Scenario, UavSpec
from swarm import codec
from swarm.coverage import from_runs
from swarm.grid import Cell, grid_of
from swarm.keys import Keys
from swarm.scenario import timing
from swarm.validate import Limits, Validator

STOP_GRACE_S = 3.0
SETUP_TIMEOUT_S = 90.0
# Agents started at once, and how long to wait for a wave's tokens before the next.
START_WAVE = 16
WAVE_WAIT_S = 20.0
SETUP_RESTARTS = 2
# How many earlier agents each agent dials; gossip finds the rest.
DIAL_FANOUT = 3


class LaunchError(Exception):
    """Set-up failed (exit 1)."""


@dataclass
class AgentProc:
    kind: str
    ident: str
    endpoint: str
    cmd: list[str]
    log_path: Path
    proc: subprocess.Popen[bytes] | None = None
    log: Any = None
    expected_exit: bool = False
    restarts: int = 0
    tail: list[str] = field(default_factory=list)
    net: CutNet | None = None
    net_dial: list[str] = field(default_factory=list)

    def start(self) -> None:
        self.log = self.log_path.open("ab")
        self.proc = subprocess.Popen(
            self.cmd,
            stdout=self.log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None


@dataclass
class Tracker:
    """The mission as seen from the bus: finds, alerts, modes, partitions, coverage."""

    scenario: Scenario
    found: dict[str, Detection] = field(default_factory=dict)
    alerts: dict[str, Alert] = field(default_factory=dict)
    heartbeats: dict[str, Heartbeat] = field(default_factory=dict)
    partitions: list[dict[str, Any]] = field(default_factory=list)
    versions_seen: set[str] = field(default_factory=set)
    covered: set[Cell] = field(default_factory=set)
    alive: set[str] = field(default_factory=set)
    lines: list[str] = field(default_factory=list)
    t: float = 0.0
    dropped: dict[str, dict[str, int]] = field(default_factory=dict)

    def take(self, key: str, msg: Any) -> None:
        match msg:
            case Detection():
                old = self.found.get(msg.survivor)
                if old is None or msg.t_seen < old.t_seen:
                    if old is None:
                        self.lines.append(
                            f"t={msg.t_seen:7.1f}  {msg.uav} found {msg.survivor} at "
                            f"({msg.position[0]:.1f}, {msg.position[1]:.1f})"
                        )
                    self.found[msg.survivor] = msg
            case Alert():
                if msg.survivor not in self.alerts:
                    self.alerts[msg.survivor] = msg
                    self.lines.append(
                        f"t={msg.t_seen:7.1f}  {msg.observer} alerts: {msg.survivor} last seen at "
                        f"({msg.lkp[0]:.1f}, {msg.lkp[1]:.1f})"
                    )
            case Heartbeat():
                self.heartbeats[msg.uav] = msg
            case Partition():
                if msg.version not in self.versions_seen:
                    self.versions_seen.add(msg.version)
                    self.partitions.append(
                        {"t": msg.t, "version": msg.version, "members": list(msg.members)}
                    )
            case Coverage():
                self.covered |= from_runs(msg.runs)
            case Dropped():
                self.dropped[msg.agent] = {"total": msg.total, **msg.counts}
            case Event() if msg.kind in (
                "mode",
                "wbe_start",
                "wbe_exhausted",
                "membership",
                "rejoin",
            ):
                self.lines.append(f"t={msg.t:7.1f}  {msg.agent} {msg.kind} {msg.detail}")
            case _:
                pass

    def all_done(self, up: set[str]) -> bool:
        """Every UAV that is up says it has nothing left to do."""
        ids = [u.id for u in self.scenario.uavs if u.id in up]
        return all(u in self.heartbeats and self.heartbeats[u].mode == "done" for u in ids)


def _cmd(
    kind: str,
    ident: str,
    scenario_path: Path,
    mission: str,
    time_scale: float,
    listen: str,
    connect: list[str],
    lease: float,
    tls: Path | None = None,
) -> list[str]:
    cmd = [
        sys.executable,
        "-m",
        "swarm.cli",
        "agent",
        kind,
        "--scenario",
        str(scenario_path),
        "--id",
        ident,
        "--mission",
        mission,
        "--time-scale",
        repr(time_scale),
        "--listen",
        listen,
        "--parent",
        str(os.getpid()),
        "--lease",
        repr(lease),
    ]
    for c in connect:
        cmd += ["--connect", c]
    if tls is not None:
        cmd += ["--tls", str(tls)]
    return cmd


def _status(tr: Tracker, n_surv: int, alive: int, n_uav: int) -> str:
    return (
        f"t={tr.t:7.1f}s  UAVs alive {alive}/{n_uav}  alerts {len(tr.alerts)}  "
        f"found {len(tr.found)}/{n_surv}"
    )


def summary(
    tr: Tracker,
    scenario_path: Path,
    mission: str,
    time_scale: float,
    wall: float,
    end_reason: str,
    alive_uavs: set[str],
    recording: str | None,
) -> dict[str, Any]:
    sc = tr.scenario
    grid = grid_of(sc)
    total = grid.nx * grid.ny
    return {
        "mission": mission,
        "scenario": str(scenario_path),
        "time_scale": time_scale,
        "sim_time": round(tr.t, 3),
        "wall_time": round(wall, 3),
        "end_reason": end_reason,
        "survivors": [
            {
                "id": v.id,
                "found": v.id in tr.found,
                "found_by": tr.found[v.id].uav if v.id in tr.found else None,
                "t_found": round(tr.found[v.id].t_seen, 3) if v.id in tr.found else None,
                "alerted": v.id in tr.alerts,
                "t_alert": round(tr.alerts[v.id].t_seen, 3) if v.id in tr.alerts else None,
            }
            for v in sc.survivors
        ],
        "uavs": [
            {
                "id": u.id,
                "distance_m": round(tr.heartbeats[u.id].distance, 3)
                if u.id in tr.heartbeats
                else 0.0,
                "final_mode": tr.heartbeats[u.id].mode if u.id in tr.heartbeats else None,
                "alive": u.id in alive_uavs,
            }
            for u in sc.uavs
        ],
        "coverage": round(len({c for c in tr.covered if grid.contains(c)}) / total, 4),
        "partitions": tr.partitions,
        "dropped": dict(sorted(tr.dropped.items())),
        "recording": recording,
    }


def print_summary(doc: dict[str, Any], out: TextIO) -> None:
    print(
        f"\nmission {doc['mission']}: {doc['end_reason']} at t={doc['sim_time']:.1f}s sim, "
        f"{doc['wall_time']:.1f}s wall, coverage {100 * doc['coverage']:.1f}%",
        file=out,
    )
    print(
        f"{'survivor':<10}{'alerted':>9}{'t_alert':>9}{'found':>7}{'by':>7}{'t_found':>9}", file=out
    )
    for s in doc["survivors"]:
        ta = f"{s['t_alert']:.1f}" if s["t_alert"] is not None else "-"
        tf = f"{s['t_found']:.1f}" if s["t_found"] is not None else "-"
        print(
            f"{s['id']:<10}{'yes' if s['alerted'] else 'no':>9}{ta:>9}"
            f"{'yes' if s['found'] else 'no':>7}{s['found_by'] or '-':>7}{tf:>9}",
            file=out,
        )
    if doc.get("noise"):
        n = doc["noise"]
        print(
            f"noise: {n['sent']} junk payloads at {n['rate']:.0f} msg/s (seed {n['seed']})",
            file=out,
        )
    if doc["dropped"]:
        total = sum(c.get("total", 0) for c in doc["dropped"].values())
        worst = ", ".join(f"{a} {c.get('total', 0)}" for a, c in doc["dropped"].items())
        print(f"dropped by receivers: {total} ({worst})", file=out)
    print(f"{'uav':<10}{'mode':>10}{'distance':>10}{'alive':>7}", file=out)
    for u in doc["uavs"]:
        print(
            f"{u['id']:<10}{u['final_mode'] or '-':>10}{u['distance_m']:>9.1f}m"
            f"{'yes' if u['alive'] else 'no':>7}",
            file=out,
        )


def main(
    scenario: Scenario,
    scenario_path: Path,
    *,
    time_scale: float | None = None,
    out_dir: Path = Path("recordings"),
    timeout: float | None = None,
    summary_path: Path | None = None,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    stop: threading.Event | None = None,
    out: TextIO = sys.stdout,
    external: list[str] | None = None,
    faults: list[Fault] | None = None,
    record: bool = True,
    report: bool = True,
    secure_links: bool = False,
    noise_rate: float | None = None,
    noise_seed: int | None = None,
) -> int:
    """Run the mission; return the exit code (0 ended, 1 set-up failed or an agent died)."""
    stop = stop or threading.Event()
    mission = scenario.mission or scenario_path.stem
    ts = time_scale or scenario.time_scale
    t_max = timeout or scenario.timeout
    keys = Keys(mission)
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    log_dir = out_dir / "logs" / f"{mission}-{stamp}"
    log_dir.mkdir(parents=True, exist_ok=True)
    extra = list(connect or [])
    lease = timing(scenario).link_lease_s
    proto = "tls" if secure_links else "tcp"
    tls_dir = out_dir / "pki" / f"{mission}-{stamp}" if secure_links else None

    roster = (
        [("uav", u.id) for u in scenario.uavs]
        + [("survivor", v.id) for v in scenario.survivors]
        + [("observer", o.id) for o in scenario.observers]
    )
    procs: list[AgentProc] = []
    outside = set(external or [])
    # UAVs dial every earlier UAV, so each pair has one dialler that re-dials a link
    # dropped by a freeze or a cut. Everyone else dials a few.
    uav_eps = {
        ident: f"{proto}/127.0.0.1:{free_port()}"
        for kind, ident in roster
        if kind == "uav" and ident not in outside
    }
    for kind, ident in roster:
        if ident in outside:
            continue
        ep = uav_eps.get(ident) or f"{proto}/127.0.0.1:{free_port()}"
        dial = [p.endpoint for p in procs[-DIAL_FANOUT:]]
        if kind == "uav":
            # Only toward earlier UAVs: two peers dialling each other at once can leave
            # their session split for good (seen after freezes).
            earlier = list(uav_eps)[: list(uav_eps).index(ident)]
            dial += [uav_eps[u] for u in earlier if uav_eps[u] not in dial]
        procs.append(
            AgentProc(
                kind,
                ident,
                ep,
                _cmd(kind, ident, scenario_path, mission, ts, ep, dial + extra, lease, tls_dir),
                log_dir / f"{ident}.log",
            )
        )
    recording: Path | None = None
    if record:
        recording = out_dir / f"{mission}-{stamp}.mcap"
        ep = f"{proto}/127.0.0.1:{free_port()}"
        dial = [p.endpoint for p in procs[:DIAL_FANOUT]] + extra
        cmd = _cmd("recorder", "recorder", scenario_path, mission, ts, ep, dial, lease, tls_dir)
        procs.append(
            AgentProc(
                "recorder",
                "recorder",
                ep,
                [*cmd, "--out", str(recording)],
                log_dir / "recorder.log",
                tail=["--out", str(recording)],
            )
        )
        roster.append(("recorder", "recorder"))

    def configure(p: AgentProc, *extra_args: str) -> None:
        """Give `p` a new port and its command. Peers dialled its old endpoint, so it dials them."""
        host = p.net.ns_ip if p.net is not None else "127.0.0.1"
        p.endpoint = f"{proto}/{host}:{free_port()}"
        dial = p.net_dial or [q.endpoint for q in procs if q is not p and q.alive()][:DIAL_FANOUT]
        cmd = _cmd(
            p.kind, p.ident, scenario_path, mission, ts, p.endpoint, dial + extra, lease, tls_dir
        )
        cmd = cmd + p.tail + list(extra_args)
        p.cmd = p.net.wrap(cmd) if p.net is not None else cmd

    def respawn(p: AgentProc) -> None:
        """Start `p` again on the endpoint it had, which every peer still dials."""
        if p.log is not None:
            p.log.close()
        if "--epoch" not in p.cmd:
            p.cmd = [*p.cmd, "--epoch", repr(epoch)]
        p.expected_exit = False
        p.start()

    def relaunch(p: AgentProc, *extra_args: str) -> None:
        """Start `p` again, on a new port."""
        if p.log is not None:
            p.log.close()
        configure(p, *extra_args)
        p.expected_exit = False
        p.start()

    own = listen or [f"{proto}/127.0.0.1:{free_port()}"]
    noise: AgentProc | None = None
    if noise_rate:
        # An intruder, not a member: no token to wait for, started once the mission is up.
        # It never gets a certificate: with --secure it dials the TLS links and is refused.
        ep = f"tcp/127.0.0.1:{free_port()}"
        # It dials the launcher too: peers do not relay, so the Start must come directly.
        dial = own + [p.endpoint for p in procs[:DIAL_FANOUT]] + extra
        seed = scenario.seed if noise_seed is None else noise_seed
        cmd = _cmd("noise", "noise", scenario_path, mission, ts, ep, dial, lease)
        cmd += ["--noise-rate", repr(noise_rate), "--seed", str(seed)]
        noise = AgentProc("noise", "noise", ep, cmd, log_dir / "noise.log")

    specs = {u.id: u for u in scenario.uavs}
    pending = [Pending(f) for f in sorted([*scenario.faults, *(faults or [])], key=lambda f: f.t)]
    nets = _isolate(
        {pf.fault.agent for pf in pending if pf.fault.kind == "cut"}, procs, configure, proto
    )
    files: dict[str, secure.TlsFiles] = {}
    if tls_dir is not None:
        hosts = ("127.0.0.1", *(ip for n in nets for ip in (n.ns_ip, n.root_ip)))
        ids = [ident for _, ident in roster] + [secure.LAUNCHER]
        files = secure.make_pki(tls_dir, mission, ids, hosts)
        print(f"secure: mutual TLS, a new CA and {len(ids)} certificates in {tls_dir}", file=out)
    conv = Convergence()
    fault_log: list[dict[str, Any]] = []
    respawn_at: dict[str, float] = {}
    frozen: set[str] = set()
    by_id = {p.ident: p for p in procs}
    # The launcher is a receiver too: it checks what it hears at its sim time once started.
    started = Clock(None, ts)
    inbox = Inbox(Validator(scenario, keys, Limits.for_scenario(scenario, ts)), started.now_or_none)
    tr = Tracker(scenario)
    tty = out.isatty()
    wall0 = time.monotonic()
    end_reason = "timeout"
    code = 0
    reason_line = ""
    alive_at_end: set[str] = set()
    node = Node(
        make_config(
            own,
            [p.endpoint for p in procs] + extra,
            lease_s=max(lease, 2.0),
            tls=secure.tls_settings(files[secure.LAUNCHER]) if files else None,
            access_control=secure.acl(scenario, keys) if files else None,
        )
    )
    try:
        for expr in (
            "uav/*/heartbeat",
            "uav/*/detection",
            "uav/*/partition",
            "uav/*/coverage",
            "observer/*/alert",
            "event/*",
            "dropped/*",
        ):
            node.subscribe(f"{keys.prefix}/{expr}", inbox.push)

        def on_alive(key: str, up: bool) -> None:
            ident = key.rsplit("/", 1)[-1]
            (tr.alive.add if up else tr.alive.discard)(ident)

        node.watch_liveliness(f"{keys.prefix}/@alive/**", on_alive)
        print(f"launching {len(procs)} agents of {mission} (logs in {log_dir})", file=out)
        # In waves: dozens of interpreters and handshakes at once starve a small machine.
        for k in range(0, len(procs), START_WAVE):
            wave = procs[k : k + START_WAVE]
            for p in wave:
                p.start()
            wave_end = time.monotonic() + WAVE_WAIT_S
            while time.monotonic() < wave_end and not stop.is_set():
                if {p.ident for p in wave} <= tr.alive or any(not p.alive() for p in wave):
                    break
                time.sleep(0.05)
        if outside:
            print(f"waiting for external agents: {', '.join(sorted(outside))}", file=out)
        want = {ident for _, ident in roster}
        # Python start-up is ~1 s of CPU per agent: big teams on 2 cores need longer.
        setup_s = SETUP_TIMEOUT_S + 1.0 * len(procs)
        deadline = time.monotonic() + setup_s
        while not want <= tr.alive:
            for p in procs:
                if p.alive():
                    continue
                # A port taken between choice and bind is the usual cause: retry elsewhere.
                if p.restarts >= SETUP_RESTARTS:
                    raise LaunchError(f"agent {p.ident} exited during set-up (see {p.log_path})")
                p.restarts += 1
                relaunch(p)
            if time.monotonic() > deadline or stop.is_set():
                if stop.is_set():
                    end_reason = "interrupted"
                    break
                missing = sorted(want - tr.alive)
                raise LaunchError(f"agents not up after {setup_s:.0f}s: {missing}")
            time.sleep(0.05)
        if noise is not None:
            noise.start()
            procs.append(noise)
            print(f"noise: flooding {mission} at {noise_rate:g} msg/s", file=out)
        epoch = time.time() + 0.3
        start = Start(t=0.0, epoch=epoch, time_scale=ts)
        started.on_start(start)
        last_start = 0.0
        n_uav = len(scenario.uavs)
        n_surv = len(scenario.survivors)
        while not stop.is_set():
            now = time.monotonic()
            if now - last_start >= 0.2:
                last_start = now
                node.publish(keys.start, codec.encode(start))
            tr.t = max(0.0, (time.time() - epoch) * ts)
            for key, msg, wall in inbox.drain_stamped():
                tr.take(key, msg)
                if isinstance(msg, (Heartbeat, Partition)):
                    conv.saw(
                        msg.uav,
                        msg.version if isinstance(msg, Partition) else msg.partition_version,
                        wall,
                    )
            changed = _inject(
                pending, by_id, tr.t, frozen, fault_log, respawn_at, specs, node, keys, tr.lines
            )
            for ident, when in list(respawn_at.items()):
                if time.time() >= when:
                    del respawn_at[ident]
                    respawn(by_id[ident])
                    tr.lines.append(f"t={tr.t:7.1f}  launcher respawns {ident}")
                    _event(node, keys, tr.t, "respawn", ident)
                    changed.append(f"respawn {ident}")
            if changed:
                up = _up(scenario, by_id, frozen, respawn_at)
                conv.expect("; ".join(changed), tr.t, time.time(), up)
            for line in tr.lines:
                print(("\r\x1b[K" if tty else "") + line, file=out)
            tr.lines.clear()
            for p in procs:
                spec = specs.get(p.ident)
                if (
                    not p.alive()
                    and spec is not None
                    and spec.respawn
                    and p.ident not in respawn_at
                    and not p.expected_exit
                ):
                    p.expected_exit = True
                    respawn_at[p.ident] = time.time() + spec.respawn_delay
                    tr.lines.append(
                        f"t={tr.t:7.1f}  {p.ident} died; respawn in {spec.respawn_delay:g}s"
                    )
            died = [p for p in procs if not p.alive() and not p.expected_exit]
            if died and died[0].kind == "noise":
                died[0].expected_exit = True
                code = 1
                reason_line = f"the noise agent died (see {died[0].log_path})"
            elif died and died[0].kind == "recorder":
                # The swarm does not need the recorder: go on, and say so at the end.
                died[0].expected_exit = True
                code = 1
                reason_line = f"the recorder died unexpectedly (see {died[0].log_path})"
                print(f"recorder died: {recording} ends at its last flush", file=out)
            elif died:
                end_reason = "agent_died"
                code = 1
                reason_line = f"agent {died[0].ident} died unexpectedly (see {died[0].log_path})"
                break
            if tty:
                alive_uavs = sum(1 for u in scenario.uavs if u.id in tr.alive)
                out.write("\r\x1b[K" + _status(tr, n_surv, alive_uavs, n_uav))
                out.flush()
            if n_surv and len(tr.found) == n_surv:
                end_reason = "all_found"
                break
            if tr.all_done(_up(scenario, by_id, frozen, respawn_at)):
                end_reason = "coverage_complete"
                break
            if tr.t >= t_max:
                end_reason = "timeout"
                tr.t = t_max
                break
            time.sleep(0.1)
        else:
            end_reason = "interrupted"
        for key, msg in inbox.drain():
            tr.take(key, msg)
        alive_at_end = {p.ident for p in procs if p.alive()} & {u.id for u in scenario.uavs}
    except LaunchError as exc:
        code = 1
        end_reason = "setup_failed"
        reason_line = str(exc)
    finally:
        for ident in frozen:
            proc = by_id[ident].proc
            if proc is not None and proc.poll() is None:
                os.kill(proc.pid, signal.SIGCONT)
        _stop_all([p for p in procs if p.kind == "noise"])
        # The recorder goes last, so that it keeps what the others said on their way out.
        _stop_all([p for p in procs if p.kind != "recorder"])
        for net in nets:
            net.delete()
        time.sleep(0.2)  # what the agents flushed on their way out (their last coverage)
        for key, msg in inbox.drain():
            tr.take(key, msg)
        _stop_all([p for p in procs if p.kind == "recorder"])
        node.close(timeout_s=2.0)
    if tty:
        out.write("\r\x1b[K")
    if code == 1 and end_reason == "setup_failed":
        print(f"swarm launch: error: {reason_line}", file=sys.stderr)
        return 1
    rec_path = str(recording) if recording is not None and recording.exists() else None
    doc = summary(
        tr,
        scenario_path,
        mission,
        ts,
        time.monotonic() - wall0,
        end_reason,
        alive_at_end,
        rec_path,
    )
    doc["faults"] = fault_log
    doc["secure"] = {"pki": str(tls_dir)} if tls_dir is not None else None
    doc["noise"] = _noise_report(noise.log_path) if noise is not None else None
    doc["convergence"] = conv.summary()
    print_summary(doc, out)
    if rec_path is not None:
        print(f"recording: {rec_path}", file=out)
        if report:
            for fig in _report(Path(rec_path), out_dir):
                print(f"figure: {fig}", file=out)
    if summary_path is not None:
        summary_path.parent.mkdir(parents=True, exist_ok=True)
        summary_path.write_text(json.dumps(doc, indent=2) + "\n")
    if reason_line:
        print(f"swarm launch: error: {reason_line}", file=sys.stderr)
    if end_reason == "interrupted":
        return 130
    return code


def _noise_report(log_path: Path) -> dict[str, Any] | None:
    """The JSON line the noise agent prints when it stops."""
    if not log_path.exists():
        return None
    for line in reversed(log_path.read_text(errors="replace").splitlines()):
        if line.startswith("{"):
            try:
                doc: dict[str, Any] = json.loads(line)
            except ValueError:
                continue
            return doc
    return None


def _isolate(
    agents: set[str],
    procs: list[AgentProc],
    configure: Callable[[AgentProc], None],
    proto: str = "tcp",
) -> list[CutNet]:
    """Move each agent to be cut into its own namespace before anything starts.

    It listens on its namespace address and dials a few root agents on an extra
    listener on the veth's root side; the rest find it by gossip.
    """
    nets: list[CutNet] = []
    hosts = [q for q in procs if q.ident not in agents]
    for k, p in enumerate(q for q in procs if q.ident in agents):
        net = CutNet.create(k)
        nets.append(net)
        p.net = net
        for q in hosts[:DIAL_FANOUT]:
            ep = f"{proto}/{net.root_ip}:{free_port()}"
            q.cmd += ["--listen", ep]
            p.net_dial.append(ep)
        configure(p)
    return nets


def _up(
    scenario: Scenario, procs: dict[str, AgentProc], frozen: set[str], respawning: dict[str, float]
) -> set[str]:
    """UAVs that are running and not frozen, killed or waiting to respawn."""
    return {
        u.id
        for u in scenario.uavs
        if u.id in procs
        and procs[u.id].alive()
        and not procs[u.id].expected_exit
        and u.id not in frozen
        and u.id not in respawning
    }


def _event(node: Node, keys: Keys, t: float, kind: EventKind, detail: str) -> None:
    ev = Event(agent="launcher", t=max(t, 0.0), kind=kind, detail=detail)
    node.publish(keys.event("launcher"), codec.encode(ev))


def _inject(
    pending: list[Pending],
    procs: dict[str, AgentProc],
    t: float,
    frozen: set[str],
    log: list[dict[str, Any]],
    respawn_at: dict[str, float],
    specs: dict[str, UavSpec],
    node: Node,
    keys: Keys,
    lines: list[str],
) -> list[str]:
    """Fire the faults due at sim time t and end the freezes that are over; say what changed."""
    changed: list[str] = []
    now = time.time()
    for pf in pending:
        f = pf.fault
        p = procs.get(f.agent)
        if p is None or p.proc is None:
            continue
        if pf.fired_wall is None and t >= f.t:
            pf.fired_wall = now
            # Say it first: peers now react within milliseconds, and their events must not
            # reach the recording before the fault that caused them.
            _event(node, keys, t, "fault", f"{f.kind} {f.agent} {f.duration:g}")
            if f.kind == "kill":
                p.expected_exit = True
                if p.alive():
                    p.proc.kill()
                spec = specs.get(f.agent)
                if spec is not None and spec.respawn:
                    respawn_at[f.agent] = now + spec.respawn_delay
            elif f.kind == "freeze":
                os.kill(p.proc.pid, signal.SIGSTOP)
                frozen.add(f.agent)
            elif f.kind == "cut" and p.net is not None:
                p.net.plug(False)
                frozen.add(f.agent)
            log.append({"kind": f.kind, "agent": f.agent, "t": round(t, 3), "duration": f.duration})
            lines.append(
                f"t={t:7.1f}  launcher injects {f.kind} {f.agent}"
                + (f" for {f.duration:g}s" if f.duration else "")
            )
            changed.append(f"{f.kind} {f.agent}")
        elif (
            pf.fired_wall is not None
            and pf.healed_wall is None
            and f.kind in ("freeze", "cut")
            and now >= pf.fired_wall + f.duration
        ):
            pf.healed_wall = now
            _event(node, keys, t, "fault", f"resume {f.agent}")
            if f.kind == "freeze":
                os.kill(p.proc.pid, signal.SIGCONT)
            elif p.net is not None:
                p.net.plug(True)
            frozen.discard(f.agent)
            lines.append(f"t={t:7.1f}  launcher resumes {f.agent}")
            changed.append(f"resume {f.agent}")
    return changed


def _report(recording: Path, out_dir: Path) -> list[Path]:
    from swarm.tools import recording as fmt
    from swarm.tools.report import write_report

    with recording.open("rb") as f:
        rec = fmt.read(f)
    return write_report(rec, out_dir, recording.stem)


def _stop_all(procs: list[AgentProc]) -> None:
    """SIGTERM everyone, then SIGKILL whoever is still there after the grace period."""
    for p in procs:
        p.expected_exit = True
        if p.alive() and p.proc is not None:
            p.proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + STOP_GRACE_S
    for p in procs:
        if p.proc is None:
            continue
        try:
            p.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.proc.kill()
            p.proc.wait(timeout=5.0)
    for p in procs:
        if p.log is not None:
            p.log.close()


def with_overrides(scenario: Scenario, mission: str | None) -> Scenario:
    return msgspec.structs.replace(scenario, mission=mission) if mission else scenario


__all__ = ["main", "with_overrides", "LaunchError"]
