"""Shared Zenoh process shell used by every sar-swarm agent process.

One :class:`Node` per OS process wraps one zenoh peer session and gives the
agents a small, typed surface: publish/subscribe with plain ``bytes``,
ring-buffered subscriptions for high-rate streams, liveliness tokens and
watchers, queryables/get, and a bounded, idempotent shutdown.

Never ``fork()`` a process that holds an open session; spawn a fresh
interpreter (``subprocess``/``multiprocessing`` "spawn") instead.
"""

from __future__ import annotations

import contextlib
import json
import logging
import random
import signal
import socket
import threading
from collections.abc import Callable
from types import FrameType, TracebackType
from typing import Any, Generic, Literal, TypeVar

import zenoh
import zenoh.ext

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

log = logging.getLogger(__name__)

#: Called as ``hook(where, exc)`` when a user callback raised; ``where`` names
#: the failing entity (e.g. ``"subscribe:swarm/**"``).
ErrorHook = Callable[[str, BaseException], None]

_KEEP_ALIVES_PER_LEASE = 4
# An advanced publisher says how far it has got this often, if it published since.
MISS_HEARTBEAT_S = 0.5


Mode = Literal["peer", "client", "router"]
_T = TypeVar("_T")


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
    agents/secure.py). `zid` fixes the Zenoh id (hex). Without `mode`, whoever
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
        # A client waits for a router (however long set-up takes, by default); a router
        # opens at once and dials in the background (0 would dial once only). Both
        # re-dial fast after a drop.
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


def _untyped(obj: object) -> Any:
    """View ``obj`` as Any: some zenoh stub methods (undeclare/close) lack annotations."""
    return obj


def _is_wild(key_expr: str) -> bool:
    return "*" in key_expr


class ChannelSubscription(Generic[_T]):
    """A subscriber whose samples wait in a zenoh channel (FIFO or drop-oldest ring).

    No Python runs on zenoh's threads: they hand a sample over without the GIL, so a
    busy or descheduled receiver does not stall its link until a FIFO channel is full
    (a Python callback waits for the GIL on zenoh's receive thread, and a link that is
    not read backs up into the router). Drain it from your own loop without blocking,
    or block in :meth:`recv` on a thread of your own; :meth:`undeclare` (for a durable
    subscriber, the session's close) wakes that thread with :class:`ChannelClosed`.
    """

    def __init__(self, sub: Any, convert: Callable[[zenoh.Sample], _T]) -> None:
        self._sub = sub
        # Receiving goes through the handler, so that `undeclare` (on the subscriber)
        # can run while a thread waits in `recv`.
        self._handler = sub.handler
        self._convert = convert

    def try_recv(self) -> _T | None:
        """Pop the oldest buffered sample, or ``None`` if empty (or closed and empty)."""
        try:
            sample = self._handler.try_recv()
        except zenoh.ZError:
            return None
        return None if sample is None else self._convert(sample)

    def recv(self) -> _T:
        """Wait for the next sample (the GIL released); ChannelClosed once undeclared."""
        try:
            return self._convert(self._handler.recv())
        except zenoh.ZError as exc:
            raise ChannelClosed(str(exc)) from exc

    def drain(self, max_items: int | None = None) -> list[_T]:
        """Pop every buffered sample (at most ``max_items``) without blocking."""
        out: list[_T] = []
        while max_items is None or len(out) < max_items:
            item = self.try_recv()
            if item is None:
                break
            out.append(item)
        return out

    def undeclare(self) -> None:
        """Undeclare the underlying subscriber (idempotent)."""
        with contextlib.suppress(zenoh.ZError):
            _untyped(self._sub).undeclare()


class ChannelClosed(Exception):
    """The channel's subscriber was undeclared (or its session closed)."""


def _data(sample: zenoh.Sample) -> tuple[str, bytes]:
    return str(sample.key_expr), sample.payload.to_bytes()


def _presence(sample: zenoh.Sample) -> tuple[str, bool]:
    return str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT


RingSubscription = ChannelSubscription[tuple[str, bytes]]


class Node:
    """One zenoh peer session plus every entity declared through it.

    The session is opened by the constructor; use as a context manager or
    call :meth:`close`.  All user callbacks are wrapped: an exception is
    logged, counted in :attr:`errors` and reported to the node-wide
    ``on_error`` hook and to the per-entity hook (zenoh would otherwise
    swallow it silently).  Callbacks run on zenoh/background threads, so
    keep them short and thread-safe.
    """

    def __init__(
        self,
        config: zenoh.Config,
        *,
        on_error: ErrorHook | None = None,
    ) -> None:
        self._on_error = on_error
        self._lock = threading.Lock()
        self._errors = 0
        self._closed = False
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._entities: list[Any] = []  # subscribers, queryables, rings
        self._tokens: list[zenoh.LivelinessToken] = []
        self._session: zenoh.Session = zenoh.open(config)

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
        return self._session

    @property
    def zid(self) -> str:
        """This session's zenoh id as a hex string."""
        return str(self._session.zid())

    @property
    def errors(self) -> int:
        """Number of exceptions raised by user callbacks so far."""
        return self._errors

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has been called."""
        return self._closed

    def peers(self) -> list[str]:
        """Zenoh ids of the peers this session currently has a transport to."""
        return [str(z) for z in self._session.info.peers_zid()]

    def routers(self) -> list[str]:
        """Zenoh ids of the routers this session has a transport to (a client: 0 or 1)."""
        return [str(z) for z in self._session.info.routers_zid()]

    # -- internals -------------------------------------------------------
    def report(self, where: str, exc: BaseException, hook: ErrorHook | None = None) -> None:
        """Count and log an error raised by code run for this node (a callback, a thread
        of the caller's), and hand it to the hooks."""
        with self._lock:
            self._errors += 1
        log.error("callback %s raised %r", where, exc, exc_info=exc)
        for h in (hook, self._on_error):
            if h is None:
                continue
            try:
                h(where, exc)
            except Exception:  # an error hook must never kill a zenoh thread
                log.exception("error hook for %s raised", where)

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("Node is closed")

    def _track(self, entity: Any) -> None:
        with self._lock:
            if self._closed:
                # Raced with close(): undeclare right away.
                with contextlib.suppress(Exception):
                    entity.undeclare()
                raise RuntimeError("Node is closed")
            self._entities.append(entity)

    # -- pub/sub ---------------------------------------------------------
    def publish(self, key: str, payload: bytes, *, cache: int = 0) -> None:
        """Put ``payload`` on ``key`` through a per-key publisher.

        With ``cache`` > 0 it is a zenoh-ext advanced publisher that keeps its last
        ``cache`` samples for late subscribers and for recovery after a drop (see
        :meth:`subscribe` with ``durable``); its sequence numbers and sporadic
        heartbeat let subscribers notice and fetch what they missed.
        """
        self._check_open()
        pub = self._publishers.get(key)
        if pub is None:
            with self._lock:
                self._check_open()
                pub = self._publishers.get(key)
                if pub is None:
                    pub = self._declare_publisher(key, cache)
                    self._publishers[key] = pub
        pub.put(payload)

    def declare(self, key: str, *, cache: int = 0) -> None:
        """Declare the publisher of ``key`` now, before its first :meth:`publish`: its
        subscribers (and, cached, its late-publisher watchers) know it beforehand."""
        self._check_open()
        with self._lock:
            self._check_open()
            if key not in self._publishers:
                self._publishers[key] = self._declare_publisher(key, cache)

    def unsubscribe(self, sub: Any) -> None:
        """Undeclare one subscriber made by :meth:`subscribe` (a no-op if closed or gone)."""
        with self._lock:
            if self._closed or sub not in self._entities:
                return
            self._entities.remove(sub)
        with contextlib.suppress(Exception):
            sub.undeclare()

    def _declare_publisher(self, key: str, cache: int) -> Any:
        if cache <= 0:
            return self._session.declare_publisher(key)
        return zenoh.ext.declare_advanced_publisher(
            self._session,
            key,
            cache=zenoh.ext.CacheConfig(cache),
            sample_miss_detection=zenoh.ext.MissDetectionConfig(
                heartbeat=None, sporadic_heartbeat=MISS_HEARTBEAT_S
            ),
            publisher_detection=True,
        )

    def put(self, key: str, payload: bytes) -> None:
        """One-off put without a cached publisher (for keys used once, such as noise)."""
        self._check_open()
        self._session.put(key, payload)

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
        self._check_open()
        where = f"subscribe:{key_expr}"

        def _cb(sample: zenoh.Sample) -> None:
            if self._closed:
                return
            try:
                handler(str(sample.key_expr), sample.payload.to_bytes())
            except Exception as exc:
                self.report(where, exc, on_error)

        sub = self._declare_subscriber(key_expr, _cb, durable)
        self._track(sub)
        return sub

    def _declare_subscriber(self, key_expr: str, handler: Any, durable: bool) -> Any:
        if durable:
            return zenoh.ext.declare_advanced_subscriber(
                self._session,
                key_expr,
                handler,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
                recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True),
            )
        return self._session.declare_subscriber(key_expr, handler)

    def subscribe_ring(self, key_expr: str, capacity: int) -> RingSubscription:
        """Subscribe into a drop-oldest ring buffer of ``capacity`` samples."""
        return self.subscribe_channel(key_expr, capacity, ring=True)

    def subscribe_channel(
        self, key_expr: str, capacity: int, *, ring: bool = False, durable: bool = False
    ) -> ChannelSubscription[tuple[str, bytes]]:
        """Subscribe into a channel of ``capacity`` samples: FIFO (a full one makes the
        link wait) or, with ``ring``, drop-oldest; ``durable`` as in :meth:`subscribe`."""
        self._check_open()
        if capacity < 1:
            raise ValueError("capacity must be >= 1")
        kind = zenoh.handlers.RingChannel if ring else zenoh.handlers.FifoChannel
        declared = self._declare_subscriber(key_expr, kind(capacity), durable)
        sub = ChannelSubscription(declared, _data)
        self._track(sub)
        return sub

    # -- liveliness ------------------------------------------------------
    def liveliness_token(self, key: str) -> zenoh.LivelinessToken:
        """Declare a liveliness token alive for as long as this session."""
        self._check_open()
        token = self._session.liveliness().declare_token(key)
        with self._lock:
            self._tokens.append(token)
        return token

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
        self._check_open()
        where = f"liveliness:{key_expr}"

        def _cb(sample: zenoh.Sample) -> None:
            if self._closed:
                return
            try:
                on_change(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)
            except Exception as exc:
                self.report(where, exc, on_error)

        sub = self._declare_liveliness(key_expr, _cb, history)
        self._track(sub)
        return sub

    def _declare_liveliness(self, key_expr: str, handler: Any, history: bool) -> Any:
        return self._session.liveliness().declare_subscriber(key_expr, handler, history=history)

    def watch_liveliness_channel(
        self, key_expr: str, capacity: int
    ) -> ChannelSubscription[tuple[str, bool]]:
        """Tokens matching ``key_expr`` (those that exist, then every change) as
        ``(key, alive)`` in a FIFO channel of ``capacity``: :meth:`watch_liveliness`
        without Python on zenoh's threads."""
        self._check_open()
        sub = self._declare_liveliness(key_expr, zenoh.handlers.FifoChannel(capacity), True)
        watch = ChannelSubscription(sub, _presence)
        self._track(watch)
        return watch

    def alive(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        """One-shot query of the liveliness tokens currently matching ``key_expr``."""
        self._check_open()
        replies = self._session.liveliness().get(key_expr, timeout=timeout_s)
        out: list[str] = []
        for reply in replies:
            sample = reply.ok
            if sample is not None:
                out.append(str(sample.key_expr))
        return out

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
        self._check_open()
        where = f"queryable:{key}"
        key_is_wild = _is_wild(key)

        def _cb(query: zenoh.Query) -> None:
            with query:
                if self._closed:
                    return
                qkey = str(query.key_expr)
                try:
                    raw = query.payload
                    result = handler(qkey, None if raw is None else raw.to_bytes())
                    if result is not None:
                        query.reply(qkey if key_is_wild else key, result)
                except Exception as exc:
                    self.report(where, exc, on_error)
                    with contextlib.suppress(Exception):
                        query.reply_err(repr(exc))

        qbl = self._session.declare_queryable(key, _cb, complete=complete)
        self._track(qbl)
        return qbl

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
        self._check_open()
        replies = self._session.get(
            key_expr,
            payload=payload,
            timeout=timeout_s,
            consolidation=consolidation,
            target=target,
        )
        out: list[tuple[str, bytes]] = []
        for reply in replies:
            sample = reply.ok
            if sample is not None:
                out.append((str(sample.key_expr), sample.payload.to_bytes()))
            else:
                err = reply.err
                log.debug("get %s: error reply %r", key_expr, err and err.payload.to_bytes())
        return out

    def get_async(
        self,
        key_expr: str,
        on_reply: Callable[[str, bytes], None],
        timeout_s: float = 1.0,
        payload: bytes | None = None,
    ) -> None:
        """Query all matching queryables without waiting: ``on_reply(key, payload)`` for
        each OK reply, on a zenoh thread (errors counted as for callbacks)."""
        self._check_open()
        where = f"get:{key_expr}"

        def _cb(reply: zenoh.Reply) -> None:
            if self._closed:
                return
            try:
                sample = reply.ok
                if sample is not None:
                    on_reply(str(sample.key_expr), sample.payload.to_bytes())
            except Exception as exc:
                self.report(where, exc, None)

        self._session.get(
            key_expr,
            _cb,
            payload=payload,
            timeout=timeout_s,
            consolidation=zenoh.ConsolidationMode.NONE,
            target=zenoh.QueryTarget.ALL,
        )

    # -- shutdown --------------------------------------------------------
    def close(self, timeout_s: float = 2.0) -> bool:
        """Undeclare everything, then close the session, bounded by ``timeout_s``.

        Returns True if teardown finished in time (False: it is still running
        in a daemon thread and will not block interpreter exit).  Idempotent.
        """
        with self._lock:
            if self._closed:
                return True
            self._closed = True
            entities = list(reversed(self._entities))
            tokens = list(reversed(self._tokens))
            publishers = list(self._publishers.values())
            self._entities.clear()
            self._tokens.clear()
            self._publishers.clear()

        def _teardown() -> None:
            for obj in [*entities, *publishers, *tokens]:
                try:
                    obj.undeclare()
                except Exception as exc:  # already undeclared by the user, etc.
                    log.debug("undeclare %r failed: %r", obj, exc)
            try:
                _untyped(self._session).close()
            except Exception as exc:
                log.warning("session.close failed: %r", exc)

        worker = threading.Thread(target=_teardown, name="zenoh-close", daemon=True)
        worker.start()
        worker.join(timeout_s)
        if worker.is_alive():
            log.warning("zenoh teardown did not finish within %.1fs", timeout_s)
            return False
        return True
