"""Shared Zenoh process shell used by every sar-swarm agent process.

One :class:`Node` per OS process wraps one zenoh peer session and gives the
agents a small, typed surface: publish/subscribe with plain ``bytes``,
ring-buffered subscriptions for high-rate streams, liveliness tokens and
watchers, queryables/get, and a bounded, idempotent shutdown.

Never ``fork()`` a process that holds an open session; spawn a fresh
interpreter (``subprocess``/``multiprocessing`` "spawn") instead.

Node is a facade over parts with one concern each, beside it in agents/runtime/:
node_core.py (the session, what is declared through it, the errors, the close),
node_pubsub.py, node_live.py (liveliness), node_query.py and node_channel.py (the
channel subscriptions they return).
"""

from __future__ import annotations

import json
import random
import signal
import socket
import threading
from collections.abc import Callable
from types import FrameType, TracebackType
from typing import Any, Literal

import zenoh

from agents.runtime.node_channel import ChannelClosed, ChannelSubscription, RingSubscription
from agents.runtime.node_core import ErrorHook, NodeCore
from agents.runtime.node_live import Liveliness
from agents.runtime.node_pubsub import PubSub
from agents.runtime.node_query import Queries

__all__ = [
    "ErrorHook",
    "Node",
    "ChannelClosed",
    "ChannelSubscription",
    "RingSubscription",
    "free_port",
    "install_stop_handlers",
    "make_config",
    "Mode",
]

_KEEP_ALIVES_PER_LEASE = 4


Mode = Literal["peer", "client", "router"]


def make_config(
    listen: list[str],
    connect: list[str],
    lease_s: float = 1.0,
    *,
    mode: Mode | None = None,
    timestamping: bool = True,
    tls: dict[str, Any] | None = None,
    access_control: dict[str, Any] | None = None,
    zid: str | None = None,
    connect_timeout_s: float | None = None,
) -> zenoh.Config:
    """Build a config with explicit endpoints, no scouting and a short link lease.

    A mission runs routers (`mode="router"`: they listen, dial each other and
    carry all traffic) and clients (everyone else: they list the routers in
    `connect` and talk through the first one that answers, failing over to the
    next). Zenoh peers no longer relay (1.9+), so "peer" is only for tests of
    two processes. A link is declared dead when nothing was received for
    ``lease_s`` (keep-alives are sent 4 times per lease): a client's lease is
    how fast its router expires it when it freezes. Endpoints are re-dialled
    in the background with a fast back-off, and a client waits for a router
    rather than failing. With `tls` (the `transport/link/tls` section) only TLS
    links are allowed; `access_control` is Zenoh's ACL section (see
    agents/network/secure.py). `zid` fixes the Zenoh id (hex). Without `mode`, whoever
    listens is a router and everyone else a client. A client's `zenoh.open`
    waits for a router `connect_timeout_s` (None: for ever) and then fails; a
    router's returns at once and keeps dialling in the background.
    """
    if lease_s <= 0:
        raise ValueError("lease_s must be > 0")
    if mode is None:
        mode = "router" if listen else "client"
    if mode == "client" and listen:
        raise ValueError("a Zenoh client cannot listen: give it routers to connect to")
    lease_ms = max(1, round(lease_s * 1000))
    conf = zenoh.Config()
    settings: dict[str, Any] = {
        "mode": mode,
        "scouting/multicast/enabled": False,
        # Routers are linked explicitly; nobody dials what gossip tells it.
        "scouting/gossip/enabled": False,
        "listen/endpoints": list(listen),
        "connect/endpoints": list(connect),
        **_dialling(mode, connect_timeout_s),
        # A handshake with a frozen process (the kernel still accepts its TCP connection)
        # must not block re-dialling for zenoh's default 10 s.
        "transport/unicast/open_timeout": max(1000, 2 * lease_ms),
        "transport/unicast/accept_timeout": max(1000, 2 * lease_ms),
        "transport/link/tx/lease": lease_ms,
        "transport/link/tx/keep_alive": _KEEP_ALIVES_PER_LEASE,
        "timestamping/enabled": timestamping,
    }
    if tls is not None:
        settings["transport/link/tls"] = tls
        settings["transport/link/protocols"] = ["tls"]
    if access_control is not None:
        settings["access_control"] = access_control
    if zid is not None:
        settings["id"] = zid
    for key, value in settings.items():
        conf.insert_json5(key, json.dumps(value))
    return conf


def _dialling(mode: Mode, connect_timeout_s: float | None) -> dict[str, Any]:
    """How long `zenoh.open` waits for a router, and how fast endpoints are re-dialled.

    A client waits for a router (however long set-up takes, by default); a router
    opens at once and dials in the background (0 would dial once only). Both
    re-dial fast after a drop.
    """
    return {
        "connect/timeout_ms": (
            -1
            if mode != "client" or connect_timeout_s is None
            else max(1, round(connect_timeout_s * 1000))
        ),
        "connect/exit_on_failure": False,
        "connect/retry": {
            "period_init_ms": 100,
            "period_max_ms": 250,
            "period_increase_factor": 2,
        },
    }


# Below Linux's default ephemeral range (32768-60999), so that the outgoing
# connections of other peers can never take a port between choice and bind.
_PORT_RANGE = (20000, 32767)


def free_port() -> int:
    """Return a TCP port on 127.0.0.1 that was free a moment ago, outside the ephemeral range."""
    rng = random.Random()
    for _ in range(200):
        port = rng.randint(*_PORT_RANGE)
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise OSError("no free TCP port found in 20000-32767")


def install_stop_handlers() -> threading.Event:
    """Return an event that is set on SIGTERM/SIGINT (main thread only)."""
    stop = threading.Event()

    def _handler(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, _handler)
    signal.signal(signal.SIGINT, _handler)
    return stop


class Node:
    """One zenoh peer session plus every entity declared through it.

    The session is opened by the constructor; use as a context manager or
    call :meth:`close`.  All user callbacks are wrapped: an exception is
    logged, counted in :attr:`errors` and reported to the node-wide
    ``on_error`` hook and to the per-entity hook (zenoh would otherwise
    swallow it silently).  Callbacks run on zenoh/background threads, so
    keep them short and thread-safe.

    A facade: the session, what is declared through it, the errors and the
    close are its core (agents/runtime/node_core.py); publishing, liveliness and
    queries are parts of their own that share that core.
    """

    def __init__(
        self,
        config: zenoh.Config,
        *,
        on_error: ErrorHook | None = None,
    ) -> None:
        self._core = NodeCore(config, on_error)
        self._pubsub = PubSub(self._core)
        self._live = Liveliness(self._core)
        self._queries = Queries(self._core)

    # -- context manager -------------------------------------------------
    def __enter__(self) -> Node:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- introspection ---------------------------------------------------
    @property
    def session(self) -> zenoh.Session:
        """The underlying zenoh session (escape hatch)."""
        return self._core.session

    @property
    def zid(self) -> str:
        """This session's zenoh id as a hex string."""
        return str(self._core.session.zid())

    @property
    def errors(self) -> int:
        """Number of exceptions raised by user callbacks so far."""
        return self._core.errors

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has been called."""
        return self._core.closed

    def peers(self) -> list[str]:
        """Zenoh ids of the peers this session currently has a transport to."""
        return [str(z) for z in self._core.session.info.peers_zid()]

    def routers(self) -> list[str]:
        """Zenoh ids of the routers this session has a transport to (a client: 0 or 1)."""
        return [str(z) for z in self._core.session.info.routers_zid()]

    def report(self, where: str, exc: BaseException, hook: ErrorHook | None = None) -> None:
        """Count and log an error raised by code run for this node (a callback, a thread
        of the caller's), and hand it to the hooks."""
        self._core.report(where, exc, hook)

    # -- pub/sub ---------------------------------------------------------
    def publish(self, key: str, payload: bytes, *, cache: int = 0) -> None:
        """Put ``payload`` on ``key`` through a per-key publisher.

        With ``cache`` > 0 it is a zenoh-ext advanced publisher that keeps its last
        ``cache`` samples for late subscribers and for recovery after a drop (see
        :meth:`subscribe` with ``durable``); its sequence numbers and sporadic
        heartbeat let subscribers notice and fetch what they missed.
        """
        self._pubsub.publish(key, payload, cache)

    def declare(self, key: str, *, cache: int = 0) -> None:
        """Declare the publisher of ``key`` now, before its first :meth:`publish`: its
        subscribers (and, cached, its late-publisher watchers) know it beforehand."""
        self._pubsub.declare(key, cache)

    def unsubscribe(self, sub: Any) -> None:
        """Undeclare one subscriber made by :meth:`subscribe` (a no-op if closed or gone)."""
        self._pubsub.unsubscribe(sub)

    def put(self, key: str, payload: bytes) -> None:
        """One-off put without a cached publisher (for keys used once, such as noise)."""
        self._pubsub.put(key, payload)

    def subscribe(
        self,
        key_expr: str,
        handler: Callable[[str, bytes], None],
        *,
        durable: bool = False,
        on_error: ErrorHook | None = None,
    ) -> Any:
        """Call ``handler(key, payload)`` for every sample matching ``key_expr``.

        With ``durable`` it is a zenoh-ext advanced subscriber: it gets what matching
        advanced publishers cached before it (or they) came up, and fetches samples it
        missed during a drop.
        """
        return self._pubsub.subscribe(key_expr, handler, durable, on_error)

    def subscribe_ring(self, key_expr: str, capacity: int) -> RingSubscription:
        """Subscribe into a drop-oldest ring buffer of ``capacity`` samples."""
        return self.subscribe_channel(key_expr, capacity, ring=True)

    def subscribe_channel(
        self, key_expr: str, capacity: int, *, ring: bool = False, durable: bool = False
    ) -> ChannelSubscription[tuple[str, bytes]]:
        """Subscribe into a channel of ``capacity`` samples: FIFO (a full one makes the
        link wait) or, with ``ring``, drop-oldest; ``durable`` as in :meth:`subscribe`."""
        return self._pubsub.subscribe_channel(key_expr, capacity, ring, durable)

    # -- liveliness ------------------------------------------------------
    def liveliness_token(self, key: str) -> zenoh.LivelinessToken:
        """Declare a liveliness token alive for as long as this session."""
        return self._live.token(key)

    def watch_liveliness(
        self,
        key_expr: str,
        on_change: Callable[[str, bool], None],
        *,
        history: bool = True,
        on_error: ErrorHook | None = None,
    ) -> zenoh.Subscriber[None]:
        """Call ``on_change(key, alive)``: True when a token appears, False when gone.

        With ``history`` (default) tokens that already exist are reported too.
        """
        return self._live.watch(key_expr, on_change, history, on_error)

    def watch_liveliness_channel(
        self, key_expr: str, capacity: int
    ) -> ChannelSubscription[tuple[str, bool]]:
        """Tokens matching ``key_expr`` (those that exist, then every change) as
        ``(key, alive)`` in a FIFO channel of ``capacity``: :meth:`watch_liveliness`
        without Python on zenoh's threads."""
        return self._live.watch_channel(key_expr, capacity)

    def alive(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        """One-shot query of the liveliness tokens currently matching ``key_expr``."""
        return self._live.alive(key_expr, timeout_s)

    # -- query/reply -----------------------------------------------------
    def queryable(
        self,
        key: str,
        handler: Callable[[str, bytes | None], bytes | None],
        *,
        complete: bool = False,
        on_error: ErrorHook | None = None,
    ) -> zenoh.Queryable[None]:
        """Answer queries on ``key`` with ``handler(query_key, query_payload)``.

        The returned bytes are sent as the reply (``None`` = no reply).  The
        reply is published on ``key`` when it is concrete, otherwise on the
        query's key expression (which must then be concrete).  If the handler
        raises, an error reply is sent and the error is counted.
        """
        return self._queries.queryable(key, handler, complete, on_error)

    def get(
        self,
        key_expr: str,
        payload: bytes | None = None,
        timeout_s: float = 1.0,
        *,
        consolidation: zenoh.ConsolidationMode = zenoh.ConsolidationMode.NONE,
        target: zenoh.QueryTarget = zenoh.QueryTarget.ALL,
    ) -> list[tuple[str, bytes]]:
        """Query all matching queryables; return ``(key, payload)`` of OK replies.

        Blocks until every queryable answered or ``timeout_s`` elapsed.
        Defaults ask *all* queryables and keep every reply (no consolidation).
        """
        return self._queries.get(key_expr, payload, timeout_s, consolidation, target)

    def get_async(
        self,
        key_expr: str,
        on_reply: Callable[[str, bytes], None],
        timeout_s: float = 1.0,
        payload: bytes | None = None,
    ) -> None:
        """Query all matching queryables without waiting: ``on_reply(key, payload)`` for
        each OK reply, on a zenoh thread (errors counted as for callbacks)."""
        self._queries.get_async(key_expr, on_reply, timeout_s, payload)

    # -- shutdown --------------------------------------------------------
    def close(self, timeout_s: float = 2.0) -> bool:
        """Undeclare everything, then close the session, bounded by ``timeout_s``.

        Returns True if teardown finished in time (False: it is still running
        in a daemon thread and will not block interpreter exit).  Idempotent.
        """
        return self._core.close(timeout_s)
