"""The launcher's handle on a mission's sites: it starts the radio, splits, heals, stops.

The radio (`agents.network.radio`) is a process of its own, in a session of its own, so
that it outlives a launcher that is killed: it then carries the agents' packets
until they are done and removes the sites. This handle speaks to it on its
stdin; its closing report is the last line of its log.
"""

from __future__ import annotations

import contextlib
import selectors
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from agents.network.radio import SiteNames, remove

READY_TIMEOUT_S = 20.0
STOP_TIMEOUT_S = 5.0


class SitesError(RuntimeError):
    """The radio did not come up."""


@dataclass
class Sites:
    """The running radio of one mission's sites."""

    ids: tuple[str, ...]
    names: SiteNames
    proc: subprocess.Popen[bytes]
    log_path: Path
    log: IO[bytes]
    lines: list[str] = field(default_factory=list)

    @classmethod
    def start(
        cls,
        names: SiteNames,
        ids: Sequence[str],
        link: str,
        seed: int,
        orphan_deadline_s: float,
        log_path: Path,
    ) -> Sites:
        """Make the sites and wait until the radio carries packets."""
        cmd = [
            sys.executable,
            "-m",
            "agents.network.radio",
            "--tag",
            names.tag,
            "--base",
            names.base,
        ]
        cmd += ["--sites", str(len(ids)), "--link", link, "--seed", str(seed)]
        cmd += ["--deadline", repr(orphan_deadline_s)]
        log = log_path.open("ab")
        proc = subprocess.Popen(
            cmd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=log,
            start_new_session=True,
        )
        sites = cls(tuple(ids), names, proc, log_path, log)
        sites._wait_ready()
        return sites

    def _wait_ready(self) -> None:
        assert self.proc.stdout is not None
        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + READY_TIMEOUT_S
        while time.monotonic() < deadline:
            if sel.select(0.1):
                line = self.proc.stdout.readline()
                if line.startswith(b'{"ready"'):
                    return
                if not line:
                    break
            if self.proc.poll() is not None:
                break
        self.stop()
        raise SitesError(f"the sites' radio did not start (see {self.log_path})")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wrap(self, k: int, cmd: list[str]) -> list[str]:
        return self.names.wrap(k, cmd)

    def address(self, k: int) -> str:
        return self.names.ip(k)

    def addresses(self) -> tuple[str, ...]:
        return tuple(self.names.ip(k) for k in range(len(self.ids)))

    def _send(self, line: str) -> None:
        if self.proc.stdin is not None and self.proc.poll() is None:
            self.proc.stdin.write(line.encode() + b"\n")
            self.proc.stdin.flush()

    def split(self, sides: list[list[str]]) -> None:
        """Cut every link between sites on different sides (lists of site ids)."""
        index = {site: k for k, site in enumerate(self.ids)}
        self._send("split " + "|".join(",".join(str(index[s]) for s in side) for side in sides))

    def heal(self) -> None:
        self._send("heal")

    def stop(self) -> None:
        """Stop the radio; it removes the sites. Removes them here too if it does not."""
        with contextlib.suppress(OSError):
            self._send("stop")
        try:
            self.proc.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=STOP_TIMEOUT_S)
        remove(self.names)
        self.log.close()
