"""What every benchmark's JSON starts with, and how it is written to bench/results/."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any


def commit() -> str | None:
    """The commit the code ran at, "+dirty" if its code had changes (results do not count)."""
    root = Path(__file__).resolve().parents[1]

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()

    try:
        head = git("rev-parse", "HEAD")
        code = ("swarm", "agents", "schemas", "bench", ":(exclude)bench/results")
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", *code)
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + ("+dirty" if dirty else "")


def stamp() -> dict[str, Any]:
    """When, on what, at which commit and with which arguments the figures were measured."""
    return {
        "when": datetime.now(UTC).isoformat(timespec="seconds"),
        "commit": commit(),
        "argv": sys.argv[1:],
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "arch": platform.machine(),
            "platform": platform.platform(),
        },
    }


def write(doc: dict[str, Any], out: Path) -> None:
    """Write the result as pretty JSON and say where."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {out}")
