"""An in-memory bus with a delivery delay, for running agents in one process."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from schemas.messages import Message


@dataclass
class Bus:
    """Messages published at t reach everyone at the first delivery at or after t + latency."""

    latency: float = 0.0
    queue: deque[tuple[float, Message]] = field(default_factory=deque)
    log: list[tuple[float, Message]] | None = None

    def publish(self, t: float, msg: Message) -> None:
        self.queue.append((t + self.latency, msg))
        if self.log is not None:
            self.log.append((t, msg))

    def deliver(self, t: float) -> list[Message]:
        """Everything due by t, in publication order."""
        out: list[Message] = []
        while self.queue and self.queue[0][0] <= t:
            out.append(self.queue.popleft()[1])
        return out
