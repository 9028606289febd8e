"""The package layers (docs/development/architecture.md), enforced: the import-linter contracts in
pyproject.toml must hold.

world -> learn | explain -> study -> sim -> analysis -> tui -> cli (imports point down only),
with errors, textfile and safetext below everything (and the glyphs, plain data, beside
errors); the domain and the analysis never import
Textual, textual-serve, typer, the TUI or the CLI (not even through another module)."""

from __future__ import annotations

from pathlib import Path

from importlinter.cli import lint_imports

ROOT = Path(__file__).resolve().parent.parent


def _lint(config: Path, capsys) -> tuple[int, str]:
    code = lint_imports(config_filename=str(config), no_cache=True, no_logo=True)
    return code, capsys.readouterr().out


def test_the_layer_contracts_of_pyproject_are_kept(capsys):
    code, out = _lint(ROOT / "pyproject.toml", capsys)
    assert code == 0, out
    assert "3 kept, 0 broken" in out, out


def test_a_broken_contract_fails_the_lint(tmp_path, capsys):
    """The check can fail: a contract the code breaks today (world imports errors) is reported."""
    config = tmp_path / "broken.toml"
    config.write_text('[tool.importlinter]\nroot_package = "lfdtui"\n\n'
                      '[[tool.importlinter.contracts]]\nname = "world without errors"\n'
                      'type = "forbidden"\nsource_modules = ["lfdtui.world"]\n'
                      'forbidden_modules = ["lfdtui.errors"]\n')
    code, out = _lint(config, capsys)
    assert code != 0
    assert "world without errors BROKEN" in out and "lfdtui.world" in out, out
