"""`swarm launch --secure`: outsiders can neither listen nor speak; the mission flies on.

A rogue process (tests/faults/rogue.py) dials the launcher's listener and, for a few
seconds, subscribes to the whole mission and forges a well-formed, timely alert for s3
(a survivor no observer reports) as obs1. Without --secure that alert lands (the control
run); with --secure, a rogue without a certificate, one with a certificate from another
CA, and one holding a stolen survivor certificate all fail to inject it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from agents.network import secure
from agents.runtime.node import free_port
from mcapio import recording as fmt
from schemas.messages import Alert
from tests.integration.conftest import LAUNCH, ROOT, start_launch, verified, wait_for_agents

SCENARIO = LAUNCH / "paper_3uav.toml"
FORGED = "s3"  # paper_3uav's observers report s1 and s2 only
AGENTS = 11  # 3 UAVs, 3 survivors, 2 observers, the recorder and 2 routers


def rogue(mission: str, ep: str, *flags: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "tests.faults.rogue", "--mission", mission, "--connect", ep]
        + ["--survivor", FORGED, "--duration", "6", *flags],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def result(p: subprocess.Popen[str]) -> dict[str, Any]:
    out, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    doc: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
    return doc


def finish(p: subprocess.Popen[str], tmp: Path) -> dict[str, Any]:
    text, _ = p.communicate(timeout=240)
    assert p.returncode == 0, text
    doc: dict[str, Any] = json.loads((tmp / "s.json").read_text())
    verified(doc["recording"])
    return doc


def forged_alerts(doc: dict[str, Any]) -> int:
    with Path(doc["recording"]).open("rb") as f:
        rec = fmt.read(f)
    return sum(
        1 for r in rec.records if isinstance(r.message, Alert) and r.message.survivor == FORGED
    )


def alerted(doc: dict[str, Any]) -> set[str]:
    return {s["id"] for s in doc["survivors"] if s["alerted"]}


def test_without_secure_a_rogue_listens_and_injects(tmp_path: Path) -> None:
    """The control: the same rogue against a plain mission hears it and steers it."""
    mission = f"insecure_{os.getpid()}"
    ep = f"tcp/127.0.0.1:{free_port()}"
    launch = start_launch(SCENARIO, tmp_path, mission, "--listen", ep, time_scale=4.0)
    try:
        wait_for_agents(mission, AGENTS)
        got = result(rogue(mission, ep))
        doc = finish(launch, tmp_path)
    finally:
        if launch.poll() is None:
            launch.kill()
    print(f"\nplain rogue: {got}; alerted {sorted(alerted(doc))}")
    assert got["received"] > 100 and got["heard_start"]
    assert FORGED in alerted(doc)
    assert forged_alerts(doc) > 0


def test_secure_mission_keeps_outsiders_out(tmp_path: Path) -> None:
    mission = f"secure_{os.getpid()}"
    ep = f"tls/127.0.0.1:{free_port()}"
    launch = start_launch(SCENARIO, tmp_path, mission, "--secure", "--listen", ep, time_scale=4.0)
    try:
        wait_for_agents(mission, AGENTS)
        pki = next((tmp_path / "pki").iterdir())
        # Another CA's certificate, with a roster id as its name.
        evil = secure.make_pki(tmp_path / "evil", "evil", ["obs1"])["obs1"]
        stolen = secure.TlsFiles.in_dir(pki, "s1")
        rogues = {
            "plain tcp": rogue(mission, ep.replace("tls/", "tcp/")),
            "no certificate": rogue(mission, ep, "--ca", str(pki / "ca.pem")),
            "other CA": rogue(
                mission, ep, "--ca", str(evil.ca), "--cert", str(evil.cert), "--key", str(evil.key)
            ),
            "other CA, trusting ours": rogue(
                mission,
                ep,
                "--ca",
                str(pki / "ca.pem"),
                "--cert",
                str(evil.cert),
                "--key",
                str(evil.key),
            ),
            "stolen survivor cert": rogue(
                mission,
                ep,
                "--ca",
                str(stolen.ca),
                "--cert",
                str(stolen.cert),
                "--key",
                str(stolen.key),
            ),
        }
        got = {name: result(p) for name, p in rogues.items()}
        doc = finish(launch, tmp_path)
    finally:
        if launch.poll() is None:
            launch.kill()
    for name, g in got.items():
        print(f"  {name:<26} {g}")
    print(f"alerted {sorted(alerted(doc))}; end {doc['end_reason']}; dropped {doc['dropped']}")
    # Refused by the routers' TLS: no session at all, so nothing heard and nothing sent.
    for name in ("plain tcp", "no certificate", "other CA", "other CA, trusting ours"):
        assert got[name]["connected"] is False and got[name]["received"] == 0, name
    # A stolen member certificate gets in and may read, but the routers' ACL keeps it from
    # speaking as an observer.
    assert got["stolen survivor cert"]["connected"] and got["stolen survivor cert"]["peers"] > 0
    assert got["stolen survivor cert"]["heard_start"]
    assert FORGED not in alerted(doc)
    assert forged_alerts(doc) == 0
    # The mission's own traffic flowed: the real alerts arrived and were acted on.
    assert alerted(doc) == {"s1", "s2"}
    assert all(s["found"] for s in doc["survivors"] if s["alerted"])
    assert doc["secure"] and Path(doc["secure"]["pki"]) == pki
    keys = sorted(pki.glob("*.key"))
    assert len(keys) >= AGENTS, keys  # one per agent, the launcher's too
    for key in keys:
        assert key.stat().st_mode & 0o777 == 0o600, key
