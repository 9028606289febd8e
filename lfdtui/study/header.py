"""A session log's header as a typed record: the fields every header has, in the order a log
writes them, then the optional ones (`extra`: how the participant got in, the simulated
teacher, the practice map, the explainer, ...) in the order they were given.

`LogHeader.fields` is what `lfdtui.study.schema.current_header` turns into line 1 of a log;
`LogHeader.of` reads a (current, i.e. upgraded) header line back.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from lfdtui.explain.registry import DEFAULT_EXPLAINER
from lfdtui.study.conditions import conditions_of_record
from lfdtui.study.design import BlockRecord

LINE_KEYS = ("type", "schema", "chain")
"""Keys of a header line that the log writes itself (the version and the hash chain)."""


@dataclass(frozen=True)
class LogHeader:
    """The header of one session: who, which study (its record and SHA-256), which map (its
    text and SHA-256), the seed and condition, the terminal's (columns, rows), the UTC start
    (ISO 8601, ``Z``) and the versions it ran with; `extra` holds the optional keys."""

    participant: str
    study_name: str
    study: dict[str, Any]
    study_sha256: str
    map_text: str
    map_sha256: str
    seed: int
    condition: str
    terminal_size: list[int] | None
    started_utc: str
    versions: dict[str, Any]
    extra: Mapping[str, Any] = field(default_factory=dict)

    def fields(self) -> dict[str, Any]:
        """The header's keys as a log writes them (without the line's own keys)."""
        core = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "extra"}
        clash = [key for key in self.extra if key in core or key in ("type", "schema")]
        if clash:
            raise ValueError(f"extra header key {clash[0]!r} clashes with a standard header field")
        return {**core, **self.extra}

    @classmethod
    def of(cls, record: Mapping[str, Any]) -> LogHeader:
        """The header of a parsed header line (KeyError when a required field is missing; a
        header without ``terminal_size`` had none to log)."""
        names = [f.name for f in fields(cls) if f.name != "extra"]
        extra = {k: v for k, v in record.items() if k not in names and k not in LINE_KEYS}
        values: dict[str, Any] = {
            name: record[name] if name != "terminal_size" else record.get(name) for name in names
        }
        return cls(**values, extra=extra)

    @property
    def practice_map_text(self) -> str | None:
        """The practice map's text (None: a header from before it was logged)."""
        return self.extra.get("practice_map_text")

    @property
    def learner_warm_start(self) -> bool:
        """Whether each set's fit started from the last set's reward (simulated sessions)."""
        return bool(self.extra.get("learner_warm_start", False))

    @property
    def explainer(self) -> str:
        """The explainer whose trajectories the explanations showed: the one the header names
        (simulated sessions, and one replacing the condition's), else the condition's own in
        the logged study (adaptive for EF and NF, so in every log written before studies
        defined their conditions)."""
        if "explainer" in self.extra:
            named: str = self.extra["explainer"]
            return named
        logged = self.study.get("conditions") if isinstance(self.study, dict) else None
        own = {c.name: c.explainer for c in conditions_of_record(logged)}
        return own.get(self.condition, DEFAULT_EXPLAINER)

    @property
    def block(self) -> BlockRecord | None:
        """The within design's block this session is (its ``block`` record), or None: a
        between-participants session, as every log before schema 4 is."""
        return BlockRecord.of(self.extra.get("block"))
