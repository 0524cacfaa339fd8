"""Scale: 5, 10, 20, 50, 100 and 150 UAVs, as many survivors and 30 observers, at time scale 1.

Each size is one `swarm launch` (two routers, every agent a client, one process
each) of a generated 600 m x 600 m scenario. While it runs, /proc is sampled for
every agent process once a second: CPU and RSS per agent kind, the routers
included, split into idle (after the process is up, before the Start) and busy
(the BUSY_S seconds from 2 s after the Start: the same phase of the mission at every
size, while the UAVs still sweep; a 300-s run would otherwise average in UAVs done with
their cells). From the launch summary: how long until every router held
every token. From the recording: bus messages per second, heartbeats missed
against the 1 Hz schedule (a stalled UAV; heartbeats no longer tell deaths),
false losses (`bench/losses.py`: a UAV a peer's membership change lost while
the recording shows it alive, no fault aimed at it; "no data" if the
recording could not show one), alert-to-replan latency (an alert's arrival
at the recorder to the first plan for its LKP) and alert reaction (the alert's
sender-stamped sim time to its first WBE plan's, in wall ms, for alerts whose owner
was free; those it queued behind another search are counted apart), the slowest UAV's
pose rate at the recorder, how long each agent's main thread waited for a core each
time it ran (/proc/PID/schedstat: what a wake-up, such as an alert's, waits on a full
machine), and for the routers and the recorder, whose load grows
with the swarm by design, CPU per 1,000 messages a second. A run counts as not
saturated when every UAV's poses reach the recorder at 9.5 Hz or more and no
heartbeat is missed; the per-agent CPU ratio between the largest and the
smallest such run is the "flat in N" figure. A figure nothing measured is null
in the JSON and "no data" in the table.

    .venv/bin/python -m bench.scale [--sizes 5,10,20,50,100,150] [--seconds 60] [--big-seconds 300]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from bench import losses
from bench.procstat import agent_processes, cpu_seconds, rss_mb, run_queue
from bench.results_file import show, stamp, write
from mcapio import recording as fmt
from schemas.messages import Alert, Heartbeat, Plan, Pose

ROOT = Path(__file__).resolve().parents[1]

TIME_SCALE = 1.0
HEARTBEAT_HZ = 1.0
KINDS = ("router", "uav", "survivor", "observer", "recorder")
# Skip a process's first seconds when judging it idle: that is its interpreter starting.
WARM_S = 3.0
LINK_LEASE_S = 3.0
# Busy CPU is judged over this many wall seconds from 2 s after the Start, at every size.
BUSY_FROM_S = 2.0
BUSY_S = 50.0


def busy_window(start_wall: float) -> tuple[float, float]:
    """The wall-clock span busy CPU (and the message rate beside it) is judged over."""
    lo = start_wall + BUSY_FROM_S
    return lo, lo + BUSY_S


def scenario(n: int, seed: int, observers: int = 30, stop_early: bool = True) -> str:
    """A 600 m square with n UAVs on a grid, n walking survivors (one starting in each UAV's
    cell) and `observers` observers, the first n of which each report one survivor once
    (launch/scale_20uav.toml is n=20, scale_50uav.toml n=50). `stop_early=False` runs it
    to its timeout, every size for as long."""
    rng = np.random.default_rng([seed, n])
    side = int(np.ceil(np.sqrt(n)))
    lines = [
        f'description = "scale benchmark: {n} UAVs, {n} survivors, {observers} observers"',
        'strategy = "wbe"',
        f"time_scale = {TIME_SCALE}",
        "timeout = 100000.0",
        f"seed = {seed}",
        *([] if stop_early else ["stop_early = false"]),
        # 230 processes on 2 cores: a client can miss a 1 s lease for want of CPU alone.
        f"link_lease_s = {LINK_LEASE_S}",
        "",
        "[environment]",
        "width = 600.0",
        "height = 600.0",
        "cell = 18.0",
    ]
    for k in range(n):
        x = 600.0 * (k % side + 0.5) / side
        y = 600.0 * (k // side + 0.5) / side
        lines += [
            "",
            "[[uavs]]",
            f'id = "uav{k + 1}"',
            f"home = [{x:.1f}, {y:.1f}]",
            "speed = 2.0",
            "altitude = 9.0",
            "footprint_m = 18.0",
            'after_find = "resume"',
        ]
    half = 0.4 * 600.0 / side
    for k in range(n):
        # One survivor per UAV's cell, so that each UAV has about one alert to chase.
        sx = 600.0 * (k % side + 0.5) / side + rng.uniform(-half, half)
        sy = 600.0 * (k // side + 0.5) / side + rng.uniform(-half, half)
        lines += [
            "",
            "[[survivors]]",
            f'id = "s{k + 1}"',
            f"start = [{sx:.1f}, {sy:.1f}]",
            f"bearing_deg = {rng.uniform(0, 360):.1f}",
            "speed = 0.3",
        ]
    for k in range(observers):
        lines += [
            "",
            "[[observers]]",
            f'id = "obs{k + 1}"',
            f"position = [{rng.uniform(0, 600):.1f}, {rng.uniform(0, 600):.1f}]",
            "radius = 30.0",
        ]
        # Observer k reports survivor k once, early: alerts to replan, and finds to check.
        if k < n:
            lines.append(f'alerts = [{{ survivor = "s{k + 1}", t = {5.0 + 0.5 * k:.1f} }}]')
    return "\n".join(lines) + "\n"


Sample = tuple[float, float, float, float, int]


def _sample(pid: int) -> tuple[float, float, float, int] | None:
    """(cpu seconds, RSS MB, run-queue wait seconds, times run) of a process, or None if
    it is gone."""
    try:
        return (cpu_seconds(pid), rss_mb(pid), *run_queue(pid))
    except OSError:
        return None


class Sampler(threading.Thread):
    """Per agent process, (wall, cpu seconds, RSS MB, run-queue wait s, times run) once a
    second."""

    def __init__(self, mission: str, period: float = 1.0) -> None:
        super().__init__(daemon=True)
        self.mission, self.period = mission, period
        self.stop = threading.Event()
        self.kinds: dict[int, str] = {}
        self.samples: dict[int, list[Sample]] = defaultdict(list)

    def run(self) -> None:
        while not self.stop.wait(self.period):
            now = time.time()
            for pid, kind in ((a.pid, a.kind) for a in agent_processes(self.mission)):
                s = _sample(pid)
                if s is not None:
                    self.kinds[pid] = kind
                    self.samples[pid].append((now, *s))

    def summary(
        self, start_wall: float, kinds: tuple[str, ...] = KINDS
    ) -> dict[str, dict[str, float | None]]:
        """Per kind: idle CPU % (up, before `start_wall`), busy CPU % (the BUSY_S s from
        BUSY_FROM_S after it), RSS MB, and (busy) the main thread's mean wait for a core
        each time it ran; None where no window of samples was long enough to tell."""
        out: dict[str, dict[str, float | None]] = {}
        lo, hi = busy_window(start_wall)
        for kind in kinds:
            pids = [p for p, k in self.kinds.items() if k == kind]
            if not pids:
                continue
            idle, busy, rss, wait = [], [], [], []
            for p in pids:
                xs = self.samples[p]
                rss += [x[2] for x in xs]
                before = [x for x in xs if xs[0][0] + WARM_S <= x[0] <= start_wall]
                after = [x for x in xs if lo <= x[0] <= hi]
                for window, into in ((before, idle), (after, busy)):
                    if len(window) > 1 and window[-1][0] > window[0][0]:
                        cpu = window[-1][1] - window[0][1]
                        into.append(100 * cpu / (window[-1][0] - window[0][0]))
                if len(after) > 1 and after[-1][4] > after[0][4]:
                    wait.append(1000 * (after[-1][3] - after[0][3]) / (after[-1][4] - after[0][4]))
            out[kind] = {
                "processes": len(pids),
                "idle_cpu_pct_mean": round(float(np.mean(idle)), 2) if idle else None,
                "busy_cpu_pct_mean": round(float(np.mean(busy)), 2) if busy else None,
                "busy_cpu_pct_total": round(float(np.sum(busy)), 1) if busy else None,
                "rss_mb_mean": round(float(np.mean(rss)), 1) if rss else None,
                "rss_mb_max": round(float(np.max(rss)), 1) if rss else None,
                "run_queue_wait_ms_mean": round(float(np.mean(wait)), 2) if wait else None,
                "run_queue_wait_ms_max": round(float(np.max(wait)), 2) if wait else None,
            }
        return out


def replan_latency(records: list[fmt.Record]) -> list[float]:
    """Wall seconds from each alert's arrival at the recorder to the first plan for its LKP."""
    first_alert: dict[tuple[float, float], int] = {}
    for r in records:
        if isinstance(r.message, Alert):
            lkp = (round(r.message.lkp[0], 3), round(r.message.lkp[1], 3))
            first_alert.setdefault(lkp, r.log_ns)
    out: list[float] = []
    seen: set[tuple[float, float]] = set()
    for r in records:
        m = r.message
        if isinstance(m, Plan) and m.lkp is not None:
            lkp = (round(m.lkp[0], 3), round(m.lkp[1], 3))
            if lkp in first_alert and lkp not in seen:
                seen.add(lkp)
                out.append(max(0.0, (r.log_ns - first_alert[lkp]) / 1e9))
    return out


def reaction_ms(records: list[fmt.Record]) -> tuple[list[float], list[float]]:
    """Wall ms from each survivor's first alert (its sender's sim time) to the first WBE
    plan for its LKP (the owner's sim time): both stamped by their senders. Split in two:
    alerts whose owner was free to act (not in WBE for another survivor at the alert),
    and alerts it queued behind the target it was already searching for (WBE takes one
    alert at a time: their wait is the other search, not a reaction)."""
    first: dict[str, Alert] = {}
    for r in records:
        if isinstance(r.message, Alert) and r.message.survivor not in first:
            first[r.message.survivor] = r.message
    plans = [r.message for r in records if isinstance(r.message, Plan)]
    free: list[float] = []
    queued: list[float] = []
    for a in first.values():
        wbe = [p for p in plans if p.mode == "wbe" and p.lkp == a.lkp and p.t >= a.t - 1e-6]
        if not wbe:
            continue
        answer = min(wbe, key=lambda p: p.t)
        before = [p for p in plans if p.uav == answer.uav and p.t < a.t - 1e-6]
        busy = bool(before) and before[-1].mode == "wbe" and before[-1].lkp != a.lkp
        (queued if busy else free).append(1000.0 * (answer.t - a.t) / TIME_SCALE)
    return free, queued


def pose_hz(records: list[fmt.Record]) -> float | None:
    """The slowest UAV's pose rate at the recorder, Hz, over its whole flight."""
    ns: dict[str, list[int]] = defaultdict(list)
    for r in records:
        if isinstance(r.message, Pose):
            ns[r.message.uav].append(r.log_ns)
    rates = [(len(v) - 1) / ((v[-1] - v[0]) / 1e9) for v in ns.values() if len(v) > 2]
    return round(min(rates), 2) if rates else None


def repartition_ms(n: int, seed: int, losses_: int = 5) -> dict[str, float | int]:
    """In process, one UAV of the n-UAV scenario: the wall ms of the tick that takes in a
    peer's loss (the one re-partition it makes: new cells, new plan), `losses_` times."""
    from swarm.mission.scenario import parse
    from swarm.team.peer import PeerTiming, UavPeer

    sc = parse(scenario(n, seed).encode(), f"scale_{n}")
    peer = UavPeer.for_scenario(sc, "uav1", PeerTiming.for_scenario(sc), 0.0, -1.0)
    team = [u.id for u in sc.uavs]
    peer.join(0.0, 0.0, team, [])
    wall, out = 0.0, []
    for uid in team[1 : 1 + losses_]:
        wall += 1.0
        peer.tick(wall, wall)
        peer.token(uid, False, wall)
        wall += 0.5
        t0 = time.perf_counter()
        peer.tick(wall, wall)
        out.append(1000.0 * (time.perf_counter() - t0))
    return {
        "uavs": n,
        "losses": len(out),
        "median_ms": round(float(np.median(out)), 2),
        "max_ms": round(max(out), 2),
    }


def _pct(xs: list[float], q: float) -> float | None:
    return round(float(np.percentile(xs, q)), 1) if xs else None


def one(
    n: int,
    seconds: float,
    seed: int,
    tmp: Path,
    observers: int = 30,
    launch_args: tuple[str, ...] = (),
) -> dict[str, Any]:
    path = tmp / f"scale_{n}.toml"
    # Every size flies for as long: the finds do not end it.
    path.write_text(scenario(n, seed, observers, stop_early=False))
    mission = f"bench_scale_{n}_{os.getpid()}"
    summary = tmp / f"scale_{n}.json"
    agents = 2 * n + observers + 1 + 2  # the recorder and two routers too
    sampler = Sampler(mission)
    sampler.start()
    t0, wall0 = time.monotonic(), time.time()
    proc = subprocess.run(
        [sys.executable, "-m", "swarm_cli", "launch", str(path), "--mission", mission]
        + ["--time-scale", repr(TIME_SCALE), "--timeout", repr(seconds * TIME_SCALE)]
        + ["--out", str(tmp / "runs"), "--summary", str(summary), "--no-report"]
        + list(launch_args),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=seconds + 1800,
    )
    wall = time.monotonic() - t0
    sampler.stop.set()
    sampler.join(timeout=10)
    if not summary.exists():
        why = (proc.stderr.strip().splitlines() or ["launch failed"])[-1][:300]
        print(f"{n:>4} UAVs: FAILED: {why}", flush=True)
        return {"uavs": n, "agents": agents, "error": why, "per_kind": {}}
    doc = json.loads(summary.read_text())
    with Path(doc["recording"]).open("rb") as f:
        rec = fmt.read(f)
    data = [r for r in rec.records if not isinstance(r.message, dict)]
    beats: dict[str, list[int]] = defaultdict(list)
    for r in data:
        if isinstance(r.message, Heartbeat):
            beats[r.message.uav].append(r.log_ns)
    # A loss is noticed within the link lease (and the token grace): wall s = sim s here.
    judged = losses.judge(
        (r.message for r in data), grace_s=(LINK_LEASE_S + 2.0) * TIME_SCALE, t_end=doc["sim_time"]
    )
    span = (data[-1].log_ns - data[0].log_ns) / 1e9 if len(data) > 1 else 0.0
    missed: int | None = None
    worst_gap: float | None = None
    for ns in beats.values():
        if len(ns) > 1:
            gaps = np.diff(np.array(ns)) / 1e9
            worst_gap = max(worst_gap or 0.0, float(gaps.max()))
            missed = (missed or 0) + int(np.maximum(np.round(gaps * HEARTBEAT_HZ) - 1, 0).sum())
    expected = sum(len(v) for v in beats.values()) + (missed or 0)
    lat = replan_latency(data)
    react, queued = reaction_ms(data)
    alerted = [s for s in doc["survivors"] if s["alerted"]]
    setup = doc.get("setup_s")
    start_wall = wall0 + (setup or 0.0)
    per_kind = sampler.summary(start_wall)
    # Messages a second over the busy window, which the routers' and recorder's CPU is.
    lo, hi = busy_window(start_wall)
    hi = min(hi, data[-1].log_ns / 1e9) if data else lo
    inside = sum(1 for r in data if lo <= r.log_ns / 1e9 <= hi)
    rate = inside / (hi - lo) if hi > lo else None
    for kind in ("router", "recorder"):
        v = per_kind.get(kind)
        if v is not None and rate and v["busy_cpu_pct_total"] is not None:
            # % of a core per 1,000 bus messages a second (all routers together).
            v["cpu_pct_per_kmsg_s"] = round(1000.0 * v["busy_cpu_pct_total"] / rate, 2)
    row = {
        "uavs": n,
        "agents": agents,
        "exit_code": proc.returncode,
        "all_up_s": setup,
        "mission_wall_s": round(doc["wall_time"], 1),
        "launch_wall_s": round(wall, 1),
        "messages": len(data),
        "messages_per_s": round(len(data) / span, 1) if span else None,
        "heartbeats": sum(len(v) for v in beats.values()),
        "missed_heartbeats": missed,
        "missed_pct": round(100 * missed / expected, 2) if missed is not None else None,
        "worst_heartbeat_gap_s": round(worst_gap, 3) if worst_gap is not None else None,
        **judged.doc(),
        "replans": len(lat),
        "replan_p50_ms": round(1000 * float(np.percentile(lat, 50)), 1) if lat else None,
        "replan_p99_ms": round(1000 * float(np.percentile(lat, 99)), 1) if lat else None,
        "reaction_p50_ms": _pct(react, 50),
        "reaction_p99_ms": _pct(react, 99),
        "reaction_max_ms": round(max(react), 1) if react else None,
        "reactions": len(react),
        "queued_alerts": len(queued),
        "queued_p50_ms": _pct(queued, 50),
        "slowest_pose_hz": pose_hz(data),
        "alerted": len(alerted),
        "alerted_found": sum(1 for s in alerted if s["found"]),
        "dropped": sum(c.get("total", 0) for c in (doc.get("dropped") or {}).values()),
        "per_kind": per_kind,
        "end_reason": doc["end_reason"],
    }
    print(
        f"{n:>4} UAVs: up in {show(setup, '', 's')}, {show(row['messages_per_s'], '.0f')} msg/s, "
        f"missed hb {show(row['missed_pct'], '.2f', '%')}, false losses "
        f"{losses.cell(row['false_losses'], row['unknown_losses'])} of {row['losses']}, "
        f"replan p50/p99 {show(row['replan_p50_ms'])}/{show(row['replan_p99_ms'])} ms, "
        f"found {row['alerted_found']}/{row['alerted']} alerted; "
        + ", ".join(
            f"{k} idle {show(v['idle_cpu_pct_mean'], '.2f', '%')} "
            f"busy {show(v['busy_cpu_pct_mean'], '.1f', '%')} "
            f"{show(v['rss_mb_mean'], '.0f', 'MB')} "
            f"waits {show(v['run_queue_wait_ms_mean'], '.1f', ' ms')} for a core"
            for k, v in row["per_kind"].items()
        ),
        flush=True,
    )
    return row


def main(
    sizes: list[int],
    seconds: float,
    big_seconds: float,
    seed: int,
    out: Path,
    observers: int = 30,
    launch_args: tuple[str, ...] = (),
    args: dict[str, Any] | None = None,
) -> dict[str, Any]:
    print(f"scale: sizes {sizes}, seed {seed}", flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            secs = big_seconds if n >= 100 else seconds
            rows.append(one(n, secs, seed, Path(tmp), observers, launch_args))
    costs = [repartition_ms(n, seed) for n in sizes]
    doc = {
        "benchmark": "scale",
        "flat": flatness(rows),
        "repartition": costs,
        **stamp(args),
        "time_scale": TIME_SCALE,
        "seed": seed,
        "seconds": seconds,
        "big_seconds": big_seconds,
        "observers": observers,
        "link_lease_s": LINK_LEASE_S,
        "busy_window_s": [BUSY_FROM_S, BUSY_FROM_S + BUSY_S],
        "rows": rows,
    }
    print(
        f"\n{'UAVs':>5}{'agents':>7}{'up s':>8}{'msg/s':>8}{'miss hb':>9}{'false losses':>20}"
        f"{'p50 ms':>9}{'p99 ms':>9}{'found':>7}"
        + "".join(f"{k[:5] + ' idle/busy%,MB':>28}" for k in KINDS)
    )
    for r in rows:
        if "error" in r:
            print(f"{r['uavs']:>5}{r['agents']:>7}  failed: {r['error'][:60]}")
            continue
        cells = ""
        for k in KINDS:
            v = r["per_kind"].get(k)
            if v is None:
                cells += f"{losses.NO_DATA:>28}"
                continue
            idle = show(v["idle_cpu_pct_mean"], ".2f")
            busy = show(v["busy_cpu_pct_mean"], ".1f")
            cells += f"{idle + '/' + busy + ', ' + show(v['rss_mb_mean'], '.0f'):>28}"
        print(
            f"{r['uavs']:>5}{r['agents']:>7}{show(r['all_up_s'], '.1f'):>8}"
            f"{show(r['messages_per_s'], '.0f'):>8}{show(r['missed_pct'], '.2f', '%'):>9}"
            f"{losses.cell(r['false_losses'], r['unknown_losses']):>20}"
            f"{show(r['replan_p50_ms'], '.0f'):>9}{show(r['replan_p99_ms'], '.0f'):>9}"
            f"{str(r['alerted_found']) + '/' + str(r['alerted']):>7}" + cells
        )
    print(
        f"\n{'UAVs':>5}{'pose Hz':>9}{'react p50':>11}{'p99':>7}{'max ms':>8}{'queued':>8}"
        f"{'router %/kmsg':>15}{'rec %/kmsg':>12}{'router MB max':>15}"
    )
    for r in rows:
        if "error" in r:
            continue
        pk = r["per_kind"]
        print(
            f"{r['uavs']:>5}{show(r['slowest_pose_hz'], '.2f'):>9}"
            f"{show(r['reaction_p50_ms'], '.1f'):>11}{show(r['reaction_p99_ms'], '.1f'):>7}"
            f"{show(r['reaction_max_ms'], '.1f'):>8}{r.get('queued_alerts', 0):>8}"
            f"{show(pk.get('router', {}).get('cpu_pct_per_kmsg_s'), '.2f'):>15}"
            f"{show(pk.get('recorder', {}).get('cpu_pct_per_kmsg_s'), '.2f'):>12}"
            f"{show(pk.get('router', {}).get('rss_mb_max'), '.0f'):>15}"
        )
    print("\nre-partition, one per membership change (in process, one UAV):")
    for c in costs:
        print(f"  {c['uavs']:>4} UAVs: median {c['median_ms']} ms, max {c['max_ms']} ms")
    flat = doc["flat"]
    print(f"\nbusy CPU per agent against {flat['base']} UAVs (unsaturated runs only):")
    for kind, by_n in flat["ratios"].items():
        print(f"  {kind:>9}: " + ", ".join(f"{n} UAVs {v:.2f}x" for n, v in by_n.items()))
    write(doc, out)
    return doc


def saturated(row: dict[str, Any]) -> bool:
    """Whether a run was starved: a UAV's poses came slower than 9.5 Hz, a heartbeat was
    missed, a loss was false (or nothing could show these), or the recorder heard less
    than 95 % of the heartbeats the UAVs owed it (a collapsed run can leave too few
    heartbeats to show a gap)."""
    hz, missed = row.get("slowest_pose_hz"), row.get("missed_heartbeats")
    owed = row["uavs"] * HEARTBEAT_HZ * (row.get("uavs_heard_until") or 0.0)
    return (
        hz is None
        or hz < 9.5
        or missed is None
        or missed > 0
        or row.get("false_losses") != 0
        or row.get("heartbeats", 0) < 0.95 * owed
    )


def flatness(rows: list[dict[str, Any]], base: int = 10) -> dict[str, Any]:
    """Each agent kind's busy CPU at every unsaturated size, as a multiple of its CPU at
    `base` UAVs (the smallest size if `base` did not run)."""
    ok = [r for r in rows if "error" not in r and not saturated(r)]
    sizes = [r["uavs"] for r in ok]
    if not ok:
        return {"base": base, "unsaturated": [], "ratios": {}}
    ref = next((r for r in ok if r["uavs"] == base), ok[0])
    ratios: dict[str, dict[int, float]] = {}
    for kind in ("uav", "survivor", "observer"):
        b = ref["per_kind"].get(kind, {}).get("busy_cpu_pct_mean")
        if not b:
            continue
        ratios[kind] = {
            r["uavs"]: round(r["per_kind"][kind]["busy_cpu_pct_mean"] / b, 2)
            for r in ok
            if r["per_kind"].get(kind, {}).get("busy_cpu_pct_mean") is not None
        }
    return {"base": ref["uavs"], "unsaturated": sizes, "ratios": ratios}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(
        prog="python -m bench.scale",
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    ap.add_argument("--sizes", default="5,10,20,50,100,150")
    ap.add_argument("--seconds", type=float, default=60.0, help="wall seconds per size")
    ap.add_argument("--big-seconds", type=float, default=300.0, help="wall seconds at 100+ UAVs")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--observers", type=int, default=30)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "scale.json")
    ap.add_argument(
        "--launch-arg",
        action="append",
        default=[],
        metavar="ARG",
        help="pass ARG on to every `swarm launch` (--launch-arg=--freeze --launch-arg=uav2@8+4)",
    )
    a = ap.parse_args()
    sizes = [int(x) for x in a.sizes.split(",")]
    main(sizes, a.seconds, a.big_seconds, a.seed, a.out, a.observers, tuple(a.launch_arg), vars(a))
