"""The radio between a mission's sites: one process that carries every packet from site to site.

Each site is a network namespace with one TUN interface on the mission's /24, and
the launcher's root namespace has one more. This process holds every TUN and
forwards IPv4 packets by destination address, so it is where the links between
sites get their delay, jitter, loss and duplication (netem's words) and where a
split cuts them. It is a userspace fabric, not veth pairs with `tc netem`,
because kernels built without sch_netem (this machine's) have no qdisc that
delays, and one place that sees every packet turns a split into one rule.

During a split a packet between sides is dropped and answered with ICMP host
unreachable, as a router with no route answers: a dialler fails at once and
redials, so a link comes back as soon as the split heals. The root namespace's
link is never cut nor impaired: it is the launcher's window on the sites.

The launcher talks to it on stdin, one command a line: `split 0,1|2` (site
indices on each side), `heal`, `stop`. End of input without `stop` means the
launcher died: the agents carry on to the mission's end, so the radio keeps
carrying their packets until no process is left in the sites' namespaces (or a
deadline passes), then removes the namespaces. Every exit path removes them.
Needs root, /dev/net/tun and iproute2's `ip`.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import heapq
import ipaddress
import json
import os
import random
import re
import selectors
import signal
import struct
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import IO

from agents.network.netns import NetnsError, ip, networks_in_use
from agents.network.netns import available as netns_available
from swarm.mission.scenario import netem_args

TUNSETIFF = 0x400454CA
IFF_TUN = 0x0001
IFF_NO_PI = 0x1000
ORPHAN_POLL_S = 1.0
# The radio's own address: the source of its ICMP answers.
RADIO_HOST = 253
ROOT_HOST = 254
MAX_SITES = 200
_UNITS = {"us": 1e-6, "ms": 1e-3, "s": 1.0}


def available() -> str | None:
    """None if sites can be made here, else why not."""
    why = netns_available("--sites", "each site is a network namespace")
    if why is None and not os.path.exists("/dev/net/tun"):
        why = "--sites needs /dev/net/tun (the radio between sites is a TUN fabric)"
    return why


class RadioError(NetnsError):
    """The radio could not be set up (an `ip` command or a TUN failed)."""


@dataclass(frozen=True)
class Impairment:
    """What a link between sites does to each packet (netem's delay, jitter, loss, duplicate)."""

    delay_s: float = 0.0
    jitter_s: float = 0.0
    loss: float = 0.0
    duplicate: float = 0.0

    @classmethod
    def parse(cls, text: str) -> Impairment:
        """`delay 50ms 10ms loss 5%` into an Impairment (ValueError names what is wrong)."""
        if not text.strip():
            return cls()
        words = netem_args(text)
        got: dict[str, list[str]] = {}
        k = 0
        while k < len(words):
            key = words[k]
            vals = []
            k += 1
            while k < len(words) and not words[k].isalpha():
                vals.append(words[k])
                k += 1
            got[key] = vals
        delay = [_seconds(v) for v in got.get("delay", [])]
        return cls(
            delay_s=delay[0] if delay else 0.0,
            jitter_s=delay[1] if len(delay) > 1 else 0.0,
            loss=_fraction(got["loss"][0]) if "loss" in got else 0.0,
            duplicate=_fraction(got["duplicate"][0]) if "duplicate" in got else 0.0,
        )

    def doc(self) -> dict[str, float]:
        return {
            "delay_ms": round(1e3 * self.delay_s, 3),
            "jitter_ms": round(1e3 * self.jitter_s, 3),
            "loss": self.loss,
            "duplicate": self.duplicate,
        }


def _seconds(word: str) -> float:
    m = re.fullmatch(r"([0-9.]+)(us|ms|s)", word)
    if m is None:
        raise ValueError(f"{word!r} is not a time such as 50ms")
    return float(m.group(1)) * _UNITS[m.group(2)]


def _fraction(word: str) -> float:
    m = re.fullmatch(r"([0-9.]+)%", word)
    if m is None or float(m.group(1)) > 100:
        raise ValueError(f"{word!r} is not a percentage such as 5%")
    return float(m.group(1)) / 100.0


def _checksum(data: bytes) -> int:
    if len(data) % 2:
        data += b"\0"
    total = sum(struct.unpack(f"!{len(data) // 2}H", data))
    while total >> 16:
        total = (total & 0xFFFF) + (total >> 16)
    return ~total & 0xFFFF


def unreachable(pkt: bytes, src: bytes) -> bytes:
    """The ICMP "host unreachable" a router at `src` sends back for IPv4 packet `pkt`."""
    ihl = (pkt[0] & 0x0F) * 4
    body = struct.pack("!BBHI", 3, 1, 0, 0) + pkt[: ihl + 8]
    body = body[:2] + struct.pack("!H", _checksum(body)) + body[4:]
    hdr = struct.pack("!BBHHHBBH4s4s", 0x45, 0, 20 + len(body), 0, 0, 64, 1, 0, src, pkt[12:16])
    hdr = hdr[:10] + struct.pack("!H", _checksum(hdr)) + hdr[12:]
    return hdr + body


@dataclass
class Fabric:
    """Where each packet goes and when: pure, the caller passes the time and reads the TUNs.

    Ports 0..n-1 are the sites, port n the root namespace. `sides` maps a site's port
    to its side while a split lasts.
    """

    addresses: dict[bytes, int]
    sites: int
    impair: Impairment = Impairment()
    rng: random.Random = field(default_factory=random.Random)
    sides: dict[int, int] = field(default_factory=dict)
    radio_ip: bytes = b"\0\0\0\0"
    counts: Counter[str] = field(default_factory=Counter)

    def route(self, pkt: bytes, src: int, now: float) -> list[tuple[float, int, bytes]]:
        """The deliveries of a packet read from port `src` at `now`: (due, port, bytes)."""
        if len(pkt) < 20 or pkt[0] >> 4 != 4:
            self.counts["not_ipv4"] += 1
            return []
        dst = self.addresses.get(pkt[16:20])
        if dst is None or dst == src:
            self.counts["no_route"] += 1
            return []
        between = src < self.sites and dst < self.sites
        if between and self.sides and self.sides.get(src) != self.sides.get(dst):
            self.counts["split"] += 1
            if pkt[9] == 1:  # never answer ICMP with ICMP
                return []
            return [(now, src, unreachable(pkt, self.radio_ip))]
        if not between:
            self.counts["root"] += 1
            return [(now, dst, pkt)]
        imp = self.impair
        if imp.loss and self.rng.random() < imp.loss:
            self.counts["lost"] += 1
            return []
        copies = 2 if imp.duplicate and self.rng.random() < imp.duplicate else 1
        self.counts["carried"] += 1
        self.counts["duplicated"] += copies - 1
        out = []
        for _ in range(copies):
            delay = imp.delay_s + (
                self.rng.uniform(-imp.jitter_s, imp.jitter_s) if imp.jitter_s else 0
            )
            out.append((now + max(0.0, delay), dst, pkt))
        return out

    def split(self, sides: list[list[int]]) -> None:
        """Cut the links between the sides (lists of site ports) until `heal`."""
        self.sides = {port: j for j, side in enumerate(sides) for port in side}

    def heal(self) -> None:
        self.sides = {}


@dataclass(frozen=True)
class SiteNames:
    """The names and addresses of one mission's sites; nothing is made by this class.

    Site k is namespace `sar<tag>s<k>` with TUN `rt<tag>s<k>` at `<base>.<k+1>`; the
    root namespace has `rt<tag>r` at `<base>.254`.
    """

    tag: str
    base: str
    count: int

    @classmethod
    def choose(cls, count: int, pid: int | None = None) -> SiteNames:
        """Names from our PID, moved past any namespace and any /24 already in use here."""
        if not 1 <= count <= MAX_SITES:
            raise ValueError(f"a mission has 1 to {MAX_SITES} sites, not {count}")
        pid = os.getpid() if pid is None else pid
        used_ns = _namespaces()
        used_nets = networks_in_use()
        tag = pid % 100000
        while any(n.startswith(f"sar{tag}s") for n in used_ns):
            tag = (tag + 1) % 100000
        for step in range(250):
            third = (pid + step) % 250
            net = ipaddress.IPv4Network(f"10.232.{third}.0/24")
            if not any(net.overlaps(u) for u in used_nets):
                return cls(str(tag), f"10.232.{third}", count)
        raise RadioError("no free /24 in 10.232.0.0/16 for the sites")

    def ns(self, k: int) -> str:
        return f"sar{self.tag}s{k}"

    def tun(self, k: int | None) -> str:
        return f"rt{self.tag}{'r' if k is None else f's{k}'}"

    def ip(self, k: int | None) -> str:
        """Site k's address; the root namespace's for None."""
        return f"{self.base}.{ROOT_HOST if k is None else k + 1}"

    def wrap(self, k: int, cmd: list[str]) -> list[str]:
        """Run `cmd` at site k."""
        return ["ip", "netns", "exec", self.ns(k), *cmd]

    def namespaces(self) -> list[str]:
        return [self.ns(k) for k in range(self.count)]


def _namespaces() -> set[str]:
    proc = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
    return {line.split()[0] for line in proc.stdout.splitlines() if line.strip()}


def _open_tun(name: str) -> int:
    fd = os.open("/dev/net/tun", os.O_RDWR | os.O_NONBLOCK)
    try:
        fcntl.ioctl(fd, TUNSETIFF, struct.pack("16sH", name.encode(), IFF_TUN | IFF_NO_PI))
    except OSError:
        os.close(fd)
        raise
    return fd


def build(names: SiteNames) -> list[int]:
    """Make every site's namespace and TUN, and the root's TUN; their fds, sites first.
    On failure, remove what was made."""
    fds: list[int] = []
    try:
        for k in range(names.count):
            ns, tun = names.ns(k), names.tun(k)
            ip("netns", "add", ns)
            fds.append(_open_tun(tun))
            ip("link", "set", tun, "netns", ns)
            ip("-n", ns, "addr", "add", f"{names.ip(k)}/24", "dev", tun)
            ip("-n", ns, "link", "set", tun, "up")
            ip("-n", ns, "link", "set", "lo", "up")
        fds.append(_open_tun(names.tun(None)))
        ip("addr", "add", f"{names.ip(None)}/24", "dev", names.tun(None))
        ip("link", "set", names.tun(None), "up")
    except (NetnsError, OSError) as exc:
        for fd in fds:
            os.close(fd)
        remove(names)
        raise RadioError(str(exc)) from exc
    return fds


def remove(names: SiteNames) -> None:
    """Remove the sites' namespaces (their TUNs go with the radio's fds)."""
    for ns in names.namespaces():
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def pids_in(names: SiteNames) -> list[int]:
    """Every process still running in one of the sites' namespaces."""
    out = []
    for ns in names.namespaces():
        proc = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True)
        out += [int(w) for w in proc.stdout.split() if w.isdigit()]
    return out


@dataclass
class Control:
    """The launcher's commands, read from stdin without blocking."""

    stream: IO[bytes]
    buf: bytes = b""
    closed: bool = False

    def read(self) -> list[str]:
        try:
            data = os.read(self.stream.fileno(), 4096)
        except BlockingIOError:
            return []
        if not data:
            self.closed = True
        self.buf += data
        *lines, self.buf = self.buf.split(b"\n")
        return [line.decode(errors="replace").strip() for line in lines if line.strip()]


def parse_sides(text: str) -> list[list[int]]:
    """`0,1|2` into [[0, 1], [2]]."""
    return [[int(p) for p in side.split(",") if p] for side in text.split("|")]


@dataclass
class Radio:
    """The running fabric: the TUNs, the packets in flight, the launcher's control line."""

    names: SiteNames
    fds: list[int]
    fab: Fabric
    control: Control
    deadline_s: float
    queue: list[tuple[float, int, int, bytes]] = field(default_factory=list)
    seq: int = 0
    stopping: bool = False
    orphaned_at: float | None = None
    last_poll: float = 0.0
    reason: str = "stop"

    def deliver_due(self, now: float) -> float:
        """Write out what is due; seconds until the next packet is (at most a poll)."""
        while self.queue and self.queue[0][0] <= now:
            _, _, port, pkt = heapq.heappop(self.queue)
            try:
                os.write(self.fds[port], pkt)
            except OSError:
                self.fab.counts["write_failed"] += 1
        return min(ORPHAN_POLL_S, max(0.0, self.queue[0][0] - now) if self.queue else 1e9)

    def read(self, fd: int, port: int) -> None:
        for _ in range(64):
            try:
                pkt = os.read(fd, 65535)
            except BlockingIOError:
                return
            for due, dst, out in self.fab.route(pkt, port, time.monotonic()):
                self.seq += 1
                heapq.heappush(self.queue, (due, self.seq, dst, out))

    def command(self, line: str) -> None:
        cmd, _, arg = line.partition(" ")
        if cmd == "split":
            self.fab.split(parse_sides(arg))
        elif cmd == "heal":
            self.fab.heal()
        elif cmd == "stop":
            self.stopping = True

    def orphan_done(self, now: float) -> bool:
        """Orphaned: whether the sites are empty, or the deadline passed (then kill the rest)."""
        if self.orphaned_at is None or now - self.last_poll < ORPHAN_POLL_S:
            return False
        self.last_poll = now
        left = pids_in(self.names)
        if not left:
            self.reason = "orphaned; the sites emptied"
            return True
        if now - self.orphaned_at > self.deadline_s:
            self.reason = f"orphaned; killed {len(left)} processes at the deadline"
            for pid in left:
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)
            return True
        return False

    def loop(self) -> None:
        ports = {fd: k for k, fd in enumerate(self.fds)}
        stdin = self.control.stream.fileno()
        sel = selectors.DefaultSelector()
        for fd in self.fds:
            sel.register(fd, selectors.EVENT_READ)
        sel.register(stdin, selectors.EVENT_READ)
        while not self.stopping:
            wait = self.deliver_due(time.monotonic())
            for key, _ in sel.select(wait):
                if key.fd != stdin:
                    self.read(key.fd, ports[key.fd])
                    continue
                for line in self.control.read():
                    self.command(line)
                if self.control.closed:
                    sel.unregister(stdin)
                    self.orphaned_at = time.monotonic()
                    self.fab.heal()
            if self.orphan_done(time.monotonic()):
                return


def run(names: SiteNames, impair: Impairment, seed: int, deadline_s: float) -> int:
    """Build the sites, say `ready` on stdout, carry packets until told to stop (or orphaned
    and the sites empty); remove the namespaces; print the counts as a JSON line on stderr."""
    fds = build(names)
    addresses = {ipaddress.IPv4Address(names.ip(k)).packed: k for k in range(names.count)}
    addresses[ipaddress.IPv4Address(names.ip(None)).packed] = names.count
    fab = Fabric(
        addresses,
        names.count,
        impair,
        random.Random(seed),
        radio_ip=ipaddress.IPv4Address(f"{names.base}.{RADIO_HOST}").packed,
    )
    os.set_blocking(sys.stdin.fileno(), False)
    radio = Radio(names, fds, fab, Control(sys.stdin.buffer), deadline_s)

    def on_signal(signum: int, frame: object) -> None:
        radio.stopping = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    print(json.dumps({"ready": names.namespaces()}), flush=True)
    try:
        radio.loop()
    finally:
        for fd in fds:
            os.close(fd)
        remove(names)
    doc = {
        "radio": dict(sorted(fab.counts.items())),
        "link": impair.doc(),
        "exit": radio.reason,
        "cpu_s": round(time.process_time(), 3),
    }
    print(json.dumps(doc), file=sys.stderr, flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m agents.network.radio", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--tag", required=True)
    ap.add_argument("--base", required=True, help="the sites' /24, as A.B.C")
    ap.add_argument("--sites", type=int, required=True)
    ap.add_argument("--link", default="", help="netem words for the links between sites")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--deadline", type=float, default=600.0, help="orphaned: wall s to wait")
    args = ap.parse_args(argv)
    try:
        impair = Impairment.parse(args.link)
        return run(SiteNames(args.tag, args.base, args.sites), impair, args.seed, args.deadline)
    except (RadioError, ValueError) as exc:
        print(f"radio: error: {exc}", file=sys.stderr, flush=True)
        return 1


if __name__ == "__main__":
    sys.exit(main())
