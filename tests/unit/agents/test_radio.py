"""The radio between sites without TUNs: the pure Fabric, its ICMP answer, parsers and names."""

from __future__ import annotations

import ipaddress
import random
import struct

import pytest

from agents.network.radio import (
    MAX_SITES,
    RADIO_HOST,
    ROOT_HOST,
    Fabric,
    Impairment,
    SiteNames,
    parse_sides,
    unreachable,
)

BASE = "10.232.7"
SITES = 3
ROOT = SITES  # the root namespace's port
RADIO_IP = ipaddress.IPv4Address(f"{BASE}.{RADIO_HOST}").packed
UDP, ICMP = 17, 1


def addr(k: int | None) -> bytes:
    """Site k's address (the root's for None), as the radio's SiteNames gives it."""
    return ipaddress.IPv4Address(SiteNames("1", BASE, SITES).ip(k)).packed


def ones_sum(data: bytes) -> int:
    """The 16-bit ones' complement sum of `data` (0xFFFF over a header with a right checksum)."""
    if len(data) % 2:
        data += b"\0"
    total = 0
    for (word,) in struct.iter_unpack("!H", data):
        total += word
        total = (total & 0xFFFF) + (total >> 16)
    return total


def ipv4(
    src: bytes,
    dst: bytes,
    proto: int = UDP,
    payload: bytes = b"\x12\x34\x56\x78\x00\x10\xab\xcd" + b"hello",
    options: bytes = b"",
    ident: int = 0x1234,
) -> bytes:
    """An IPv4 packet with a right header checksum (and `options`, a multiple of 4 bytes)."""
    ihl = 5 + len(options) // 4
    hdr = struct.pack(
        "!BBHHHBBH4s4s",
        0x40 | ihl,
        0,
        4 * ihl + len(payload),
        ident,
        0x4000,
        61,
        proto,
        0,
        src,
        dst,
    )
    hdr += options
    csum = ~ones_sum(hdr) & 0xFFFF
    return hdr[:10] + struct.pack("!H", csum) + hdr[12:] + payload


NONE = Impairment()


def fabric(impair: Impairment = NONE, seed: int = 0) -> Fabric:
    addresses = {addr(k): k for k in range(SITES)}
    addresses[addr(None)] = ROOT
    return Fabric(addresses, SITES, impair, random.Random(seed), radio_ip=RADIO_IP)


# --------------------------------------------------------------------------- routing


def test_site_to_site_without_impairment_is_carried_at_once() -> None:
    fab = fabric()
    pkt = ipv4(addr(0), addr(2))
    assert fab.route(pkt, 0, 10.0) == [(10.0, 2, pkt)]
    assert fab.counts == {"carried": 1, "duplicated": 0}


@pytest.mark.parametrize("seed", [1, 7, 2024])
def test_site_to_site_is_delayed_within_delay_plus_minus_jitter(seed: int) -> None:
    print(f"seed {seed}")
    fab = fabric(Impairment.parse("delay 50ms 10ms"), seed)
    dues = []
    for n in range(2000):
        now = 100.0 + n
        out = fab.route(ipv4(addr(1), addr(0)), 1, now)
        assert len(out) == 1
        due, port, _ = out[0]
        assert port == 0
        dues.append(due - now)
    assert all(0.040 - 1e-9 <= d <= 0.060 + 1e-9 for d in dues), (min(dues), max(dues))
    # The jitter is spread over the range, not a constant.
    assert min(dues) < 0.042 and max(dues) > 0.058
    assert abs(sum(dues) / len(dues) - 0.050) < 0.001


def test_a_jitter_larger_than_the_delay_never_schedules_into_the_past() -> None:
    fab = fabric(Impairment(delay_s=0.001, jitter_s=0.010), seed=3)
    for _ in range(500):
        ((due, _, _),) = fab.route(ipv4(addr(0), addr(1)), 0, 5.0)
        assert 5.0 <= due <= 5.011


@pytest.mark.parametrize("src,dst", [(0, ROOT), (ROOT, 0), (2, ROOT), (ROOT, 1)])
def test_root_and_site_are_never_impaired(src: int, dst: int) -> None:
    fab = fabric(Impairment(delay_s=1.0, jitter_s=0.5, loss=1.0, duplicate=1.0), seed=0)
    for n in range(50):
        pkt = ipv4(addr(None if src == ROOT else src), addr(None if dst == ROOT else dst))
        assert fab.route(pkt, src, float(n)) == [(float(n), dst, pkt)]
    assert fab.counts == {"root": 50}


@pytest.mark.parametrize("src,dst", [(0, ROOT), (ROOT, 2), (1, ROOT)])
def test_root_and_site_are_never_split(src: int, dst: int) -> None:
    fab = fabric()
    fab.split([[0], [1], [2]])
    pkt = ipv4(addr(None if src == ROOT else src), addr(None if dst == ROOT else dst))
    assert fab.route(pkt, src, 3.0) == [(3.0, dst, pkt)]
    assert fab.counts == {"root": 1}


@pytest.mark.parametrize("seed", [11, 12345])
@pytest.mark.parametrize("loss", [0.05, 0.3])
def test_loss_is_close_to_the_configured_fraction(seed: int, loss: float) -> None:
    print(f"seed {seed}, loss {loss}")
    fab = fabric(Impairment(loss=loss), seed)
    n = 20000
    got = sum(len(fab.route(ipv4(addr(0), addr(1)), 0, 0.0)) for _ in range(n))
    lost = n - got
    # Binomial: within 5 standard deviations of n * loss.
    sd = (n * loss * (1 - loss)) ** 0.5
    assert abs(lost - n * loss) < 5 * sd, (lost, n * loss)
    assert fab.counts["lost"] == lost and fab.counts["carried"] == got


def test_the_same_seed_loses_the_same_packets() -> None:
    def pattern(seed: int) -> list[int]:
        fab = fabric(Impairment(loss=0.5), seed)
        return [len(fab.route(ipv4(addr(0), addr(1)), 0, 0.0)) for _ in range(200)]

    assert pattern(5) == pattern(5)
    assert pattern(5) != pattern(6)


def test_duplicate_gives_two_deliveries() -> None:
    fab = fabric(Impairment(duplicate=1.0), seed=0)
    pkt = ipv4(addr(2), addr(1))
    assert fab.route(pkt, 2, 1.0) == [(1.0, 1, pkt), (1.0, 1, pkt)]
    assert fab.counts == {"carried": 1, "duplicated": 1}


def test_duplicate_fraction_is_close_to_the_configured_one() -> None:
    seed = 99
    print(f"seed {seed}")
    fab = fabric(Impairment(duplicate=0.2), seed)
    n = 10000
    copies = [len(fab.route(ipv4(addr(0), addr(1)), 0, 0.0)) for _ in range(n)]
    assert set(copies) == {1, 2}
    assert abs(copies.count(2) - 0.2 * n) < 5 * (n * 0.2 * 0.8) ** 0.5
    assert fab.counts["duplicated"] == copies.count(2)


def test_each_copy_of_a_duplicate_draws_its_own_jitter() -> None:
    fab = fabric(Impairment(delay_s=0.05, jitter_s=0.01, duplicate=1.0), seed=4)
    (a, _, _), (b, _, _) = fab.route(ipv4(addr(0), addr(1)), 0, 0.0)
    assert a != b and 0.04 <= a <= 0.06 and 0.04 <= b <= 0.06


@pytest.mark.parametrize(
    "pkt",
    [
        b"",
        b"\x45" + b"\0" * 18,  # 19 bytes: shorter than an IPv4 header
        b"\x60" + b"\0" * 39,  # IPv6
        b"\x00" * 40,
    ],
    ids=["empty", "short", "ipv6", "version-0"],
)
def test_what_is_not_ipv4_is_dropped_and_counted(pkt: bytes) -> None:
    fab = fabric()
    assert fab.route(pkt, 0, 0.0) == []
    assert fab.counts == {"not_ipv4": 1}


def test_unknown_destinations_and_packets_to_oneself_are_dropped_and_counted() -> None:
    fab = fabric()
    assert fab.route(ipv4(addr(0), bytes([10, 232, 7, 99])), 0, 0.0) == []
    assert fab.route(ipv4(addr(0), bytes([8, 8, 8, 8])), 0, 0.0) == []
    assert fab.route(ipv4(addr(0), RADIO_IP), 0, 0.0) == []
    assert fab.route(ipv4(addr(1), addr(1)), 1, 0.0) == []
    assert fab.counts == {"no_route": 4}


def test_a_split_answers_a_packet_between_sides_with_one_icmp_to_its_source() -> None:
    fab = fabric(Impairment(delay_s=0.5, loss=0.0))
    fab.split([[0, 1], [2]])
    pkt = ipv4(addr(0), addr(2))
    out = fab.route(pkt, 0, 7.0)
    assert len(out) == 1
    due, port, reply = out[0]
    assert (due, port) == (7.0, 0)
    assert reply == unreachable(pkt, RADIO_IP)
    assert reply[12:16] == RADIO_IP and reply[16:20] == addr(0)
    assert fab.counts == {"split": 1}
    # The other way too.
    back = ipv4(addr(2), addr(1))
    ((_, port, reply),) = fab.route(back, 2, 8.0)
    assert port == 2 and reply[16:20] == addr(2) and reply[20] == 3
    assert fab.counts == {"split": 2}


def test_a_split_never_answers_icmp_with_icmp() -> None:
    fab = fabric()
    fab.split([[0], [1, 2]])
    ping = ipv4(addr(0), addr(1), proto=ICMP, payload=b"\x08\x00\xf7\xff\x00\x00\x00\x00")
    assert fab.route(ping, 0, 0.0) == []
    # An ICMP unreachable bounced across the split (as from a site's own stack) neither.
    assert fab.route(unreachable(ipv4(addr(0), addr(2)), addr(2)), 2, 0.0) == []
    assert fab.counts == {"split": 2}


def test_a_split_carries_packets_within_a_side() -> None:
    fab = fabric(Impairment(delay_s=0.02))
    fab.split([[0, 2], [1]])
    pkt = ipv4(addr(2), addr(0))
    assert fab.route(pkt, 2, 1.0) == [(1.02, 0, pkt)]
    assert fab.counts == {"carried": 1, "duplicated": 0}


def test_a_site_on_no_side_is_cut_from_every_side() -> None:
    fab = fabric()
    fab.split([[0], [1]])
    assert fab.route(ipv4(addr(2), addr(0)), 2, 0.0)[0][1] == 2
    assert fab.route(ipv4(addr(2), addr(1)), 2, 0.0)[0][1] == 2
    assert fab.counts == {"split": 2}


def test_heal_restores_the_links() -> None:
    fab = fabric()
    fab.split(parse_sides("0|1,2"))
    pkt = ipv4(addr(1), addr(0))
    assert fab.route(pkt, 1, 0.0)[0][1] == 1
    fab.heal()
    assert fab.sides == {}
    assert fab.route(pkt, 1, 1.0) == [(1.0, 0, pkt)]
    assert fab.counts == {"split": 1, "carried": 1, "duplicated": 0}


# --------------------------------------------------------------------------- unreachable


@pytest.mark.parametrize(
    "options", [b"", b"\x01\x01\x01\x00", b"\x94\x04\x00\x00" * 2], ids=["ihl5", "ihl6", "ihl7"]
)
def test_unreachable_is_a_valid_icmp_host_unreachable(options: bytes) -> None:
    src, dst = addr(0), addr(2)
    payload = bytes(range(40))
    pkt = ipv4(src, dst, payload=payload, options=options)
    ihl = 20 + len(options)
    assert ones_sum(pkt[:ihl]) == 0xFFFF  # our own packet is right to begin with
    reply = unreachable(pkt, RADIO_IP)
    # IPv4 header: version 4, IHL 5, total length, ICMP, a right checksum.
    assert reply[0] == 0x45
    assert struct.unpack("!H", reply[2:4])[0] == len(reply)
    assert reply[8] > 0  # TTL
    assert reply[9] == ICMP
    assert ones_sum(reply[:20]) == 0xFFFF
    # From the router that has no route, back to the sender.
    assert reply[12:16] == RADIO_IP
    assert reply[16:20] == src
    # ICMP: type 3 (destination unreachable), code 1 (host), unused word zero, right checksum.
    icmp = reply[20:]
    assert (icmp[0], icmp[1]) == (3, 1)
    assert icmp[4:8] == b"\0\0\0\0"
    assert ones_sum(icmp) == 0xFFFF
    # It quotes the original IP header and the first 8 bytes of its payload.
    assert icmp[8:] == pkt[: ihl + 8]
    assert icmp[8:][12:16] == src and icmp[8:][16:20] == dst
    assert len(reply) == 20 + 8 + ihl + 8


def test_unreachable_quotes_what_there_is_of_a_short_packet() -> None:
    pkt = ipv4(addr(1), addr(0), payload=b"abc")  # 23 bytes: odd, shorter than header + 8
    reply = unreachable(pkt, RADIO_IP)
    assert reply[28:] == pkt
    assert ones_sum(reply[:20]) == 0xFFFF
    assert ones_sum(reply[20:]) == 0xFFFF
    assert struct.unpack("!H", reply[2:4])[0] == len(reply) == 20 + 8 + 23


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_unreachable_checksums_hold_for_random_packets(seed: int) -> None:
    print(f"seed {seed}")
    rng = random.Random(seed)
    for _ in range(200):
        src = bytes(rng.randrange(256) for _ in range(4))
        dst = bytes(rng.randrange(256) for _ in range(4))
        payload = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 60)))
        pkt = ipv4(src, dst, payload=payload, ident=rng.randrange(65536))
        reply = unreachable(pkt, RADIO_IP)
        assert ones_sum(reply[:20]) == 0xFFFF
        assert ones_sum(reply[20:]) == 0xFFFF
        assert reply[16:20] == src and reply[28:] == pkt[:28]


# --------------------------------------------------------------------------- parsers


@pytest.mark.parametrize(
    "text,want",
    [
        ("", Impairment()),
        ("   ", Impairment()),
        ("delay 50ms", Impairment(delay_s=0.05)),
        ("delay 50ms 10ms", Impairment(delay_s=0.05, jitter_s=0.01)),
        ("delay 1.5s 250us", Impairment(delay_s=1.5, jitter_s=0.00025)),
        ("loss 5%", Impairment(loss=0.05)),
        ("duplicate 100%", Impairment(duplicate=1.0)),
        ("loss 0.5% duplicate 2%", Impairment(loss=0.005, duplicate=0.02)),
        (
            "delay 50ms 10ms loss 5% duplicate 1%",
            Impairment(delay_s=0.05, jitter_s=0.01, loss=0.05, duplicate=0.01),
        ),
        ("loss 5%   delay 20ms", Impairment(delay_s=0.02, loss=0.05)),
    ],
)
def test_impairment_parse_good(text: str, want: Impairment) -> None:
    got = Impairment.parse(text)
    assert got.delay_s == pytest.approx(want.delay_s)
    assert got.jitter_s == pytest.approx(want.jitter_s)
    assert got.loss == pytest.approx(want.loss)
    assert got.duplicate == pytest.approx(want.duplicate)


@pytest.mark.parametrize(
    "text",
    [
        "delay",
        "delay fast",
        "delay 50",
        "delay 50MS",
        "delay -5ms",
        "delay 50ms 10ms 5ms",
        "delay 50ms delay 10ms",
        "loss",
        "loss 5",
        "loss 101%",
        "loss 5% 6%",
        "duplicate",
        "jitter 10ms",
        "rate 1mbit",
        "corrupt 1%",
        "50ms",
    ],
)
def test_impairment_parse_bad(text: str) -> None:
    with pytest.raises(ValueError):
        Impairment.parse(text)


def test_impairment_doc_is_in_milliseconds_and_fractions() -> None:
    doc = Impairment.parse("delay 50ms 10ms loss 5% duplicate 1%").doc()
    assert doc == {"delay_ms": 50.0, "jitter_ms": 10.0, "loss": 0.05, "duplicate": 0.01}


@pytest.mark.parametrize(
    "text,want",
    [
        ("0,1|2", [[0, 1], [2]]),
        ("0|1|2", [[0], [1], [2]]),
        ("2|0,1", [[2], [0, 1]]),
        ("10,11,12|199", [[10, 11, 12], [199]]),
        ("0,1,|2", [[0, 1], [2]]),
    ],
)
def test_parse_sides(text: str, want: list[list[int]]) -> None:
    assert parse_sides(text) == want


@pytest.mark.parametrize("text", ["a|b", "0;1|2", "0|x"])
def test_parse_sides_rejects_what_is_not_site_indices(text: str) -> None:
    with pytest.raises(ValueError):
        parse_sides(text)


def test_fabric_split_from_parsed_sides_maps_each_port_to_its_side() -> None:
    fab = fabric()
    fab.split(parse_sides("0,2|1"))
    assert fab.sides == {0: 0, 2: 0, 1: 1}


# --------------------------------------------------------------------------- names


def test_site_names_for_given_values() -> None:
    names = SiteNames("4242", "10.232.17", 3)
    assert [names.ns(k) for k in range(3)] == ["sar4242s0", "sar4242s1", "sar4242s2"]
    assert names.namespaces() == ["sar4242s0", "sar4242s1", "sar4242s2"]
    assert names.tun(0) == "rt4242s0" and names.tun(2) == "rt4242s2"
    assert names.tun(None) == "rt4242r"
    assert [names.ip(k) for k in range(3)] == ["10.232.17.1", "10.232.17.2", "10.232.17.3"]
    assert names.ip(None) == f"10.232.17.{ROOT_HOST}" == "10.232.17.254"
    assert names.wrap(1, ["python", "-m", "x", "--flag"]) == [
        "ip",
        "netns",
        "exec",
        "sar4242s1",
        "python",
        "-m",
        "x",
        "--flag",
    ]
    assert names.wrap(0, []) == ["ip", "netns", "exec", "sar4242s0"]


def test_site_names_at_the_most_sites_stay_distinct_and_valid() -> None:
    names = SiteNames("99999", "10.232.249", MAX_SITES)
    ips = [names.ip(k) for k in range(MAX_SITES)] + [names.ip(None), f"{names.base}.{RADIO_HOST}"]
    assert len(set(ips)) == MAX_SITES + 2
    net = ipaddress.IPv4Network(f"{names.base}.0/24")
    for ip in ips:
        a = ipaddress.IPv4Address(ip)
        assert a in net and a not in (net.network_address, net.broadcast_address)
    tuns = [names.tun(k) for k in range(MAX_SITES)] + [names.tun(None)]
    assert len(set(tuns)) == len(tuns)
    # Linux interface names are at most 15 bytes (IFNAMSIZ 16 with its NUL).
    assert max(len(t) for t in tuns) <= 15
    assert len(set(names.namespaces())) == MAX_SITES
