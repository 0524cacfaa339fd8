"""Clean records: every record decoded as its key's type, from a sender of the roster."""

from __future__ import annotations

from collections.abc import Sequence

from swarm.evidence.history import Refused
from swarm.evidence.verify.common import Facts, Violation


def check_records(refused: Sequence[Refused], facts: Facts) -> list[Violation]:
    """A violation per key and reason of the records that did not decode as their key's
    type from a sender of the roster."""
    out = []
    for r in refused:
        agent = (facts.keys.parse(r.key) or ("", r.key, ""))[1]
        out.append(
            Violation(
                "records",
                agent,
                0.0,
                f"{r.count} record(s) on {r.key} refused ({r.reason}): {r.why}",
            )
        )
    return out
