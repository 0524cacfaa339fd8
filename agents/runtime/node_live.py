"""A node's liveliness: its own tokens, and watches and queries of everyone's.

A token lives as long as the session that declared it, so a process that dies
(or is cut off for a lease) loses its tokens and its watchers hear it gone.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import zenoh

from agents.runtime.node_channel import ChannelSubscription, presence
from agents.runtime.node_core import ErrorHook, NodeCore


class Liveliness:
    """Liveliness through a node's core (see the `Node` methods that hand over to it)."""

    def __init__(self, core: NodeCore) -> None:
        self._core = core

    def token(self, key: str) -> zenoh.LivelinessToken:
        self._core.check_open()
        token = self._core.session.liveliness().declare_token(key)
        self._core.keep_token(token)
        return token

    def watch(
        self,
        key_expr: str,
        on_change: Callable[[str, bool], None],
        history: bool,
        on_error: ErrorHook | None,
    ) -> zenoh.Subscriber[None]:
        """A watch calling ``on_change(key, alive)``; what it raises is reported."""
        core = self._core
        core.check_open()

        def _run(sample: zenoh.Sample) -> None:
            on_change(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        cb = core.callback(f"liveliness:{key_expr}", on_error, _run)
        sub = self._declare(key_expr, cb, history)
        core.track(sub)
        return sub

    def watch_channel(self, key_expr: str, capacity: int) -> ChannelSubscription[tuple[str, bool]]:
        self._core.check_open()
        sub = self._declare(key_expr, zenoh.handlers.FifoChannel(capacity), True)
        watch = ChannelSubscription(sub, presence)
        self._core.track(watch)
        return watch

    def alive(self, key_expr: str, timeout_s: float) -> list[str]:
        self._core.check_open()
        replies = self._core.session.liveliness().get(key_expr, timeout=timeout_s)
        out: list[str] = []
        for reply in replies:
            sample = reply.ok
            if sample is not None:
                out.append(str(sample.key_expr))
        return out

    def _declare(self, key_expr: str, handler: Any, history: bool) -> Any:
        return self._core.session.liveliness().declare_subscriber(
            key_expr, handler, history=history
        )
