"""A viewer that is slow or vanishes must never slow the mission.

`swarm launch --view` at time scale 10, run to a fixed end (`stop_early = false`), with a
Foxglove client that subscribes to every channel and then stops reading, or one that
vanishes (TCP reset, no close handshake) mid-mission. Meanwhile a healthy client keeps
reading. Judged against the same mission without a viewer: the same finds at about the
same sim times, the same end, the UAVs' poses as regular in sim time as without; the
viewer keeps serving (a client that joins mid-stall gets serverInfo and the whole scene
at once), does not spin after the reset, is not reported dead and stops cleanly.

A client that only stops reading does not, by itself, hold the server up within a
mission's span: its own buffers are small, but the server's kernel send buffer grows by
autotuning up to net.ipv4.tcp_wmem's maximum (4 MiB here; measured 3.9 MB), which takes
this mission (about 25 kB/s to a client of every channel) minutes to fill. So the healthy
client floods it: each (re)subscription makes the viewer send the whole scene (28 kB) to
every /scene subscriber, the stalled one included. Once more than the kernel can hold has
been sent to it, and then more than twice the per-client backlog (512 messages), the
server's writer for it is blocked and its backlog has overflowed: what it reads when it
resumes shows the hole where the oldest were dropped.
"""

from __future__ import annotations

import socket
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import ExitStack
from functools import partial
from pathlib import Path

import pytest
from websockets.exceptions import ConnectionClosed

from agents.process.viewer import BACKLOG
from agents.runtime.node import free_port
from bench.procstat import cpu_seconds
from swarm.wire.keys import Keys
from tests.foxglove_ws import FoxgloveClient, Received
from tests.integration.conftest import copy_scenario, pid_of

from .conftest import POSE_S, TIME_SCALE, Live, Run, ends_at, launch

UAVS = ["uav1", "uav2", "uav3", "uav4", "uav5"]
# Whether the sweep finds s4 is a coin toss (tests/faults/conftest.py), so it is left out.
# Not killed at t=0 (HIDE_S4) as elsewhere: that fault fires before the epoch, and its
# launcher Event then sometimes reaches the recorder before the Start does and is refused
# as "early" (seen once in eight runs here: summary dropped {'recorder': {'early': 1}}).
NO_S4 = {'[[survivors]]\nid = "s4"\nstart = [15.0, 5.0]\nbearing_deg = 90.0\nspeed = 0.5\n\n': ""}
# Sim s: the UAVs are all done by about t=40; the stall and its checks take about 20 s
# wall (200 s sim) after the epoch on a quiet machine, and more under a full `make test`
# (once over 30 s: the mission ended, and the viewer with it, before the checks were done).
END = 600.0
SETUP_S = 120.0
AT_ONCE_S = 2.0
DERIVED = ["/scene", "/survivors", "/mission", "/log"]
# Sim s: the last find (s2) is at about t=23.6.
T_FLOOD_S = 25.0
# t_found may move this much between runs (sim s). Measured without a viewer at time scale
# 10 (nineteen runs: five with s4 killed at t=0, four without s4, ten baselines of this
# file): s1, s2, s3, s5 found by uav1, uav2, uav3, uav5 every time, t_found spreading by
# 0.37 (s1 14.10..14.47), 0.03 (s2 23.586..23.615), 0.41 (s3 6.28..6.69) and 0.29 (s5
# 6.88..7.17); coverage 0.3..0.305 (two cells); wall time 32.7..33.6 s. Eighteen runs with
# a stalled or vanished client spread about as wide: s1 14.11..14.67, s2 23.586..23.611,
# s3 6.26..6.72, s5 6.90..7.35, coverage 0.295..0.305 (0.29 for a baseline at e9adea3,
# whose UAVs start their plans after the team query). 0.75 s is 1.8 times the largest
# spread without a viewer (a pose period is 1 sim s here).
T_FOUND_TOL_S = 0.75
COVERAGE_TOL = 0.01
# The stalled client: a small kernel receive buffer, one frame in websockets' queue, no
# pings (a ping's pong would go unread and websockets would close the connection).
STALL_RCVBUF = 4096
WS_READ_CHUNK = 65536  # websockets' sync client reads the socket in chunks this big
MAX_FRAME = 65536  # more than any one message of this mission (a whole scene is 28 kB)


def url(port: int) -> str:
    return f"ws://127.0.0.1:{port}"


def wmem_max() -> int:
    """The most the kernel lets a TCP socket's send buffer grow to by autotuning."""
    return int(Path("/proc/sys/net/ipv4/tcp_wmem").read_text().split()[2])


def server_tx_queue(server_port: int, client_port: int) -> tuple[str, int] | None:
    """(state, bytes queued unacknowledged) of the server's end of one loopback connection,
    from /proc/net/tcp; None once the kernel has no such socket."""
    want = (f"0100007F:{server_port:04X}", f"0100007F:{client_port:04X}")
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        f = line.split()
        if (f[1], f[2]) == want:
            return f[3], int(f[4].split(":")[0], 16)
    return None


def viewer_pid(mission: str) -> int:
    pid = pid_of(mission, "viewer")
    assert pid is not None, f"no viewer process of {mission}"
    return pid


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("view_scenario")
    return copy_scenario(tmp, "paper_5uav.toml", {**ends_at(END), **NO_S4}, "view_faults")


@pytest.fixture(scope="module")
def baseline(scenario: Path, tmp_path_factory: pytest.TempPathFactory) -> Run:
    """The same mission without a viewer."""
    run = launch(scenario, tmp_path_factory.mktemp("view_base"), "view_base")
    print_run("without a viewer", run)
    return run


def print_run(title: str, run: Run) -> None:
    d = run.doc
    found = " ".join(f"{s['id']}:{s['found_by']}@{s['t_found']}" for s in d["survivors"])
    print(
        f"\n[{title}] {d['end_reason']} at t={d['sim_time']} sim, {d['wall_time']} s wall, "
        f"coverage {d['coverage']}, max pose gap {max_pose_gap(run):.2f} sim s: {found}"
    )


def max_pose_gap(run: Run) -> float:
    """The longest sim-time gap between two consecutive recorded poses of any UAV while
    the mission ran: a UAV held up (by CPU, by a blocked bus) shows as a gap."""
    gaps = []
    for u in UAVS:
        ts = [p.t for p in run.poses(u) if 0.0 < p.t < END]
        gaps += [b - a for a, b in zip(ts, ts[1:], strict=False)]
    return max(gaps)


def pose_count(run: Run, uav: str) -> int:
    return sum(1 for p in run.poses(uav) if 0.0 < p.t < END)


def assert_unslowed(run: Run, base: Run) -> None:
    """Same outcome as without a viewer; the UAVs as regular in sim time; the viewer
    neither reported dead nor killed at the end (its log says it stopped)."""
    d, b = run.doc, base.doc
    assert d["end_reason"] == b["end_reason"] == "timeout", (d["end_reason"], b["end_reason"])
    assert d["sim_time"] == b["sim_time"] == END
    rows = {s["id"]: (s["found"], s["found_by"], s["alerted"]) for s in d["survivors"]}
    want = {s["id"]: (s["found"], s["found_by"], s["alerted"]) for s in b["survivors"]}
    assert rows == want, (d["survivors"], b["survivors"])
    for x, y in zip(d["survivors"], b["survivors"], strict=True):
        if x["found"]:
            assert abs(x["t_found"] - y["t_found"]) <= T_FOUND_TOL_S, (x, y)
    # The summary rounds coverage: 0.3 - 0.29 is a hair over 0.01 in floating point.
    gap = abs(d["coverage"] - b["coverage"])
    assert gap <= COVERAGE_TOL + 1e-9, (d["coverage"], b["coverage"])
    assert all(u["alive"] for u in d["uavs"]), d["uavs"]
    assert d["partition_changes"] and all(p["members"] == UAVS for p in d["partition_changes"]), d[
        "partition_changes"
    ]
    assert d["dropped"] == b["dropped"] == {}, d["dropped"]
    # A pose every POSE_S wall s (1 sim s here; measured without a viewer: 299..301 per UAV
    # in 300 s, the longest gap 1.5..2.0 s): a UAV held up would send fewer, further apart.
    period = POSE_S * TIME_SCALE
    assert max_pose_gap(run) <= max(3 * period, max_pose_gap(base) + period), max_pose_gap(run)
    for u in UAVS:
        n, n0 = pose_count(run, u), pose_count(base, u)
        assert n >= 0.97 * n0, (u, n, n0)
    # A wall budget only against gross slowness: this machine is noisy.
    assert d["wall_time"] <= 1.5 * b["wall_time"] + 10.0, (d["wall_time"], b["wall_time"])
    assert "viewer died" not in run.stdout, run.stdout
    assert "live view died" not in run.stdout, run.stdout
    logs = list((run_dir(run) / "logs").glob(f"{d['mission']}-*/viewer.log"))
    assert len(logs) == 1, logs
    text = logs[0].read_text()
    assert "viewer: stopped" in text, text[-2000:]
    assert "Traceback" not in text and "panicked" not in text, text[-2000:]


def run_dir(run: Run) -> Path:
    return Path(run.doc["recording"]).parent


def check_joiner(port: int, mission: str, now_ns: int) -> float:
    """A client that connects now gets serverInfo and, once it subscribes, the whole scene
    at once, stamped no earlier than `now_ns`; how long that took (wall s)."""
    t0 = time.monotonic()
    with FoxgloveClient.connect(url(port), 10.0) as c:
        assert c.server_info is not None and mission in c.server_info["name"], c.server_info
        c.wait_topics(DERIVED, AT_ONCE_S)
        c.subscribe(["/scene"])
        c.wait_for(lambda c: bool(c.received("/scene")), AT_ONCE_S)
        first = c.received("/scene")[0]
        doc = first.json()
        assert any(d["type"] == 1 for d in doc["deletions"]), doc["deletions"]
        assert {f"uav/{u}" for u in UAVS} <= {e["id"] for e in doc["entities"]}
        assert first.log_time_ns >= now_ns, (first.log_time_ns, now_ns)
    return time.monotonic() - t0


class Flood:
    """The healthy client's part: it reads everything, and while flooding, (re)subscribes
    to one channel over and over, each time waiting for the whole scene that this makes
    the viewer send to every /scene subscriber."""

    def __init__(self, client: FoxgloveClient, toggle: str) -> None:
        self.c = client
        self.toggle = toggle
        self.rounds = 0

    def _scene_since(self, k: int, _: FoxgloveClient) -> bool:
        return any(b'"id":"area"' in m.payload for m in self.c.received("/scene", k))

    def run(self, done: Iterator[bool], timeout_s: float) -> None:
        """Flood until `next(done)` is true (asked after each round)."""
        deadline = time.monotonic() + timeout_s
        while not next(done):
            assert time.monotonic() < deadline, f"flood not done in {timeout_s:g} s"
            sid = self.c.subscribe([self.toggle])[self.toggle]
            self.c.wait_for(partial(self._scene_since, len(self.c.messages)), 10.0)
            self.c.unsubscribe([sid])
            self.rounds += 1


Mark = tuple[Counter[str], Counter[str]]


def mark(c: FoxgloveClient) -> Mark:
    """What `c` has received so far: (frames, bytes) by topic."""
    return Counter(c.frames), Counter(c.frame_bytes)


def sent_to(c: FoxgloveClient, topics: set[str], since: Mark) -> tuple[int, int]:
    """(frames, bytes) `c` got on `topics` since `since`."""
    frames = sum(c.frames[t] - since[0][t] for t in topics)
    data = sum(c.frame_bytes[t] - since[1][t] for t in topics)
    return frames, data


def log_times(msgs: list[Received]) -> list[int]:
    return [m.log_time_ns for m in msgs]


def test_stalled_client_does_not_slow_the_mission(
    scenario: Path, baseline: Run, tmp_path: Path
) -> None:
    port = free_port()
    view = ("--view", f"127.0.0.1:{port}")
    with Live(scenario, tmp_path, "view_stall", *view) as live, ExitStack() as clients:
        mission = live.mission
        keys = Keys(mission)
        pose = keys.pose("uav1")
        healthy = clients.enter_context(FoxgloveClient.connect(url(port), SETUP_S))
        healthy.wait_topics([*DERIVED, *(keys.pose(u) for u in UAVS)], SETUP_S)
        topics = sorted(healthy.topics())
        toggle = keys.alive("router", "router1")
        assert toggle in topics, topics
        # The healthy client subscribes first: whatever the stalled one gets, it gets too.
        healthy.subscribe([t for t in topics if t != toggle])
        stalled = clients.enter_context(
            FoxgloveClient.connect(url(port), 10.0, max_queue=1, rcvbuf=STALL_RCVBUF, ping=False)
        )
        stalled.wait_topics(topics, AT_ONCE_S)
        stalled.subscribe(topics)
        # From here on the stalled client never reads, until it resumes below.
        t_stall = time.monotonic()
        since = mark(healthy)
        theirs = set(topics) - {toggle}
        rcvbuf = stalled.sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        # What the TCP connection and the stalled client's websockets can hold at most.
        holds = wmem_max() + 2 * rcvbuf + WS_READ_CHUNK + 2 * MAX_FRAME
        state: dict[str, int] = {}

        def overflowed() -> Iterator[bool]:
            while True:
                frames, data = sent_to(healthy, theirs, since)
                if data >= holds and "full" not in state:
                    state["full"] = frames
                yield "full" in state and frames - state["full"] >= 2 * BACKLOG

        # It stalls through the search with what the mission sends; the flood (and the CPU
        # this test's own clients then take) waits until every find is made.
        healthy.wait_for(lambda c: (c.server_time_ns or 0) >= T_FLOOD_S * 1e9, SETUP_S)
        flood = Flood(healthy, toggle)
        flood.run(overflowed(), 60.0)
        frames, data = sent_to(healthy, theirs, since)
        tcp = server_tx_queue(port, stalled.sock.getsockname()[1])
        print(
            f"\nstalled for {time.monotonic() - t_stall:.1f} s wall: {flood.rounds} flood "
            f"rounds; sent it {frames} messages, {data / 1e6:.2f} MB (TCP holds <= "
            f"{holds / 1e6:.2f} MB); server socket (state, Send-Q) {tcp}"
        )
        # Backpressure reached the server: its socket still holds megabytes for the client.
        assert tcp is not None and tcp[0] == "01", tcp  # ESTABLISHED
        assert tcp[1] >= 1_000_000, tcp
        # While stalled: a newcomer is served at once, and nobody says the viewer died.
        took = check_joiner(port, mission, healthy.received("/scene")[-1].log_time_ns)
        print(f"a client joining mid-stall had the whole scene {took:.2f} s after connecting")
        assert not any("viewer died" in line for line in live.lines), live.lines
        # The stalled client reads again. Either it is still connected and catches up (to
        # what the healthy one had at this moment), having lost the oldest part of its
        # backlog; or, if the stall outlasted the server's control backlog too (the server
        # time goes there, once per viewer loop), the server dropped it and said why.
        last = healthy.received(pose)[-1].log_time_ns
        try:
            stalled.wait_for(lambda c: any(m.log_time_ns >= last for m in c.received(pose)), 60.0)
            cut = ""
        except ConnectionClosed as exc:
            cut = f"the server closed it ({exc}) after statuses {stalled.statuses}"
        got = log_times(stalled.received(pose))
        # Its first pose is the latest one, sent again as it subscribed.
        ref = [t for t in log_times(healthy.received(pose)) if got[0] <= t <= last]
        missing = sorted(set(ref) - set(got))
        print(
            f"resumed: uav1 poses: it got {len(got)}, the healthy client {len(ref)}; "
            f"{len(missing)} never came ({stalled.frames.total()} messages in all); "
            f"{cut or 'still connected'}"
        )
        assert set(got) - set(ref) <= {t for t in got if t > last}, "poses from nowhere"
        assert len(missing) >= 10, (len(got), len(ref))
        if cut:
            said = [st.get("message", "") for st in stalled.statuses]
            assert any("message backlog" in m for m in said), cut
        else:
            # The hole is in the middle: it kept the oldest (in TCP), the newest (backlog).
            assert got[0] < missing[0] < missing[-1] < got[-1], (got[:3], missing[-3:], got[-3:])
        stalled.close()
        healthy.close()
        run = live.finish()
    print_run("stalled client", run)
    assert_unslowed(run, baseline)


def test_vanished_client_does_not_slow_the_mission(
    scenario: Path, baseline: Run, tmp_path: Path
) -> None:
    port = free_port()
    view = ("--view", f"127.0.0.1:{port}")
    with Live(scenario, tmp_path, "view_gone", *view) as live, ExitStack() as clients:
        mission = live.mission
        keys = Keys(mission)
        healthy = clients.enter_context(FoxgloveClient.connect(url(port), SETUP_S))
        healthy.wait_topics([*DERIVED, *(keys.pose(u) for u in UAVS)], SETUP_S)
        topics = sorted(healthy.topics())
        healthy.subscribe(topics)
        pid = viewer_pid(mission)
        gone = clients.enter_context(
            FoxgloveClient.connect(url(port), 10.0, max_queue=1, rcvbuf=STALL_RCVBUF, ping=False)
        )
        gone.wait_topics(topics, AT_ONCE_S)
        gone.subscribe(topics)
        its_port = gone.sock.getsockname()[1]
        # It stops reading with a backlog building up (the healthy client sees what it is
        # sent), then vanishes: a TCP reset, no close handshake.
        since = mark(healthy)
        healthy.wait_for(lambda c: sent_to(c, set(topics), since)[0] >= 2 * BACKLOG, 30.0)
        before = server_tx_queue(port, its_port)
        # Its CPU over the same stretch of the healthy client's reading, before and after.
        span = 2 * BACKLOG
        c0, w0 = cpu_seconds(pid), time.monotonic()
        since = mark(healthy)
        healthy.wait_for(lambda c: sent_to(c, set(topics), since)[0] >= span, 30.0)
        c1, w1 = cpu_seconds(pid), time.monotonic()
        gone.abort()
        since = mark(healthy)
        healthy.wait_for(lambda c: sent_to(c, set(topics), since)[0] >= span, 30.0)
        c2, w2 = cpu_seconds(pid), time.monotonic()
        busy = ((c1 - c0) / (w1 - w0), (c2 - c1) / (w2 - w1))
        after = server_tx_queue(port, its_port)
        print(
            f"\nserver socket before the reset {before}, after {after}; viewer CPU "
            f"{busy[0]:.0%} before, {busy[1]:.0%} after the reset"
        )
        assert before is not None and before[1] > 0, before
        assert after is None, after  # the reset closed the server's end
        # A server spinning on the dead socket would take a core.
        assert busy[1] <= max(2.0 * busy[0], 0.25), busy
        took = check_joiner(port, mission, healthy.received("/scene")[-1].log_time_ns)
        print(f"a client joining after the reset had the whole scene {took:.2f} s after connecting")
        assert not any("viewer died" in line for line in live.lines), live.lines
        healthy.close()
        run = live.finish()
    print_run("vanished client", run)
    assert_unslowed(run, baseline)
