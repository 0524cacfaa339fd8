"""The README and docs/: short front page, no link leaves the repository, every link
resolves (files and anchors), and docs/performance.md is what bench/results/ says."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")
TOPICS = {
    "launch",
    "transport",
    "foxglove",
    "verify",
    "planners",
    "faults",
    "sites-and-security",
    "montecarlo",
    "scenario",
    "architecture",
    "performance",
}


def anchors(page: Path) -> set[str]:
    """GitHub's anchors of a page's headings."""
    out = set()
    for line in page.read_text().splitlines():
        if line.startswith("#"):
            text = line.lstrip("#").strip().lower()
            out.add(re.sub(r"[^\w\- ]", "", text).replace(" ", "-"))
    return out


def test_the_readme_is_a_short_front_page_with_a_page_per_topic() -> None:
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 250, len(lines)
    assert {p.stem for p in (ROOT / "docs").glob("*.md")} >= TOPICS
    text = "\n".join(lines)
    for topic in TOPICS:
        assert f"(docs/{topic}.md)" in text, f"the README does not link docs/{topic}.md"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_link_stays_in_the_repository_and_resolves(page: Path) -> None:
    text = page.read_text()
    assert "../shared" not in text, "a link outside the repository"
    for target in LINK.findall(text):
        assert "://" not in target, f"{target}: a link outside the repository"
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        assert dest.is_relative_to(ROOT), f"{target} leaves the repository"
        assert dest.exists(), f"{target}: no such file"
        if anchor:
            assert anchor in anchors(dest), f"{target}: no such heading in {dest.name}"


def test_the_performance_page_is_what_the_benchmark_files_say() -> None:
    res = subprocess.run(
        [sys.executable, "-m", "bench.performance_page", "--check"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
