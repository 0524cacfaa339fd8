"""What /proc says of a process and of the machine: the one sampler of the benchmarks
and the tests that measure CPU or memory."""

from __future__ import annotations

import os
from pathlib import Path

TICKS = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User plus system CPU time of a process so far (OSError once it is gone)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def run_queue(pid: int) -> tuple[float, int]:
    """(seconds spent runnable but waiting for a core, times run) of a process's main
    thread so far (/proc/PID/schedstat; OSError once it is gone): how long a wake-up
    waits for a core on this machine."""
    _, wait_ns, slices = Path(f"/proc/{pid}/schedstat").read_text().split()
    return int(wait_ns) / 1e9, int(slices)


def memory_mb(pid: int) -> dict[str, float]:
    """VmRSS, and its anonymous and file-backed parts, in MB.

    The file-backed part (shared libraries) depends on what the page cache holds, so it
    varies from run to run; the anonymous part is the process's own.
    """
    fields = {"VmRSS:": "rss_mb", "RssAnon:": "anon_mb", "RssFile:": "file_mb"}
    out = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        name, *value = line.split()
        if name in fields:
            out[fields[name]] = int(value[0]) / 1024.0
    return out


def rss_mb(pid: int) -> float:
    """VmRSS in MB (0 for a process that has none, a zombie)."""
    return memory_mb(pid).get("rss_mb", 0.0)


def threads(pid: int) -> int:
    return len(list(Path(f"/proc/{pid}/task").iterdir()))


def machine_ticks() -> tuple[int, int]:
    """(busy, total) clock ticks of all the machine's cores so far (/proc/stat)."""
    f = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = f[3] + f[4]
    return sum(f) - idle, sum(f)
