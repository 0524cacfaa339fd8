"""Cut a UAV's network through its own namespace: split brain while cut, convergence after."""

from __future__ import annotations

import ipaddress
import os
import subprocess
from pathlib import Path

import pytest

from agents.network.netns import CutNet, NetnsError
from tests.integration.conftest import LAUNCH

from .conftest import (
    EXPIRY_SEEN_S,
    HEAL_SEEN_S,
    LEASE_S,
    RESUME,
    TIME_SCALE,
    Live,
    assert_agreement,
    assert_timeout_end,
    ends_at,
    print_common,
)

UAVS = ["uav1", "uav2", "uav3", "uav4", "uav5"]
CUT_AT = 10.0
CUT_S = 3.0
# All five have swept everything by about t=130; the heal comes at about t=40.
CUT_END = 200.0


@pytest.mark.skipif(os.geteuid() != 0, reason="network namespaces need root")
def test_cut_uav_splits_then_converges(tmp_path: Path, scenario_copy) -> None:  # type: ignore[no-untyped-def]
    """uav3's veth is down for 3 s wall: its link really was down and it unheard (though it
    ran on), the other four lost it within two leases and split its cell, uav3 judged nobody,
    and after the heal all five agree again and the sweep completes."""
    assert CUT_S > EXPIRY_SEEN_S, (CUT_S, EXPIRY_SEEN_S)
    path = scenario_copy("paper_5uav.toml", {**RESUME, **ends_at(CUT_END)}, stem="cut5")
    with Live(path, tmp_path, "fault_cut", "--cut", f"uav3@{CUT_AT:g}+{CUT_S:g}") as live:
        live.watch("uav3")
        ns = live.watch_link("uav3")
        run = live.finish()
    print_common(run, f"cut uav3@{CUT_AT:g}+{CUT_S:g}")
    fault = run.fault("cut uav3")
    heal = run.fault("resume uav3")
    t0, t1 = fault.message.t, heal.message.t
    link = run.process("uav3:link")
    proc = run.process("uav3")
    downs = [t for t, v in link if t >= t0 and v == "down"]
    cut = run.convergence("cut uav3")
    back = run.convergence("resume uav3")
    lost = run.reactions("uav3", "lost", fault)
    seen_back = run.reactions("uav3", "back", heal)
    print(
        f"  cut t={t0:.1f} (link down t={downs[0] if downs else None}), heal t={t1:.1f}; "
        f"lost=uav3 after {lost} sim s; back=uav3 after {seen_back} sim s; others "
        f"re-partitioned in {cut['converged_s']} s wall, all five agreed {back['converged_s']} s "
        f"wall after the heal; namespace {ns}"
    )

    faults = [(f["kind"], f["agent"], f["duration"]) for f in run.doc["faults"]]
    assert faults == [("cut", "uav3", CUT_S)], run.doc["faults"]
    assert_timeout_end(run, CUT_END)
    # The link was up before the cut, down within half a lease of it and all along until the
    # heal (never unobserved for half a lease), and up again after it.
    assert [v for t, v in link if t < t0][-1:] == ["up"], link[:3]
    assert downs and downs[0] - t0 <= 0.5 * LEASE_S * TIME_SCALE, (t0, downs[:1])
    during = [(t, v) for t, v in link if downs[0] <= t < t1]
    times = [downs[0]] + [t for t, _ in during] + [t1]
    blind = max(b - a for a, b in zip(times, times[1:], strict=False))
    assert blind <= 0.5 * LEASE_S * TIME_SCALE, f"link unobserved for {blind:.2f} sim s"
    assert {v for _, v in during} == {"down"}, sorted({v for _, v in during})
    assert "up" in [v for t, v in link if t >= t1], link[-3:]
    # A cut stops no process: uav3 ran all along, in its own namespace, and was not heard.
    assert proc and all(v not in ("T", "t", "Z", "gone") for t, v in proc if t < t1), proc[:3]
    heard = run.said("uav3", downs[0], t1)
    assert not heard, f"uav3 was heard through its cut link: {heard[0].message}"
    # The others lost it when its lease ran out, and got it back once it was linked again.
    assert set(lost) == set(UAVS) - {"uav3"}, f"lost=uav3 seen by {sorted(lost)}"
    assert max(lost.values()) <= EXPIRY_SEEN_S * TIME_SCALE, lost
    assert cut["members"] == ["uav1", "uav2", "uav4", "uav5"]
    assert cut["converged_s"] is not None and cut["converged_s"] <= EXPIRY_SEEN_S, cut
    assert set(seen_back) == set(UAVS) - {"uav3"}, f"back=uav3 seen by {sorted(seen_back)}"
    assert max(seen_back.values()) <= EXPIRY_SEEN_S * TIME_SCALE, seen_back
    assert back["members"] == UAVS
    assert back["converged_s"] is not None and back["converged_s"] <= HEAL_SEEN_S, back
    # The cut-off UAV knows its own link dropped: it judges nobody until it is back, and
    # goes on with its own cell while the others cover it too.
    logs = Path(run.doc["recording"]).parent / "logs"
    log = next(logs.glob(f"{run.doc['mission']}-*/uav3.log")).read_text()
    assert "lost=" not in log and "repartition" not in log, log
    assert not run.changes("uav3"), run.changes("uav3")[0].message
    assert all(u["alive"] for u in run.doc["uavs"])
    assert run.doc["coverage"] == 1.0
    alerted = {s["id"]: s["found"] for s in run.doc["survivors"] if s["alerted"]}
    assert alerted == {"s1": True, "s3": True, "s5": True}, alerted
    assert_agreement(run, UAVS)
    # The launcher removed the namespace and its veth pair.
    assert not (Path("/run/netns") / ns).exists(), ns
    assert not Path(f"/sys/class/net/vs{ns.removeprefix('sar')}").exists(), ns


def test_cut_without_root_exits_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from swarm_cli.main import main

    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    rc = main(
        ["launch", str(LAUNCH / "paper_3uav.toml"), "--out", str(tmp_path), "--cut", "uav1@5+2"]
    )
    assert rc == 2
    assert "--cut needs root" in capsys.readouterr().err


@pytest.mark.skipif(os.geteuid() != 0, reason="network namespaces need root")
def test_a_cut_namespace_never_shares_a_subnet() -> None:
    """A /30 in use here (another launch's veth, or one a killed launch left) is never taken
    again: sharing one, the root namespace routes one namespace's traffic into the other's
    veth once a cut is healed, and that agent never links again."""
    first = CutNet.named(0)
    taken = ipaddress.IPv4Network(f"{first.root_ip}/30", strict=False)
    dummy = f"sdum{os.getpid() % 100000}"
    peer = ["peer", "name", f"sdup{os.getpid() % 100000}"]
    subprocess.run(["ip", "link", "add", dummy, "type", "veth", *peer], check=True)
    try:
        subprocess.run(["ip", "addr", "add", f"{first.root_ip}/30", "dev", dummy], check=True)
        again = CutNet.named(0)
        print(f"\n{taken} taken by {dummy}: the namespace gets {again.root_ip}/30 instead")
        assert ipaddress.IPv4Network(f"{again.root_ip}/30", strict=False) != taken, again
        with pytest.raises(NetnsError, match="in use"):
            first.make()
        assert not (Path("/run/netns") / first.name).exists()
    finally:
        subprocess.run(["ip", "link", "del", dummy], check=True)
