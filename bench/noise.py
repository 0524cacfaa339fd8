"""Noise benchmark: how much junk a 5-UAV mission takes before it notices.

Runs the paper's 5-UAV mission once per noise rate (`swarm launch --noise R`, the
same seed each time) and reports, side by side: the rate the noise agent reached,
what the receivers dropped, the worst gap between two heartbeats of one UAV at the
recorder, false losses (`bench/losses.py`: a UAV a peer's membership change lost
while the recording shows it alive; "no data" if the recording could not show
one), and whether the finds match the run without noise. The highest rate with
the same finds, no false loss and no heartbeat missed (a gap under two heartbeat
periods) is the rate the mission sustained; a figure nothing measured is null in
the JSON, "no data" in the table, and never counts as sustained.

    .venv/bin/python -m bench.noise [--rates 0,2000,4000,8000] [--time-scale 2.5] [--seed 6]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from bench import losses
from bench.results_file import show, stamp, write
from mcapio import recording as fmt
from schemas.messages import Heartbeat
from swarm.mission.scenario import parse, timing
from swarm.team.peer import PeerTiming

ROOT = Path(__file__).resolve().parents[1]

SCENARIO = ROOT / "launch" / "paper_5uav.toml"


def one(rate: float, seed: int, time_scale: float, tmp: Path, lease_s: float) -> dict[str, Any]:
    out = tmp / f"rate{int(rate)}"
    summary = out / "s.json"
    cmd = [
        sys.executable,
        "-m",
        "swarm_cli",
        "launch",
        str(SCENARIO),
        "--mission",
        f"bench_noise_{int(rate)}_{os.getpid()}",
        "--time-scale",
        repr(time_scale),
        "--out",
        str(out),
        "--summary",
        str(summary),
        "--no-report",
        # s4 walks to the edge and is found or not by a hair (seen at 0 and at 2000 msg/s alike):
        # hide it, as the fault tests do, so that "same finds" compares like with like.
        "--kill",
        "s4@0",
    ]
    if rate > 0:
        cmd += ["--noise", repr(rate), "--noise-seed", str(seed)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    if proc.returncode != 0:
        raise SystemExit(f"launch failed at rate {rate}:\n{proc.stdout}\n{proc.stderr}")
    doc = json.loads(summary.read_text())
    with Path(doc["recording"]).open("rb") as f:
        rec = fmt.read(f)
    beats: dict[str, list[int]] = {}
    for r in rec.records:
        if isinstance(r.message, Heartbeat):
            beats.setdefault(r.message.uav, []).append(r.log_ns)
    # A loss is noticed within the link lease and the token grace (wall s; sim s scale).
    judged = losses.judge(
        (r.message for r in rec.records),
        grace_s=(lease_s + 2.0) * time_scale,
        t_end=doc["sim_time"],
        cover_s=2.0 * time_scale,
    )
    gaps = [(b - a) / 1e9 for ns in beats.values() for a, b in zip(ns, ns[1:], strict=False)]
    # No noise agent at rate 0: it sent nothing. At a rate, a missing report is no data.
    noise = doc.get("noise") or ({} if rate > 0 else {"sent": 0, "rate": 0.0, "wall_s": 0.0})
    drops = doc.get("dropped") or {}
    return {
        "target_rate": rate,
        "sent": noise.get("sent"),
        "rate": noise.get("rate"),
        "noise_wall_s": noise.get("wall_s"),
        "noise_heard_start": noise.get("heard_start"),
        "mission_wall_s": doc["wall_time"],
        "end_reason": doc["end_reason"],
        "found": sorted(s["id"] for s in doc["survivors"] if s["found"]),
        **judged.doc(),
        "max_heartbeat_gap_s": round(max(gaps), 3) if gaps else None,
        "heartbeats": sum(len(v) for v in beats.values()),
        "dropped_total": sum(c.get("total", 0) for c in drops.values()),
        "dropped_by_agent": {a: c.get("total", 0) for a, c in drops.items()},
        "dropped_by_reason": _by_reason(drops),
    }


def _by_reason(drops: dict[str, dict[str, int]]) -> dict[str, int]:
    out: dict[str, int] = {}
    for counts in drops.values():
        for k, v in counts.items():
            if k != "total":
                out[k] = out.get(k, 0) + v
    return dict(sorted(out.items()))


def main(
    rates: list[float], seed: int, time_scale: float, out: Path, args: dict[str, Any] | None = None
) -> dict[str, Any]:
    lease = timing(parse(SCENARIO.read_bytes(), SCENARIO.stem)).link_lease_s
    # Heartbeats no longer tell deaths (tokens do); a missed one still means a stalled UAV.
    max_gap = 2.0 * PeerTiming.for_scenario(parse(SCENARIO.read_bytes())).heartbeat_period_s
    print(f"noise: rates {rates}, seed {seed}, time scale {time_scale:g}", flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for rate in rates:
            rows.append(one(rate, seed, time_scale, Path(tmp), lease))
            r = rows[-1]
            print(
                f"rate {rate:>7g}: sent {show(r['rate'], '.1f')}/s  found {','.join(r['found'])}  "
                f"false losses {losses.cell(r['false_losses'], r['unknown_losses'])} of "
                f"{r['losses']}  max hb gap {show(r['max_heartbeat_gap_s'], '.3f', 's')}  "
                f"dropped {r['dropped_total']}",
                flush=True,
            )
    base = next((r["found"] for r in rows if r["target_rate"] == 0), rows[0]["found"])
    for r in rows:
        r["same_finds"] = r["found"] == base
        gap, sent = r["max_heartbeat_gap_s"], r["rate"]
        r["sustained"] = bool(
            r["same_finds"]
            and r["false_losses"] == 0
            and r["unknown_losses"] == 0
            and gap is not None
            and gap < max_gap
            and sent is not None
            and (r["target_rate"] == 0 or sent >= 0.9 * r["target_rate"])
        )
    ok = [r["rate"] for r in rows if r["sustained"] and r["target_rate"] > 0]
    doc = {
        "benchmark": "noise",
        **stamp(args),
        "scenario": str(SCENARIO.relative_to(ROOT)),
        "time_scale": time_scale,
        "seed": seed,
        "lease_s": lease,
        "max_heartbeat_gap_s": max_gap,
        "rows": rows,
        "sustained_rate": max(ok, default=None),
    }
    print()
    print(
        f"{'target/s':>9}{'sent/s':>9}{'finds same':>11}{'false losses':>20}{'hb gap s':>10}"
        f"{'dropped':>9}{'sustained':>10}"
    )
    for r in rows:
        print(
            f"{r['target_rate']:>9g}{show(r['rate'], '.0f'):>9}"
            f"{'yes' if r['same_finds'] else 'NO':>11}"
            f"{losses.cell(r['false_losses'], r['unknown_losses']):>20}"
            f"{show(r['max_heartbeat_gap_s'], '.3f'):>10}{r['dropped_total']:>9}"
            f"{'yes' if r['sustained'] else 'no':>10}"
        )
    print(
        f"\nsustained: {show(doc['sustained_rate'], '.0f', ' msg/s')} "
        f"(heartbeat gap < {max_gap:g} s)"
    )
    write(doc, out)
    return doc


if __name__ == "__main__":
    ap = argparse.ArgumentParser(
        prog="python -m bench.noise",
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    ap.add_argument("--rates", default="0,2000,4000,8000", help="comma-separated msg/s")
    ap.add_argument("--seed", type=int, default=6)
    ap.add_argument("--time-scale", type=float, default=2.5)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "noise.json")
    a = ap.parse_args()
    main([float(x) for x in a.rates.split(",")], a.seed, a.time_scale, a.out, vars(a))
