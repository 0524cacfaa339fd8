"""The launcher's plan, without processes: the routers, their links, and each client's routers."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import pytest

from agents.launch.topology import MeshOptions, MeshPlan, SiteLayout, layout, moved, placed, plan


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


# --------------------------------------------------------------------------- sites

SITE_IDS = ("north", "east", "south")
SITE_ADDRS = ("10.232.7.1", "10.232.7.2", "10.232.7.3")


def over_sites(
    agents: list[tuple[str, str]],
    pinned: dict[str, str] | None = None,
    n: int = 3,
    **kw: object,
) -> MeshPlan:
    of = layout(SITE_IDS[:n], pinned or {}, agents)
    sites = SiteLayout(SITE_IDS[:n], SITE_ADDRS[:n], of)
    return make(agents, MeshOptions(sites=sites, **kw))  # type: ignore[arg-type]


def test_layout_takes_turns_kind_by_kind_and_puts_the_recorder_first() -> None:
    of = layout(("a", "b", "c"), {}, team(5, 2, 4))
    assert of == {
        "recorder": 0,
        "uav1": 0,
        "uav2": 1,
        "uav3": 2,
        "uav4": 0,
        "uav5": 1,
        # Each kind starts again at the first site, so each spreads over all of them.
        "s1": 0,
        "s2": 1,
        "obs1": 0,
        "obs2": 1,
        "obs3": 2,
        "obs4": 0,
    }


def test_layout_pins_agents_and_the_others_take_turns_around_them() -> None:
    of = layout(("a", "b", "c"), {"uav2": "c", "obs1": "b", "uav4": "a"}, team(4, 0, 2))
    assert of["uav2"] == 2 and of["obs1"] == 1 and of["uav4"] == 0
    # Pinned agents take no turn: uav1, uav3 are the first two unpinned UAVs.
    assert (of["uav1"], of["uav3"]) == (0, 1)
    assert of["obs2"] == 0
    assert of["recorder"] == 0


def test_layout_on_one_site_puts_everyone_there() -> None:
    assert set(layout(("only",), {}, team(3, 1, 1)).values()) == {0}


def test_sites_agents_at_lists_who_runs_there() -> None:
    sites = SiteLayout(("a", "b"), ("10.0.0.1", "10.0.0.2"), layout(("a", "b"), {}, team(3)))
    assert sorted(sites.agents_at(0)) == ["recorder", "uav1", "uav3"]
    assert sites.agents_at(1) == ["uav2"]


def test_a_plan_over_sites_runs_one_router_per_site_on_its_address() -> None:
    mesh = over_sites(team(4, 1, 1))
    assert [r.ident for r in mesh.routers] == ["router1", "router2", "router3"]
    for k, r in enumerate(mesh.routers):
        assert r.site == k
        assert len(r.listen) == 1 and r.listen[0].startswith(f"tcp/{SITE_ADDRS[k]}:")
        # Router k dials every router before it, and no other.
        assert r.dial == tuple(x.listen[0] for x in mesh.routers[:k])
    assert mesh.router_endpoints() == tuple(r.listen[0] for r in mesh.routers)
    assert len(set(mesh.router_endpoints())) == 3


@pytest.mark.parametrize("n", [1, 2, 3])
def test_a_plan_over_sites_has_as_many_routers_as_sites_whatever_routers_says(n: int) -> None:
    mesh = over_sites(team(3), n=n, routers=5)
    assert len(mesh.routers) == n


def test_each_client_dials_its_own_sites_router_first_and_the_others_after() -> None:
    agents = team(4, 2, 2)
    mesh = over_sites(agents, pinned={"s2": "south"})
    of = layout(SITE_IDS, {"s2": "south"}, agents)
    eps = mesh.router_endpoints()
    assert [p.ident for p in mesh.agents] == [i for _, i in agents] + ["recorder"]
    for p in mesh.agents:
        assert p.site == of[p.ident], p
        assert p.listen == () and p.ns is None
        assert p.dial[0] == eps[of[p.ident]], p
        assert sorted(p.dial) == sorted(eps) and len(p.dial) == len(eps), p
    assert mesh.place("s2").site == 2 and mesh.place("s2").dial[0] == eps[2]
    kinds = {p.ident: p.kind for p in mesh.agents}
    assert kinds["uav1"] == "uav" and kinds["s1"] == "survivor" and kinds["obs2"] == "observer"


def test_the_recorder_runs_at_the_first_site() -> None:
    mesh = over_sites(team(3, 1))
    rec = mesh.place("recorder")
    assert rec.kind == "recorder" and rec.site == 0
    assert rec.dial[0] == mesh.routers[0].listen[0]


def test_over_sites_extra_listeners_and_connects_go_to_the_routers() -> None:
    mesh = over_sites(
        team(2), listen=("tcp/0.0.0.0:7447",), connect=("tcp/10.9.9.9:7447",), noise=True
    )
    r1, r2, r3 = mesh.routers
    assert r1.listen[1:] == ("tcp/0.0.0.0:7447",) and r2.listen[1:] == r3.listen[1:] == ()
    assert r1.dial == ("tcp/10.9.9.9:7447",)
    assert r3.dial == (r1.listen[0], r2.listen[0], "tcp/10.9.9.9:7447")
    assert mesh.noise is not None and set(mesh.noise.dial) == set(mesh.router_endpoints())


def test_over_sites_external_agents_and_no_recorder_get_no_place() -> None:
    mesh = over_sites(team(3), external=frozenset({"uav2"}), record=False)
    assert [p.ident for p in mesh.agents] == ["uav1", "uav3"]


def test_a_plan_over_sites_with_a_cut_is_an_error() -> None:
    with pytest.raises(ValueError, match="split"):
        over_sites(team(3), cut={"uav1": Ns("10.201.0.1", "10.201.0.2")})


def test_the_viewer_is_a_client_after_the_recorder() -> None:
    mesh = make(team(2, 1), MeshOptions(view=True))
    assert [p.ident for p in mesh.agents] == ["uav1", "uav2", "s1", "recorder", "viewer"]
    view = mesh.place("viewer")
    assert view.kind == "viewer" and view.listen == () and view.ns is None
    assert set(view.dial) == set(mesh.router_endpoints())
    assert placed(team(1), MeshOptions(view=True, record=False)) == ["uav1", "viewer"]


def test_over_sites_the_viewer_runs_on_this_host_dialling_every_site() -> None:
    mesh = over_sites(team(3, 1), view=True)
    view = mesh.place("viewer")
    assert view.kind == "viewer" and view.site is None
    assert view.dial == tuple(r.listen[0] for r in mesh.routers)
