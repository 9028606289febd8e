"""The documentation: the generated reference pages are what the code generates, every CLI
option and study key has documentation, every page is in the site's navigation, the README's
links resolve, and code and tests speak of the project alone (no files outside it, no
tracker numbers)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import typer

from lfdtui.cli import docs_gen

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"


def test_the_committed_reference_pages_are_what_the_generator_writes():
    for name, text in docs_gen.generate().items():
        committed = (DOCS / "reference" / name).read_text(encoding="utf-8")
        assert committed == text, (
            f"docs/reference/{name} is stale: run python -m lfdtui.cli.docs_gen"
        )


def test_check_fails_on_a_stale_page_and_passes_on_fresh_ones(tmp_path, capsys):
    assert docs_gen.main([str(tmp_path)]) == 0
    assert docs_gen.main([str(tmp_path), "--check"]) == 0
    page = tmp_path / "docs" / "reference" / "cli.md"
    page.write_text(page.read_text(encoding="utf-8") + "an edit by hand\n", encoding="utf-8")
    assert docs_gen.main([str(tmp_path), "--check"]) == 1
    assert "cli.md differs from the code" in capsys.readouterr().err


def test_every_command_and_option_has_help():
    assert docs_gen.undocumented_options() == []


def test_an_option_without_help_is_reported():
    app = typer.Typer()

    @app.command()
    def plain(
        count: int = typer.Option(1, "--count"),
        name: str = typer.Option("x", "--name", help="A name."),
    ) -> None:
        """Has help itself."""

    command = typer.main.get_command(app)
    assert docs_gen.undocumented_options([("lfdtui plain", command)]) == ["lfdtui plain --count"]


def test_every_cli_option_is_in_the_cli_page():
    page = (DOCS / "reference" / "cli.md").read_text(encoding="utf-8")
    for name, command in docs_gen.cli_commands():
        assert f"`{name}`" in page
        for param in command.params:
            if param.name != "help" and not getattr(param, "hidden", False):
                assert (
                    f"`{(param.opts or [param.name])[0]}`" in page
                    or param.param_type_name == "argument"
                ), f"{name} {param.opts}"


def test_every_study_key_has_a_meaning_and_a_check():
    assert docs_gen.undocumented_study_keys() == []


def test_a_study_key_without_a_comment_is_reported():
    from lfdtui.study.config import default_study_text

    text = default_study_text().replace(
        "# Valid demonstrations per demonstration set; the robot learns after each set.\n", ""
    )
    assert "demonstrations.per_set: no meaning" in docs_gen.undocumented_study_keys(text)


def test_the_study_page_names_every_key_with_its_default_and_range():
    page = (DOCS / "reference" / "study-file.md").read_text(encoding="utf-8")
    row = next(line for line in page.splitlines() if line.startswith("| `protocol.min_sets` |"))
    assert "`4`" in row and "2 <= min_sets <= protocol.max_sets" in row
    assert "| `world.slip` | `0.2` | a number, 0 <= slip < 1 |" in page
    for key in docs_gen.study_keys():
        assert f"| `{key.name}` |" in page


def nav_pages(text: str) -> set[str]:
    """The pages named in mkdocs.yml's nav (lines ``- Title: page.md``)."""
    return set(re.findall(r"^\s*- (?:[^:\n]+: )?([\w./-]+\.md)\s*$", text, re.M))


def test_every_page_is_in_the_navigation_and_every_nav_entry_exists():
    nav = nav_pages((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))
    pages = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md")}
    assert pages == nav


def test_the_readme_links_resolve():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    links = re.findall(r"\]\(((?!https?:)[^)#]+)(?:#[^)]*)?\)", readme)
    assert links
    missing = [link for link in links if not (ROOT / link).exists()]
    assert missing == []


def test_the_readme_stays_short_and_keeps_the_quick_start():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(readme.splitlines()) <= 250
    assert (
        "pip install -e . && lfdtui run --pilot\npip install -e '.[test]' && pytest -q\n" in readme
    )


def test_ci_checks_the_generated_pages_and_builds_the_site_before_the_suite():
    script = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    check, build = (
        script.index("lfdtui.cli.docs_gen --check"),
        script.index("mkdocs build --strict"),
    )
    assert script.index("pip install") < check < build < script.index("\npytest -q")
    assert script.rstrip().endswith("pytest -q")


spec_name, design_name = "SP" + "EC", "DES" + "IGN"  # in pieces: this file does not match
CITATION = re.compile(
    "|".join(
        (rf"\b{spec_name}\b", rf"\b{design_name}\b", r"\.\./" + "shared", r"[Ii]ss" + r"ue [0-9]")
    )
)
"""A reference to a file outside the repository, or to a tracker's issue number."""


@pytest.mark.parametrize("folder", ["lfdtui", "tests"])
def test_code_and_tests_speak_of_the_project_alone(folder):
    found = []
    for path in sorted((ROOT / folder).rglob("*")):
        if (
            path.suffix not in (".py", ".toml", ".json", ".tcss", ".txt")
            or (ROOT / "tests" / "data") in path.parents
        ):
            continue
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if CITATION.search(line):
                found.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert found == []
