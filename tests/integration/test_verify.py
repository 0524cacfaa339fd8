"""`swarm verify` on a launched mission's recording: it holds, and tampering with it does not.

One launch of the paper's 5-UAV mission with `--verify` (the verdict is printed under the
summary and stored in its JSON); then copies of its recording, each with one message
rewritten, must each fail with the broken promise named.
"""

from __future__ import annotations

import json
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec
import pytest

from mcapio import recording as fmt
from mcapio.recording import RecordingWriter
from schemas.messages import Detection, Message, Pose
from swarm.wire import codec

from .conftest import LAUNCH, ROOT, run_launch, swarm_cmd


@pytest.fixture(scope="module")
def launched(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], str]:
    tmp = tmp_path_factory.mktemp("verify")
    doc, proc = run_launch(
        LAUNCH / "paper_5uav.toml", tmp, "--time-scale", "10", "--no-report", "--verify"
    )
    return doc, proc.stdout


def verify(path: Path | str, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        swarm_cmd("verify", str(path), *extra),
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )


def rewrite(src: str, dst: Path, change: Callable[[Message], Message | None]) -> int:
    """Copy a recording, passing each bus message through `change`; how many it changed."""
    with open(src, "rb") as f:
        rec = fmt.read(f)
    changed = 0
    with dst.open("wb") as out:
        w = RecordingWriter(out)
        for name, meta in rec.metadata.items():
            w.metadata(name, meta)
        for r in rec.records:
            data = r.data
            if r.message is not None and not isinstance(r.message, dict):
                new = change(r.message)
                if new is not None and new != r.message:
                    data = codec.encode(new)
                    changed += 1
            w.write(r.topic, r.schema, data, r.log_ns, r.publish_ns)
        w.finish()
    return changed


def test_launch_verify_prints_the_verdict_and_stores_it(
    launched: tuple[dict[str, Any], str],
) -> None:
    doc, stdout = launched
    assert "verify: verdict: OK, every promise holds" in stdout, stdout
    assert doc["verify"]["ok"] is True and doc["verify"]["violations"] == []
    assert doc["verify"]["checked"]["motion"] > 0 and doc["verify"]["checked"]["coverage"] > 0
    out = verify(doc["recording"], "--json")
    assert out.returncode == 0, out.stdout
    verdict = json.loads(out.stdout)
    assert verdict["ok"] and verdict["checked"]["detection"] == len(doc["detections"])


def test_a_camera_that_misses_keeps_every_promise(tmp_path: Path) -> None:
    """The 5-UAV mission with a camera that detects on 3 passes in 10: every promise
    holds, and the passes that found nothing are reported as camera misses, per survivor."""
    scenario = tmp_path / "paper_5uav_pd.toml"
    scenario.write_text((LAUNCH / "paper_5uav.toml").read_text() + "\n[detection]\npd = 0.3\n")
    doc, proc = run_launch(scenario, tmp_path, "--time-scale", "10", "--no-report", "--verify")
    verdict = doc["verify"]
    assert verdict["ok"] is True, proc.stdout
    assert verdict["camera_misses"] and all(n > 0 for n in verdict["camera_misses"].values())
    assert "camera misses (passes without a find, pd < 1)" in proc.stdout


def test_a_pose_moved_across_the_area_is_named(
    launched: tuple[dict[str, Any], str], tmp_path: Path
) -> None:
    doc, _ = launched
    poses = [m for _, m in _bus(doc["recording"]) if isinstance(m, Pose) and m.uav == "uav1"]
    target = poses[len(poses) // 2]

    def move(m: Message) -> Message | None:
        if m == target:
            # To the far corner of the 20 m area: at least 9.5 m in one pose period.
            far = (19.5 if m.x < 10 else 0.5, 19.5 if m.y < 10 else 0.5)
            return msgspec.structs.replace(m, x=far[0], y=far[1])
        return None

    bad = tmp_path / "pose.mcap"
    assert rewrite(doc["recording"], bad, move) == 1
    out = verify(bad)
    assert out.returncode == 1, out.stdout
    assert f"motion: uav1 t={target.t:.2f}: moved" in out.stdout, out.stdout


def test_a_detection_moved_away_is_named(
    launched: tuple[dict[str, Any], str], tmp_path: Path
) -> None:
    doc, _ = launched
    dets = [m for _, m in _bus(doc["recording"]) if isinstance(m, Detection)]
    assert dets, "the mission found nobody"
    target = dets[0]

    def move(m: Message) -> Message | None:
        if isinstance(m, Detection) and m.survivor == target.survivor and m.uav == target.uav:
            x, y = m.position
            # 6 m away, towards the middle: far from the survivor and from the UAV.
            return msgspec.structs.replace(m, position=(x + 6.0 if x < 10 else x - 6.0, y))
        return None

    bad = tmp_path / "detection.mcap"
    assert rewrite(doc["recording"], bad, move) >= 1
    out = verify(bad, "--json")
    assert out.returncode == 1, out.stdout
    found = [
        v
        for v in json.loads(out.stdout)["violations"]
        if v["promise"] == "detection" and v["agent"] == target.uav
    ]
    assert found and target.survivor in found[0]["detail"], out.stdout
    assert found[0]["evidence"][0]["type"] == "detection"


def test_a_file_that_is_not_a_recording_exits_2(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    out = verify(junk)
    assert out.returncode == 2 and "not a readable MCAP recording" in out.stderr, out.stderr
    assert verify(tmp_path / "missing.mcap").returncode == 2


def _bus(path: str) -> list[tuple[str, Message]]:
    with open(path, "rb") as f:
        return list(fmt.read(f).bus())
