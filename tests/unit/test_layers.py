"""Imports run one way: every import of every module, lazy ones included, read from its source.

The layers, bottom up: `schemas`; the core (`swarm`, but for its offline tools and
the command line); the recording I/O (`mcapio`); the offline tools
(`swarm.tools`) and the agents (`agents`), side by side, neither importing the
other; then the command line (`swarm_cli`) and `bench`, which may import anything.
A module may import its own layer and those below it, nothing above or beside.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# Layer name -> the layers it may import (itself included).
ALLOWED: dict[str, set[str]] = {
    "schemas": {"schemas"},
    "core": {"schemas", "core"},
    "mcapio": {"schemas", "core", "mcapio"},
    "tools": {"schemas", "core", "mcapio", "tools"},
    "agents": {"schemas", "core", "mcapio", "agents"},
    "cli": {"schemas", "core", "mcapio", "tools", "agents", "cli"},
    "bench": {"schemas", "core", "mcapio", "tools", "agents", "cli", "bench", "tests"},
}
# Third-party packages the pure core must never import: it does no I/O of its own.
CORE_FORBIDS = ("zenoh", "mcap", "matplotlib", "websockets", "zstandard")


# Top-level package -> its layer; `swarm.tools` is a layer of its own inside `swarm`.
LAYER_OF_PACKAGE = {
    "schemas": "schemas",
    "swarm": "core",
    "mcapio": "mcapio",
    "agents": "agents",
    "swarm_cli": "cli",
    "bench": "bench",
    "tests": "tests",
}


def layer_of(module: str) -> str | None:
    """The layer a dotted module name belongs to; None: not ours (the stdlib, a dependency)."""
    if module == "swarm.tools" or module.startswith("swarm.tools."):
        return "tools"
    return LAYER_OF_PACKAGE.get(module.split(".")[0])


def modules() -> list[tuple[str, Path]]:
    """(dotted name, path) of every module in the layered packages."""
    out = []
    for top in ("schemas", "swarm", "mcapio", "agents", "swarm_cli", "bench"):
        for path in sorted((ROOT / top).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            out.append((".".join(parts), path))
    return out


def imports(name: str, path: Path) -> list[tuple[int, str]]:
    """(line, dotted module) of every import in the file: top level, in functions, under
    TYPE_CHECKING; a relative import resolved against the module's package."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*up, base] if base else up)
            # `from swarm import tools` imports swarm.tools: judge each name as a submodule too.
            out.append((node.lineno, base))
            out += [(node.lineno, f"{base}.{a.name}") for a in node.names if a.name != "*"]
    return out


MODULES = modules()


def test_the_layers_are_found() -> None:
    layers = {layer_of(name) for name, _ in MODULES}
    assert {"schemas", "core", "mcapio", "tools", "agents", "cli", "bench"} <= layers


@pytest.mark.parametrize(("name", "path"), MODULES, ids=[n for n, _ in MODULES])
def test_a_module_imports_only_its_layer_and_those_below(name: str, path: Path) -> None:
    mine = layer_of(name)
    assert mine is not None
    bad = []
    for line, target in imports(name, path):
        theirs = layer_of(target)
        if theirs is not None and theirs not in ALLOWED[mine]:
            bad.append(f"{path.relative_to(ROOT)}:{line}: {mine} imports {target} ({theirs})")
        if mine == "core" and target.split(".")[0] in CORE_FORBIDS:
            bad.append(f"{path.relative_to(ROOT)}:{line}: the core imports {target}")
    assert not bad, "\n".join(bad)


def test_the_rule_catches_an_upward_import(tmp_path: Path) -> None:
    """The checker itself: a lazy import of the agents inside a core function is seen."""
    src = tmp_path / "x.py"
    src.write_text("def f():\n    from agents.runtime import node\n    from . import tools\n")
    found = imports("swarm.x", src)
    assert (2, "agents.runtime.node") in found
    assert (3, "swarm.tools") in found
    assert layer_of("agents.runtime.node") not in ALLOWED["core"]
    assert layer_of("swarm.tools") not in ALLOWED["core"]
