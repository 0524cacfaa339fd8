"""Child-process program for tests/integration/test_node.py.

Run as ``python -m tests.integration.node_peer --name A --listen 7447 [--connect 7448 ...]``
from the repository root.  It opens one :class:`agents.runtime.node.Node`, declares a
liveliness token ``sartest/alive/<name>``, watches ``sartest/alive/*``,
subscribes to ``sartest/msg/**`` and serves ``sartest/q/<name>``.

Protocol: JSON lines.  stdin commands: ``{"op": "pub", "key": k, "data": s}``,
``{"op": "get", "key": k}``, ``{"op": "peers"}``, ``{"op": "exit"}``.
stdout events carry ``"t"`` = ``time.monotonic()`` (system-wide on Linux,
so comparable across processes): ``ready``, ``msg``, ``alive``, ``got``,
``peers``, ``bye``.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from typing import Any

from agents.runtime.node import Node, install_stop_handlers, make_config

_out_lock = threading.Lock()


def emit(ev: str, **fields: Any) -> None:
    """Write one JSON event line to stdout."""
    line = json.dumps({"ev": ev, "t": time.monotonic(), **fields})
    with _out_lock:
        sys.stdout.write(line + "\n")
        sys.stdout.flush()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--name", required=True)
    ap.add_argument("--listen", type=int, required=True)
    ap.add_argument("--connect", type=int, nargs="*", default=[])
    ap.add_argument("--lease", type=float, default=1.0)
    args = ap.parse_args()

    stop = install_stop_handlers()
    conf = make_config(
        [f"tcp/127.0.0.1:{args.listen}"],
        [f"tcp/127.0.0.1:{p}" for p in args.connect],
        lease_s=args.lease,
    )
    with Node(conf) as node:
        node.subscribe("sartest/msg/**", lambda k, p: emit("msg", key=k, data=p.decode()))
        node.watch_liveliness("sartest/alive/*", lambda k, alive: emit("alive", key=k, alive=alive))
        node.queryable("sartest/q/" + args.name, lambda k, p: args.name.encode())
        node.liveliness_token("sartest/alive/" + args.name)

        def stdin_loop() -> None:
            for line in sys.stdin:
                cmd = json.loads(line)
                op = cmd["op"]
                if op == "pub":
                    node.publish(cmd["key"], cmd["data"].encode())
                elif op == "get":
                    got = node.get(cmd["key"], timeout_s=cmd.get("timeout", 1.0))
                    emit("got", replies=[[k, v.decode()] for k, v in got])
                elif op == "peers":
                    emit("peers", zids=node.peers() + node.routers())
                elif op == "exit":
                    break
            stop.set()  # stdin closed (parent gone) or explicit exit

        threading.Thread(target=stdin_loop, daemon=True).start()
        emit("ready", name=args.name, zid=node.zid)
        while not stop.wait(0.1):
            pass
        clean = node.close(timeout_s=1.5)
    emit("bye", clean=clean, errors=node.errors)
    return 0


if __name__ == "__main__":
    sys.exit(main())
