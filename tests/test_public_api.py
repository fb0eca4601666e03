"""The public surface: every name of every subpackage's ``__all__`` imports and is documented, the
issue's import line works, and the package has no import cycle."""

from __future__ import annotations

import ast
import importlib
import inspect
import re
from pathlib import Path

import pytest

import sea_torchrl

SUBPACKAGES = ("sim", "mapping", "planning", "models", "transforms", "sac")
ROOT = Path(sea_torchrl.__file__).parent


@pytest.mark.parametrize("name", SUBPACKAGES)
def test_every_public_name_imports_and_has_a_docstring(name):
    module = importlib.import_module(f"sea_torchrl.{name}")
    assert module.__doc__, name
    assert len(module.__all__) == len(set(module.__all__)), name
    for public in module.__all__:
        obj = getattr(module, public)  # AttributeError: exported but missing
        assert not public.startswith("_"), public
        if inspect.isclass(obj) or inspect.isfunction(obj):
            assert inspect.getdoc(obj), f"sea_torchrl.{name}.{public} has no docstring"


def test_the_transforms_import_line_of_the_issue():
    from sea_torchrl.transforms import (  # noqa: F401
        ConfidenceAwareFullMapper,
        ConfidenceEstimation,
        ExplorationMetrics,
        MapCompletion,
        SEAReward,
        SemanticMapping,
    )


def module_imports() -> dict[str, set[str]]:
    """Module -> the package modules it imports at import time (module level, not inside functions)."""
    graph = {}
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT.parent).with_suffix("")
        name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        deps = set()
        for node in ast.parse(path.read_text()).body:  # module level only: lazy imports break cycles
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                if node.module.startswith("sea_torchrl"):
                    deps.add(node.module)
                    deps.update(f"{node.module}.{a.name}" for a in node.names)
            elif isinstance(node, ast.Import):
                deps.update(a.name for a in node.names if a.name.startswith("sea_torchrl"))
        # importing a.b.c runs the packages a.b and a first: their __init__ modules are imported too
        deps.update(".".join(d.split(".")[:i]) for d in list(deps) for i in range(2, d.count(".") + 1))
        graph[name] = deps
    return {k: {d for d in v if d in graph and d != k} for k, v in graph.items()}


def test_no_import_cycle_inside_the_package():
    graph = module_imports()
    assert "sea_torchrl.transforms.base" in graph["sea_torchrl.envs"] or "sea_torchrl.transforms" in graph[
        "sea_torchrl.envs"
    ]  # the walk sees the package's imports
    # a package's __init__ re-exporting its modules is not a cycle with them: drop edges child -> own parent
    for name, deps in graph.items():
        deps.difference_update({p for p in deps if name.startswith(p + ".")})
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(graph[node]):
            if state.get(dep) == 1:
                cycle = stack[stack.index(dep):] + [dep]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if dep not in state:
                visit(dep)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)


def test_the_architecture_page_is_the_import_graph():
    graph = module_imports()
    group = {m: (m.split(".")[1] if m.count(".") else m) for m in graph}
    actual: dict[str, set[str]] = {}
    for m, deps in graph.items():
        actual.setdefault(group[m], set()).update(group[d] for d in deps if group[d] != group[m])
    actual.pop("sea_torchrl", None)
    for deps in actual.values():
        deps.discard("sea_torchrl")
    page = (ROOT.parent.parent / "docs" / "architecture.md").read_text()
    documented = {}
    for row in page.splitlines():
        cells = [c.strip() for c in row.split(" | ")]
        if row.startswith("| `") and len(cells) == 3:
            name = cells[0].strip("| `")
            documented[name] = set(re.findall(r"`(\w+)`", cells[2]))
    assert documented == actual
