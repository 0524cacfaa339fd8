"""An outsider for the --secure tests: listens to a mission and forges alerts; prints JSON.

    python -m tests.faults.rogue --mission M --connect EP [--ca CA --cert C --key K]
        [--no-cert] --observer obs1 --survivor s3 --lkp 10,10 --duration 8

With no TLS flags it dials plain TCP. `--ca` alone (or `--no-cert`) dials TLS without a
client certificate. The forged alert is well formed and timely (it takes the epoch from
the mission's Start if it can hear it), so only the transport or the ACL can stop it.
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from agents.runtime.node import Node, make_config
from schemas.messages import Alert, Start
from swarm.wire import codec
from swarm.wire.keys import Keys


def main(args: argparse.Namespace) -> dict[str, Any]:
    keys = Keys(args.mission)
    tls: dict[str, Any] | None = None
    if args.ca is not None:
        tls = {"root_ca_certificate": str(args.ca), "verify_name_on_connect": True}
        if args.cert is not None:
            tls.update(
                {
                    "listen_certificate": str(args.cert),
                    "listen_private_key": str(args.key),
                    "connect_certificate": str(args.cert),
                    "connect_private_key": str(args.key),
                    "enable_mtls": True,
                }
            )
        else:
            tls["enable_mtls"] = False
    received: list[str] = []
    epoch: dict[str, float] = {}
    lock = threading.Lock()
    sent = 0
    # A client of the mission's routers, like every agent; one refused gives up in time.
    conf = make_config([], list(args.connect), lease_s=1.0, tls=tls, connect_timeout_s=3.0)
    try:
        node = Node(conf)
    except zenoh.ZError as exc:
        return {"received": 0, "connected": False, "error": str(exc)[:120], "heard_start": False}
    with node:
        own = keys.alert(args.observer)

        def on_sample(key: str, payload: bytes) -> None:
            if key == own:
                return  # our own forgeries, delivered locally
            with lock:
                received.append(key)
            if key == keys.start:
                try:
                    s = codec.decode_as(Start, payload)
                except codec.DecodeError:
                    return
                epoch.setdefault("epoch", s.epoch)
                epoch.setdefault("scale", s.time_scale)

        node.subscribe(keys.all, on_sample)
        # The Start is said once, on a cached topic: as an agent does, ask for its history.
        node.subscribe(keys.start, on_sample, durable=True)
        tokens: list[str] = []
        node.watch_liveliness(keys.all_alive, lambda k, up: tokens.append(k))
        x, y = (float(v) for v in args.lkp.split(","))
        deadline = time.monotonic() + args.duration
        while time.monotonic() < deadline:
            t = 0.0
            if "epoch" in epoch:
                t = max(0.0, (time.time() - epoch["epoch"]) * epoch["scale"])
            alert = Alert(
                observer=args.observer,
                t=t,
                survivor=args.survivor,
                lkp=(x, y),
                heading=0.0,
                speed=0.5,
                t_seen=max(0.0, t - 0.1),
            )
            node.publish(keys.alert(args.observer), codec.encode(alert))
            sent += 1
            time.sleep(0.1)  # the forgeries' rate, 10 a second: no synchronisation
        peers = len(node.peers()) + len(node.routers())
    with lock:
        got = list(received)
    return {
        "received": len(got),
        "topics": sorted(set(got))[:20],
        "tokens_seen": len(tokens),
        "alerts_sent": sent,
        "heard_start": "epoch" in epoch,
        "peers": peers,
        "connected": True,
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--mission", required=True)
    ap.add_argument("--connect", action="append", required=True)
    ap.add_argument("--ca", type=Path)
    ap.add_argument("--cert", type=Path)
    ap.add_argument("--key", type=Path)
    ap.add_argument("--observer", default="obs1")
    ap.add_argument("--survivor", default="s3")
    ap.add_argument("--lkp", default="10,10")
    ap.add_argument("--duration", type=float, default=8.0)
    print(json.dumps(main(ap.parse_args())), flush=True)
