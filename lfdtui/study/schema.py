"""The log schema's versions, in one place: the current version, what each older one lacks, and
how an older record is read as a current one (`upgrade`) or a current one written as an older
log has it (`as_schema`, for resuming and replaying old logs).

Schema 2 added the hash chain (``chain`` in the header, ``prev`` on every event), the study
keys of `SCHEMA1_PROTOCOL` and the learned-record keys of `SCHEMA2_KEYS`; schema 3 adds the
learner settings in `SCHEMA3_LEARNER` to every learned record's ``learner_settings`` (with new
defaults); schema 4 adds the header's ``block`` record of a within-participant design's block
(`lfdtui.study.design.block_header`; a header without it is a between-participants session, as
every older log is). Logs of schemas 1, 2 and 3 are still read, checked, replayed and analysed.
This is the only module that reads a record's ``schema`` number.
"""

from __future__ import annotations

import copy
import os
from typing import Any

from lfdtui.study.vocab import EventType, PerformanceDefinition

LOG_SCHEMA_VERSION = 4
"""The schema every new log is written with."""
SCHEMA_VERSIONS: tuple[int, ...] = tuple(range(1, LOG_SCHEMA_VERSION + 1))
"""Every schema this lfdtui reads."""
OLDEST_CHAINED_SCHEMA = 2
"""The first schema with a hash chain."""

SCHEMA1_PROTOCOL = {
    "min_sets": 1,
    "allow_continue_after_max": False,
    "performance": PerformanceDefinition.T_U,
    "prediction_cells": "independent",
}
"""What sessions logged with schema 1 (before these keys existed) ran with: the task could
end after any set, no continuing past max_sets, performance = the T_u success rate,
independent prediction cells (and, in `BudgetRule`, rule target_distance always capped)."""
SCHEMA2_KEYS: dict[str, tuple[str, ...]] = {
    "learned": (
        "performance_definition",
        "performances",
        "learner_settings",
        "converged",
        "objective",
        "gradient_norm",
    ),
}
"""Keys of event records that schema 2 added (a schema-1 log has none of them)."""
SCHEMA3_LEARNER: dict[str, dict[str, Any]] = {"maxent": {"precondition": False, "kernel": "numpy"}}
"""Learner settings that schema 3 logs, with the values every older log was fitted with (a
replay of an older log uses them; its learned records do not name them)."""


class SchemaVersionError(ValueError):
    """A header without a readable schema version, or one newer than this lfdtui reads."""

    def __init__(self, message: str, hint: str = ""):
        super().__init__(message)
        self.message, self.hint = message, hint


def schema_of(header: dict[str, Any]) -> int:
    """The schema a log `header` was written with (a header without one: schema 1)."""
    schema: int = header.get("schema", 1)
    return schema


def check_version(header: dict[str, Any]) -> int:
    """The header's schema version; SchemaVersionError when it is not a whole number or is
    newer than `LOG_SCHEMA_VERSION`."""
    schema = header.get("schema")
    if not isinstance(schema, int) or isinstance(schema, bool):
        raise SchemaVersionError('the header has no integer "schema" version')
    if schema > LOG_SCHEMA_VERSION:
        raise SchemaVersionError(
            f"written with log schema {schema}; this lfdtui reads up to {LOG_SCHEMA_VERSION}",
            hint="upgrade lfdtui",
        )
    return schema


def is_chained(header: dict[str, Any]) -> bool:
    """Whether a log of this header has a hash chain (schema 2 and later)."""
    return schema_of(header) >= OLDEST_CHAINED_SCHEMA


def current_header(fields: dict[str, Any]) -> dict[str, Any]:
    """A header line of the current schema from its `fields` (without ``type``/``schema``;
    those two are always this function's)."""
    return {
        "type": "header",
        "schema": LOG_SCHEMA_VERSION,
        **{k: v for k, v in fields.items() if k not in ("type", "schema")},
    }


def upgrade_study(study: dict[str, Any]) -> dict[str, Any]:
    """A logged study record as a current one: keys a schema-1 record lacks take their
    schema-1 meaning (`SCHEMA1_PROTOCOL`)."""
    return {**SCHEMA1_PROTOCOL, **study}


def learner_defaults(learner: str, from_schema: int) -> dict[str, Any]:
    """The settings of `learner` that a log of `from_schema` ran with without naming them
    ({} for a current log)."""
    return dict(SCHEMA3_LEARNER.get(learner, {})) if from_schema < 3 else {}


def upgrade(record: dict[str, Any], from_schema: int) -> dict[str, Any]:
    """A record of a log of `from_schema` as a current one: a header's study record gets the
    schema-1 protocol defaults (`upgrade_study`); other records are current already (keys an
    old record lacks read as absent). The learner settings an old log was fitted with are
    `learner_defaults`: a replay applies them under any kernel it is asked to run."""
    if (
        from_schema >= LOG_SCHEMA_VERSION
        or record.get("type") != "header"
        or not isinstance(record.get("study"), dict)
    ):
        return record
    return {**record, "study": upgrade_study(record["study"])}


def as_schema(kind: str, data: dict[str, Any], schema: int) -> dict[str, Any]:
    """A record of type `kind` as a log of `schema` writes it (later schemas' keys dropped)."""
    if schema < 3 and kind == EventType.LEARNED and "learner_settings" in data:
        unlogged = SCHEMA3_LEARNER.get(data.get("learner", ""), {})
        data = {
            **data,
            "learner_settings": {
                k: v for k, v in data["learner_settings"].items() if k not in unlogged
            },
        }
    if schema >= 2:
        return data
    return {k: v for k, v in data.items() if k not in SCHEMA2_KEYS.get(kind, ())}


# ------------------------------------------------------------------------ the JSON Schema

LOG_JSON_SCHEMA = "log_schema.json"
"""The JSON Schema file of a log line, shipped in this package for outside validators."""


def generated_json_schema(schema: dict[str, Any]) -> dict[str, Any]:
    """`schema` (the shipped JSON Schema of a log line) with every part that the types define
    set from them: its title and the header's version list (`SCHEMA_VERSIONS`), the chain's
    algorithms, the assignment rules and the name patterns (`lfdtui.study.vocab`)."""
    from lfdtui.study.design import WITHIN
    from lfdtui.study.vocab import ASSIGNMENT_RULES, NAME_REGEX, ChainAlgorithm

    out = copy.deepcopy(schema)
    versions = [str(v) for v in SCHEMA_VERSIONS]
    out["title"] = (
        f"lfdtui session log line (schema versions {', '.join(versions[:-1])} and {versions[-1]})"
    )
    header = out["$defs"]["header"]["properties"]
    header["schema"]["enum"] = list(SCHEMA_VERSIONS)
    header["chain"]["properties"]["alg"]["enum"] = [alg.value for alg in ChainAlgorithm]
    header["assignment"]["properties"]["rule"]["enum"] = list(ASSIGNMENT_RULES)
    header["participant"]["pattern"] = f"^{NAME_REGEX}$"
    header["block"]["properties"]["design"]["enum"] = [WITHIN]
    header["platform_parameters"]["additionalProperties"]["pattern"] = f"^{NAME_REGEX}$"
    return out


def render_json_schema(schema: dict[str, Any]) -> str:
    """The file text of a JSON Schema: two-space indents, UTF-8 as is, a final newline."""
    import json

    return json.dumps(schema, indent=2, ensure_ascii=False) + "\n"


def regenerate_json_schema(path: str | os.PathLike[str]) -> bool:
    """Rewrite the JSON Schema file at `path` from the types (`generated_json_schema`);
    whether it changed. ``python -m lfdtui.study.schema`` runs it on the shipped file."""
    import json
    from pathlib import Path

    path = Path(path)
    old = path.read_text(encoding="utf-8")
    new = render_json_schema(generated_json_schema(json.loads(old)))
    if new != old:
        path.write_text(new, encoding="utf-8")
    return new != old


if __name__ == "__main__":
    from pathlib import Path

    shipped = Path(__file__).with_name(LOG_JSON_SCHEMA)
    print(
        f"{shipped.name}: " + ("regenerated" if regenerate_json_schema(shipped) else "up to date")
    )
