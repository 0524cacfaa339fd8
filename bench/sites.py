"""Sites benchmark: what radio-like links between sites cost, and how fast a split heals.

Side by side in one run, the 5-UAV paper mission (UAVs resume after a find, so it
ends when the area is swept) over sites joined by the radio (`swarm launch
--sites K`), with clean links and with `--link` impaired:

- three sites, no fault: the wall ms from each alert to the owner's first WBE
  plan for it (the alert's own t to the `wbe_start` Event's t, both sim times
  stamped by their senders), false losses (`bench/losses.py`: in a run with no
  fault, every loss not explained by a Leave), how the mission ended and whether
  every alerted survivor was found;
- two sites split at t=8 for a few wall s: the wall s from the split until each
  side agreed on its own partition, and from the heal until all five agreed
  again (the launch summary's `convergence`, judged on the UAVs' sim stamps),
  and whether every detection is in the recording exactly once.

Needs root (the sites are network namespaces).

    .venv/bin/python -m bench.sites [--runs 3] [--link "delay 50ms 10ms loss 5%"]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path
from typing import Any

from bench import losses
from bench.results_file import show, stamp, write
from mcapio import recording as fmt
from schemas.messages import Alert, Detection, Event

ROOT = Path(__file__).resolve().parents[1]

TIME_SCALE = 10.0
SPLIT = "8+4"


def scenario_text(timeout: float | None) -> str:
    text = (ROOT / "launch" / "paper_5uav.toml").read_text()
    text = text.replace('after_find = "return"', 'after_find = "resume"')
    if timeout is not None:
        text = text.replace("timeout = 300.0", f"timeout = {timeout:g}\nstop_early = false")
    return text


def launch(tmp: Path, name: str, text: str, *extra: str) -> tuple[dict[str, Any], fmt.Recording]:
    path = tmp / f"{name}.toml"
    path.write_text(text)
    summary = tmp / f"{name}.json"
    cmd = [sys.executable, "-m", "swarm_cli", "launch", str(path), "--out", str(tmp)]
    cmd += ["--summary", str(summary), "--no-report", "--time-scale", repr(TIME_SCALE), *extra]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0 or not summary.exists():
        raise SystemExit(f"launch failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    doc: dict[str, Any] = json.loads(summary.read_text())
    with Path(doc["recording"]).open("rb") as f:
        return doc, fmt.read(f)


def alert_to_plan_ms(rec: fmt.Recording) -> list[float]:
    """Per alerted survivor, wall ms from its first alert to the first wbe_start for it."""
    alerts: dict[str, float] = {}
    for r in rec.messages(Alert):
        m = r.message
        if isinstance(m, Alert):
            alerts[m.survivor] = min(m.t, alerts.get(m.survivor, m.t))
    starts: dict[str, float] = {}
    for r in rec.messages(Event):
        m = r.message
        if isinstance(m, Event) and m.kind == "wbe_start":
            sid = dict(w.split("=", 1) for w in m.detail.split() if "=" in w).get("survivor")
            if sid in alerts:
                starts[sid] = min(m.t, starts.get(sid, m.t))
    return [1000 * (starts[s] - alerts[s]) / TIME_SCALE for s in starts]


def false_losses(rec: fmt.Recording) -> int:
    """Losses no fault or Leave explains, as `bench/losses.py` (and `swarm verify`) judge
    them; in a run with no fault, those never heard again count too."""
    got = losses.judge((r.message for r in rec.records), time_scale=TIME_SCALE)
    return got.false + got.unknown


def all_alerted_found(doc: dict[str, Any]) -> bool:
    return all(s["found"] for s in doc["survivors"] if s["alerted"])


def stats(xs: list[float]) -> dict[str, Any]:
    if not xs:
        return {"n": 0, "median": None, "max": None}
    return {"n": len(xs), "median": round(statistics.median(xs), 3), "max": round(max(xs), 3)}


def steady(tmp: Path, k: int, link: str) -> dict[str, Any]:
    extra = ("--link", link) if link else ()
    doc, rec = launch(tmp, f"steady{k}", scenario_text(None), "--sites", "3", *extra)
    return {
        "alert_to_plan_ms": alert_to_plan_ms(rec),
        "false_losses": false_losses(rec),
        "end_reason": doc["end_reason"],
        "all_alerted_found": all_alerted_found(doc),
        "wall_s": doc["wall_time"],
        "radio": doc["sites"]["radio"]["radio"],
    }


def split(tmp: Path, k: int, link: str) -> dict[str, Any]:
    extra = ("--link", link) if link else ()
    text = scenario_text(150.0)
    doc, rec = launch(tmp, f"split{k}", text, "--sites", "2", "--split", SPLIT, *extra)
    conv = {c["cause"].split()[0]: c["converged_s"] for c in doc["convergence"]}
    dets = Counter(
        (r.message.uav, r.message.survivor, r.message.t_seen)
        for r in rec.messages(Detection)
        if isinstance(r.message, Detection)
    )
    return {
        "split_agreed_s": conv.get("split"),
        "heal_agreed_s": conv.get("heal"),
        "detections": len(dets),
        "detections_twice": sum(1 for n in dets.values() if n > 1),
        "in_summary": len(doc["detections"]),
        "all_alerted_found": all_alerted_found(doc),
    }


def main(runs: int, link: str, out: Path, args: dict[str, Any] | None = None) -> dict[str, Any]:
    print(f"sites: {runs} runs per row, links clean vs {link!r}", flush=True)
    rows: dict[str, dict[str, list[dict[str, Any]]]] = {"clean": {}, "impaired": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(runs):
            for name, setting in (("clean", ""), ("impaired", link)):
                for kind, fn in (("steady", steady), ("split", split)):
                    row = fn(Path(tmp), k, setting)
                    rows[name].setdefault(kind, []).append(row)
                    print(f"  {name} {kind} run {k + 1}: {row}", flush=True)
    results: dict[str, Any] = {}
    for name, kinds in rows.items():
        st, sp = kinds["steady"], kinds["split"]
        results[name] = {
            "alert_to_plan_ms": stats([x for r in st for x in r["alert_to_plan_ms"]]),
            "false_losses": sum(r["false_losses"] for r in st),
            "steady_all_alerted_found": all(r["all_alerted_found"] for r in st),
            "steady_end_reasons": sorted({r["end_reason"] for r in st}),
            "split_agreed_s": stats([r["split_agreed_s"] for r in sp if r["split_agreed_s"]]),
            "heal_agreed_s": stats([r["heal_agreed_s"] for r in sp if r["heal_agreed_s"]]),
            "split_unconverged": sum(1 for r in sp if r["heal_agreed_s"] is None),
            "detections_twice": sum(r["detections_twice"] for r in sp),
            "split_all_alerted_found": all(r["all_alerted_found"] for r in sp),
            "lost_packets": sum(r["radio"].get("lost", 0) for r in st),
            "carried_packets": sum(r["radio"].get("carried", 0) for r in st),
        }
    result = {
        "benchmark": "sites",
        **stamp(args),
        "time_scale": TIME_SCALE,
        "split": SPLIT,
        "link": link,
        "results": results,
        "runs": rows,
    }
    write(result, out)
    print(f"\n{'links':<10}{'alert->plan ms':>22}{'false':>7}{'split s':>16}{'heal s':>16}")
    print(f"{'':<10}{'median / max':>22}{'losses':>7}{'median / max':>16}{'median / max':>16}")
    for name, r in results.items():
        a, s, h = r["alert_to_plan_ms"], r["split_agreed_s"], r["heal_agreed_s"]
        print(
            f"{name:<10}{show(a['median'], '.1f'):>13} / {show(a['max'], '.1f'):<6}"
            f"{r['false_losses']:>7}{show(s['median'], '.2f'):>9} / {show(s['max'], '.2f'):<5}"
            f"{show(h['median'], '.2f'):>9} / {show(h['max'], '.2f'):<5}"
        )
    return result


if __name__ == "__main__":
    ap = argparse.ArgumentParser(prog="python -m bench.sites", description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--link", default="delay 50ms 10ms loss 5%")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "sites.json")
    a = ap.parse_args()
    main(a.runs, a.link, a.out, vars(a))
