"""A subscription whose samples wait in a zenoh channel, read from the agent's own loop.

What :meth:`agents.runtime.node.Node.subscribe_channel`, ``subscribe_ring`` and
``watch_liveliness_channel`` return: a high-rate stream is read without Python
on zenoh's threads.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Any, Generic, TypeVar

import zenoh

from agents.runtime.node_core import untyped

_T = TypeVar("_T")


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
            untyped(self._sub).undeclare()


class ChannelClosed(Exception):
    """The channel's subscriber was undeclared (or its session closed)."""


def data(sample: zenoh.Sample) -> tuple[str, bytes]:
    """A sample as ``(key, payload)``."""
    return str(sample.key_expr), sample.payload.to_bytes()


def presence(sample: zenoh.Sample) -> tuple[str, bool]:
    """A liveliness sample as ``(key, alive)``."""
    return str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT


RingSubscription = ChannelSubscription[tuple[str, bytes]]
