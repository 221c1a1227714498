"""The house's rules, read from the source: no import circles (imports inside functions
included), rooms of ``agents`` that import only rooms below them, the physics package that
imports nothing of ``agents``, short modules, and light imports where no network is needed."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mr_suspension_env", "agents")
# the rooms of agents from the bottom up: a module may import its own room and those below
ROOMS = ("ground", "controllers", "evaluation", "training", "export", "report", "cli")
GROUND = ("errors", "files", "seeds")  # agents' ground floor: plain modules
MAX_LINES = 600


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            mods[name.removesuffix(".__init__")] = path
    return mods


def _imports(mods: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the package modules it imports, anywhere in its body (function bodies too);
    an import of a package's ``__init__`` counts only through the submodules it names."""
    graph = {}
    for name, path in mods.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        targets = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*parts, base] if base else parts)
                found = [base, *(f"{base}.{a.name}" for a in node.names)]
            else:
                continue
            for target in found:
                while target and target not in mods:
                    target = target.rpartition(".")[0]
                if target and target != name and mods[target].name != "__init__.py":
                    targets.add(target)
        graph[name] = targets
    return graph


MODS = _modules()
GRAPH = _imports(MODS)


def _room(name: str) -> str:
    parts = name.split(".")
    return "ground" if len(parts) < 3 and (len(parts) == 1 or parts[1] in GROUND) else parts[1]


def test_no_import_circles():
    """Tarjan's strongly connected components of the import graph: none has two modules."""
    index, low, stack, on, circles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while not comp or comp[-1] != v:
                comp.append(stack.pop())
                on.discard(comp[-1])
            if len(comp) > 1:
                circles.append(sorted(comp))

    sys.setrecursionlimit(10_000)
    for v in GRAPH:
        if v not in index:
            visit(v)
    assert circles == []


def test_the_checker_sees_a_circle_inside_a_function(tmp_path):
    """The graph counts an import inside a function body (the usual way to hide a circle)."""
    pkg = tmp_path / "agents"
    pkg.mkdir()
    (pkg / "a.py").write_text("def f():\n    from agents.b import g\n")
    (pkg / "b.py").write_text("from agents.a import f\n")
    mods = {"agents.a": pkg / "a.py", "agents.b": pkg / "b.py"}
    assert _imports(mods) == {"agents.a": {"agents.b"}, "agents.b": {"agents.a"}}


def test_physics_imports_nothing_of_agents():
    offenders = {m: t for m, t in GRAPH.items() if m.startswith("mr_suspension_env")}
    assert {m: sorted(x for x in t if x.startswith("agents")) for m, t in offenders.items()} == {
        m: [] for m in offenders
    }


@pytest.mark.parametrize("ground", ["layout", "linalg", "validation", "metrics"])
def test_ground_modules_of_the_physics_import_nothing_of_the_package(ground):
    assert GRAPH[f"mr_suspension_env.{ground}"] == set()


def test_rooms_import_only_rooms_below_them():
    upward = [
        (m, t)
        for m, targets in GRAPH.items()
        if m.startswith("agents.")  # not the package itself: the facade re-exports every room
        for t in targets
        if t.startswith("agents") and ROOMS.index(_room(t)) > ROOMS.index(_room(m))
    ]
    assert upward == []


def test_every_agents_module_is_in_a_room():
    rooms = {_room(m) for m in MODS if m.startswith("agents.") and m.count(".") >= 1}
    assert rooms <= set(ROOMS)


def test_no_agents_module_is_over_600_lines():
    long = {
        m: n
        for m, p in MODS.items()
        if m.startswith("agents")
        if (n := len(p.read_text().splitlines())) > MAX_LINES
    }
    assert long == {}


@pytest.mark.parametrize(
    "module",
    [
        "agents",
        "agents.controllers",
        "agents.evaluation",
        "agents.evaluation.statistics",
        "agents.evaluation.verdict",
        "agents.evaluation.episodes",
        "agents.controllers.mpc",
        "agents.controllers.estimators",
        "mr_suspension_env",
    ],
)
def test_light_modules_load_neither_torch_nor_sb3(module):
    code = (
        f"import sys, {module}\n"
        "heavy = sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules)\n"
        "print(','.join(heavy))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True
    ).stdout.strip()
    assert out == "", f"importing {module} loads {out}"
