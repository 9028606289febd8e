"""The app's files import one another without cycles, and the glyphs are plain data."""

from __future__ import annotations

import ast
from pathlib import Path

import lfdtui

PACKAGE = Path(lfdtui.__file__).resolve().parent


def module_of(path: Path) -> str:
    parts = ["lfdtui", *path.relative_to(PACKAGE).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported(path: Path, modules: set[str]) -> set[str]:
    """The lfdtui modules `path` imports anywhere (TYPE_CHECKING and function bodies too)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        found |= {name for name in names if name in modules}
    return found - {module_of(path)}


def cycle_from(start: str, graph: dict[str, set[str]]) -> list[str] | None:
    """A chain of imports from `start` back to itself, or None."""
    stack, seen = [(start, [start])], set()
    while stack:
        node, chain = stack.pop()
        for nxt in graph.get(node, ()):
            if nxt == start:
                return chain + [start]
            if nxt not in seen:
                seen.add(nxt)
                stack.append((nxt, chain + [nxt]))
    return None


def test_no_import_cycles_among_the_files_of_the_app():
    files = {module_of(p): p for p in (PACKAGE / "tui").rglob("*.py")}
    graph = {name: imported(path, set(files)) for name, path in files.items()}
    assert graph["lfdtui.tui.app"], "the import graph was not read"
    cycles = [c for name in sorted(files) if (c := cycle_from(name, graph))]
    assert not cycles, " -> ".join(cycles[0])


def test_the_glyph_module_imports_no_drawing_library_and_nothing_of_lfdtui():
    tree = ast.parse((PACKAGE / "glyphs.py").read_text(encoding="utf-8"))
    modules = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    modules |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert modules <= {"__future__", "dataclasses"}
