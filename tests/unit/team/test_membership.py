"""Membership from tokens and heartbeats, on wall times passed in."""

from __future__ import annotations

from swarm.team.membership import Membership

ROSTER = frozenset({"uav1", "uav2", "uav3"})


def team(t0: float = 100.0) -> Membership:
    m = Membership("uav1", ROSTER, timeout=1.0, started=t0)
    for p in ROSTER:
        m.token(p, True)
    return m


def test_everyone_alive_while_beating() -> None:
    m = team()
    for w in (100.2, 100.4, 100.6):
        m.heartbeat("uav2", w)
        m.heartbeat("uav3", w)
    assert m.update(101.0) == (None, [], [])
    assert m.alive(101.0) == ROSTER


def test_silent_peer_is_lost_after_the_timeout_and_back_when_it_beats() -> None:
    m = team()
    m.heartbeat("uav2", 100.5)
    m.heartbeat("uav3", 100.5)
    m.heartbeat("uav3", 101.4)
    alive, lost, back = m.update(101.6)
    assert alive == {"uav1", "uav3"} and lost == ["uav2"] and back == []
    m.heartbeat("uav2", 101.7)
    alive, lost, back = m.update(101.7)
    assert alive == ROSTER and back == ["uav2"]


def test_vanished_token_is_lost_at_once() -> None:
    m = team()
    m.heartbeat("uav2", 100.5)
    m.heartbeat("uav3", 100.5)
    m.token("uav3", False, 100.55)
    alive, lost, _ = m.update(100.6)
    assert alive == {"uav1", "uav2"} and lost == ["uav3"]


def test_heartbeats_after_a_vanished_token_keep_the_peer() -> None:
    """A token can go missing on one broken link while the peer is heard through others."""
    m = team()
    m.heartbeat("uav2", 100.5)
    m.heartbeat("uav3", 100.5)
    m.token("uav3", False, 100.55)
    assert "uav3" not in m.alive(100.6)
    m.heartbeat("uav3", 100.7)
    assert "uav3" in m.alive(100.8)
    assert "uav3" not in m.alive(101.8)  # and lost again once it falls silent


def test_grace_before_first_heartbeat_then_lost() -> None:
    m = team()
    assert m.alive(101.0) == ROSTER  # nobody has beaten yet: still in the start-up grace
    m.heartbeat("uav2", 102.0)
    assert m.alive(103.5) == {"uav1"}  # uav3 never beat; uav2 went quiet


def test_unknown_peers_are_ignored_and_self_is_always_alive() -> None:
    m = team()
    m.token("intruder", True)
    m.heartbeat("intruder", 100.1)
    m.token("uav1", False)
    assert "intruder" not in m.alive(100.2)
    assert "uav1" in m.alive(1e9)


def test_waking_from_a_freeze_does_not_lose_the_team() -> None:
    m = team()
    m.heartbeat("uav2", 100.5)
    m.heartbeat("uav3", 100.5)
    m.token("uav3", False, 100.55)
    m.update(100.6)  # uav3 really lost before the freeze
    # Frozen for 3 s: our own links timed out, so every token seems gone and beats are old.
    m.token("uav2", False, 103.9)
    m.woke(104.0)
    assert m.alive(104.1) == {"uav1", "uav2"}
    m.heartbeat("uav2", 104.2)
    m.token("uav2", True)
    assert m.update(104.5) == (None, [], [])
    # uav3, lost before, is not brought back by the wake-up.
    assert "uav3" not in m.alive(104.5)


def routed(t0: float = 100.0) -> Membership:
    """Tokens alone, held by routers, as in a launched mission."""
    m = Membership("uav1", ROSTER, timeout=None, started=t0, token_grace=0.1, failover_grace=2.0)
    for p in ROSTER:
        m.token(p, True, t0)
    m.update(t0)
    return m


def test_a_token_lost_with_a_router_may_come_back_through_the_other() -> None:
    m = routed()
    m.token("uav2", False, 101.000)
    m.router_gone(101.002)  # uav2's router died; uav2 moves to the other one
    assert m.update(101.5) == (None, [], [])
    m.token("uav2", True, 101.010)
    assert m.update(104.0) == (None, [], [])
    assert m.alive(104.0) == ROSTER


def test_a_token_lost_with_a_router_that_never_comes_back_is_lost_after_the_failover() -> None:
    m = routed()
    m.router_gone(100.999)
    m.token("uav3", False, 101.0)
    assert m.update(102.9) == (None, [], [])
    alive, lost, _ = m.update(103.05)
    assert alive == {"uav1", "uav2"} and lost == ["uav3"]


def test_a_token_lost_alone_is_a_loss_after_the_short_grace_and_its_return_a_rejoin() -> None:
    m = routed()
    m.router_gone(90.0)  # long before: no excuse
    m.token("uav3", False, 101.0)
    assert m.update(101.09) == (None, [], [])
    alive, lost, _ = m.update(101.15)
    assert alive == {"uav1", "uav2"} and lost == ["uav3"]
    m.token("uav3", True, 103.0)
    alive, _, back = m.update(103.0)
    assert alive == ROSTER and back == ["uav3"]


def test_a_peer_without_a_token_is_lost_once_the_grace_is_over() -> None:
    m = Membership("uav1", ROSTER, timeout=None, started=100.0, token_grace=0.1)
    m.token("uav2", True, 100.0)
    m.token("uav3", False, 100.0)
    assert m.alive(100.05) == ROSTER
    assert m.alive(100.15) == {"uav1", "uav2"}


def test_while_our_own_link_is_down_we_judge_nobody() -> None:
    m = routed()
    m.link(False, 101.0)
    # Every token we had vanishes with our router.
    for p in ("uav2", "uav3"):
        m.token(p, False, 101.0)
    assert m.update(105.0) == (None, [], [])
    m.link(True, 106.0)
    # Back through the other router: the tokens get the grace again from then.
    assert m.update(106.05) == (None, [], [])
    m.token("uav2", True, 106.02)
    alive, lost, _ = m.update(106.15)
    assert alive == {"uav1", "uav2"} and lost == ["uav3"]


def test_a_token_back_after_a_death_counts_as_fresh_not_as_its_old_beat() -> None:
    """A respawned peer's token comes back long after its former life's last heartbeat:
    it is alive from then on, not lost again until its first new beat."""
    m = team()
    m.heartbeat("uav2", 100.5)
    m.heartbeat("uav3", 100.5)
    m.token("uav2", False, 100.6)
    assert m.update(100.7)[1] == ["uav2"]
    m.heartbeat("uav3", 103.0)
    m.token("uav2", True, 103.0)
    assert m.update(103.0)[2] == ["uav2"]
    m.heartbeat("uav3", 103.4)
    assert m.update(103.5) == (None, [], [])
