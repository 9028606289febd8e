"""The largest terminal the app lays out for (Textual's memory grows with the cells: a
30000 x 30000 window took gigabytes in seconds), without importing Textual: the server
(`lfdtui serve --max-size`) and the drivers (`lfdtui.tui.driver`) share it."""

from __future__ import annotations

import os
import re

MAX_SIZE_ENV = "LFDTUI_MAX_SIZE"
"""Environment variable with the largest size the app lays out for, ``COLUMNSxROWS``
(``lfdtui serve --max-size`` sets it for its tabs)."""
DEFAULT_MAX_SIZE = (300, 100)
"""(columns, rows): more than this app's screens use (a 4K screen at a 13 px font)."""
SIZE_CEILING = (1000, 400)
"""(columns, rows) no setting may exceed: more than any screen shows (the app measured 67 MiB
at this size on its first screen, 60 MiB at 80 x 24; unbounded, 1.5 GiB in 12 s)."""
_SIZE = re.compile(r"([0-9]{1,5})x([0-9]{1,5})")


def parse_size(text: str) -> tuple[int, int] | None:
    """``"300x100"`` as (300, 100); None unless both are 1 to `SIZE_CEILING`."""
    match = _SIZE.fullmatch(text.strip().lower())
    if match is None:
        return None
    columns, rows = int(match[1]), int(match[2])
    if not (1 <= columns <= SIZE_CEILING[0] and 1 <= rows <= SIZE_CEILING[1]):
        return None
    return columns, rows


def max_size() -> tuple[int, int]:
    """The largest (columns, rows) to lay out for: `MAX_SIZE_ENV` if valid, else the default."""
    return parse_size(os.environ.get(MAX_SIZE_ENV, "")) or DEFAULT_MAX_SIZE


def bounded(columns: int, rows: int, bound: tuple[int, int] | None = None) -> tuple[int, int]:
    """(columns, rows) clamped to 1 .. `bound` (default `max_size()`) each."""
    most_columns, most_rows = bound or max_size()
    return max(1, min(columns, most_columns)), max(1, min(rows, most_rows))
