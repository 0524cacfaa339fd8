"""The noise source: seeded, and every payload it makes is dropped for the reason it aims at."""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import pytest

from swarm.mission.scenario import parse
from swarm.sim.mission import run
from swarm.wire.keys import Keys
from swarm.wire.noise import EXPECTED, KINDS, Noise
from swarm.wire.noise import captured as noise_captured
from swarm.wire.validate import Limits, Rejected, Validator

ROOT = Path(__file__).resolve().parents[3]
SCENARIO = parse((ROOT / "launch" / "paper_5uav.toml").read_bytes(), "paper_5uav")
KEYS = Keys(SCENARIO.mission or "paper_5uav")
LIMITS = Limits.for_scenario(SCENARIO, 10.0)
SEED = int(os.environ.get("SWARM_TEST_SEED", "7"))


def verdicts(kind: str, t_now: float, n: int = 300, captured: list | None = None) -> Counter[str]:
    print(f"seed={SEED}")
    noise = Noise(SCENARIO, KEYS, seed=SEED, limits=LIMITS)
    v = Validator(SCENARIO, KEYS, LIMITS)
    out: Counter[str] = Counter()
    for _ in range(n):
        key, payload = noise.make(kind, t_now, captured or [])
        assert key.startswith(KEYS.prefix + "/")
        try:
            v.check(key, payload, t_now)
        except Rejected as exc:
            out[exc.reason] += 1
        else:
            out["accepted"] += 1
    return out


@pytest.mark.parametrize("t_now", [0.0, 3.0, 250.0])
@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_is_dropped_for_its_reason(kind: str, t_now: float) -> None:
    got = verdicts(kind, t_now)
    assert "accepted" not in got, got
    assert set(got) <= EXPECTED[kind], got


def test_replays_come_from_captured_traffic() -> None:
    log = run(SCENARIO, keep_log=True, t_max=200.0).log
    assert log
    captured = [noise_captured(KEYS.for_message(m), m) for _, m in log]
    got = verdicts("replay", 200.0, captured=captured)
    assert got == Counter(stale=300)
    noise = Noise(SCENARIO, KEYS, seed=SEED, limits=LIMITS)
    assert (*noise.make("replay", 200.0, captured),) in [(k, p) for _, k, p in captured]


def test_mixed_noise_is_seeded_and_covers_every_reason() -> None:
    a = Noise(SCENARIO, KEYS, seed=3, limits=LIMITS)
    b = Noise(SCENARIO, KEYS, seed=3, limits=LIMITS)
    first = [a.next(300.0) for _ in range(500)]
    assert first == [b.next(300.0) for _ in range(500)]
    assert first != [Noise(SCENARIO, KEYS, seed=4, limits=LIMITS).next(300.0) for _ in range(500)]
    v = Validator(SCENARIO, KEYS, LIMITS)
    reasons: Counter[str] = Counter()
    for key, payload in first:
        with pytest.raises(Rejected) as info:
            v.check(key, payload, 300.0)
        reasons[info.value.reason] += 1
    assert {"decode", "wrong_type", "out_of_area", "spoofed", "unknown_sender"} <= set(reasons)
    assert {"stale", "future", "size"} <= set(reasons)


def test_unknown_kind() -> None:
    with pytest.raises(ValueError, match="unknown noise kinds"):
        Noise(SCENARIO, KEYS, kinds=["bytes", "lasers"])


def test_receivers_without_an_epoch_take_no_noise() -> None:
    """Before Start a receiver cannot judge time, so nothing but Start gets in (found by the
    launcher's tracker taking a far-future Partition before the epoch)."""
    noise = Noise(SCENARIO, KEYS, seed=SEED, limits=LIMITS)
    v = Validator(SCENARIO, KEYS, LIMITS)
    for _ in range(2000):
        key, payload = noise.next(0.0)
        with pytest.raises(Rejected):
            v.check(key, payload, None)


@pytest.mark.parametrize("t_receiver", [0.0, 20.0, 60.0, 500.0])
def test_noise_without_an_epoch_is_dropped_at_any_receiver_time(t_receiver: float) -> None:
    """A flooder that has not heard Start must not make "future" junk that a receiver's
    clock later finds timely (seen: a forged find of s4 got through at 2,000 msg/s)."""
    noise = Noise(SCENARIO, KEYS, seed=SEED, limits=LIMITS)
    v = Validator(SCENARIO, KEYS, LIMITS)
    for _ in range(3000):
        key, payload = noise.next(None)
        with pytest.raises(Rejected):
            v.check(key, payload, t_receiver)


@pytest.mark.parametrize("t_noise", [None, 0.0, 14.0, 30.0, 80.0, 400.0])
def test_receivers_whose_clock_lags_or_leads_still_drop_everything(t_noise: float | None) -> None:
    """Receivers read their clocks at other moments than the flooder (the launcher's lags by
    a loop period): junk must sit well clear of the window's edges (seen: a stale alert
    at t=0 taken at t=13.4 with a 13.5 s window)."""
    noise = Noise(SCENARIO, KEYS, seed=SEED, limits=LIMITS)
    log = run(SCENARIO, keep_log=True, t_max=60.0).log or []
    captured = [noise_captured(KEYS.for_message(m), m) for _, m in log]
    skew = LIMITS.future_s / 2
    base = 0.0 if t_noise is None else t_noise
    for k in range(2000):
        key, payload = noise.next(t_noise, captured)
        t_receiver = max(0.0, base + skew * ((k % 5) - 2) / 2)
        with pytest.raises(Rejected):
            Validator(SCENARIO, KEYS, LIMITS).check(key, payload, t_receiver)
