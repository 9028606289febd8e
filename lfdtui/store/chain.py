"""The hash chain of a session log (schema 2): every line names the digest of the line before.

Each event line carries ``"prev"``: the digest of the previous line's bytes (without its
newline). The header says how digests are made, ``"chain": {"alg": "sha256"}`` or, when the
environment variable ``LFDTUI_LOG_KEY`` was set at the start, ``{"alg": "hmac-sha256",
"key_id": ...}`` (HMAC-SHA256 under that key; `key_id` tells keys apart without revealing
them). The digest of the last line is also kept in the ledger, so a cut tail shows.

Without a key the chain shows edits, insertions, deletions and cut tails made by anyone who
does not recompute it; with a key nobody without the key can forge it. Whoever has the key
can still rewrite history.
"""

from __future__ import annotations

import hashlib
import hmac
import os

from lfdtui.study.vocab import ChainAlgorithm

KEY_ENV = "LFDTUI_LOG_KEY"
MIN_KEY_LENGTH = 16


def log_key() -> bytes | None:
    """The HMAC key from ``$LFDTUI_LOG_KEY`` (UTF-8 bytes), None when unset or empty.

    Raises ValueError for a key shorter than MIN_KEY_LENGTH characters.
    """
    text = os.environ.get(KEY_ENV, "")
    if not text:
        return None
    if len(text) < MIN_KEY_LENGTH:
        raise ValueError(f"${KEY_ENV} must be at least {MIN_KEY_LENGTH} characters long")
    return text.encode("utf-8")


def key_id(key: bytes) -> str:
    """16 hex digits naming `key` (a one-way hash; it does not reveal the key)."""
    return hashlib.sha256(b"lfdtui log key id\0" + key).hexdigest()[:16]


class Chain:
    """How one log's digests are made: plain SHA-256, or HMAC-SHA256 under a key."""

    def __init__(self, key: bytes | None = None):
        self.key = key

    @classmethod
    def for_new_log(cls) -> Chain:
        return cls(log_key())

    def describe(self) -> dict:
        """The header's ``"chain"`` value."""
        if self.key is None:
            return {"alg": ChainAlgorithm.PLAIN}
        return {"alg": ChainAlgorithm.KEYED, "key_id": key_id(self.key)}

    def digest(self, line: bytes) -> str:
        """The hex digest of one line's bytes (without its newline)."""
        if self.key is None:
            return hashlib.sha256(line).hexdigest()
        return hmac.new(self.key, line, hashlib.sha256).hexdigest()


def chain_of_header(header: dict) -> tuple[Chain | None, str | None]:
    """The `Chain` a logged header describes, or (None, why it cannot be verified here)."""
    described = header.get("chain")
    if not isinstance(described, dict) or described.get("alg") not in tuple(ChainAlgorithm):
        return None, 'the header has no valid "chain" description'
    try:
        key = log_key()
    except ValueError as exc:
        return None, str(exc)
    if described["alg"] == ChainAlgorithm.PLAIN:
        if key is not None:
            return None, (
                f"the log is not keyed, but ${KEY_ENV} is set: a keyed study's log "
                "cannot lose its key (rewritten without it?)"
            )
        return Chain(None), None
    if key is None:
        return None, f"the log's chain is keyed (HMAC); set ${KEY_ENV} to verify it"
    if described.get("key_id") != key_id(key):
        return None, (
            f"the log was keyed with key id {described.get('key_id')!r}, not the "
            f"${KEY_ENV} given (id {key_id(key)})"
        )
    return Chain(key), None


def chain_problems(chain: Chain, raw_lines: list[bytes], events: list[dict]) -> list[str]:
    """Every line whose ``prev`` is not the digest of the line before (line numbers 1-based;
    `raw_lines[0]` is the header, `events[i]` is `raw_lines[i + 1]`)."""
    problems = []
    for index, event in enumerate(events):
        expected = chain.digest(raw_lines[index])
        prev = event.get("prev")
        if prev != expected:
            what = "missing" if prev is None else "does not match"
            problems.append(
                f"line {index + 2}: chain link {what}: the line before it was "
                "changed, inserted, removed or moved (or this line was)"
            )
    return problems
