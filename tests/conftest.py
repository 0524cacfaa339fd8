"""Fixtures shared by every test directory."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

# Each test's tier, by the folder it lives in: `make test-fast` runs `-m unit`.
TIERS = {"unit": "unit", "integration": "integration", "faults": "faults"}
# The benchmarks' regression guards run bench scripts at toy sizes: a tier of their own.
BENCH_FILES = {"test_bench_guards.py"}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark every test with its tier (unit, integration, faults or bench)."""
    here = Path(__file__).resolve().parent
    for item in items:
        path = Path(str(item.fspath)).resolve()
        if path.name in BENCH_FILES:
            item.add_marker(pytest.mark.bench)
            continue
        parts = path.relative_to(here).parts if path.is_relative_to(here) else ()
        tier = TIERS.get(parts[0]) if parts else None
        if tier is not None:
            item.add_marker(getattr(pytest.mark, tier))


@pytest.fixture(scope="module")
def hypothesis_without_local_constants() -> Iterator[None]:
    """Hypothesis examples that depend only on the test's source and the Hypothesis version.

    Hypothesis (6.131 and later) draws some integers, floats and strings from a pool of the
    constants in the source of every non-test module loaded at the time, and
    `derandomize=True` does not pin that pool: the examples then depend on which other
    modules happen to be imported. A whole-suite run collects every test file first, and so
    imports many more of the project's modules than one file run alone: the same
    derandomized test draws other examples (tests/unit/planners/test_partition.py met a failure only
    in whole-suite runs that way). Module-scoped (Hypothesis flags function-scoped fixtures
    of `@given` tests); opt in with `pytestmark = pytest.mark.usefixtures(...)`. It empties
    the pool (the built-in constants stay) and the cache of what it permits, for as long as
    the module's tests run."""
    from hypothesis.internal.conjecture import providers

    empty = providers.Constants()
    with pytest.MonkeyPatch.context() as mp:
        # raising: a Hypothesis without this hook fails here, not with drifting examples
        mp.setattr(providers, "_get_local_constants", lambda: empty)
        providers.CONSTANTS_CACHE.cache.clear()
        try:
            yield
        finally:
            providers.CONSTANTS_CACHE.cache.clear()
