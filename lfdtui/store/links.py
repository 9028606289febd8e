"""Participant links: unguessable tokens bound to participant ids, ``sessions_dir/links.json``.

A personal link's token opens one participant's session (it starts it, later resumes it, and
once finished shows its end screen again); a general link's token, with a named URL parameter
(e.g. Prolific's ``PROLIFIC_PID``), makes that parameter's value the participant id. The
experimenter secret unlocks the experimenter menu in served and SSH sessions.

Tokens are 26 characters of Crockford's base32 (130 bits from `secrets`), shown to people in
groups of four; `normalise_code` accepts them in any case, with or without the dashes.
Only their SHA-256 is stored (a token is random, so a fast hash is enough: nobody can guess
one from its hash)::

    {"format": "lfdtui-links", "version": 1,
     "links": [{"participant": "P01", "sha256": "...", "created_utc": "...",
                "revoked_utc": null}, ...],
     "general": [{"param": "PROLIFIC_PID", "sha256": "...", "created_utc": "...",
                  "revoked_utc": null}, ...],
     "experimenter_sha256": null}

The file is mode 0600 and replaced whole (temporary file, fsync, rename) under a file lock,
like the ledger; a corrupt file (also one record without a key of `FIELDS`, or with a value
of the wrong type) is an error naming it and the record, never reset.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import re
import secrets
import tempfile
from dataclasses import dataclass
from pathlib import Path

from filelock import FileLock, Timeout

from lfdtui.errors import LfdError
from lfdtui.store.fields import (
    PARTICIPANT_ID,
    Field,
    field_problem,
    is_participant_id,
    is_text,
    is_text_or_null,
)
from lfdtui.store.log import format_utc, utc_now
from lfdtui.store.log_reader import find_sessions
from lfdtui.store.safefile import MAX_LINKS_BYTES, loads_strict, read_regular
from lfdtui.study.config import PARAMETER_PATTERN
from lfdtui.study.ids import check_participant_id
from lfdtui.textfile import write_all

LINKS_NAME = "links.json"
LINKS_FORMAT = "lfdtui-links"
ALPHABET = "0123456789abcdefghjkmnpqrstvwxyz"
"""Crockford's base32, lower case: no i, l, o or u to misread."""
TOKEN_CHARS = 26
"""26 base32 characters are 130 random bits."""
TOKEN_PATTERN = re.compile(f"[{ALPHABET}]{{{TOKEN_CHARS}}}")


@dataclass(frozen=True)
class Access:
    """What a valid token opens: a personal link (`participant`) or a general one (`param`)."""

    kind: str
    participant: str | None = None
    param: str | None = None


def new_token() -> str:
    """A fresh token: 26 characters from `ALPHABET` (130 bits from `secrets`)."""
    return "".join(secrets.choice(ALPHABET) for _ in range(TOKEN_CHARS))


def display_code(token: str) -> str:
    """The token in groups of four for people to read and type: ``ab12-cd34-...``."""
    return "-".join(token[i : i + 4] for i in range(0, len(token), 4))


def normalise_code(text: str) -> str | None:
    """A typed or pasted code as a token (case, dashes and spaces ignored; Crockford's
    look-alikes I/L -> 1, O -> 0), or None when it cannot be one."""
    if not isinstance(text, str) or len(text) > 200:
        return None
    token = re.sub(r"[\s-]", "", text).lower().translate(str.maketrans("ilo", "110"))
    return token if TOKEN_PATTERN.fullmatch(token) else None


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode("ascii")).hexdigest()


def check_param_name(name: str, where: str = "--param") -> str:
    if not isinstance(name, str) or not PARAMETER_PATTERN.fullmatch(name):
        raise LfdError(
            f"{name!r} is not a URL parameter name",
            where=where,
            hint="use a letter, then letters, digits or '_' (e.g. PROLIFIC_PID)",
        )
    return name


def valid_param_value(value: str | None) -> bool:
    """A platform parameter's value must be usable as a participant id."""
    return is_participant_id(value)


class LinkStore:
    """The links of one sessions folder."""

    def __init__(self, sessions_dir: str | Path, timeout: float = 30.0):
        self.sessions_dir = Path(sessions_dir)
        self.path = self.sessions_dir / LINKS_NAME
        self.timeout = timeout

    # -- making links
    def create(self, count: int, prefix: str = "P") -> list[tuple[str, str]]:
        """`count` new personal links for new ids ``PREFIX01``, ... after the highest one
        already used; returns ``[(participant, token)]`` (the tokens are not stored)."""
        check_participant_id(prefix + "1")
        with self._locked():
            data = self._load()
            taken = {link["participant"] for link in data["links"]}
            number = max([_number(pid, prefix) for pid in taken] + [0])
            width = max(2, len(str(number + count)))
            made: list[tuple[str, str]] = []
            while len(made) < count:
                number += 1
                pid = check_participant_id(f"{prefix}{number:0{width}d}")  # its digits too
                if pid in taken or find_sessions(self.sessions_dir, pid):
                    continue
                token = new_token()
                data["links"].append(_record(participant=pid, sha256=token_hash(token)))
                made.append((pid, token))
            self._save(data)
        return made

    def create_general(self, param: str) -> str:
        """A new general link whose URL parameter `param` names the participant."""
        check_param_name(param)
        token = new_token()
        with self._locked():
            data = self._load()
            data["general"].append(_record(param=param, sha256=token_hash(token)))
            self._save(data)
        return token

    def new_experimenter_secret(self) -> str:
        """A new experimenter secret (replacing any earlier one)."""
        token = new_token()
        with self._locked():
            data = self._load()
            data["experimenter_sha256"] = token_hash(token)
            self._save(data)
        return token

    def revoke(self, participant: str) -> int:
        """Revoke every link of `participant`; returns how many were live."""
        check_participant_id(participant)
        with self._locked():
            data = self._load()
            live = [
                link
                for link in data["links"]
                if link["participant"] == participant and link["revoked_utc"] is None
            ]
            for link in live:
                link["revoked_utc"] = format_utc(utc_now())
            self._save(data)
        return len(live)

    def revoke_general(self) -> int:
        """Revoke every general link; returns how many were live."""
        with self._locked():
            data = self._load()
            live = [g for g in data["general"] if g["revoked_utc"] is None]
            for link in live:
                link["revoked_utc"] = format_utc(utc_now())
            self._save(data)
        return len(live)

    # -- using links
    def resolve(self, token: str | None) -> Access | None:
        """What a live `token` opens, or None (unknown, revoked or malformed alike)."""
        token = normalise_code(token or "")
        if token is None:
            return None
        digest = token_hash(token)
        data = self.records()
        for link in data["links"]:
            if hmac.compare_digest(link["sha256"], digest) and link["revoked_utc"] is None:
                return Access("personal", participant=link["participant"])
        for link in data["general"]:
            if hmac.compare_digest(link["sha256"], digest) and link["revoked_utc"] is None:
                return Access("general", param=link["param"])
        return None

    def is_experimenter_secret(self, text: str) -> bool:
        token = normalise_code(text or "")
        stored = self.records()["experimenter_sha256"]
        return bool(token and stored and hmac.compare_digest(stored, token_hash(token)))

    def has_experimenter_secret(self) -> bool:
        return bool(self.records()["experimenter_sha256"])

    def records(self) -> dict:
        """The whole store (empty when there is none); reading needs no lock."""
        return self._load()

    # -- internals
    def _locked(self) -> _Locked:
        try:
            self.sessions_dir.mkdir(parents=True, exist_ok=True, mode=0o700)
        except OSError as exc:
            raise LfdError(
                f"cannot create the sessions folder: {exc.strerror}", where=str(self.sessions_dir)
            ) from None
        return _Locked(
            FileLock(str(self.path) + ".lock", timeout=self.timeout, mode=0o600), self.path
        )

    def _load(self) -> dict:
        empty = {
            "format": LINKS_FORMAT,
            "version": 1,
            "links": [],
            "general": [],
            "experimenter_sha256": None,
        }
        raw = read_regular(self.path, MAX_LINKS_BYTES, "the links file")
        if raw is None:
            return empty
        try:
            data = loads_strict(raw.decode("utf-8"))
        except (ValueError, RecursionError) as exc:  # not UTF-8, not JSON, NaN, a repeated key
            raise self._corrupt(f"not valid JSON ({exc})") from None
        if not (
            isinstance(data, dict)
            and data.get("format") == LINKS_FORMAT
            and isinstance(data.get("links"), list)
            and isinstance(data.get("general"), list)
        ):
            raise self._corrupt("not an lfdtui links file")
        problem = _links_problem(data)
        if problem:
            raise self._corrupt(problem)
        return {**empty, **data}

    def _save(self, data: dict) -> None:
        raw = (json.dumps(data, indent=1) + "\n").encode("utf-8")
        fd, tmp = tempfile.mkstemp(prefix=".links-", suffix=".tmp", dir=self.sessions_dir)
        try:
            os.fchmod(fd, 0o600)
            write_all(fd, raw)
            os.fsync(fd)
            os.close(fd)
            fd = -1
            os.replace(tmp, self.path)
        except OSError as exc:
            if fd >= 0:
                os.close(fd)
            Path(tmp).unlink(missing_ok=True)
            raise LfdError(
                f"cannot write the links file ({exc.strerror or exc})", where=str(self.path)
            ) from None

    def _corrupt(self, problem: str) -> LfdError:
        return LfdError(
            f"the links file is corrupt: {problem}",
            where=str(self.path),
            hint="restore it from a backup; it is never reset automatically",
        )


class _Locked:
    def __init__(self, lock: FileLock, path: Path):
        self.lock, self.path = lock, path

    def __enter__(self) -> _Locked:
        try:
            self.lock.acquire()
        except Timeout:
            raise LfdError(
                "the links file is locked by another process",
                where=str(self.path),
                hint="try again in a moment",
            ) from None
        except OSError as exc:
            raise LfdError(
                f"cannot lock the links file ({exc.strerror or exc})", where=str(self.path.parent)
            ) from None
        return self

    def __exit__(self, *exc_info) -> None:
        self.lock.release()


SHA256_PATTERN = re.compile("[0-9a-f]{64}")


def _is_sha256(value: object) -> bool:
    return isinstance(value, str) and SHA256_PATTERN.fullmatch(value) is not None


def _is_param_name(value: object) -> bool:
    return isinstance(value, str) and PARAMETER_PATTERN.fullmatch(value) is not None


TIMES: dict[str, Field] = {
    "created_utc": (is_text, "text"),
    "revoked_utc": (is_text_or_null, "text or null"),
}
SHA256: dict[str, Field] = {"sha256": (_is_sha256, "a SHA-256 in lower-case hex")}
FIELDS: dict[str, dict[str, Field]] = {
    "links": {"participant": PARTICIPANT_ID, **SHA256, **TIMES},
    "general": {"param": (_is_param_name, "a URL parameter name"), **SHA256, **TIMES},
}
"""Each section's record keys."""


def _links_problem(data: dict) -> str | None:
    """What is wrong in a links file's records (`FIELDS`), or None; ``experimenter_sha256``
    is a hex SHA-256 or null."""
    for section, fields in FIELDS.items():
        for index, record in enumerate(data[section]):
            if not isinstance(record, dict):
                return f"{section}[{index}] is not an object"
            problem = field_problem(record, fields)
            if problem:
                return f"{section}[{index}]: {problem}"
    secret = data.get("experimenter_sha256")
    if not (secret is None or _is_sha256(secret)):
        return f"'experimenter_sha256' is {secret!r}, not a SHA-256 in lower-case hex or null"
    return None


def _record(**fields) -> dict:
    return {**fields, "created_utc": format_utc(utc_now()), "revoked_utc": None}


def _number(pid: str, prefix: str) -> int:
    rest = pid[len(prefix) :] if pid.startswith(prefix) else ""
    return int(rest) if rest.isdigit() else 0
