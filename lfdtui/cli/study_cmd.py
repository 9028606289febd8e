"""`lfdtui study show|check`: the effective study configuration."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from lfdtui.study.config import load_study

app = typer.Typer(
    no_args_is_help=True,
    rich_markup_mode=None,
    help="Show and check study configuration files.\n\nExample: lfdtui study show",
)


@app.command("show")
def show(
    file: Optional[Path] = typer.Argument(None, help="A study .toml file; omit for the default study."),
    as_json: bool = typer.Option(False, "--json", help="Print the configuration as JSON."),
    toml: bool = typer.Option(False, "--toml", help="Print the file's TOML text (the default "
                                                    "study's is a documented template to copy)."),
) -> None:
    """Print the effective configuration of a study (the file merged over the default).

    Example: lfdtui study show --toml > my_study.toml
    """
    config = load_study(file)
    if toml:
        typer.echo(config.text, nl=False)
        return
    data = config.to_dict(include_text=False)
    if as_json:
        typer.echo(json.dumps(data, indent=2))
        return
    typer.echo("\n".join(setting_lines(data)))


def setting_lines(data: dict, prefix: str = "") -> list[str]:
    """The configuration as one `dotted.key: value` line per setting, for people (`--json`
    is the form for programs): a long text shows its first line and its length."""
    lines = []
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            lines += setting_lines(value, name + ".") if value else [f"{name}: (none)"]
        elif isinstance(value, list) and value and isinstance(value[0], (dict, str)):
            for index, item in enumerate(value):
                lines += (setting_lines(item, f"{name}[{index}].") if isinstance(item, dict)
                          else [f"{name}[{index}]: {_short_text(item)}"])
        else:
            lines.append(f"{name}: {_short_text(value) if isinstance(value, str) else value}")
    return lines


def _short_text(text: str) -> str:
    first = text.strip().split("\n")[0]
    return first if first == text.strip() else f"{first} ... ({len(text)} characters)"


@app.command("check")
def check(file: Path = typer.Argument(..., help="The study .toml file to validate.")) -> None:
    """Validate a study file; a bad one gets an error naming the key and the allowed values.

    Example: lfdtui study check my_study.toml
    """
    from lfdtui.study.config import unfilled_parts

    config = load_study(file)
    for key, part in unfilled_parts(config):
        typer.echo(f"warning: {file}: {key}: {part} is still to be filled in (lfdtui run refuses "
                   "a statement with such parts unless --pilot)", err=True)
    typer.echo(f"ok: study {config.name!r} ({file}): map {config.map}, learner {config.learner}, "
               f"{config.demos_per_set} demonstrations per set, up to {config.max_sets} sets, "
               f"condition {config.condition}; sha256 {config.sha256[:12]}")
