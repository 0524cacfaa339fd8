"""A node's publishing and subscribing: per-key publishers, callback and channel subscribers.

Cached publishers and durable subscribers are zenoh-ext's advanced ones: a
publisher keeps its last samples for late subscribers and for recovery after
a drop, and its sequence numbers and sporadic heartbeat let subscribers notice
and fetch what they missed.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Any

import zenoh
import zenoh.ext

from agents.runtime.node_channel import ChannelSubscription, data
from agents.runtime.node_core import ErrorHook, NodeCore

# An advanced publisher says how far it has got this often, if it published since.
MISS_HEARTBEAT_S = 0.5


class PubSub:
    """Publish and subscribe through a node's core (see the `Node` methods of the same name)."""

    def __init__(self, core: NodeCore) -> None:
        self._core = core

    def publish(self, key: str, payload: bytes, cache: int) -> None:
        """Put ``payload`` on ``key`` through its publisher, declared on first use."""
        core = self._core
        core.check_open()
        pub = core.publishers.get(key)
        if pub is None:
            with core.lock:
                core.check_open()
                pub = core.publishers.get(key)
                if pub is None:
                    pub = self._declare_publisher(key, cache)
                    core.publishers[key] = pub
        pub.put(payload)

    def declare(self, key: str, cache: int) -> None:
        core = self._core
        core.check_open()
        with core.lock:
            core.check_open()
            if key not in core.publishers:
                core.publishers[key] = self._declare_publisher(key, cache)

    def unsubscribe(self, sub: Any) -> None:
        if not self._core.untrack(sub):
            return
        with contextlib.suppress(Exception):
            sub.undeclare()

    def put(self, key: str, payload: bytes) -> None:
        self._core.check_open()
        self._core.session.put(key, payload)

    def subscribe(
        self,
        key_expr: str,
        handler: Callable[[str, bytes], None],
        durable: bool,
        on_error: ErrorHook | None,
    ) -> Any:
        """A subscriber calling ``handler(key, payload)``; what it raises is reported."""
        core = self._core
        core.check_open()

        def _run(sample: zenoh.Sample) -> None:
            handler(str(sample.key_expr), sample.payload.to_bytes())

        cb = core.callback(f"subscribe:{key_expr}", on_error, _run)
        sub = self._declare_subscriber(key_expr, cb, durable)
        core.track(sub)
        return sub

    def subscribe_channel(
        self, key_expr: str, capacity: int, ring: bool, durable: bool
    ) -> ChannelSubscription[tuple[str, bytes]]:
        self._core.check_open()
        if capacity < 1:
            raise ValueError("capacity must be >= 1")
        kind = zenoh.handlers.RingChannel if ring else zenoh.handlers.FifoChannel
        declared = self._declare_subscriber(key_expr, kind(capacity), durable)
        sub = ChannelSubscription(declared, data)
        self._core.track(sub)
        return sub

    def _declare_publisher(self, key: str, cache: int) -> Any:
        session = self._core.session
        if cache <= 0:
            return session.declare_publisher(key)
        return zenoh.ext.declare_advanced_publisher(
            session,
            key,
            cache=zenoh.ext.CacheConfig(cache),
            sample_miss_detection=zenoh.ext.MissDetectionConfig(
                heartbeat=None, sporadic_heartbeat=MISS_HEARTBEAT_S
            ),
            publisher_detection=True,
        )

    def _declare_subscriber(self, key_expr: str, handler: Any, durable: bool) -> Any:
        session = self._core.session
        if durable:
            return zenoh.ext.declare_advanced_subscriber(
                session,
                key_expr,
                handler,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
                recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True),
            )
        return session.declare_subscriber(key_expr, handler)
