"""Network namespaces for `--cut`: an agent runs behind a veth pair that can be unplugged.

The namespace side gets 10.231.x.y+2, the root side +1, in a /30 of its own;
traffic goes only between this machine's root namespace and that namespace.
Needs root and iproute2's `ip`.
"""

from __future__ import annotations

import ipaddress
import os
import subprocess
from dataclasses import dataclass


class NetnsError(RuntimeError):
    """An `ip` command failed."""


def ip(*args: str) -> None:
    """Run `ip ARGS`; NetnsError with its message if it fails."""
    proc = subprocess.run(["ip", *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise NetnsError(f"ip {' '.join(args)}: {proc.stderr.strip()}")


def networks_in_use() -> set[ipaddress.IPv4Network]:
    """The IPv4 networks of this namespace's interfaces (`ip -o -4 addr show`)."""
    proc = subprocess.run(["ip", "-o", "-4", "addr", "show"], capture_output=True, text=True)
    out = set()
    for line in proc.stdout.splitlines():
        words = line.split()
        if "inet" in words:
            out.add(ipaddress.IPv4Interface(words[words.index("inet") + 1]).network)
    return out


def available(
    flag: str = "--cut", why: str = "it runs the agent in its own network namespace"
) -> str | None:
    """None if namespaces can be made here for `flag`, else why not."""
    if os.geteuid() != 0:
        return f"{flag} needs root ({why})"
    try:
        subprocess.run(["ip", "-V"], capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return f"{flag} needs iproute2's `ip` command"
    return None


@dataclass(frozen=True)
class CutNet:
    """One namespace joined to the root namespace by a veth pair."""

    name: str
    veth: str
    root_ip: str
    ns_ip: str

    @classmethod
    def named(cls, k: int) -> CutNet:
        """The names and addresses of this process's k-th namespace; nothing is made yet.

        The /30 comes from our PID, moved on past any /30 an interface here already uses.
        Two launches whose PIDs agree modulo 4000 (or one and a namespace a killed launch
        left behind) would otherwise share one; once one of them is cut and healed, the
        root namespace routes its namespace's traffic into the other's veth, and its agent
        never links again, in silence.
        """
        tag = f"{os.getpid() % 100000}{k}"
        used = networks_in_use()
        first = ((os.getpid() % 4000) * 16 + k * 4) % 65536
        # Steps of 256 keep the k-th namespace's candidates apart from the other k's.
        for step in range(256):
            idx = (first + step * 256) % 65536
            if ipaddress.IPv4Network(f"10.231.{idx // 256}.{idx % 256}/30") not in used:
                break
        base = f"10.231.{idx // 256}"
        return cls(f"sar{tag}", f"vs{tag}", f"{base}.{idx % 256 + 1}", f"{base}.{idx % 256 + 2}")

    def make(self) -> CutNet:
        """Add the namespace and its veth pair (on failure, remove what was made). A /30
        taken since `named` chose it (a launch starting at the same moment) is an error."""
        net = self
        tag = net.name.removeprefix("sar")
        mine = ipaddress.IPv4Network(f"{net.root_ip}/30", strict=False)
        if mine in networks_in_use():
            raise NetnsError(f"{mine} is in use here already: another launch took it")
        ip("netns", "add", net.name)
        try:
            ip("link", "add", net.veth, "type", "veth", "peer", "name", f"vn{tag}")
            ip("link", "set", f"vn{tag}", "netns", net.name)
            ip("addr", "add", f"{net.root_ip}/30", "dev", net.veth)
            ip("link", "set", net.veth, "up")
            ip("-n", net.name, "addr", "add", f"{net.ns_ip}/30", "dev", f"vn{tag}")
            ip("-n", net.name, "link", "set", f"vn{tag}", "up")
            ip("-n", net.name, "link", "set", "lo", "up")
        except NetnsError:
            net.delete()
            raise
        return net

    def wrap(self, cmd: list[str]) -> list[str]:
        """Run `cmd` inside the namespace."""
        return ["ip", "netns", "exec", self.name, *cmd]

    def plug(self, up: bool) -> None:
        """Unplug (False) or plug back (True) the namespace's link."""
        ip("link", "set", self.veth, "up" if up else "down")

    def delete(self) -> None:
        """Remove the namespace; its end of the veth pair goes with it."""
        subprocess.run(["ip", "netns", "del", self.name], capture_output=True)
        subprocess.run(["ip", "link", "del", self.veth], capture_output=True)
