"""A node's queries: queryables that answer with bytes, and gets that wait or call back.

A get asks *all* matching queryables and keeps every reply (no consolidation)
unless told otherwise: a swarm asks its members, not the nearest one.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable

import zenoh

from agents.runtime.node_core import ErrorHook, NodeCore, log


def _is_wild(key_expr: str) -> bool:
    return "*" in key_expr


class Queries:
    """Query and reply through a node's core (see the `Node` methods that hand over to it)."""

    def __init__(self, core: NodeCore) -> None:
        self._core = core

    def queryable(
        self,
        key: str,
        handler: Callable[[str, bytes | None], bytes | None],
        complete: bool,
        on_error: ErrorHook | None,
    ) -> zenoh.Queryable[None]:
        """A queryable replying what ``handler`` returns; what it raises is reported and
        answered with an error reply."""
        core = self._core
        core.check_open()
        where = f"queryable:{key}"
        key_is_wild = _is_wild(key)

        def _cb(query: zenoh.Query) -> None:
            with query:
                if core.closed:
                    return
                qkey = str(query.key_expr)
                try:
                    raw = query.payload
                    result = handler(qkey, None if raw is None else raw.to_bytes())
                    if result is not None:
                        query.reply(qkey if key_is_wild else key, result)
                except Exception as exc:
                    core.report(where, exc, on_error)
                    with contextlib.suppress(Exception):
                        query.reply_err(repr(exc))

        qbl = core.session.declare_queryable(key, _cb, complete=complete)
        core.track(qbl)
        return qbl

    def get(
        self,
        key_expr: str,
        payload: bytes | None,
        timeout_s: float,
        consolidation: zenoh.ConsolidationMode,
        target: zenoh.QueryTarget,
    ) -> list[tuple[str, bytes]]:
        self._core.check_open()
        replies = self._core.session.get(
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
        timeout_s: float,
        payload: bytes | None,
    ) -> None:
        core = self._core
        core.check_open()

        def _run(reply: zenoh.Reply) -> None:
            sample = reply.ok
            if sample is not None:
                on_reply(str(sample.key_expr), sample.payload.to_bytes())

        core.session.get(
            key_expr,
            core.callback(f"get:{key_expr}", None, _run),
            payload=payload,
            timeout=timeout_s,
            consolidation=zenoh.ConsolidationMode.NONE,
            target=zenoh.QueryTarget.ALL,
        )
