"""The study's vocabulary, in one place: condition names, assignment modes, the name rule.

Plain data with no numpy, so that the CLI, the ledger, the log checks and the analysis can all
import it cheaply. Every other module takes these names from here.
"""

from __future__ import annotations

import re
from enum import StrEnum


class Condition(StrEnum):
    """The two experimental conditions: explanatory feedback (EF) and no feedback (NF)."""

    EF = "ef"
    NF = "nf"


class AssignmentMode(StrEnum):
    """How a session gets its condition: forced to one, or balanced by the ledger (`auto`)."""

    EF = "ef"
    NF = "nf"
    AUTO = "auto"


CONDITIONS: tuple[str, ...] = tuple(c.value for c in Condition)
"""The condition names in their fixed order, ("ef", "nf")."""

ASSIGNMENT_MODES: tuple[str, ...] = tuple(m.value for m in AssignmentMode)
"""The assignment modes, ("ef", "nf", "auto")."""

ASSIGNMENT_RULES: tuple[str, ...] = ("permuted_blocks", "alternation")
"""How ``auto`` balances the conditions: permuted blocks (each block of `DEFAULT_BLOCK_SIZE`
sessions holds each condition equally often, in an order drawn from the sessions folder's
secret) or strict alternation (the condition with fewer sessions so far; predictable). The
first is the default study's rule; a header or study record without a rule ran alternation."""
LEGACY_ASSIGNMENT_RULE = "alternation"
"""The rule of every session logged before the rule was named."""
DEFAULT_BLOCK_SIZE = 4

MAX_NAME_LENGTH = 64
NAME_CHARACTERS = "A-Za-z0-9_-"
"""The characters of a name, as a regular-expression character set."""
NAME_REGEX = r"[A-Za-z0-9_][%s]{0,%d}" % (NAME_CHARACTERS, MAX_NAME_LENGTH - 1)
"""Participant ids, study names and file-name parts: 1-64 ASCII letters, digits, '-' or '_',
not starting with '-'. The log schema's `pattern` for these fields is ``^NAME_REGEX$``."""
NAME_PATTERN = re.compile(NAME_REGEX)
