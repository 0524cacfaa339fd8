"""What every benchmark's JSON starts with, and how it is written to bench/results/.

`stamp(args)` records when, on what machine, at which commit and with which
arguments (every option as parsed, defaults included) the figures were measured,
and `command`, how to run it again (`python -m bench.scale --sizes 5`; `argv` is
the same arguments as a list, without the program).
`commit` is the HEAD the code ran at; `dirty` says whether the code a benchmark
runs (swarm, agents, schemas, bench, launch, pyproject.toml; not bench/results)
differed from it, and `dirty_files` which. Paths in the repository are written
relative to it. Where nothing was measured a figure is
null, and tables print it as "no data": `write` turns NaN and infinities into null
too, so that no file holds a number nobody measured (or JSON cannot read).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import shlex
import subprocess
import sys
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
NO_DATA = "no data"
# What a benchmark's figures depend on; its results do not count.
CODE = (
    "swarm",
    "agents",
    "schemas",
    "bench",
    "launch",
    "pyproject.toml",
    ":(exclude)bench/results",
)


def _git(*args: str) -> str:
    return subprocess.run(
        ["git", *args], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout


def commit() -> dict[str, Any]:
    """{"commit": HEAD or None, "dirty": bool or None, "dirty_files": [...]} of the code."""
    try:
        head = _git("rev-parse", "HEAD").strip()
        status = _git("status", "--porcelain", "--untracked-files=normal", "--", *CODE)
    except (OSError, subprocess.CalledProcessError):
        return {"commit": None, "dirty": None, "dirty_files": []}
    files = sorted(line[3:] for line in status.splitlines() if line.strip())
    return {"commit": head, "dirty": bool(files), "dirty_files": files}


def relative(text: str) -> str:
    """`text` with every path inside the repository written relative to its root, so
    that a result does not record the machine's folders."""
    inside = re.escape(str(ROOT)) + r"(/|(?![\w.-]))"
    return re.sub(inside, lambda m: "" if m.group(1) else ".", text)


def _plain(v: Any) -> Any:
    if isinstance(v, Path | str):
        return relative(str(v))
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    return v


def main_module() -> str | None:
    """The module `python -m` ran (`bench.scale`), or None for a script run by its path."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    name = getattr(spec, "name", None)
    if not isinstance(name, str):
        return None
    return name.removesuffix(".__main__")


def command(argv: Sequence[str], module: str | None) -> str:
    """How to run the benchmark again, from the repository root: `python -m MODULE ARGS`
    for a module run, else `python PROGRAM ARGS` (argv[0], the path as given), with paths
    in the repository written relative to it."""
    prog = ["-m", module] if module else [relative(a) for a in argv[:1]]
    return shlex.join(["python", *prog, *(relative(a) for a in argv[1:])])


def stamp(args: argparse.Namespace | Mapping[str, Any] | None = None) -> dict[str, Any]:
    """When, on what, at which commit and with which arguments the figures were measured."""
    parsed = vars(args) if isinstance(args, argparse.Namespace) else dict(args or {})
    return {
        "when": datetime.now(UTC).isoformat(timespec="seconds"),
        **commit(),
        "command": command(sys.argv, main_module()),
        "argv": [relative(a) for a in sys.argv[1:]],
        "args": _plain(parsed),
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "arch": platform.machine(),
            "platform": platform.platform(),
        },
    }


def finite(v: Any) -> Any:
    """The document with every NaN and infinity replaced by None (JSON null)."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, list | tuple):
        return [finite(x) for x in v]
    if isinstance(v, dict):
        return {k: finite(x) for k, x in v.items()}
    return v


def show(v: Any, spec: str = "", unit: str = "") -> str:
    """A figure for a printed table: "no data" for None (or NaN), else formatted."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return NO_DATA
    return f"{v:{spec}}{unit}"


def write(doc: dict[str, Any], out: Path) -> None:
    """Write the result as pretty JSON (no NaN: null) and say where."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(_plain(finite(doc)), indent=2, allow_nan=False) + "\n")
    print(f"wrote {out}")
