"""The one use of Textual's private API: the Key event a terminal driver sends for a key.

`App._press_keys` (what `Pilot.press` runs) builds it from `textual.keys`' private
`_character_to_key` and `_get_unicode_name_from_key`; `key_event` does the same, so a key
pressed by lfdtui's pilot arrives exactly as a typed one. Checked against Textual 8.2.8, the
exact pin of pyproject.toml (`TEXTUAL_CHECKED`); tests/test_private_apis.py fails when the
installed Textual is another version or these functions change shape: re-check this module
against the new `App._press_keys` before moving the pin.
"""

from __future__ import annotations

import unicodedata

from textual import events
from textual.keys import REPLACED_KEYS, _character_to_key, _get_unicode_name_from_key

TEXTUAL_CHECKED = "8.2.8"


def key_event(key: str) -> events.Key:
    """The Key event a terminal driver sends for `key` (a key name or one character)."""
    if len(key) == 1 and not key.isalnum():
        key = _character_to_key(key)
    char: str | None
    try:  # as App._press_keys does it
        char = unicodedata.lookup(_get_unicode_name_from_key(REPLACED_KEYS.get(key, key)))
    except KeyError:
        char = key if len(key) == 1 else None
    return events.Key(key, char)
