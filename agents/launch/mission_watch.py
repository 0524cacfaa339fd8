"""A running `swarm launch` mission as the launcher sees it: what it hears and who is up.

The launcher is one more client of the routers: it checks what it hears as any
receiver does, follows the agents' liveliness tokens, and counts as up only the
UAVs that can act (not frozen, cut or waiting to respawn), since that is who the
outcome and the convergence targets are judged against.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from agents.launch.faults import Injector
from agents.launch.mission_setup import SiteMap
from agents.launch.progress import Tracker
from agents.launch.supervisor import Supervisor
from agents.runtime.common import Clock, Inbox, subscribe
from agents.runtime.node import Node
from schemas.messages import Heartbeat, Partition
from schemas.scenario import Scenario
from swarm.evidence.convergence import Convergence
from swarm.mission.scenario import to_json
from swarm.wire.keys import Keys
from swarm.wire.validate import Limits, Validator

# What the launcher subscribes to: what the tracker follows (plans: the summary's
# search-theory accounting), and the partitions and heartbeats convergence is judged by.
HEARD = (
    "heartbeat",
    "plan",
    "detection",
    "partition",
    "coverage",
    "alert",
    "event",
    "membership",
    "dropped",
    "leave",
)


def site_uavs(uavs: Sequence[str], site_map: SiteMap | None) -> dict[str, list[str]]:
    """Site id -> the UAVs that run there (empty on one host)."""
    if site_map is None:
        return {}
    of = site_map.layout.of
    return {site: [u for u in uavs if of.get(u) == k] for k, site in enumerate(site_map.ids)}


class Listener:
    """What the launcher hears: the agents' messages, checked at its sim time once started,
    and whose liveliness token is up (`tokens`, shared with whoever asks)."""

    def __init__(
        self,
        scenario: Scenario,
        keys: Keys,
        time_scale: float,
        tokens: set[str],
        tracker: Tracker,
        conv: Convergence,
    ) -> None:
        self.keys, self.tokens, self.tracker, self.conv = keys, tokens, tracker, conv
        self.started = Clock(None, time_scale)
        limits = Limits.for_scenario(scenario, time_scale)
        self.inbox = Inbox(Validator(scenario, keys, limits), self.started.now_or_none)
        self.scenario = scenario

    def listen(self, node: Node) -> None:
        """Subscribe, follow the tokens, and answer for the scenario."""
        subscribe(node, self.keys, HEARD, self.inbox.push)

        def on_alive(key: str, up: bool) -> None:
            ident = key.rsplit("/", 1)[-1]
            (self.tokens.add if up else self.tokens.discard)(ident)

        node.watch_liveliness(self.keys.all_alive, on_alive)
        # `swarm view --mission M` asks for the scenario here: self-contained, files read.
        text = to_json(self.scenario)
        node.queryable(self.keys.scenario, lambda key, payload: text)

    def take(self) -> None:
        """Feed what was heard to the tracker, and the partition versions to convergence."""
        for key, msg in self.inbox.drain():
            self.tracker.take(key, msg)
            if isinstance(msg, Heartbeat):
                self.conv.saw(msg.uav, msg.partition_version, msg.t)
            elif isinstance(msg, Partition):
                self.conv.saw(msg.uav, msg.version, msg.t)

    def take_rest(self) -> None:
        """Feed the tracker what was heard last (the agents' words on their way out)."""
        for key, msg in self.inbox.drain():
            self.tracker.take(key, msg)


@dataclass
class Presence:
    """Which UAVs are up, and which of them can hear each other."""

    # Every UAV of the scenario, in its order.
    uavs: list[str]
    # Agents started elsewhere: only their token says they are up.
    external: tuple[str, ...]
    tokens: set[str]
    sup: Supervisor
    injector: Injector
    # The sites, whose split sides say who can hear whom (None: one host).
    site_map: SiteMap | None

    def up(self) -> set[str]:
        """UAVs that are running and not frozen, cut, killed or waiting to respawn, and the
        external ones (started elsewhere) whose token is up."""
        here = self.sup.running(self.uavs)
        return (here | self.outside_up()) - self.injector.frozen

    def outside_up(self) -> set[str]:
        """External UAVs whose liveliness token we hold: we have no process to watch."""
        return {u for u in self.uavs if u in self.external} & set(self.tokens)

    def groups(self) -> list[set[str]]:
        """The UAVs that are up, by which of them can hear each other (split sides)."""
        up = self.up()
        sides, site_map = self.injector.sides, self.site_map
        if sides is None or site_map is None:
            return [up]
        of = site_map.layout.of
        index = {site: k for k, site in enumerate(site_map.ids)}
        return [{u for u in up if of[u] in {index[s] for s in side}} for side in sides]

    def alive_at_end(self) -> set[str]:
        """The UAVs still running (or, if external, still holding a token)."""
        here = {p.ident for p in self.sup.procs if p.alive()}
        return (here | self.outside_up()) & set(self.uavs)
