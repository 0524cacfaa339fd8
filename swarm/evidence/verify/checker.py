"""Every promise's check run on one history, gathered into a Verdict."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence

from schemas.messages import Message
from schemas.scenario import Scenario
from swarm.evidence.history import Seen, history_of
from swarm.evidence.notices import describe
from swarm.evidence.verify.airspace import check_airspace
from swarm.evidence.verify.alerts import check_alerts
from swarm.evidence.verify.common import Bounds, Facts, Verdict, Violation
from swarm.evidence.verify.convergence import check_convergence
from swarm.evidence.verify.coverage import check_coverage
from swarm.evidence.verify.detections import check_detections
from swarm.evidence.verify.losses import check_losses
from swarm.evidence.verify.motion import check_motion
from swarm.evidence.verify.nothing_lost import check_nothing_lost
from swarm.evidence.verify.records import check_records
from swarm.wire.keys import Keys


def check_log(log: Iterable[tuple[float, Message]], scenario: Scenario, tick_s: float) -> Verdict:
    """Check a `swarm.sim` run's bus log (`keep_log=True`), ticked every `tick_s` sim s."""
    keys = Keys(scenario.mission or "mission")
    bounds = Bounds.for_scenario(scenario, scenario.time_scale, tick_s)
    return check(history_of(log, keys), scenario, bounds, keys)


def check(
    seen: Sequence[Seen], scenario: Scenario, bounds: Bounds, keys: Keys | None = None
) -> Verdict:
    """Check a history against every promise."""
    keys = keys or Keys(scenario.mission or "mission")
    facts = Facts(scenario, keys, bounds)
    bad_records = check_records(facts.read(seen), facts)
    facts.settle()
    checked: dict[str, int] = {}
    unjudged: Counter[str] = Counter()
    violations: list[Violation] = []
    misses: dict[str, str] = {}
    for name, fn in (
        ("motion", check_motion),
        ("airspace", check_airspace),
        ("detection", check_detections),
        ("coverage", check_coverage),
        ("alert", check_alerts),
        ("loss", check_losses),
        ("convergence", check_convergence),
    ):
        n, found, skipped = fn(facts)
        checked[name] = n
        violations += found
        if skipped:
            unjudged[name] += skipped
    n, found, misses, camera_misses = check_nothing_lost(facts)
    checked["nothing_lost"] = n
    violations += found
    checked["records"] = len(seen)
    violations += bad_records
    violations.sort(key=lambda v: (v.t, v.promise, v.agent))
    refused = {a: d.total for a, d in sorted(facts.dropped.items()) if d.total}
    faults = [f"{describe(f.notice)} @ t={f.t0:.2f}" for f in facts.faults if f.notice is not None]
    worst = {k: round(v, 4) for k, v in sorted(facts.worst.items())}
    return Verdict(
        bounds,
        checked,
        violations,
        dict(unjudged),
        refused,
        misses,
        faults,
        worst,
        facts.notes,
        camera_misses,
    )
