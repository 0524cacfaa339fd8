"""Cut a UAV's network through its own namespace: split brain while cut, convergence after."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

from tests.integration.conftest import LAUNCH, ROOT, swarm_cmd


@pytest.mark.skipif(os.geteuid() != 0, reason="network namespaces need root")
def test_cut_uav_splits_then_converges(tmp_path: Path) -> None:
    mission = f"cut_{os.getpid()}"
    path = tmp_path / "cut5.toml"
    text = (LAUNCH / "paper_5uav.toml").read_text()
    path.write_text(text.replace('after_find = "return"', 'after_find = "resume"'))
    summary = tmp_path / "s.json"
    p = subprocess.run(
        swarm_cmd(
            "launch",
            str(path),
            "--mission",
            mission,
            "--time-scale",
            "10",
            "--out",
            str(tmp_path),
            "--summary",
            str(summary),
            "--no-report",
            "--cut",
            "uav3@10+3",
        ),
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    doc = json.loads(summary.read_text())
    cut, back = doc["convergence"]
    print(
        f"\ncut uav3: others re-partitioned in {cut['converged_s']} s wall; "
        f"after the cut, all five agreed in {back['converged_s']} s; "
        f"coverage {doc['coverage']}, found {[s['id'] for s in doc['survivors'] if s['found']]}"
    )
    assert doc["faults"] == [
        {"kind": "cut", "agent": "uav3", "t": doc["faults"][0]["t"], "duration": 3.0}
    ]
    assert cut["members"] == ["uav1", "uav2", "uav4", "uav5"]
    assert cut["converged_s"] is not None and cut["converged_s"] <= 1.0 + 0.5
    assert back["members"] == ["uav1", "uav2", "uav3", "uav4", "uav5"]
    assert back["converged_s"] is not None
    # The cut-off UAV knows its own link dropped: it judges nobody until it is back, and
    # goes on with its own cell while the others cover it too.
    log = next((tmp_path / "logs").glob(f"{mission}-*/uav3.log")).read_text()
    assert "lost=" not in log and "repartition" not in log, log
    assert all(u["alive"] for u in doc["uavs"])
    assert doc["coverage"] == 1.0
    assert all(s["found"] for s in doc["survivors"] if s["alerted"])
    assert not [
        n
        for n in subprocess.run(
            ["ip", "netns", "list"], capture_output=True, text=True
        ).stdout.split()
        if n.startswith("sar")
    ]


def test_cut_without_root_exits_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from swarm.cli import main

    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    rc = main(
        ["launch", str(LAUNCH / "paper_3uav.toml"), "--out", str(tmp_path), "--cut", "uav1@5+2"]
    )
    assert rc == 2
    assert "--cut needs root" in capsys.readouterr().err
