"""The end of a `swarm launch` mission: why it ended, its summary, and the exit code.

The summary is `agents.launch.progress.summary` plus what only the launcher knows: how
long set-up took, the faults it fired, how fast the swarm converged after each,
who ran as which process, and the sites. Everything read from a log (the noise
agent's and the radio's closing reports) is read once everything has stopped.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from agents.launch.faults import Injector
from agents.launch.mission_setup import SiteMap
from agents.launch.progress import Tracker, closing_report, print_summary, summary
from agents.launch.supervisor import AgentProc
from agents.network.sites import Sites
from schemas.outcome import EndReason
from swarm.evidence.convergence import Convergence


@dataclass(frozen=True)
class Result:
    """The exit code, and the recording if one was written (the CLI draws its figures)."""

    code: int
    recording: Path | None = None


@dataclass
class Ending:
    """Why the mission ended, as found out while it ran."""

    code: int = 0
    end_reason: EndReason = "timeout"
    # The error line printed last (empty: none).
    reason_line: str = ""


def sites_doc(site_map: SiteMap | None, sites: Sites | None) -> dict[str, Any] | None:
    """Which agents ran at which site, the links, and what the radio carried."""
    if site_map is None:
        return None
    names, layout = site_map.names, site_map.layout
    return {
        "sites": [
            {"id": site, "address": names.ip(k), "agents": layout.agents_at(k)}
            for k, site in enumerate(site_map.ids)
        ],
        "link": site_map.link,
        "radio": closing_report(sites.log_path, '{"radio"') if sites else None,
    }


@dataclass
class Report:
    """What the summary of a stopped mission is made of, and where it goes."""

    tracker: Tracker
    scenario_path: Path
    mission: str
    time_scale: float
    ending: Ending
    # Monotonic seconds at launch, and from launch until the Start (None: never started).
    wall0: float
    setup_s: float | None
    alive_at_end: set[str]
    tls_dir: Path | None
    injector: Injector
    noise: AgentProc | None
    conv: Convergence
    procs: list[AgentProc]
    recording: Path | None
    summary_path: Path | None
    site_map: SiteMap | None
    # The sites' radio, if it was started: the summary has its closing report.
    sites: Sites | None

    def finish(self, tty: bool, out: TextIO) -> Result:
        """Print (and write) the summary; the exit code."""
        if tty:
            out.write("\r\x1b[K")
        if self.ending.end_reason == "setup_failed":
            print(f"swarm launch: error: {self.ending.reason_line}", file=sys.stderr)
            return Result(1)
        rec = self.recording if self.recording is not None and self.recording.exists() else None
        doc = self.summary(rec)
        print_summary(doc, out)
        if rec is not None:
            print(f"recording: {rec}", file=out)
        if self.summary_path is not None:
            self.summary_path.parent.mkdir(parents=True, exist_ok=True)
            self.summary_path.write_text(json.dumps(doc, indent=2) + "\n")
        if self.ending.reason_line:
            print(f"swarm launch: error: {self.ending.reason_line}", file=sys.stderr)
        code = 130 if self.ending.end_reason == "interrupted" else self.ending.code
        return Result(code, rec)

    def summary(self, rec: Path | None) -> dict[str, Any]:
        wall = time.monotonic() - self.wall0
        doc = summary(
            self.tracker,
            self.scenario_path,
            self.mission,
            self.time_scale,
            wall,
            self.ending.end_reason,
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
        doc["pids"] = {p.ident: list(p.pids) for p in self.procs}
        doc["sites"] = sites_doc(self.site_map, self.sites)
        return doc
