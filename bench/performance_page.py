"""Write the generated parts of docs/performance.md from bench/results/*.json.

Each generated block sits between `<!-- generated: NAME -->` and `<!-- end: NAME -->`
and is rewritten whole, so a benchmark rerun followed by this script keeps the pages
true to their files; text outside the blocks is left as it is. Blocks so far:
`scale-summary` (the per-agent CPU curve and the full swarm against its targets) and
`scale` (bench/scale.py), and `overload` (bench/overload.py).

    .venv/bin/python -m bench.performance_page [--check]

`--check` writes nothing and exits 1 if the page differs from what the files give.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bench import losses

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "performance.md"
RESULTS = ROOT / "bench" / "results"
NO_DATA = "no data"


def num(x: float | int | None, fmt: str = "", unit: str = "") -> str:
    """A figure as the page prints it; "no data" where nothing was measured."""
    return NO_DATA if x is None else f"{x:{fmt}}{unit}"


def _kind(row: dict[str, Any], kind: str) -> dict[str, Any]:
    return dict(row.get("per_kind", {}).get(kind) or {})


def _found(r: dict[str, Any]) -> str:
    """'found/alerted' of one size's row."""
    return f"{r.get('alerted_found')}/{r.get('alerted')}"


def _row(r: dict[str, Any]) -> list[str]:
    """One size's cells of the scale table."""
    u, s, o = _kind(r, "uav"), _kind(r, "survivor"), _kind(r, "observer")
    ro, rec = _kind(r, "router"), _kind(r, "recorder")
    react = " / ".join(num(r.get(f"reaction_{q}_ms"), ".1f") for q in ("p50", "p99", "max"))
    uav_cpu = " / ".join(num(u.get(f"{w}_cpu_pct_mean"), ".2f") for w in ("idle", "busy"))
    routers = [
        num(ro.get("busy_cpu_pct_total"), ".1f", " %"),
        num(ro.get("rss_mb_max"), ".0f", " MB"),
        num(ro.get("cpu_pct_per_kmsg_s"), ".1f", " %"),
    ]
    recorder = [
        num(rec.get("busy_cpu_pct_total"), ".1f", " %"),
        num(rec.get("cpu_pct_per_kmsg_s"), ".1f", " %"),
    ]
    return [
        str(r["uavs"]),
        str(r["agents"]),
        num(r.get("all_up_s"), ".1f"),
        num(r.get("messages_per_s"), ".0f"),
        num(r.get("missed_pct"), ".2f", " %"),
        num(r.get("slowest_pose_hz"), ".2f", " Hz"),
        num(r.get("false_losses")),
        react,
        num(r.get("queued_alerts")),
        _found(r),
        f"{uav_cpu} %, {num(u.get('rss_mb_mean'), '.0f')} MB",
        num(s.get("busy_cpu_pct_mean"), ".2f", " %"),
        num(o.get("busy_cpu_pct_mean"), ".2f", " %"),
        ", ".join(routers),
        ", ".join(recorder),
    ]


HEADER = [
    "UAVs",
    "agents",
    "all up, s",
    "msg/s recorded",
    "heartbeats missed",
    "slowest UAV's poses",
    "false losses",
    "reaction p50 / p99 / max, ms (owner free)",
    "alerts queued",
    "alerted found",
    "UAV idle / busy CPU, RSS",
    "survivor busy",
    "observer busy",
    "routers busy, max RSS, CPU per 1,000 msg/s",
    "recorder busy, CPU per 1,000 msg/s",
]


def _table(header: list[str], rows: list[list[str]], align: str) -> list[str]:
    """A Markdown table; `align` has one letter per column: l(eft) or r(ight)."""
    rule = "|" + "|".join("---:" if a == "r" else "---" for a in align) + "|"
    return ["| " + " | ".join(header) + " |", rule] + ["| " + " | ".join(r) + " |" for r in rows]


def _source(doc: dict[str, Any], file: str) -> str:
    """'From `bench/results/FILE` (commit C[, dirty], DATE': how a block names its file."""
    commit = str(doc.get("commit") or "")[:7] or NO_DATA
    dirty = ", dirty" if doc.get("dirty") else ""
    return f"From `bench/results/{file}` (commit {commit}{dirty}, {doc.get('when', NO_DATA)[:10]}"


def scale(doc: dict[str, Any]) -> str:
    """The scale table, the flatness ratios and re-partition cost, from scale.json."""
    args = doc.get("args", {})
    lines = [
        f"{_source(doc, 'scale.json')};"
        f" sizes {args.get('sizes')}, {num(args.get('seconds'), 'g')} s per size and"
        f" {num(args.get('big_seconds'), 'g')} s from 100 UAVs on, seed {args.get('seed')},"
        f" {args.get('observers')} observers, time scale {num(doc.get('time_scale'), 'g')},"
        f" link lease {num(doc.get('link_lease_s'), 'g')} s).",
        "",
    ]
    rows = []
    for r in doc["rows"]:
        if "error" in r:
            why = "failed: " + r["error"].split(" (see ")[0]
            rows.append([str(r["uavs"]), str(r["agents"]), why] + [""] * (len(HEADER) - 3))
        else:
            rows.append(_row(r))
    lines += _table(HEADER, rows, "rrrrrrrlrrlllll")
    flat = doc.get("flat", {})
    sizes = list(flat.get("unsaturated", []))
    lines += [
        "",
        f"Busy CPU per agent against {flat.get('base')} UAVs, in the runs that were not saturated"
        f" (every UAV's poses at 9.5 Hz or more, no heartbeat missed:"
        f" {', '.join(str(n) for n in sizes) or 'none'} UAVs):",
        "",
    ]
    ratios = [
        [kind] + [num(by_n.get(str(n)), ".2f", "x") for n in sizes]
        for kind, by_n in flat.get("ratios", {}).items()
    ]
    lines += _table(["kind"] + [f"{n} UAVs" for n in sizes], ratios, "l" + "r" * len(sizes))
    lines += [
        "",
        "Re-partition, once per membership change (in process, one UAV, over its losses):",
        "",
    ]
    costs = [
        [str(c["uavs"]), str(c["losses"]), num(c["median_ms"]), num(c["max_ms"])]
        for c in doc.get("repartition", [])
    ]
    lines += _table(["UAVs", "losses", "median ms", "max ms"], costs, "rrrr")
    return "\n".join(lines)


def overload(doc: dict[str, Any]) -> str:
    """The overload run's two windows, what broke first and whether it recovered."""
    args = doc.get("args", {})
    lines = [
        f"{_source(doc, 'overload.json')}; {doc.get('uavs')} UAVs, {doc.get('shed')} of them"
        f" killed at t = {num(args.get('shed_at'), 'g')} s, {num(args.get('seconds'), 'g')} s in"
        f" all, seed {args.get('seed')}, {args.get('observers')} observers, time scale 1;"
        f" all up in {num(doc.get('all_up_s'), '.1f')} s, ended by {doc.get('end_reason')}).",
        "",
    ]
    header = [
        "window",
        "sim s",
        "UAVs",
        "machine busy",
        "heartbeats missed",
        "worst gap, s",
        "slowest UAV's poses",
        "losses",
        "false losses",
    ]
    rows = []
    for name in ("loaded", "relieved"):
        w = doc.get(name, {})
        rows.append(
            [
                name,
                f"{num(w.get('from_t'), 'g')} to {num(w.get('to_t'), 'g')}",
                str(w.get("uavs")),
                num(doc.get("machine_busy_pct", {}).get(name), ".1f", " %"),
                num(w.get("missed_pct"), ".2f", " %"),
                num(w.get("worst_heartbeat_gap_s"), ".1f"),
                num(w.get("slowest_pose_hz"), ".2f", " Hz"),
                num(w.get("losses")),
                losses.cell(w.get("false_losses"), w.get("unknown_losses") or 0),
            ]
        )
    lines += _table(header, rows, "lrrrrrrrr")
    broke = "; ".join(doc.get("breaks_first") or []) or "nothing"
    lines += [
        "",
        f"Before the kills: reaction p50 / p99 {num(doc.get('reaction_p50_ms'), '.1f')} /"
        f" {num(doc.get('reaction_p99_ms'), '.1f')} ms ({doc.get('queued_alerts')} queued);"
        f" {doc.get('alerted_found')} of {doc.get('alerted')} alerted survivors found."
        f" Broke first: {broke}. Recovered when the load dropped:"
        f" {'yes' if doc.get('recovers') else 'no'}.",
    ]
    return "\n".join(lines)


# The full swarm's targets (issue 26), each as (label, field of the 100-UAV row, bound,
# format): a figure meets its target if it is at most the bound.
FULL_SWARM_UAVS = 100
FULL_SWARM: list[tuple[str, str, float, str]] = [
    ("all agents up, s", "all_up_s", 60.0, "g"),
    ("false losses over the run", "false_losses", 0, "g"),
    ("alert reaction p99, ms (owner free)", "reaction_p99_ms", 250.0, ",g"),
    ("busiest router's RSS, MB", "router_rss_mb_max", 150.0, "g"),
    ("a UAV's busy CPU, % of a core", "uav_busy_cpu_pct", 0.6, "g"),
]


# The agents whose busy CPU the curve shows, one column each.
CURVE_KINDS = ("uav", "survivor", "observer")


def _curve_row(r: dict[str, Any]) -> list[str]:
    """One size's cells of the per-agent CPU curve."""
    busy = [num(_kind(r, k).get("busy_cpu_pct_mean"), ".2f", " %") for k in CURVE_KINDS]
    return [
        str(r["uavs"]),
        str(r["agents"]),
        *busy,
        num(r.get("missed_pct"), ".2f", " %"),
        losses.cell(r.get("false_losses"), r.get("unknown_losses") or 0),
        _found(r),
        num(r.get("reaction_p99_ms"), ",.0f"),
    ]


def _full_swarm(r: dict[str, Any]) -> list[list[str]]:
    """The 100-UAV row against each of its targets."""
    have = dict(r)
    have["router_rss_mb_max"] = _kind(r, "router").get("rss_mb_max")
    have["uav_busy_cpu_pct"] = _kind(r, "uav").get("busy_cpu_pct_mean")
    rows = []
    for label, field, bound, fmt in FULL_SWARM:
        x = have.get(field)
        met = NO_DATA if x is None else ("yes" if x <= bound else "no")
        rows.append([label, num(x, fmt), f"<= {bound:{fmt}}", met])
    every = "yes" if r.get("alerted_found") == r.get("alerted") else "no"
    rows.insert(2, ["alerted survivors found", _found(r), "all", every])
    return rows


def scale_summary(doc: dict[str, Any]) -> str:
    """The short scale table: busy CPU per agent against N, and the full swarm."""
    ok = [r for r in doc["rows"] if "error" not in r]
    failed = [r for r in doc["rows"] if "error" in r]
    lines = [
        f"{_source(doc, 'scale.json')}; time scale {num(doc.get('time_scale'), 'g')},"
        f" each size its own launch, one process per agent).",
        "",
    ]
    header = [
        "UAVs",
        "processes",
        *(f"{k} busy CPU" for k in CURVE_KINDS),
        "heartbeats missed",
        "false losses",
        "alerted found",
        "reaction p99, ms",
    ]
    rows = [_curve_row(r) for r in ok]
    rows += [[str(r["uavs"]), str(r["agents"]), "set-up failed"] + [""] * 6 for r in failed]
    lines += _table(header, rows, "rrrrrrrrr")
    full = [r for r in ok if r["uavs"] == FULL_SWARM_UAVS]
    if full:
        lines += ["", f"The full swarm, {FULL_SWARM_UAVS} UAVs, {full[0]['agents']} processes:", ""]
        lines += _table(["target", "measured", "bound", "met"], _full_swarm(full[0]), "lrrl")
    return "\n".join(lines)


BLOCKS: dict[str, tuple[str, Callable[[dict[str, Any]], str]]] = {
    "scale-summary": ("scale.json", scale_summary),
    "scale": ("scale.json", scale),
    "overload": ("overload.json", overload),
}


def render(page: str) -> str:
    """The page with every generated block rewritten from its results file."""
    for name, (file, make) in BLOCKS.items():
        doc = json.loads((RESULTS / file).read_text())
        pattern = re.compile(
            rf"(<!-- generated: {name} -->\n)(?:.*?\n)?(<!-- end: {name} -->)", re.DOTALL
        )
        found = pattern.search(page)
        if found is None:
            raise SystemExit(f"{PAGE}: no generated block {name!r}")
        page = f"{page[: found.end(1)]}{make(doc)}\n{page[found.start(2) :]}"
    return page


def main(check: bool = False) -> int:
    old = PAGE.read_text()
    new = render(old)
    if check:
        if new != old:
            stale = f"{PAGE.relative_to(ROOT)} is stale: run python -m bench.performance_page"
            print(stale, file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(new)
    print(f"wrote {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    ap = argparse.ArgumentParser(
        prog="python -m bench.performance_page", description=__doc__.splitlines()[0]
    )
    ap.add_argument("--check", action="store_true", help="exit 1 if the page is stale")
    sys.exit(main(ap.parse_args().check))
