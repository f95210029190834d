"""The house's layout: the imports between primopt's rooms run one way (no circle, none up).

A room is a module, or a whole subpackage (``primopt.human``, ``primopt.viz``,
``primopt.solvers``, ``primopt.cli``): an import from a lower room back into a subpackage
that uses it would be a circle between rooms even where the files alone make none.
Imports inside functions count (they only defer the load). ``primopt`` itself (the lazy
front door, ``__version__``) is the ground floor and is left out.
"""

import ast
from pathlib import Path

import primopt

PACKAGE = Path(primopt.__file__).parent
SUBPACKAGES = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}


def _room(module: str) -> str:
    """``primopt.human.model`` -> ``primopt.human``; ``primopt.reach.reacher`` -> itself."""
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 and parts[1] in SUBPACKAGES else module


def _module(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Room -> the rooms it imports (every import in its files, deferred ones included)."""
    graph: dict[str, set[str]] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        room = _room(_module(path))
        targets = graph.setdefault(room, set())
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names = [node.module]
                if node.module == "primopt":  # from primopt import viz: the subpackage
                    names = [f"primopt.{a.name}" for a in node.names if a.name in SUBPACKAGES]
            for name in names:
                if name.startswith("primopt.") and _room(name) != room:
                    targets.add(_room(name))
    return graph


def find_circle(graph: dict[str, set[str]]) -> list[str] | None:
    """One circle of the graph as [a, b, ..., a], or None (depth-first search)."""
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    path: list[str] = []

    def visit(room: str) -> list[str] | None:
        state[room] = 1
        path.append(room)
        for target in sorted(graph.get(room, ())):
            if state.get(target) == 1:
                return path[path.index(target) :] + [target]
            if target not in state and (circle := visit(target)):
                return circle
        path.pop()
        state[room] = 2
        return None

    for room in sorted(graph):
        if room not in state and (circle := visit(room)):
            return circle
    return None


def test_the_rooms_import_one_way():
    graph = import_graph()
    assert {"primopt.cli", "primopt.solvers", "primopt.primitives"} <= set(graph)
    assert find_circle(graph) is None, f"import circle: {' -> '.join(find_circle(graph))}"


def test_the_circle_finder_finds_circles():
    assert find_circle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_circle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_the_core_never_reaches_the_command_line_or_the_solvers_the_domain():
    graph = import_graph()
    users_of_cli = sorted(room for room, targets in graph.items() if "primopt.cli" in targets)
    assert users_of_cli == []
    assert graph["primopt.solvers"] == set()  # a problem interface only, no arm, no files
    assert "primopt.human" not in graph["primopt.primitives"]
