"""The launcher's mesh plan, without processes: who listens where and who dials whom."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import pytest

from agents.topology import DIAL_FANOUT, MeshOptions, MeshPlan, Place, next_generation, placed, plan


@dataclass(frozen=True)
class Ns:
    root_ip: str
    ns_ip: str


def ports() -> itertools.count[int]:
    return itertools.count(7000)


def team(n_uav: int, n_surv: int = 0, n_obs: int = 0) -> list[tuple[str, str]]:
    return (
        [("uav", f"uav{i + 1}") for i in range(n_uav)]
        + [("survivor", f"s{i + 1}") for i in range(n_surv)]
        + [("observer", f"obs{i + 1}") for i in range(n_obs)]
    )


def make(agents: list[tuple[str, str]], opts: MeshOptions | None = None) -> MeshPlan:
    counter = ports()
    return plan(agents, opts or MeshOptions(), lambda: next(counter))


def who_dials(mesh: MeshPlan) -> dict[str, set[str]]:
    by_ep = {p.endpoint: p.ident for p in mesh.agents}
    return {p.ident: {by_ep[e] for e in p.dial if e in by_ep} for p in mesh.agents}


def test_who_dials_whom_in_a_small_mission() -> None:
    mesh = make(team(4, 2, 1))
    ids = [p.ident for p in mesh.agents]
    assert ids == ["uav1", "uav2", "uav3", "uav4", "s1", "s2", "obs1", "recorder"]
    # UAV ports come first, in roster order.
    assert [p.endpoint for p in mesh.agents[:4]] == [f"tcp/127.0.0.1:{7000 + k}" for k in range(4)]
    dials = who_dials(mesh)
    assert dials["uav1"] == set()
    assert dials["uav4"] == {"uav1", "uav2", "uav3"}
    assert dials["s1"] == {"uav2", "uav3", "uav4"}
    assert dials["s2"] == {"uav3", "uav4", "s1"}
    assert dials["obs1"] == {"uav4", "s1", "s2"}
    assert dials["recorder"] == {"uav1", "uav2", "uav3"}
    assert mesh.launcher_dial == tuple(p.endpoint for p in mesh.agents)
    assert mesh.noise is None


@pytest.mark.parametrize("n_uav", [1, 2, 3, 5, 8])
def test_each_uav_pair_has_exactly_one_dialler(n_uav: int) -> None:
    mesh = make(team(n_uav, 2, 3))
    dials = who_dials(mesh)
    uavs = [f"uav{i + 1}" for i in range(n_uav)]
    for a, b in itertools.combinations(uavs, 2):
        assert (b in dials[a]) + (a in dials[b]) == 1, (a, b)
        assert a in dials[b], "the later UAV dials the earlier one"


@pytest.mark.parametrize("secure", [False, True])
def test_nobody_dials_itself_and_endpoints_are_unique(secure: bool) -> None:
    opts = MeshOptions(
        proto="tls" if secure else "tcp", noise=True, cut={"s1": Ns("10.0.0.1", "10.0.0.2")}
    )
    mesh = make(team(5, 3, 4), opts)
    for p in mesh.agents:
        assert p.endpoint not in p.dial
        assert len(set(p.dial)) == len(p.dial)
    assert mesh.noise is not None
    listeners = [p.endpoint for p in mesh.agents] + [mesh.noise.endpoint]
    listeners += [*mesh.launcher_listen, *(e for p in mesh.agents for e in p.listen_extra)]
    assert len(set(listeners)) == len(listeners)
    proto = "tls/" if secure else "tcp/"
    assert all(p.endpoint.startswith(proto) for p in mesh.agents)


def test_fanout_bounds_what_non_uavs_dial() -> None:
    mesh = make(team(2, 6, 6))
    for p in mesh.agents:
        if p.kind != "uav":
            assert len(p.dial) <= DIAL_FANOUT


def test_external_agents_get_no_place_and_nobody_dials_them() -> None:
    opts = MeshOptions(external=frozenset({"uav2", "obs1"}))
    mesh = make(team(3, 1, 1), opts)
    assert [p.ident for p in mesh.agents] == ["uav1", "uav3", "s1", "recorder"]
    assert placed(team(3, 1, 1), opts) == ["uav1", "uav3", "s1", "recorder"]
    assert who_dials(mesh)["uav3"] == {"uav1"}


def test_extra_connect_endpoints_are_dialled_by_everyone() -> None:
    extra = ("tcp/10.9.9.9:7447",)
    mesh = make(team(3, 1), MeshOptions(connect=extra, noise=True))
    assert mesh.noise is not None
    for p in [*mesh.agents, mesh.noise]:
        assert p.dial[-1:] == extra
    assert mesh.launcher_dial[-1:] == extra


def test_recorder_and_noise_and_launcher() -> None:
    mesh = make(team(4, 1), MeshOptions(proto="tls", noise=True, listen=("tls/127.0.0.1:1",)))
    first = tuple(p.endpoint for p in mesh.agents[:DIAL_FANOUT])
    assert mesh.place("recorder").dial == first
    assert mesh.launcher_listen == ("tls/127.0.0.1:1",)
    assert mesh.noise is not None
    # No certificate for the intruder: plain TCP, dialling the launcher and the first three.
    assert mesh.noise.endpoint.startswith("tcp/")
    assert mesh.noise.dial == ("tls/127.0.0.1:1", *first)
    no_rec = make(team(2), MeshOptions(record=False))
    assert [p.ident for p in no_rec.agents] == ["uav1", "uav2"]
    assert no_rec.launcher_listen == ("tcp/127.0.0.1:7002",)


def test_a_cut_agent_lives_in_its_namespace_and_dials_root_side_listeners() -> None:
    ns = Ns("10.231.0.1", "10.231.0.2")
    mesh = make(team(4, 1), MeshOptions(cut={"uav2": ns}))
    cut = mesh.place("uav2")
    assert cut.ns is ns
    assert cut.endpoint.startswith("tcp/10.231.0.2:")
    # It dials uav1, the earlier UAV, through a listener uav1 opens on the veth's root side.
    assert cut.dial == cut.root_dial == mesh.place("uav1").listen_extra
    assert all(e.startswith("tcp/10.231.0.1:") for e in cut.dial)
    # The later UAVs, s1 and the recorder dial its namespace address, as they dialled it.
    for who in ("uav3", "uav4", "s1", "recorder"):
        assert cut.endpoint in mesh.place(who).dial, who
        assert mesh.place(who).listen_extra == ()
    assert cut.endpoint in mesh.launcher_dial


@pytest.mark.parametrize("cut_ids", [("uav1",), ("uav3",), ("uav5",), ("uav2", "s1")])
def test_a_cut_keeps_every_link_with_one_dialler_each(cut_ids: tuple[str, ...]) -> None:
    """Every pair that had a link without the cut has one with it, dialled from one side,
    on an address the dialler can reach (a cut agent reaches only its veth's root side)."""
    nets = {c: Ns(f"10.231.{k}.1", f"10.231.{k}.2") for k, c in enumerate(cut_ids)}
    plain = who_dials(make(team(5, 2, 2)))
    mesh = make(team(5, 2, 2), MeshOptions(noise=True, cut=nets))
    owner = {p.endpoint: p.ident for p in mesh.agents}
    owner |= {e: p.ident for p in mesh.agents for e in p.listen_extra}
    for p in mesh.agents:
        if p.ident in nets:
            assert all(e.startswith(f"tcp/{nets[p.ident].root_ip}:") for e in p.dial)
        got = {owner[e] for e in p.dial if e in owner}
        want = {d for d in plain[p.ident] if not (d in nets and p.ident in nets)}
        assert got == want, p.ident
    dials = who_dials(mesh) | {
        p.ident: {owner[e] for e in p.dial if e in owner} for p in mesh.agents
    }
    for a, b in itertools.combinations([f"uav{i}" for i in range(1, 6)], 2):
        if not (a in nets and b in nets):
            assert (b in dials[a]) + (a in dials[b]) == 1, (a, b)
    assert mesh.noise is not None
    for c in nets:
        assert mesh.place(c).endpoint in mesh.noise.dial or c not in ("uav1", "uav2", "uav3")


def test_moved_gives_a_new_port_and_dials_the_live_peers() -> None:
    mesh = make(
        team(3), MeshOptions(connect=("tcp/10.9.9.9:1",), cut={"uav3": Ns("10.1.0.1", "10.1.0.2")})
    )
    p = mesh.place("uav1")
    alive = ["tcp/127.0.0.1:1", "tcp/127.0.0.1:2", "tcp/127.0.0.1:3", "tcp/127.0.0.1:4"]
    moved = mesh.moved(p, alive, 9999)
    assert moved == Place(
        "uav",
        "uav1",
        "tcp/127.0.0.1:9999",
        (*alive[:3], "tcp/10.9.9.9:1"),
        p.listen_extra,
        zid=p.zid,
    )
    cut = mesh.place("uav3")
    again = mesh.moved(cut, alive, 9998)
    assert again.endpoint == "tcp/10.1.0.2:9998"
    assert again.dial == cut.dial


def zkey(zid: str) -> bytes:
    """How Zenoh orders ids (checked against zenoh 1.10's greater-zid gossip): little-endian."""
    return int(zid, 16).to_bytes(16, "little")


@pytest.mark.parametrize("cut_ids", [(), ("uav3",), ("uav1", "s2")])
def test_every_dialler_has_the_greater_zenoh_id(cut_ids: tuple[str, ...]) -> None:
    """Gossip auto-connects from the greater id only: it then dials each pair from the side
    that dials it anyway, and no pair is ever dialled from both sides."""
    nets = {c: Ns(f"10.231.{k}.1", f"10.231.{k}.2") for k, c in enumerate(cut_ids)}
    mesh = make(team(5, 3, 3), MeshOptions(noise=True, cut=nets, salt=12345))
    owner = {p.endpoint: p for p in mesh.agents}
    owner |= {e: p for p in mesh.agents for e in p.listen_extra}
    zids = [p.zid for p in mesh.agents] + [mesh.launcher_zid]
    assert mesh.noise is not None
    zids.append(mesh.noise.zid)
    assert len(set(zids)) == len(zids) and all(z and not z.startswith("0") for z in zids)
    for p in [*mesh.agents, mesh.noise]:
        for e in p.dial:
            if e in owner:
                assert zkey(p.zid) > zkey(owner[e].zid), (p.ident, owner[e].ident)
    assert all(zkey(mesh.launcher_zid) > zkey(p.zid) for p in mesh.agents)
    assert zkey(mesh.noise.zid) > zkey(mesh.launcher_zid)


def test_a_restarted_process_keeps_its_place_in_the_order() -> None:
    mesh = make(team(3), MeshOptions(salt=7))
    a, b, c = (p.zid for p in mesh.agents[:3])
    again = next_generation(b)
    assert again != b
    assert zkey(a) < zkey(b) < zkey(again) < zkey(c)
    assert next_generation(again) != again
