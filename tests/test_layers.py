"""The package layers (docs/development/architecture.md), enforced: the import-linter contracts in
pyproject.toml must hold.

world -> learn | explain -> study -> store -> sim -> analysis -> tui -> cli (imports point down
only), with errors, textfile and safetext below everything (and the glyphs, plain data, beside
errors); the domain and the analysis never import
Textual, textual-serve, typer, the TUI or the CLI (not even through another module); the study's
protocol never imports the session store; and no import cycles between the files of any
package (a deferred import counts)."""

from __future__ import annotations

import re
import shutil
import sys
from pathlib import Path

from importlinter.cli import lint_imports

ROOT = Path(__file__).resolve().parent.parent


def _lint(config: Path, capsys) -> tuple[int, str]:
    code = lint_imports(config_filename=str(config), no_cache=True, no_logo=True)
    return code, capsys.readouterr().out


def test_the_layer_contracts_of_pyproject_are_kept(capsys):
    code, out = _lint(ROOT / "pyproject.toml", capsys)
    assert code == 0, out
    assert "5 kept, 0 broken" in out, out


def test_a_broken_contract_fails_the_lint(tmp_path, capsys):
    """The check can fail: a contract the code breaks today (world imports errors) is reported."""
    config = tmp_path / "broken.toml"
    config.write_text(
        '[tool.importlinter]\nroot_package = "lfdtui"\n\n'
        '[[tool.importlinter.contracts]]\nname = "world without errors"\n'
        'type = "forbidden"\nsource_modules = ["lfdtui.world"]\n'
        'forbidden_modules = ["lfdtui.errors"]\n'
    )
    code, out = _lint(config, capsys)
    assert code != 0
    assert "world without errors BROKEN" in out and "lfdtui.world" in out, out


def test_a_cycle_through_a_relative_and_a_deferred_import_fails_the_lint(
    tmp_path, capsys, monkeypatch
):
    """The acyclic contract can fail: pkg.a imports pkg.sub.b, whose function imports pkg.a
    back (relatively, at call time), so the siblings pkg.a and pkg.sub import each other."""
    root = tmp_path / "pkg"
    (root / "sub").mkdir(parents=True)
    (root / "__init__.py").write_text("")
    (root / "sub" / "__init__.py").write_text("")
    (root / "a.py").write_text("from pkg.sub import b\n")
    (root / "sub" / "b.py").write_text("def f():\n    from .. import a\n")
    (root / "c.py").write_text("import pkg.a\n")
    config = tmp_path / "cycle.toml"
    config.write_text(
        '[tool.importlinter]\nroot_package = "pkg"\n\n'
        '[[tool.importlinter.contracts]]\nname = "pkg acyclic"\n'
        'type = "acyclic_siblings"\nancestors = ["pkg"]\n'
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    code, out = _lint(config, capsys)
    assert code != 0
    assert "pkg acyclic BROKEN" in out, out
    assert "No cycles are allowed in pkg." in out and "- .sub -> .a (1 import)" in out, out


def test_a_protocol_module_importing_the_store_fails_the_lint(tmp_path, capsys, monkeypatch):
    """The protocol/store contract of pyproject.toml can fail: a copy of lfdtui whose budget
    module (protocol) imports the ledger (store) inside a function breaks it, and the
    report names both modules."""
    copy = tmp_path / "lfdtui"
    shutil.copytree(ROOT / "lfdtui", copy, ignore=shutil.ignore_patterns("__pycache__"))
    budget = copy / "study" / "budget.py"
    budget.write_text(
        budget.read_text(encoding="utf-8")
        + "\n\ndef _ledger():\n    from lfdtui.store import ledger\n",
        encoding="utf-8",
    )
    config = tmp_path / "pyproject.toml"
    config.write_text((ROOT / "pyproject.toml").read_text(encoding="utf-8"), encoding="utf-8")
    monkeypatch.chdir(tmp_path)  # the linter looks for the root package here first
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "lfdtui")  # found in sys.modules before sys.path
    code, out = _lint(config, capsys)
    assert code != 0
    assert "The study protocol never imports the session store BROKEN" in out, out
    report = out.split("The study protocol never imports the session store\n")[-1]
    report = report.split("No import cycles")[0]
    assert "lfdtui.study is not allowed to import lfdtui.store:" in report, out
    assert re.search(r"- +lfdtui\.study\.budget -> lfdtui\.store\.ledger \(l\.\d+\)", report), out
