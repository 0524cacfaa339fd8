"""The launcher's plan, without processes: the routers, their links, and each client's routers."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import pytest

from agents.topology import MeshOptions, MeshPlan, moved, placed, plan


@dataclass(frozen=True)
class Ns:
    root_ip: str
    ns_ip: str


def team(n_uav: int, n_surv: int = 0, n_obs: int = 0) -> list[tuple[str, str]]:
    return (
        [("uav", f"uav{i + 1}") for i in range(n_uav)]
        + [("survivor", f"s{i + 1}") for i in range(n_surv)]
        + [("observer", f"obs{i + 1}") for i in range(n_obs)]
    )


def make(agents: list[tuple[str, str]], opts: MeshOptions | None = None) -> MeshPlan:
    counter = itertools.count(7000)
    return plan(agents, opts or MeshOptions(), lambda: next(counter))


def test_two_linked_routers_and_every_agent_a_client_of_both() -> None:
    mesh = make(team(3, 1, 1))
    r1, r2 = mesh.routers
    assert (r1.ident, r2.ident) == ("router1", "router2")
    assert r1.listen == ("tcp/127.0.0.1:7000",) and r2.listen == ("tcp/127.0.0.1:7001",)
    # One dialler per router pair: the later one.
    assert r1.dial == () and r2.dial == r1.listen
    ids = [p.ident for p in mesh.agents]
    assert ids == ["uav1", "uav2", "uav3", "s1", "obs1", "recorder"]
    eps = set(mesh.router_endpoints())
    for p in mesh.agents:
        assert p.listen == () and set(p.dial) == eps, p
    # Clients take turns at which router they try first.
    firsts = [p.dial[0] for p in mesh.agents]
    assert firsts == [r1.listen[0], r2.listen[0]] * 3
    assert set(mesh.router_endpoints()) == eps
    assert mesh.noise is None


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_each_router_dials_every_earlier_one(n: int) -> None:
    mesh = make(team(2), MeshOptions(routers=n))
    eps = [r.listen[0] for r in mesh.routers]
    assert len(set(eps)) == n
    for j, r in enumerate(mesh.routers):
        assert r.dial == tuple(eps[:j])


def test_no_routers_is_an_error() -> None:
    with pytest.raises(ValueError, match="router"):
        make(team(1), MeshOptions(routers=0))


def test_external_agents_get_no_place_and_extra_endpoints_go_to_the_routers() -> None:
    opts = MeshOptions(
        external=frozenset({"uav2", "obs1"}),
        connect=("tcp/10.0.0.9:7447",),
        listen=("tcp/0.0.0.0:7447",),
    )
    mesh = make(team(3, 0, 1), opts)
    assert [p.ident for p in mesh.agents] == ["uav1", "uav3", "recorder"]
    assert placed(team(3, 0, 1), opts) == ["uav1", "uav3", "recorder"]
    r1, r2 = mesh.routers
    # Remote agents dial the first router's extra listener; our routers dial remote ones.
    assert r1.listen[1:] == ("tcp/0.0.0.0:7447",) and r2.listen[1:] == ()
    assert r1.dial == ("tcp/10.0.0.9:7447",)
    assert r2.dial == (r1.listen[0], "tcp/10.0.0.9:7447")


def test_tls_noise_and_no_recorder() -> None:
    mesh = make(team(2, 1), MeshOptions(proto="tls", noise=True, record=False))
    assert all(ep.startswith("tls/") for ep in mesh.router_endpoints())
    assert [p.ident for p in mesh.agents] == ["uav1", "uav2", "s1"]
    assert mesh.noise is not None
    assert set(mesh.noise.dial) == set(mesh.router_endpoints())


def test_a_cut_agent_lists_router_listeners_on_its_veth() -> None:
    ns = Ns("10.201.0.1", "10.201.0.2")
    mesh = make(team(3, 1), MeshOptions(cut={"uav2": ns}))
    cut = mesh.place("uav2")
    assert cut.ns == ns
    assert len(cut.dial) == 2 and all(ep.startswith("tcp/10.201.0.1:") for ep in cut.dial)
    # Each router listens on the veth's root side, once.
    for r in mesh.routers:
        assert len([e for e in r.listen if e in cut.dial]) == 1
    for p in mesh.agents:
        if p.ident != "uav2":
            assert p.ns is None and not set(p.dial) & set(cut.dial)
    listeners = [e for r in mesh.routers for e in r.listen]
    assert len(set(listeners)) == len(listeners)


def test_moved_puts_a_router_on_a_new_port_for_everyone() -> None:
    mesh = make(team(2, 1), MeshOptions(noise=True))
    old = mesh.place("router1").listen[0]
    again = moved(mesh, "router1", 9999)
    new = "tcp/127.0.0.1:9999"
    assert again.place("router1").listen[0] == new
    assert again.place("router2").dial == (new,)
    for p in (*again.agents, again.noise):
        assert p is not None and new in p.dial and old not in p.dial
    assert new in again.router_endpoints() and old not in again.router_endpoints()
