"""A UAV's decisions: the state machine every strategy shares, and one module per strategy.

`machine` holds the state, the flight, the coverage, the battery and the team,
and the shared modes (sweep, resume, return, done). `search` is the interface a
strategy implements and the table of strategies; `wbe_search` and `pmap_search`
are the two that search for alerted survivors (the lawnmower only sweeps: the
interface's own defaults). Importing this package registers them all.
"""

from swarm.uav import pmap_search, wbe_search
from swarm.uav.machine import (
    CellBox,
    Inputs,
    Starts,
    Strategy,
    UavConfig,
    UavState,
    battery,
    heartbeat,
    hover,
    init,
    mission_state,
    next_wakeup,
    pose,
    step,
    survivor_model,
)
from swarm.uav.search import SEARCHES, Search, search_of

__all__ = [
    "SEARCHES",
    "CellBox",
    "Inputs",
    "Search",
    "Starts",
    "Strategy",
    "UavConfig",
    "UavState",
    "battery",
    "heartbeat",
    "hover",
    "init",
    "mission_state",
    "next_wakeup",
    "pmap_search",
    "pose",
    "search_of",
    "step",
    "survivor_model",
    "wbe_search",
]
