"""Text from a session log is hostile until shown otherwise: one function per kind of output.

A participant's free text, an abort reason or a hand-edited header can hold terminal escape
sequences (ESC, OSC links, cursor moves), spreadsheet formulas, HTML or rich markup. Everything
logged that lfdtui writes out goes through one of these:

- `plain` for any text: control characters (C0, DEL, C1), bidirectional overrides, lone
  surrogates and the noncharacters U+FFFE/U+FFFF become visible escapes (``\\x1b``,
  ``\\ud800``), so nothing reaches a terminal or file as a control, and every output stays
  valid UTF-8 and XML (a JSON ``"\\ud800"`` in a log made the analysis fail writing its CSV);
- `csv_cell` for CSV cells: `plain`, then a cell starting with ``= + - @``, tab or CR is
  prefixed with ``'`` (OWASP's advice against formula injection);
- `markdown_text` for the Markdown report: `plain`, HTML escaped (no ``<iframe>``),
  Markdown link, emphasis and table characters escaped;
- `rich_text` for anything printed through rich: `plain`, then rich markup escaped (a ``[/]``
  cannot raise MarkupError, a ``[link=...]`` is shown, not followed).
"""

from __future__ import annotations

import html
import re

TERMINAL_CONTROLS = "\x00-\x08\x0b-\x1f\x7f-\x9f"
"""The characters a terminal acts on (a regular-expression class body): C0 but tab and
newline, DEL, C1."""
BIDI_CONTROLS = "\u202a-\u202e\u2066-\u2069"
"""Bidirectional embeddings, overrides and isolates (a class body): they reorder the text
after them, so what is shown is not what was written. The right-to-left marks (U+200E,
U+200F, U+061C) only mark a direction, and stay allowed in participant texts."""
_CONTROL = re.compile(
    f"[\t\n{TERMINAL_CONTROLS}\u200b-\u200f{BIDI_CONTROLS}\ufeff\ud800-\udfff\ufffe\uffff]"
)
_TERMINAL_CONTROL = re.compile(f"[{TERMINAL_CONTROLS}{BIDI_CONTROLS}]")
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")
_MARKDOWN_SPECIAL = re.compile(r"([\\`*\[\]|])")


def _escape_char(match: re.Match) -> str:
    code = ord(match.group())
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def plain(text: object) -> str:
    """`text` as a string whose control, direction-changing and non-text characters (lone
    surrogates, U+FFFE, U+FFFF) are visible escapes (``"\\x1b[31m"`` for ESC ``[31m``);
    printable text is unchanged."""
    return _CONTROL.sub(_escape_char, str(text))


def one_line(text: object) -> str:
    """`text` (an error, say) as one line for a terminal: runs of whitespace, newlines
    included, become one space, then `plain`."""
    return plain(" ".join(str(text).split()))


def terminal_control(text: str) -> str | None:
    """The first character of `text` a terminal would act on (`TERMINAL_CONTROLS`) or that
    reorders the text shown after it (`BIDI_CONTROLS`), or None."""
    found = _TERMINAL_CONTROL.search(text)
    return found.group() if found else None


def csv_cell(text: object) -> str:
    """A CSV cell that a spreadsheet shows as text, never runs as a formula (OWASP: a cell
    starting with ``= + - @``, tab or CR gets a leading ``'``)."""
    raw = str(text)
    if raw.startswith(FORMULA_STARTS):
        return "'" + plain(raw)
    return plain(raw)


def markdown_text(text: object) -> str:
    """Text for the Markdown report, also as a table cell: no controls, HTML escaped (no
    ``<iframe>``), Markdown syntax escaped (no links, emphasis or ``|`` cell breaks)."""
    return _MARKDOWN_SPECIAL.sub(r"\\\1", html.escape(plain(text), quote=False))


def rich_text(text: object) -> str:
    """Text to print through rich: no controls, markup shown literally."""
    from rich.markup import escape

    return escape(plain(text))
