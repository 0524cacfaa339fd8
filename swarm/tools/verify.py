"""`swarm verify`: a recording's history checked against the swarm's promises
(`swarm.evidence.verify`).

Reading the file is the only I/O here: the recording's bus messages (not its derived
channels) become the history, its metadata gives the scenario, and its Start message
the time scale.
"""

from __future__ import annotations

from collections.abc import Mapping

from mcapio.recording import Recording
from schemas.messages import Start
from schemas.scenario import Scenario
from swarm.evidence.history import Seen
from swarm.evidence.verify import Bounds, Verdict, check
from swarm.wire.keys import Keys


class VerifyError(ValueError):
    """A recording that cannot be judged: no scenario, no bus messages."""


def time_scale_of(rec: Recording, scenario: Scenario) -> float:
    """The time scale the mission ran at: its Start message's, else the scenario's."""
    for r in rec.records:
        if isinstance(r.message, Start):
            return r.message.time_scale
    return scenario.time_scale


def history(rec: Recording) -> list[Seen]:
    """Every record of a bus key (liveliness included), in file order: as the recorder
    heard them on each of its subscriptions (the order across them is not kept)."""
    return [Seen(r.topic, r.data, r.log_ns) for r in rec.records if not r.topic.startswith("/")]


def verify(
    rec: Recording,
    scenario: Scenario | None = None,
    overrides: Mapping[str, str] | None = None,
) -> Verdict:
    """Check a recording; the scenario defaults to the one stored in it."""
    sc = scenario or rec.scenario()
    if sc is None:
        raise VerifyError("the recording holds no scenario metadata (give --scenario F)")
    mission = rec.metadata.get("scenario", {}).get("mission") or sc.mission or "mission"
    seen = history(rec)
    if not seen:
        raise VerifyError("the recording holds no bus messages")
    bounds = Bounds.for_scenario(sc, time_scale_of(rec, sc))
    if overrides:
        bounds = bounds.override(overrides)
    env = sc.environment
    return check(seen, sc, bounds, Keys.for_area(mission, env.width, env.height))
