"""`swarm`: the one front door. Parses arguments, dispatches, and maps failures to exit codes.

Exit codes: 0 success, 1 runtime failure, 2 bad input (a bad scenario names its field).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

from schemas.scenario import Fault, Scenario
from swarm.mission.scenario import ScenarioError, fault_overlap, from_json

if TYPE_CHECKING:
    import threading

    from matplotlib.figure import Figure

    from agents.launch.launcher import LaunchOptions
    from agents.process.viewer import Address
    from agents.runtime.common import AgentContext
    from mcapio.recording import Recording
    from swarm.space.grid import Cell, Grid

    Subparsers: TypeAlias = argparse._SubParsersAction[argparse.ArgumentParser]


class UsageError(Exception):
    """Bad command-line input; printed as one line, exit 2."""


def load_scenario(path: str | Path) -> Scenario:
    from agents.runtime.scenario_file import read_scenario

    return read_scenario(Path(path))


def _pair(text: str, sep: str, what: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.lower().split(sep))
    except ValueError:
        raise UsageError(
            f"{what}: expected two numbers separated by {sep!r}, got {text!r}"
        ) from None
    return a, b


def _plan_partition(args: argparse.Namespace) -> int:
    """`swarm plan partition`: each UAV's cells and sweep time, as used and as plain Voronoi."""
    from swarm.planners.partition import capability_of, compute
    from swarm.space.grid import grid_of
    from swarm.tools import plan as tool

    if not args.scenario:
        raise UsageError("partition needs --scenario F")
    sc = load_scenario(args.scenario)
    grid = grid_of(sc)
    if args.cell:
        grid = dataclasses.replace(grid, cell=args.cell)
    roster = {u.id: u.home for u in sc.uavs}
    alive = [a for a in args.alive.split(",") if a] if args.alive else list(roster)
    unknown = [a for a in alive if a not in roster]
    if unknown or not alive:
        raise UsageError(f"--alive: {', '.join(unknown) or '(none)'} not UAVs of {args.scenario}")
    homes = {a: roster[a] for a in alive}
    caps = {u.id: capability_of(u) for u in sc.uavs}
    part, voronoi = compute(grid, homes, caps), compute(grid, homes)
    if args.export:
        _plan_export(args, sc)
    doc = tool.partition_json(part, voronoi, caps)
    if args.png:
        tool.save(tool.draw_partition(part, voronoi, caps), Path(args.png))
        print(f"wrote {args.png}", file=sys.stderr)
    if args.json:
        print(json.dumps(doc))
        return 0
    print(f"partition: {doc['method']} of {len(part.members)} UAVs, version {doc['version']}")
    head = ("uav", "m/s", "cells", "sweep s", "voronoi cells", "sweep s")
    print("{:<8} {:>5} {:>6} {:>8}   {:>13} {:>8}".format(*head))
    for u in doc["uavs"]:
        print(
            f"{u['id']:<8} {u['speed']:>5g} {u['cells']:>6} {u['sweep_s']:>8.1f}   "
            f"{u['voronoi_cells']:>13} {u['voronoi_sweep_s']:>8.1f}"
        )
    print(f"slowest/fastest sweep: {doc['ratio']} (plain Voronoi {doc['voronoi_ratio']})")
    return 0


def _plan_export(args: argparse.Namespace, sc: Scenario) -> None:
    """`swarm plan partition --export DIR`: the partition and each UAV's first plan (as the
    UAVs make them at t = 0) in `swarm export`'s files, before any flight."""
    from swarm.tools import export

    stem = f"{sc.mission}-plan"
    _write_exports(export.planned(sc), sc, _frame(args, sc), Path(args.export), stem, None)


def _frame(args: argparse.Namespace, sc: Scenario) -> Any:
    """The way back to WGS84 of `sc`, or of `--origin LAT,LON` for a metric one."""
    from swarm.mission.geo import check_latlon
    from swarm.tools import export

    origin = _pair(args.origin, ",", "--origin") if args.origin else None
    try:
        if origin is not None:
            check_latlon(origin)
        return export.frame_of(sc, origin)
    except export.ExportError as exc:
        raise UsageError(str(exc)) from None
    except ValueError as exc:
        raise UsageError(f"--origin: {exc}") from None


def _plan_pmap(
    args: argparse.Namespace,
    grid: Grid,
    cells: frozenset[Cell] | None,
    start: tuple[float, float],
    sc: Scenario | None,
) -> tuple[dict[str, Any], Figure | None]:
    """`swarm plan pmap`: the cloud of a survivor reported at --lkp, --since seconds ago,
    and the path the UAV plans over it."""
    import numpy as np

    from schemas.messages import Alert
    from swarm.planners import pmap
    from swarm.space.compass import heading_from_bearing
    from swarm.tools import plan as tool
    from swarm.uav import survivor_model

    if not args.lkp:
        raise UsageError("pmap needs --lkp X,Y")
    lkp = _pair(args.lkp, ",", "--lkp")
    if not (0 <= lkp[0] <= grid.width and 0 <= lkp[1] <= grid.height):
        raise UsageError(f"--lkp: {lkp} is outside the {grid.width:g} x {grid.height:g} m area")
    if args.since < 0 or args.noise_m < 0 or not 0 <= args.noise_deg <= 180:
        raise UsageError("--since and --noise-m must be >= 0, --noise-deg in [0, 180]")
    if sc is not None:
        model = survivor_model(sc)
        speed = next(u.speed for u in sc.uavs if u.id == (args.uav or sc.uavs[0].id))
    else:
        model = pmap.Model(grid.width, grid.height, args.speed_max or 2.0)
        speed = args.uav_speed
    if args.speed_max is not None and sc is not None:  # the flag wins over the scenario
        model = pmap.Model(
            grid.width, grid.height, args.speed_max, model.turn_deg, model.turn_every
        )
    alert = Alert(
        observer="cli",
        t=0.0,
        survivor="s",
        lkp=lkp,
        heading=heading_from_bearing(args.bearing % 360.0),
        speed=0.0,
        t_seen=0.0,
    )
    cloud = pmap.seed(alert, model, args.noise_m, args.noise_deg)
    pmap.propagate(cloud, args.since, model)
    own = np.ones(grid.shape, dtype=bool)
    if cells is not None:
        own[:] = False
        for c in cells:
            own[c] = True
    path = pmap.plan([cloud], grid, own, start, args.since, speed, model)
    mass = pmap.mass_map([cloud], grid, args.since)
    doc = tool.pmap_json(grid, mass, path, start, args.since)
    return doc, (tool.draw_pmap(grid, mass, path, start, args.since) if args.png else None)


def _plan(args: argparse.Namespace) -> int:
    from swarm.planners import lawnmower, wbe
    from swarm.planners.partition import capability_of, compute
    from swarm.space.compass import heading_from_bearing
    from swarm.space.grid import Grid, grid_of
    from swarm.tools import plan as tool

    if args.planner == "partition":
        return _plan_partition(args)
    cells = None
    start = (0.0, 0.0)
    sc: Scenario | None = None
    if args.scenario:
        sc = load_scenario(args.scenario)
        grid = grid_of(sc)
        if args.cell:
            grid = dataclasses.replace(grid, cell=args.cell)
        # the partition the UAVs fly: capability-weighted for a mixed team
        part = compute(
            grid, {u.id: u.home for u in sc.uavs}, {u.id: capability_of(u) for u in sc.uavs}
        )
        uav_id = args.uav or sc.uavs[0].id
        if uav_id not in part.members:
            raise UsageError(f"--uav: {uav_id!r} is not a UAV of {args.scenario}")
        cells = part.cells_of(uav_id)
        start = next(u.home for u in sc.uavs if u.id == uav_id)
    else:
        if args.uav:
            raise UsageError("--uav needs --scenario")
        w, h = _pair(args.size, "x", "--size")
        if w <= 0 or h <= 0 or (args.cell is not None and args.cell <= 0):
            raise UsageError("--size and --cell must be positive")
        grid = Grid(w, h, args.cell or 1.0)
    if args.start:
        start = _pair(args.start, ",", "--start")
    if args.planner == "wbe":
        if not args.lkp:
            raise UsageError("wbe needs --lkp X,Y")
        lkp = _pair(args.lkp, ",", "--lkp")
        if not (0 <= lkp[0] <= grid.width and 0 <= lkp[1] <= grid.height):
            raise UsageError(f"--lkp: {lkp} is outside the {grid.width:g} x {grid.height:g} m area")
        p = wbe.plan(grid, lkp, heading_from_bearing(args.bearing % 360.0), cells)
        doc = tool.wbe_json(p)
        fig = tool.draw_wbe(grid, p) if args.png else None
    elif args.planner == "pmap":
        doc, fig = _plan_pmap(args, grid, cells, start, sc)
    else:
        order = lawnmower.plan(grid, cells if cells is not None else grid.cells(), start)
        doc = tool.lawnmower_json(grid, order, start)
        fig = tool.draw_lawnmower(grid, order, start) if args.png else None
    if fig is not None:
        tool.save(fig, Path(args.png))
        print(f"wrote {args.png}", file=sys.stderr)
    if args.json:
        print(json.dumps(doc))
    else:
        print(f"{args.planner}: {len(doc['order'])} cells, first {doc['order'][:5]}")
        if args.planner == "wbe":
            print(f"N = {doc['N']}, weights {doc['weights']}")
    return 0


def _schemas(args: argparse.Namespace) -> int:
    from schemas.messages import MESSAGE_TYPES
    from swarm.wire import codec

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for kind in MESSAGE_TYPES:
        (out / f"{kind.__name__}.json").write_text(codec.schema_json(kind))
    print(f"wrote {len(MESSAGE_TYPES)} schemas to {out}")
    return 0


def _check(args: argparse.Namespace) -> int:
    sc = load_scenario(args.scenario)
    print(
        f"{args.scenario}: ok (mission {sc.mission}, {len(sc.uavs)} UAVs, "
        f"{len(sc.survivors)} survivors, {len(sc.observers)} observers)"
    )
    env = sc.environment
    if env.frame is not None:
        lat, lon = env.frame.origin
        print(f"  geographic: origin [{lat:g}, {lon:g}], {env.width:.0f} x {env.height:.0f} m")
    if env.area or env.no_fly:
        print(
            f"  {len(env.area)} area polygon(s), {len(env.no_fly)} no-fly zone(s): only "
            "searchable cells are planned, and every leg goes around the no-fly zones"
        )
    return 0


def _pki(args: argparse.Namespace) -> int:
    """`swarm pki`: a CA and one certificate per id of a mission, naming the given hosts."""
    import ipaddress

    from agents.network import secure

    sc = load_scenario(args.scenario)
    hosts = ["127.0.0.1"]
    for h in args.host:
        try:
            ip = str(ipaddress.ip_address(h))
        except ValueError:
            raise UsageError(f"--host: {h!r} is not an IP address") from None
        if ip not in hosts:
            hosts.append(ip)
    out = Path(args.out)
    if (out / "ca.pem").exists():
        raise UsageError(f"--out: {out} holds a CA already (a new one would void what it signed)")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out: {out} is not a folder")
    ids = secure.mission_ids(sc)
    secure.make_pki(out, args.mission or sc.mission or out.name, ids, tuple(hosts))
    print(f"wrote a CA and {len(ids)} certificates ({', '.join(ids)}) to {out}")
    print(f"they name the hosts {', '.join(hosts)}; give each agent --tls {out}")
    return 0


def _agent(args: argparse.Namespace) -> int:
    from agents.runtime.common import AgentContext
    from agents.runtime.node import install_stop_handlers

    if args.id is None:
        if args.kind not in ("recorder", "noise", "router", "viewer"):
            raise UsageError(f"agent {args.kind} needs --id")
        args.id = args.kind
    if args.kind == "noise":
        return _noise(args)
    if args.listen and args.kind != "router":
        raise UsageError(f"--listen: agent {args.kind} is a Zenoh client; only a router listens")
    if args.kind == "router" and not (args.listen or args.connect):
        raise UsageError("agent router needs --listen or --connect")
    if args.tls is not None:
        _check_tls(args.tls, args.kind, args.id)
    stop = install_stop_handlers()
    ctx = AgentContext.from_args(args)
    if args.kind == "router":
        from agents.process import router

        return router.main(ctx, stop)
    if args.kind == "recorder":
        from datetime import UTC, datetime

        from agents.process import recorder

        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
        out = (
            Path(args.out) if args.out else Path("recordings") / f"{ctx.keys.mission}-{stamp}.mcap"
        )
        return recorder.main(ctx, stop, out, Path(args.scenario).read_text())
    if args.kind == "viewer":
        from agents.process import viewer

        return _serve(ctx, stop, _view_address(args.view or str(viewer.DEFAULT_PORT)))
    roster = {
        "uav": [u.id for u in ctx.scenario.uavs],
        "survivor": [v.id for v in ctx.scenario.survivors],
        "observer": [o.id for o in ctx.scenario.observers],
    }[args.kind]
    if ctx.ident not in roster:
        raise UsageError(f"--id: {ctx.ident!r} is not a {args.kind} of {args.scenario}")
    if args.kind == "uav":
        from agents.process import uav as agent
    elif args.kind == "survivor":
        from agents.process import survivor as agent  # type: ignore[no-redef]
    else:
        from agents.process import observer as agent  # type: ignore[no-redef]
    return agent.main(ctx, stop)


def _check_tls(folder: Path, kind: str, ident: str) -> None:
    """--tls DIR holds this agent's certificate; a router's CN is one the ACL lets route."""
    from agents.launch.topology import router_ids
    from agents.network import secure

    if kind == "router" and ident not in router_ids(secure.MAX_ROUTERS):
        raise UsageError(
            f"--id: with --tls a router is router1 to router{secure.MAX_ROUTERS} "
            f"(the names the routers' ACL lets forward), not {ident!r}"
        )
    try:
        secure.TlsFiles.in_dir(folder, ident)
    except FileNotFoundError as exc:
        raise UsageError(str(exc)) from None


def _noise(args: argparse.Namespace) -> int:
    from agents.process import noise
    from agents.runtime.common import AgentContext
    from agents.runtime.node import install_stop_handlers
    from swarm.wire.noise import KINDS

    if args.noise_rate <= 0:
        raise UsageError("--noise-rate must be positive")
    kinds = [k.strip() for k in args.kinds.split(",")] if args.kinds else list(KINDS)
    bad = [k for k in kinds if k not in KINDS]
    if bad:
        raise UsageError(f"--kinds: unknown {', '.join(bad)} (choose from {', '.join(KINDS)})")
    if not args.connect:
        raise UsageError("agent noise needs --connect (a mission router to flood)")
    stop = install_stop_handlers()
    ctx = AgentContext.from_args(args)
    return noise.main(ctx, stop, args.noise_rate, args.seed, kinds, args.duration)


def _bench_search(args: argparse.Namespace) -> int:
    import json
    import math

    from swarm.tools import search

    sc = load_scenario(args.scenario)
    mc = sc.montecarlo
    if mc is None:
        raise UsageError(f"{args.scenario}: no [montecarlo] table: nothing to randomise")
    strategies = [s.strip() for s in args.strategies.split(",") if s.strip()]
    bad = [s for s in strategies if s not in search.KNOWN]
    if bad or not strategies:
        known = ", ".join(search.KNOWN)
        raise UsageError(f"--strategies: unknown {', '.join(bad) or '(none)'} ({known})")
    if args.trials < 1:
        raise UsageError("--trials must be at least 1")
    jobs = args.jobs or search.default_jobs()
    if jobs < 1:
        raise UsageError("--jobs must be at least 1")
    if args.reserve is not None:
        if not 0.0 <= args.reserve < 1.0:
            raise UsageError("--reserve must be in [0, 1)")
        sc = search.with_reserve(sc, args.reserve)
    if args.pd is not None:
        if not 0.0 < args.pd <= 1.0:
            raise UsageError("--pd must be in (0, 1]")
        sc = search.with_pd(sc, args.pd)
    rows, team, results, wall = search.main(sc, args.trials, strategies, args.seed, jobs)
    rate = len(results) / wall if wall > 0 else math.inf
    reserve = ", ".join(f"{r:g}" for r in search.reserves(sc))
    if args.json:
        doc = {
            "scenario": args.scenario,
            "seed": args.seed,
            "trials": args.trials,
            "jobs": jobs,
            "reserve": search.reserves(sc),
            "pd": round(search.pass_pd(sc), 4),
            "uavs": len(sc.uavs),
            "homes": mc.homes,
            "wall_s": round(wall, 3),
            "trials_per_s": round(rate, 1),
            "results": rows,
            "team": team,
        }
        print(json.dumps(doc, indent=2))
    else:
        print(
            f"{args.scenario}: {args.trials} trials x {len(strategies)} strategies, seed "
            f"{args.seed}, {jobs} jobs: {wall:.1f} s ({rate:.0f} trials/s); "
            f"{len(sc.uavs)} UAVs (homes: {mc.homes}), "
            f"{len(sc.survivors) or 1} survivors, reserve {reserve}, "
            f"pd {search.pass_pd(sc):.3g} a pass"
        )
        if len(sc.survivors) <= 1:
            print(search.table(rows))
            print()
        print(search.team_table(team))
    if args.png:
        path = search.cdf_png(results, strategies, search.flight_time(sc), Path(args.png))
        print(f"figure: {path}", file=sys.stderr)
    return 0


def _view_address(text: str) -> Address:
    from agents.process.viewer import Address

    try:
        return Address.parse(text)
    except ValueError as exc:
        raise UsageError(f"--view: {exc}") from None


def _port_free(at: Address) -> None:
    """--view's address can be served on now (else a usage error before anything starts)."""
    import os
    import socket

    try:
        with socket.create_server((at.host, at.port)):
            pass
    except OSError as exc:
        why = os.strerror(exc.errno) if exc.errno else str(exc)
        raise UsageError(f"--view: cannot serve on {at.host}:{at.port}: {why}") from None


def _serve(ctx: AgentContext, stop: threading.Event, at: Address) -> int:
    from agents.process import viewer

    try:
        return viewer.main(ctx, stop, at)
    except viewer.ViewError as exc:
        print(f"swarm: error: {exc}", file=sys.stderr)
        return 1


def _view(args: argparse.Namespace) -> int:
    """`swarm view`: join a running mission as a client of its routers, and serve it live."""
    from agents.process import viewer
    from agents.runtime.common import AgentContext
    from agents.runtime.node import install_stop_handlers
    from swarm.mission.scenario import timing
    from swarm.wire.keys import Keys

    if not args.connect:
        raise UsageError("view needs --connect ENDPOINT (a router of the mission)")
    if args.scenario is None and args.mission is None:
        raise UsageError("view needs --mission NAME (or --scenario F)")
    at = _view_address(f"{args.host}:{args.port}")
    _port_free(at)
    if args.scenario is not None:
        sc = load_scenario(args.scenario)
    else:
        try:
            text = viewer.fetch_scenario(args.connect, args.mission, 2.0, args.wait)
        except viewer.ViewError as exc:
            print(f"swarm: error: {exc}", file=sys.stderr)
            return 1
        sc = from_json(text)
    mission = args.mission or sc.mission or Path(args.scenario).stem
    ctx = AgentContext(
        scenario=sc,
        keys=Keys.for_area(mission, sc.environment.width, sc.environment.height),
        ident=args.id,
        kind="viewer",
        listen=[],
        connect=list(args.connect),
        lease=timing(sc).link_lease_s,
        parent=0,
        rate=None,
        epoch=None,
        time_scale=sc.time_scale,
    )
    return _serve(ctx, install_stop_handlers(), at)


def _launch(args: argparse.Namespace) -> int:
    import signal
    import threading

    from agents.launch import launcher
    from agents.network.netns import NetnsError

    path = Path(args.scenario)
    sc = launcher.with_overrides(load_scenario(path), args.mission)
    opts = _launch_options(args, sc, path)
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        result = launcher.run(sc, path, opts, stop=stop)
    except NetnsError as exc:
        print(
            f"swarm launch: error: cannot make the network namespaces (--cut, sites): {exc}",
            file=sys.stderr,
        )
        return 1
    if result.recording is not None and not args.no_report:
        for fig in _figures(result.recording, opts.out_dir):
            print(f"figure: {fig}")
    if args.verify:
        if result.recording is None:
            print("verify: no recording to check (--no-record)")
            return result.code or 1
        held = _verify_run(result.recording, opts.summary_path)
        return result.code or (0 if held else 1)
    return result.code


def _verify_run(recording: Path, summary: Path | None) -> bool:
    """`swarm verify` on a launch's recording: the verdict under the summary, and in its JSON."""
    from swarm.evidence.verify import report_lines
    from swarm.tools.verify import VerifyError, verify

    try:
        verdict = verify(_read_recording(str(recording)))
    except (UsageError, VerifyError) as exc:
        print(f"verify: {recording}: {exc}")
        return False
    for line in report_lines(verdict):
        print(f"verify: {line}")
    if summary is not None and summary.exists():
        doc = json.loads(summary.read_text())
        full = verdict.doc()
        doc["verify"] = {
            "ok": verdict.ok,
            "checked": full["checked"],
            "violations": [v.line() for v in verdict.violations],
            "camera_misses": full["camera_misses"],
        }
        summary.write_text(json.dumps(doc, indent=2) + "\n")
    return verdict.ok


def _launch_options(args: argparse.Namespace, sc: Scenario, path: Path) -> LaunchOptions:
    """Check `swarm launch`'s flags against the scenario; the launcher's options."""
    from agents.launch.launcher import LaunchOptions

    if args.verify and args.no_record:
        raise UsageError("--verify checks the recording: not with --no-record")
    if args.time_scale is not None and args.time_scale <= 0:
        raise UsageError("--time-scale must be positive")
    if args.noise is not None and args.noise <= 0:
        raise UsageError("--noise must be positive")
    ids = {u.id for u in sc.uavs} | {v.id for v in sc.survivors} | {o.id for o in sc.observers}
    for ident in args.external:
        if ident not in ids:
            raise UsageError(f"--external: {ident!r} is not an agent of {path}")
    sites = args.sites if args.sites is not None else len(sc.sites)
    injected = _launch_faults(args, ids | {"recorder", *_routers(sites)}, path)
    faults = [*injected, *sc.faults]
    overlap = fault_overlap(faults, args.time_scale or sc.time_scale)
    if overlap is not None:
        raise UsageError(overlap)
    _check_sites(args, sc, faults)
    if any(f.kind == "cut" for f in faults):
        from agents.network import netns

        why = netns.available()
        if why is not None:
            raise UsageError(why)
    if args.pki is not None:
        _check_pki(args, sc, faults)
    if args.view is not None:
        _port_free(_view_address(args.view))
        if args.secure or args.pki is not None:
            raise UsageError("--view: the live view has no certificate; not with --secure")
    return LaunchOptions(
        time_scale=args.time_scale,
        out_dir=Path(args.out),
        timeout=args.timeout,
        summary_path=Path(args.summary) if args.summary else None,
        listen=tuple(args.listen),
        connect=tuple(args.connect),
        external=tuple(args.external),
        faults=tuple(injected),
        record=not args.no_record,
        view=args.view,
        secure=args.secure or args.pki is not None,
        pki=Path(args.pki) if args.pki is not None else None,
        noise_rate=args.noise,
        noise_seed=args.noise_seed,
        sites=args.sites,
        link=args.link,
    )


def _check_pki(args: argparse.Namespace, sc: Scenario, faults: list[Fault]) -> None:
    """--pki DIR holds a certificate for everyone the launcher starts, and nothing needs
    an address `swarm pki` could not have named."""
    from agents.launch.topology import ROUTERS, roster, router_ids
    from agents.network import secure

    if any(f.kind == "cut" for f in faults) or args.sites is not None or sc.sites:
        raise UsageError("--pki: its certificates name only its hosts; --cut and sites: --secure")
    ids = [ident for _, ident in roster(sc) if ident not in set(args.external)]
    ids = [*router_ids(ROUTERS), *ids, *([] if args.no_record else ["recorder"])]
    try:
        secure.load_pki(Path(args.pki), [*ids, secure.LAUNCHER])
    except FileNotFoundError as exc:
        raise UsageError(f"--pki: {exc} (make it with swarm pki)") from None


def _check_sites(args: argparse.Namespace, sc: Scenario, faults: list[Fault]) -> None:
    """--sites, --split and --link against each other and the scenario."""
    from agents.network import radio
    from swarm.mission.scenario import netem_args

    if args.sites is not None:
        if sc.sites:
            raise UsageError(f"--sites: the scenario has its own {len(sc.sites)} [[sites]]")
        if not 1 <= args.sites <= radio.MAX_SITES:
            raise UsageError(f"--sites: 1 to {radio.MAX_SITES} sites, not {args.sites}")
    over_sites = args.sites is not None or bool(sc.sites)
    if any(f.kind == "split" for f in faults) and not over_sites:
        raise UsageError("--split: a split cuts sites apart; give --sites K (or [[sites]])")
    if args.link is not None:
        if not over_sites:
            raise UsageError("--link: the links are between sites; give --sites K (or [[sites]])")
        try:
            netem_args(args.link)
        except ValueError as exc:
            raise UsageError(f"--link: {exc}") from None
    elif sc.link and not over_sites:
        raise UsageError("link: the scenario's links are between sites; give --sites K")
    if over_sites:
        if any(f.kind == "cut" for f in faults):
            raise UsageError("--cut: over sites, cut the links between them with --split")
        from agents.network import secure

        count = args.sites if args.sites is not None else len(sc.sites)
        if args.secure and count > secure.MAX_ROUTERS:
            raise UsageError(
                f"--secure: the access control knows {secure.MAX_ROUTERS} routers, one per "
                f"site; {count} sites are too many"
            )
        why = radio.available()
        if why is not None:
            raise UsageError(why)


def _routers(sites: int) -> list[str]:
    """The ids of the routers `swarm launch` starts: one per site, else two."""
    from agents.launch.topology import ROUTERS, router_ids

    return router_ids(sites or ROUTERS)


def _launch_faults(args: argparse.Namespace, ids: set[str], path: Path) -> list[Fault]:
    """The --split, --kill, --freeze and --cut flags as Faults on `ids` (the scenario's
    agents, the recorder and the routers)."""
    from agents.launch import faults as fault_args

    injected = []
    for text in args.split:
        try:
            injected.append(fault_args.parse("split", text))
        except fault_args.FaultSyntaxError as exc:
            raise UsageError(str(exc)) from None
    for kind in ("kill", "freeze", "cut"):
        for text in getattr(args, kind):
            try:
                f = fault_args.parse(kind, text)
            except fault_args.FaultSyntaxError as exc:
                raise UsageError(str(exc)) from None
            if f.agent not in ids:
                raise UsageError(f"--{kind}: {f.agent!r} is not an agent of {path}")
            injected.append(f)
    return injected


def _figures(recording: Path, out_dir: Path) -> list[Path]:
    """Draw the end-of-run figures of a launch (in the CLI: agents do not import swarm.tools)."""
    from mcapio import recording as fmt
    from swarm.tools.report import write_report

    with recording.open("rb") as f:
        rec = fmt.read(f)
    return write_report(rec, out_dir, recording.stem)


def _read_recording(path: str) -> Recording:
    from mcapio import recording

    try:
        with open(path, "rb") as f:
            return recording.read(f)
    except OSError as exc:
        raise UsageError(f"cannot read {path}: {exc.strerror}") from None


def _export(args: argparse.Namespace) -> int:

    rec = _read_recording(args.recording)
    if not rec.records and rec.error and not rec.channels:
        raise UsageError(f"{args.recording} is not a readable MCAP recording ({rec.error})")
    sc = rec.scenario()
    if sc is None:
        raise UsageError(f"{args.recording} holds no scenario to place on the map")
    frame = _frame(args, sc)
    src = Path(args.recording)
    _write_exports(rec, sc, frame, Path(args.out) if args.out else src.parent, src.stem, args.png)
    return 0


def _write_exports(
    rec: Recording, sc: Scenario, frame: Any, out: Path, stem: str, png: str | None
) -> None:
    """`swarm export`'s files of `rec` in `out`, named after `stem` (and the map, to `png`)."""
    from swarm.tools import export

    out.mkdir(parents=True, exist_ok=True)
    doc = export.geojson(rec, frame)
    written = [out / f"{stem}.geojson", out / f"{stem}.kml"]
    written[0].write_text(json.dumps(doc))
    written[1].write_text(export.kml(doc, stem))
    homes = {u.id: u.home for u in sc.uavs}
    for uav, plan in sorted(export.last_plans(rec).items()):
        home, alt = homes.get(uav, plan.start), export.altitude_of(sc, uav)
        qgc = out / f"{stem}-{uav}.plan"
        qgc.write_text(json.dumps(export.qgc_plan(frame, plan, alt, home, sc), indent=2))
        wpl = out / f"{stem}-{uav}.waypoints"
        wpl.write_text(export.wpl(frame, plan, alt, home))
        written += [qgc, wpl]
    if png:
        from swarm.tools.plan import save

        # Drawn from the file as written, as any reader of it would see it.
        save(export.draw(json.loads(written[0].read_text())), Path(png))
        written.append(Path(png))
    for f in written:
        print(f"wrote {f}")


def _inspect(args: argparse.Namespace) -> int:
    from swarm.tools import inspect

    rec = _read_recording(args.recording)
    if not rec.records and rec.error and not rec.channels:
        raise UsageError(f"{args.recording} is not a readable MCAP recording ({rec.error})")
    if args.echo:
        for line in inspect.echo(rec, args.echo):
            print(line)
        return 0
    doc = inspect.report(rec)
    print(json.dumps(doc) if args.json else inspect.text(doc))
    return 0


def _report(args: argparse.Namespace) -> int:
    from swarm.mission.search_theory import table
    from swarm.tools.report import search_theory, write_report

    rec = _read_recording(args.recording)
    if rec.scenario() is None:
        raise UsageError(f"{args.recording} holds no scenario metadata (not a swarm recording?)")
    for path in write_report(rec, Path(args.out), Path(args.recording).stem):
        print(path)
    acc = search_theory(rec)
    if acc is not None:
        print("\n".join(table(acc)))
    return 0


def _verify(args: argparse.Namespace) -> int:
    from swarm.evidence.verify import BoundsError, report_lines
    from swarm.tools.verify import VerifyError, verify

    rec = _read_recording(args.recording)
    if not rec.records and rec.error:
        raise UsageError(f"{args.recording} is not a readable MCAP recording ({rec.error})")
    overrides: dict[str, str] = {}
    for item in args.bounds:
        name, eq, value = item.partition("=")
        if not eq:
            raise UsageError(f"--bounds: expected NAME=VALUE, got {item!r}")
        overrides[name.strip()] = value.strip()
    scenario = load_scenario(args.scenario) if args.scenario else None
    try:
        verdict = verify(rec, scenario, overrides)
    except (VerifyError, BoundsError) as exc:
        raise UsageError(f"{args.recording}: {exc}") from None
    if args.json:
        doc = verdict.doc()
        doc["recording"] = args.recording
        doc["complete"] = rec.complete
        print(json.dumps(doc))
    else:
        if not rec.complete:
            print(f"note: {args.recording} has no summary section ({rec.error or 'cut short'})")
        for line in report_lines(verdict):
            print(line)
    return 0 if verdict.ok else 1


def build_parser() -> argparse.ArgumentParser:
    """The `swarm` parser: one sub-parser per command."""
    ap = argparse.ArgumentParser(prog="swarm", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)
    _add_plan(sub)
    _add_schemas(sub)
    _add_launch(sub)
    _add_agent(sub)
    _add_view(sub)
    _add_bench(sub)
    _add_inspect(sub)
    _add_export(sub)
    _add_report(sub)
    _add_verify(sub)
    _add_check(sub)
    _add_pki(sub)
    return ap


def _add_plan(sub: Subparsers) -> None:
    """The parser of `swarm plan`."""
    p = sub.add_parser("plan", help="one planner's order and weight maps, or the partition")
    p.add_argument("planner", choices=["wbe", "lawnmower", "pmap", "partition"])
    p.add_argument("--size", default="18x18", help="area W x H in metres (default 18x18)")
    p.add_argument("--cell", type=float, default=None, help="grid cell side, m (default 1)")
    p.add_argument("--lkp", help="survivor's last known position X,Y (wbe)")
    p.add_argument("--bearing", type=float, default=0.0, help="survivor's compass bearing, deg")
    p.add_argument("--start", help="UAV start X,Y (lawnmower; default the UAV's home or 0,0)")
    p.add_argument(
        "--since", type=float, default=30.0, help="pmap: seconds since the report (default 30)"
    )
    p.add_argument(
        "--speed-max",
        type=float,
        default=None,
        help="pmap: the fastest the survivor may walk, m/s (default the scenario's, else 2)",
    )
    p.add_argument("--uav-speed", type=float, default=12.0, help="pmap without --scenario: UAV m/s")
    p.add_argument("--noise-m", type=float, default=0.0, help="pmap: observer position noise")
    p.add_argument("--noise-deg", type=float, default=0.0, help="pmap: observer heading noise")
    p.add_argument("--scenario", help="restrict to one UAV's partition of this scenario")
    p.add_argument("--uav", help="the UAV whose partition to plan (with --scenario)")
    p.add_argument(
        "--alive", help="partition: the UAVs still up, ID,ID,... (default the whole roster)"
    )
    p.add_argument("--json", action="store_true", help="print the plan as JSON")
    p.add_argument("--png", help="draw the maps to this PNG file")
    p.add_argument(
        "--export", metavar="DIR", help="partition: write swarm export's files of t = 0 here"
    )
    p.add_argument("--origin", metavar="LAT,LON", help="with --export, for a metric scenario")
    p.set_defaults(func=_plan)


def _add_schemas(sub: Subparsers) -> None:
    """The parser of `swarm schemas`."""
    s = sub.add_parser("schemas", help="write the JSON Schema of every message")
    s.add_argument("--out", default="schemas/json")
    s.set_defaults(func=_schemas)


def _add_launch(sub: Subparsers) -> None:
    """The parser of `swarm launch`: its options group by group, in the order of its help."""
    la = sub.add_parser("launch", help="run a mission: every agent its own process")
    _add_launch_run(la)
    _add_launch_network(la)
    _add_launch_faults(la)
    _add_launch_sites(la)
    _add_launch_noise(la)
    _add_launch_security(la)
    _add_launch_end(la)
    la.set_defaults(func=_launch)


def _add_launch_run(la: argparse.ArgumentParser) -> None:
    """Options of `swarm launch`: what to run, for how long, where its results go."""
    la.add_argument("scenario")
    la.add_argument("--time-scale", type=float, default=None, help="sim s per wall s")
    la.add_argument("--out", default="recordings", help="run folder (default recordings/)")
    la.add_argument("--timeout", type=float, default=None, help="sim seconds (default: scenario)")
    la.add_argument("--summary", help="also write the summary as JSON here")
    la.add_argument("--mission", help="mission id (default: the scenario's)")


def _add_launch_network(la: argparse.ArgumentParser) -> None:
    """Options of `swarm launch`: links beyond its own routers, agents started elsewhere."""
    la.add_argument(
        "--listen", action="append", default=[], help="one more listener for the first router"
    )
    la.add_argument(
        "--connect",
        action="append",
        default=[],
        help="extra Zenoh locator every agent dials (a router or remote peer)",
    )
    la.add_argument(
        "--external",
        action="append",
        default=[],
        metavar="ID",
        help="an agent started elsewhere: wait for it instead of starting it",
    )


def _add_launch_faults(la: argparse.ArgumentParser) -> None:
    """Options of `swarm launch`: faults of single agents at given sim times."""
    la.add_argument(
        "--kill", action="append", default=[], metavar="ID@T", help="SIGKILL agent ID at sim time T"
    )
    la.add_argument(
        "--freeze",
        action="append",
        default=[],
        metavar="ID@T+D",
        help="SIGSTOP agent ID at sim time T, SIGCONT D wall seconds later",
    )
    la.add_argument(
        "--cut",
        action="append",
        default=[],
        metavar="ID@T+D",
        help="cut agent ID's network at sim time T for D wall seconds (root)",
    )


def _add_launch_sites(la: argparse.ArgumentParser) -> None:
    """Options of `swarm launch`: a mission over sites, the splits between them, their radio."""
    la.add_argument(
        "--sites",
        type=int,
        default=None,
        metavar="K",
        help="run over K sites: a network namespace and router each, joined by a radio (root)",
    )
    la.add_argument(
        "--split",
        action="append",
        default=[],
        metavar="T+D",
        help="cut the links between sites at sim time T for D wall seconds",
    )
    la.add_argument(
        "--link",
        default=None,
        metavar="NETEM",
        help='the links between sites, in netem\'s words: "delay 50ms 10ms loss 5%%"',
    )


def _add_launch_noise(la: argparse.ArgumentParser) -> None:
    """Options of `swarm launch`: junk traffic flooding the mission."""
    la.add_argument(
        "--noise",
        type=float,
        default=None,
        metavar="RATE",
        help="also flood the mission with RATE junk payloads per wall second (swarm agent noise)",
    )
    la.add_argument("--noise-seed", type=int, default=None, help="noise seed (default: scenario)")


def _add_launch_security(la: argparse.ArgumentParser) -> None:
    """Options of `swarm launch`: mutual TLS and per-agent ACLs."""
    la.add_argument(
        "--secure",
        action="store_true",
        help="mutual TLS on every link with a new per-mission CA, and a per-agent ACL",
    )
    la.add_argument(
        "--pki",
        default=None,
        metavar="DIR",
        help="--secure with the CA and certificates in DIR (from swarm pki), not a new set",
    )


def _add_launch_end(la: argparse.ArgumentParser) -> None:
    """Options of `swarm launch`: the live view, and what is done at the end."""
    la.add_argument(
        "--view",
        default=None,
        metavar="[HOST:]PORT",
        help="also serve the mission live over the Foxglove WebSocket (e.g. 8765)",
    )
    la.add_argument("--no-record", action="store_true", help="do not start the recorder")
    la.add_argument("--no-report", action="store_true", help="do not draw figures at the end")
    la.add_argument(
        "--verify",
        action="store_true",
        help="check the recording against the swarm's promises at the end (exit 1 if broken)",
    )


def _add_agent(sub: Subparsers) -> None:
    """The parser of `swarm agent`."""
    ag = sub.add_parser("agent", help="run one agent (what launch starts)")
    ag.add_argument(
        "kind", choices=["router", "uav", "survivor", "observer", "recorder", "noise", "viewer"]
    )
    ag.add_argument("--view", metavar="[HOST:]PORT", help="viewer: where to serve (default 8765)")
    ag.add_argument(
        "--out", help="recorder: the .mcap to write (default recordings/<mission>-<UTC>.mcap)"
    )
    ag.add_argument(
        "--noise-rate", type=float, default=1000.0, help="noise: payloads per wall second"
    )
    ag.add_argument("--seed", type=int, default=0, help="noise: random seed")
    ag.add_argument("--kinds", help="noise: comma-separated kinds (default: all)")
    ag.add_argument("--duration", type=float, help="noise: stop after this many wall seconds")
    from agents.runtime.common import add_common_args

    add_common_args(ag)
    ag.set_defaults(func=_agent)


def _add_view(sub: Subparsers) -> None:
    """The parser of `swarm view`."""
    v = sub.add_parser("view", help="live Foxglove WebSocket view of a running mission")
    v.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="a router of the mission, e.g. tcp/127.0.0.1:7447 (repeat for more)",
    )
    v.add_argument("--mission", help="the mission's id (its scenario is asked of the mission)")
    v.add_argument("--scenario", help="the mission's scenario file, instead of asking for it")
    v.add_argument("--port", type=int, default=8765, help="WebSocket port (default 8765; 0: any)")
    v.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    v.add_argument("--id", default="view", help="this viewer's id on the bus (default view)")
    v.add_argument(
        "--wait", type=float, default=10.0, help="seconds to wait for the mission to answer"
    )
    v.set_defaults(func=_view)


def _add_bench(sub: Subparsers) -> None:
    """The parser of `swarm bench`."""
    be = sub.add_parser("bench", help="benchmarks that run in this process")
    bsub = be.add_subparsers(dest="bench", required=True)
    bs = bsub.add_parser("search", help="Monte-Carlo time-to-find study: wbe, lawnmower, pmap")
    bs.add_argument("--scenario", required=True, help="scenario with a [montecarlo] table")
    bs.add_argument("--trials", type=int, default=1000)
    bs.add_argument(
        "--strategies",
        default="wbe,lawnmower,pmap,oracle",
        help="of wbe, lawnmower, pmap, oracle (the bound always runs)",
    )
    bs.add_argument(
        "--reserve", type=float, help="every UAV keeps back this fraction of its flight time"
    )
    bs.add_argument("--pd", type=float, help="the camera detects on a pass with this chance")
    bs.add_argument("--seed", type=int, default=0)
    bs.add_argument("--jobs", type=int, default=None, help="processes (default: one per core)")
    bs.add_argument("--json", action="store_true", help="print JSON instead of a table")
    bs.add_argument("--png", help="draw the CDF of time-to-find here")
    bs.set_defaults(func=_bench_search)


def _add_inspect(sub: Subparsers) -> None:
    """The parser of `swarm inspect`."""
    ins = sub.add_parser("inspect", help="channels, counts, event timeline and finds of a run")
    ins.add_argument("recording")
    ins.add_argument("--json", action="store_true")
    ins.add_argument("--echo", metavar="KEY_GLOB", help="print matching messages as NDJSON")
    ins.set_defaults(func=_inspect)


def _add_export(sub: Subparsers) -> None:
    """The parser of `swarm export`."""
    ex = sub.add_parser(
        "export", help="a run in WGS84: GeoJSON, KML, and each UAV's plan for QGroundControl"
    )
    ex.add_argument("recording")
    ex.add_argument("--out", help="folder to write to (default: the recording's)")
    ex.add_argument(
        "--origin", metavar="LAT,LON", help="where a metric scenario's (0, 0) lies on the earth"
    )
    ex.add_argument("--png", help="also draw the exported GeoJSON as a map here")
    ex.set_defaults(func=_export)


def _add_report(sub: Subparsers) -> None:
    """The parser of `swarm report`."""
    rep = sub.add_parser("report", help="PNG figures of a run (the paper's kinds)")
    rep.add_argument("recording")
    rep.add_argument("--out", default="recordings")
    rep.set_defaults(func=_report)


def _add_verify(sub: Subparsers) -> None:
    """The parser of `swarm verify`."""
    v = sub.add_parser(
        "verify", help="check a recording against the swarm's promises (exit 0 holds, 1 broken)"
    )
    v.add_argument("recording")
    v.add_argument("--json", action="store_true", help="the verdict as one JSON document")
    v.add_argument("--scenario", help="judge by this scenario, not the one stored in the file")
    v.add_argument(
        "--bounds",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override one bound (sim s, metres or a fraction), e.g. alert_s=5",
    )
    v.set_defaults(func=_verify)


def _add_check(sub: Subparsers) -> None:
    """The parser of `swarm check`."""
    c = sub.add_parser("check", help="validate a scenario file")
    c.add_argument("scenario")
    c.set_defaults(func=_check)


def _add_pki(sub: Subparsers) -> None:
    """The parser of `swarm pki`."""
    pk = sub.add_parser(
        "pki", help="a CA and every agent's certificate, for a --secure mission over hosts"
    )
    pk.add_argument("--scenario", required=True, help="the mission's scenario")
    pk.add_argument("--out", required=True, metavar="DIR", help="new folder to write to")
    pk.add_argument(
        "--host",
        action="append",
        default=[],
        metavar="IP",
        help="an address the agents will be dialled on (one per host; 127.0.0.1 always)",
    )
    pk.add_argument("--mission", help="mission id, for the CA's name (default: the scenario's)")
    pk.set_defaults(func=_pki)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except ScenarioError as exc:
        print(f"swarm: error: {exc}", file=sys.stderr)
        return 2
    except UsageError as exc:
        print(f"swarm: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
