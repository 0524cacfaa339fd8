"""The camera's chance of seeing a survivor on a pass, and the seeded draw of each pass.

A pass is one stretch of time a survivor stays within a UAV's detection radius. Each
pass is drawn once, from (the mission's seed, the UAV, the survivor, the pass's index),
so a UAV process, the tick engine and the event engine draw the same outcome for it.
"""

from __future__ import annotations

import hashlib
import math

from schemas.scenario import DetectionModel


def pass_pd(model: DetectionModel | None, spacing: float) -> float:
    """The chance that one pass detects: the model's pd, or 1 - exp(-W/S) from its sweep
    width W and the track spacing S (search theory's POD of one sweep); 1 without one."""
    if model is None:
        return 1.0
    if model.sweep_width is not None:
        return 1.0 - math.exp(-model.sweep_width / spacing)
    return 1.0 if model.pd is None else model.pd


def detects(seed: int, uav: str, survivor: str, index: int, pd: float) -> bool:
    """Whether pass `index` of `uav` over `survivor` detects it (always, at pd = 1)."""
    if pd >= 1.0:
        return True
    key = f"{seed}/{uav}/{survivor}/{index}".encode()
    draw = int.from_bytes(hashlib.blake2b(key, digest_size=8).digest(), "big") / 2.0**64
    return draw < pd
