"""Every distribution lfdtui imports is declared in pyproject.toml's dependencies: an import
that only works because another package happens to pull the distribution in breaks on the day
that package stops doing so."""

from __future__ import annotations

import ast
import sys
import tomllib
from importlib.metadata import packages_distributions
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parent.parent


def top_level_imports(source: str) -> set[str]:
    """The top-level names of the absolute imports in `source`, wherever they stand."""
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names |= {alias.name.partition(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.partition(".")[0])
    return names


def undeclared(imports: set[str], declared: set[str], own: str = "lfdtui") -> dict[str, list[str]]:
    """Import name -> its distributions, for each third-party import no declared one provides
    (an import no installed distribution provides is listed with none)."""
    providers = packages_distributions()
    found = {}
    for name in sorted(imports - set(sys.stdlib_module_names) - {own, "__future__"}):
        distributions = sorted({canonicalize_name(d) for d in providers.get(name, [])})
        if not set(distributions) & declared:
            found[name] = distributions
    return found


def declared_distributions() -> set[str]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    return {canonicalize_name(Requirement(line).name) for line in project["dependencies"]}


def test_every_distribution_lfdtui_imports_is_a_declared_dependency():
    imports = set()
    for path in sorted((ROOT / "lfdtui").rglob("*.py")):
        imports |= top_level_imports(path.read_text(encoding="utf-8"))
    assert undeclared(imports, declared_distributions()) == {}


def test_an_import_only_another_package_pulls_in_is_found():
    """jinja2 comes with textual-serve, PIL with matplotlib: imported, they must be declared."""
    source = (
        "import numpy as np\nfrom os import path\n\ndef f():\n    import jinja2.sandbox\n"
        "    from PIL import Image\n    from . import sibling\n    import no_such_module\n"
    )
    assert top_level_imports(source) == {"numpy", "os", "jinja2", "PIL", "no_such_module"}
    assert undeclared(top_level_imports(source), {"numpy", "textual-serve", "matplotlib"}) == {
        "PIL": ["pillow"],
        "jinja2": ["jinja2"],
        "no_such_module": [],
    }
