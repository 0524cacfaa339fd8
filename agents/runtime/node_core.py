"""What every part of a :class:`agents.runtime.node.Node` shares: its zenoh session, the entities
declared through it, the count of callback errors, and the bounded close.

The node's publishing, liveliness and queries (agents/runtime/node_pubsub.py,
agents/runtime/node_live.py, agents/runtime/node_query.py) each hold this one core, so they
track what they declare in one place and a close undeclares all of it.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Callable
from typing import Any, TypeVar

import zenoh

# Every part of a node logs as the node.
log = logging.getLogger("agents.runtime.node")

#: Called as ``hook(where, exc)`` when a user callback raised; ``where`` names
#: the failing entity (e.g. ``"subscribe:swarm/**"``).
ErrorHook = Callable[[str, BaseException], None]

_T = TypeVar("_T")


def untyped(obj: object) -> Any:
    """View ``obj`` as Any: some zenoh stub methods (undeclare/close) lack annotations."""
    return obj


class NodeCore:
    """One open zenoh session and everything declared through it, under one lock."""

    def __init__(self, config: zenoh.Config, on_error: ErrorHook | None) -> None:
        self.lock = threading.Lock()
        self.closed = False
        self.errors = 0
        # Per-key publishers, made on first use (see PubSub.publish).
        self.publishers: dict[str, zenoh.Publisher] = {}
        self.entities: list[Any] = []  # subscribers, queryables, rings
        self.tokens: list[zenoh.LivelinessToken] = []
        self._on_error = on_error
        self.session: zenoh.Session = zenoh.open(config)

    def check_open(self) -> None:
        if self.closed:
            raise RuntimeError("Node is closed")

    def track(self, entity: Any) -> None:
        """Keep ``entity`` for the close (undeclared at once if the close came first)."""
        with self.lock:
            if self.closed:
                # Raced with close(): undeclare right away.
                with contextlib.suppress(Exception):
                    entity.undeclare()
                raise RuntimeError("Node is closed")
            self.entities.append(entity)

    def untrack(self, entity: Any) -> bool:
        """Forget ``entity``; False if it was not tracked (or the node is closed)."""
        with self.lock:
            if self.closed or entity not in self.entities:
                return False
            self.entities.remove(entity)
            return True

    def keep_token(self, token: zenoh.LivelinessToken) -> None:
        with self.lock:
            self.tokens.append(token)

    def report(self, where: str, exc: BaseException, hook: ErrorHook | None = None) -> None:
        """Count and log an error raised by code run for this node (a callback, a thread
        of the caller's), and hand it to the hooks."""
        with self.lock:
            self.errors += 1
        log.error("callback %s raised %r", where, exc, exc_info=exc)
        for h in (hook, self._on_error):
            if h is None:
                continue
            try:
                h(where, exc)
            except Exception:  # an error hook must never kill a zenoh thread
                log.exception("error hook for %s raised", where)

    def callback(
        self, where: str, hook: ErrorHook | None, run: Callable[[_T], None]
    ) -> Callable[[_T], None]:
        """``run`` as a zenoh callback: skipped once closed, and what it raises is reported
        (zenoh would swallow it)."""

        def _cb(arg: _T) -> None:
            if self.closed:
                return
            try:
                run(arg)
            except Exception as exc:
                self.report(where, exc, hook)

        return _cb

    def close(self, timeout_s: float) -> bool:
        """Undeclare everything, then close the session, bounded by ``timeout_s``.

        Returns True if teardown finished in time (False: it is still running
        in a daemon thread and will not block interpreter exit).  Idempotent.
        """
        with self.lock:
            if self.closed:
                return True
            self.closed = True
            entities = list(reversed(self.entities))
            tokens = list(reversed(self.tokens))
            publishers = list(self.publishers.values())
            self.entities.clear()
            self.tokens.clear()
            self.publishers.clear()

        def _teardown() -> None:
            for obj in [*entities, *publishers, *tokens]:
                try:
                    obj.undeclare()
                except Exception as exc:  # already undeclared by the user, etc.
                    log.debug("undeclare %r failed: %r", obj, exc)
            try:
                untyped(self.session).close()
            except Exception as exc:
                log.warning("session.close failed: %r", exc)

        worker = threading.Thread(target=_teardown, name="zenoh-close", daemon=True)
        worker.start()
        worker.join(timeout_s)
        if worker.is_alive():
            log.warning("zenoh teardown did not finish within %.1fs", timeout_s)
            return False
        return True
