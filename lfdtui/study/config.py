"""Study configuration: a TOML file merged over the packaged default study.

A study file may set only some keys; every missing key takes the value of
``lfdtui/study/data/default.toml`` (which documents every key). Tables merge key by key;
arrays (``instructions``, ``[[texts.demographics]]``, ``[[texts.survey]]``) replace the
default's array as a whole. ``learner.settings`` is inherited from the default only when
the learner is the default's learner.

Loading a study (`load_study`, `study_from_text`) parses its TOML, checks its keys and
values (`lfdtui.study.config_check`: errors are `StudyError`s naming the file and the dotted
key, or ``file:line:column`` for syntax errors) and fills its participant texts
(`lfdtui.study.templating`) into a `StudyConfig`. A configuration logged by an older schema
reads with that schema's meaning (`StudyConfig.from_dict`).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import re
import tomllib
import urllib.parse
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lfdtui.errors import MapError
from lfdtui.learn.registry import LEARNER_NAMES
from lfdtui.safetext import terminal_control
from lfdtui.study.conditions import (
    DEFAULT_CONDITIONS,
    ConditionSpec,
    condition_labels,
    condition_names,
    conditions_of_record,
    conditions_record,
)
from lfdtui.study.config_check import (
    MAX_INTEGER,
    StudyError,
    Validator,
    check_known_keys,
    unknown_key,
    value_kind,
)
from lfdtui.study.design import (
    DESIGN_KINDS,
    ORDER_RULES,
    WithinDesign,
    check_block_size,
    parse_design,
)
from lfdtui.study.practice import PRACTICE_POLICIES
from lfdtui.study.schema import upgrade_study
from lfdtui.study.templating import (
    AFTER_TASK_CHOICE,
    BUDGET_DEPENDS_ON,
    SUCCESS_MEANINGS,
    percent_text,
    screen_shows,
)
from lfdtui.study.vocab import (
    ASSIGNMENT_RULES,
    AUTO,
    DEFAULT_BLOCK_SIZE,
    LEGACY_ASSIGNMENT_RULE,
    MAX_CONDITIONS,
    MIN_CONDITIONS,
    NAME_PATTERN,
    POOLED,
    ExplainWhen,
    PerformanceDefinition,
    assignment_choices,
    default_block_size,
)
from lfdtui.textfile import read_text_file

if TYPE_CHECKING:
    from lfdtui.world.grid import GridMap

DEFAULT_SOURCE = "<default>"


ANIMATIONS = ("full", "reduced", "none")


BUDGET_RULES = ("preferred_distance", "target_distance")
"""``[budget] rule`` values (see `lfdtui.study.budget`): ``preferred_distance`` depends on the
distance to the preferred goal only (the paper's wording); ``target_distance`` on the
distance to the goal targeted (lfdtui's first rule)."""


PERFORMANCE_DEFINITIONS: tuple[str, ...] = tuple(PerformanceDefinition)
"""``[protocol] performance`` values: the share of start cells whose noise-free rollout ends
in a goal the participant demonstrated (``t_u``, the paper's Sec. III), in any goal
(``any_goal``, the paper's Metrics), or in the goal the budget rule assigns to that start
(``rule_target``). See `lfdtui.study.performance`."""


PREDICTION_CELLS = ("independent", "same", "stratified")
"""``[protocol] prediction_cells`` values (see `lfdtui.study.engine`)."""
CONDITION_KEYS = ("label", "explainer", "explain", "ethics_approval")
"""The keys of a ``[conditions.NAME]`` table."""
CONDITION_REQUIRED = CONDITION_KEYS[:3]
"""The keys every ``[conditions.NAME]`` table sets (``ethics_approval``: only a sham arm)."""
CONDITION_KEY_MEANINGS = {
    "label": "How tables, figures and reports name the condition: one line, at most 24 "
    "printable characters, each condition its own.",
    "explainer": "Which trajectories its explanations show (`lfdtui.explain.registry`): the "
    "paper's adaptive sample, the robot's own from random start cells, none, or "
    "a decoy robot's (sham: a deception, only with ethics_approval).",
    "explain": "When it explains: after every set's performance (the paper's EF), once at the "
    "end after the final predictions (the paper's NF), or never.",
    "ethics_approval": "Only with a simulation-only explainer (sham), and then required: the "
    "approval of showing participants another robot's trajectories, e.g. "
    "the board and protocol number; one line, at most 200 characters.",
}
"""What each key of a ``[conditions.NAME]`` table means (the reference page's words)."""
MAX_LABEL_LENGTH = 24
MAX_APPROVAL_LENGTH = 200
"""The longest condition label and ethics approval, in characters."""


PARAMETER_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")


MAX_STUDY_BYTES = 1 << 20
"""A study file larger than this is refused (the default study is about 10 kB)."""


@dataclass(frozen=True)
class BudgetRule:
    """The action-budget rule (see `lfdtui.study.budget`).

    The defaults of `rule` and `min_chance` are what logs of schema 1 ran with (they had no
    such keys); the default study sets both.
    """

    preferred_reach: int
    slack: float
    extra: int
    rule: str = "target_distance"
    min_chance: float = 0.0


@dataclass(frozen=True)
class PracticeConfig:
    """The practice session: its map and the pre-defined policy its feedback comes from."""

    map: str
    policy: str


@dataclass(frozen=True)
class SurveyItem:
    """A 7-point scale item: 1 is labelled `low`, 7 is labelled `high`.

    `reverse` marks an item on which a higher answer is the *less* favourable one (analysis
    may reverse it as 8 - answer). `label` is an optional short name for tables and figures.
    """

    id: str
    text: str
    low: str
    high: str
    reverse: bool
    label: str = ""


@dataclass(frozen=True)
class Texts:
    """Participant-facing texts, placeholders already filled in."""

    explanatory_statement: str
    consent: str
    instructions: tuple[str, ...]
    demographics: tuple[SurveyItem, ...]
    survey: tuple[SurveyItem, ...]
    debrief: str
    feedback: str = ""
    practice_notice: str = ""
    to_task: str = ""  # one line as the first set begins, after the practice
    after_predictions: str = ""  # one line as teaching goes on after the initial predictions


@dataclass(frozen=True)
class StudyConfig:
    """An effective, validated study configuration.

    `map` and `practice.map` are shipped map names or resolved absolute paths. `source` is
    the study file's path or ``"<default>"``; `text` its exact TOML text (see `sha256`).
    """

    name: str
    map: str
    slip: float
    discount: float
    learner: str
    learner_settings: dict[str, Any]
    demos_per_set: int
    explanations_shown: int
    action_predictions: int
    goal_predictions: int
    performance_threshold: float
    max_sets: int
    min_sets: int
    allow_continue_after_max: bool
    performance: str
    prediction_cells: str
    budget: BudgetRule
    practice: PracticeConfig
    texts: Texts
    condition: str
    animation: str
    source: str
    text: str = field(repr=False)
    completion_code: str = ""
    completion_url: str = ""
    platform_parameters: tuple[str, ...] = ()
    """Schema-2 keys; a schema-1 log's study record has none of them (read as these defaults)."""
    show_target_hint: bool = True
    show_chance: bool = True
    """Whether the demonstration screen shows the "Aim for" and the "Chance to arrive in time"
    lines. The default study sets both false; a header logged before these keys existed has
    neither and ran with both lines shown (read as these defaults)."""
    assignment: str = LEGACY_ASSIGNMENT_RULE
    block_size: int = DEFAULT_BLOCK_SIZE
    """How ``auto`` balances (`ASSIGNMENT_RULES`) and the permuted blocks' size; a logged study
    without them ran alternation."""
    conditions: tuple[ConditionSpec, ...] = DEFAULT_CONDITIONS
    """The study's arms, in study order; a logged study without them ran EF and NF."""
    design: WithinDesign | None = None
    """A within-participant design (`lfdtui.study.design`); None: between participants (then
    not logged, so a between study's record is as before designs existed)."""

    @property
    def condition_names(self) -> tuple[str, ...]:
        """The arms' names, in study order (("ef", "nf") in the default study)."""
        return condition_names(self.conditions)

    @property
    def condition_labels(self) -> dict[str, str]:
        """name -> display label of each arm, in study order."""
        return condition_labels(self.conditions)

    def condition_spec(self, name: str) -> ConditionSpec:
        """The arm named `name` (ValueError naming the study's arms otherwise)."""
        for spec in self.conditions:
            if spec.name == name:
                return spec
        raise ValueError(
            f"condition must be one of {', '.join(self.condition_names)}, got {name!r}"
        )

    @property
    def sha256(self) -> str:
        """Hex SHA-256 of the study file's exact text (UTF-8)."""
        return hashlib.sha256(self.text.encode("utf-8")).hexdigest()

    def to_dict(self, include_text: bool = True) -> dict[str, Any]:
        """The effective configuration as JSON-able data (tuples become lists).

        Includes ``sha256`` and, unless `include_text` is false, the exact ``text``.
        """
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            if (f.name == "text" and not include_text) or (
                f.name == "design" and self.design is None
            ):
                continue
            if f.name == "conditions":
                if (logged := conditions_record(self.conditions)) is not None:
                    out[f.name] = logged
                continue
            out[f.name] = _jsonable(getattr(self, f.name))
        out["sha256"] = self.sha256
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> StudyConfig:
        """Rebuild a configuration from `to_dict` output (e.g. a session log header).

        The values are trusted (they were validated when the log was written); ``sha256``
        is ignored since it is derived from ``text``. Keys a schema-1 log lacks take their
        schema-1 meaning (`lfdtui.study.schema.upgrade_study`, `BudgetRule`'s defaults).
        """
        try:
            texts = dict(data["texts"])
            texts["instructions"] = tuple(texts["instructions"])
            for key in ("demographics", "survey"):
                texts[key] = tuple(SurveyItem(**item) for item in texts[key])
            data = upgrade_study(data)
            kwargs = {
                f.name: data[f.name]
                for f in dataclasses.fields(cls)
                if f.name not in ("budget", "practice", "texts")
                and (f.name in data or f.default is dataclasses.MISSING)
            }
            if "platform_parameters" in kwargs:
                kwargs["platform_parameters"] = tuple(kwargs["platform_parameters"])
            kwargs["conditions"] = conditions_of_record(data.get("conditions"))
            kwargs["learner_settings"] = dict(kwargs["learner_settings"])
            if kwargs.get("design") is not None:
                kwargs["design"] = WithinDesign.from_dict(kwargs["design"])
            return cls(
                budget=BudgetRule(**data["budget"]),
                practice=PracticeConfig(**data["practice"]),
                texts=Texts(**texts),
                **kwargs,
            )
        except (KeyError, TypeError) as exc:
            raise StudyError(f"not a study configuration record ({exc})") from None

    def load_map(self) -> GridMap:
        """The study's GridMap (raises MapError)."""
        from lfdtui.world.grid import load_map

        return load_map(self.map)

    def load_practice_map(self) -> GridMap:
        """The practice session's GridMap (raises MapError)."""
        from lfdtui.world.grid import load_map

        return load_map(self.practice.map)


def _jsonable(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def default_study_path() -> Path:
    """Where the packaged default study lives (for `lfdtui study show` and copying)."""
    return Path(str(resources.files("lfdtui.study") / "data" / "default.toml"))


def default_study_text() -> str:
    return (resources.files("lfdtui.study") / "data" / "default.toml").read_text(encoding="utf-8")


def default_study() -> StudyConfig:
    """The packaged default study (the paper's protocol)."""
    return load_study(None)


EXAMPLE_STUDIES = ("online", "adaptive-vs-random", "within-ef-nf")
"""Packaged example studies a ``--study`` may name instead of a file (``data/NAME.toml``)."""


def load_study(path: str | Path | None) -> StudyConfig:
    """Load and validate a study file merged over the default; None = the default itself; the
    name of an `EXAMPLE_STUDIES` study (when no such file exists here) = that packaged study."""
    if path is not None and str(path) in EXAMPLE_STUDIES and not Path(path).exists():
        path = Path(str(resources.files("lfdtui.study") / "data" / f"{path}.toml"))
    default_text = default_study_text()
    default_data = _parse_toml(default_text, "default.toml")
    if path is None:
        return _build(
            default_data, default_data, default_text, DEFAULT_SOURCE, "default.toml", None
        )
    path = Path(path)
    where = str(path)
    text = read_text_file(
        path,
        MAX_STUDY_BYTES,
        StudyError,
        "a study file",
        missing="no such study file",
        missing_hint="give the path of a .toml study file, or omit it for the default",
    )
    data = _parse_toml(text, where)
    return _build(data, default_data, text, str(path), where, path.parent)


def study_from_text(text: str, source: str = "<text>", *, check_maps: bool = True) -> StudyConfig:
    """A study from TOML text, as if read from the file `source` (relative map paths resolve
    against its folder; ``"<default>"`` or ``"<...>"``: no folder, the current directory).

    The text is merged over the *current* packaged default; to rebuild exactly the
    configuration a session ran with, prefer ``StudyConfig.from_dict(header["study"])``.
    `check_maps=False` skips loading the maps (e.g. on replay, where the logged map texts
    are used and the map files may have moved).
    """
    default_text = default_study_text()
    default_data = _parse_toml(default_text, "default.toml")
    is_file = not (source.startswith("<") and source.endswith(">"))
    where = source if is_file else ("default.toml" if source == DEFAULT_SOURCE else source)
    data = _parse_toml(text, where)
    folder = Path(source).parent if is_file else None
    return _build(data, default_data, text, source, where, folder, check_maps=check_maps)


def _parse_toml(text: str, where: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise StudyError(
            "TOML syntax error: arrays or tables nested too deeply",
            where=where,
            hint="see https://toml.io for the syntax",
        ) from None
    except ValueError as exc:
        if not isinstance(exc, tomllib.TOMLDecodeError):  # e.g. an integer of 5000 digits
            raise StudyError(
                f"TOML value error: {str(exc).split(';')[0]}",
                where=where,
                hint=f"numbers are at most {MAX_INTEGER}",
            ) from None
        message = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", message)
        if m:
            where = f"{where}:{m.group(1)}:{m.group(2)}"
            message = message[: m.start()].strip()
        elif "(at end of document)" in message:
            where = f"{where}:end"
            message = message.replace("(at end of document)", "").strip()
        raise StudyError(
            f"TOML syntax error: {message}", where=where, hint="see https://toml.io for the syntax"
        ) from None


def _build(
    data: dict[str, Any],
    default: dict[str, Any],
    text: str,
    source: str,
    where: str,
    folder: Path | None,
    check_maps: bool = True,
) -> StudyConfig:
    check_known_keys(data, where)
    merged = _merge(default, data)
    if "conditions" in data:  # a study's arms replace the default's as a whole
        merged["conditions"] = copy.deepcopy(data["conditions"])
    v = Validator(merged, where)
    # learner settings follow the learner: inherit the default's only for the same learner
    learner = v.choice("learner.name", LEARNER_NAMES)
    if learner != default.get("learner", {}).get("name") and "settings" not in data.get(
        "learner", {}
    ):
        merged["learner"]["settings"] = {}
    settings = v.learner_settings(learner)
    budget = _budget_rule(v)
    protocol = _protocol(v)
    slip = v.number(
        "world.slip", minimum=0.0, maximum=1.0, exclusive_maximum=True, rule="0 <= slip < 1"
    )
    discount = v.number(
        "world.discount",
        minimum=0.0,
        maximum=1.0,
        exclusive_minimum=True,
        exclusive_maximum=True,
        rule="0 < discount < 1",
    )
    name = v.string("study.name")
    if not NAME_PATTERN.fullmatch(name):
        raise StudyError(
            f"study name {name!r} cannot be used in file names",
            where=v.at("study.name"),
            hint="use 1-64 letters, digits, '-' or '_', not starting with '-'",
        )
    conditions = _conditions(v)
    condition = v.choice("study.condition", assignment_choices(condition_names(conditions)))
    animation = v.choice("study.animation", ANIMATIONS)
    display: dict[str, Any] = {
        "show_target_hint": v.boolean("study.show_target_hint"),
        "show_chance": v.boolean("study.show_chance"),
    }
    assignment, block_size = _assignment(v, len(conditions), "block_size" in data.get("study", {}))
    map_name = _resolve_map(v.string("world.map"), folder, v.at("world.map"))
    practice = PracticeConfig(
        map=_resolve_map(v.string("practice.map"), folder, v.at("practice.map")),
        policy=v.choice("practice.policy", PRACTICE_POLICIES),
    )
    texts = _texts(v, _placeholder_values(protocol, slip, budget, display))
    design = _design(v, folder, condition, assignment, block_size, condition_names(conditions))
    if check_maps:
        _check_maps(v, map_name, practice.map, protocol)
        for index, block in enumerate(design.blocks if design else ()):
            _check_maps(v, block.map, practice.map, protocol, f"design.blocks[{index}].map")
    completion_code, completion_url = _completion(v)
    return StudyConfig(
        completion_code=completion_code,
        completion_url=completion_url,
        platform_parameters=_platform_parameters(v),
        name=name,
        map=map_name,
        slip=slip,
        discount=discount,
        learner=learner,
        learner_settings=settings,
        **protocol,
        budget=budget,
        practice=practice,
        texts=texts,
        condition=condition,
        animation=animation,
        source=source,
        text=text,
        **display,
        assignment=assignment,
        block_size=block_size,
        conditions=conditions,
        design=design,
    )


def _design(
    v: Validator,
    folder: Path | None,
    condition: str,
    assignment: str,
    block_size: int,
    arms: tuple[str, ...],
) -> WithinDesign | None:
    """``[design]`` (`lfdtui.study.design`): None between participants. A within design's
    sessions take their condition from the block (one of the study's `arms`), so
    ``study.condition`` must be auto."""
    table = v.get("design")
    if not isinstance(table, dict):
        raise v.fail("design", f"must be a table [design], got {value_kind(table)}")
    v.choice("design.kind", DESIGN_KINDS)
    v.choice("design.order", ORDER_RULES)
    v.blocks("design.blocks")
    design = parse_design(
        table, v.fail, lambda value, key: _resolve_map(value, folder, v.at(key)), arms
    )
    if design is not None and condition != AUTO:
        raise v.fail(
            "study.condition",
            f"{condition!r}: a within design's blocks name their conditions",
            hint='set condition = "auto" (the order is balanced)',
        )
    check_block_size(design, assignment, block_size, v.fail)
    return design


MAX_BLOCK_SIZE = 1000


def _assignment(v: Validator, arms: int, size_given: bool) -> tuple[str, int]:
    """``[study] assignment`` and ``block_size`` (a whole multiple of the number of `arms`); a
    study that does not set the size (`size_given`) and has other than two arms gets
    `default_block_size`."""
    rule = v.choice("study.assignment", ASSIGNMENT_RULES)
    size = v.integer("study.block_size", minimum=2, maximum=MAX_BLOCK_SIZE)
    if not size_given and arms != 2:
        return rule, default_block_size(arms)
    if size % arms:
        raise v.fail(
            "study.block_size",
            f"{size} is not a multiple of {arms}: a block holds "
            f"each of the {arms} conditions equally often",
            hint=f"allowed: a multiple of {arms}, 2-{MAX_BLOCK_SIZE}",
        )
    return rule, size


def _conditions(v: Validator) -> tuple[ConditionSpec, ...]:
    """``[conditions.NAME]`` tables: 2-6 arms, each with a label, an explainer and when it
    explains; a simulation-only explainer (sham) only with the arm's ``ethics_approval``. A
    study without them has the paper's EF and NF (`DEFAULT_CONDITIONS`)."""
    from lfdtui.explain.registry import EXPLAINER_NAMES, EXPLAINERS

    if "conditions" not in v.data:
        return DEFAULT_CONDITIONS
    tables = v.get("conditions")
    count = f"{MIN_CONDITIONS} to {MAX_CONDITIONS} tables [conditions.NAME]"
    if not isinstance(tables, dict) or not MIN_CONDITIONS <= len(tables) <= MAX_CONDITIONS:
        raise v.fail(
            "conditions",
            f"must be {count}, got "
            + (f"{len(tables)}" if isinstance(tables, dict) else value_kind(tables)),
            hint='e.g. [conditions.ef] label = "EF" explainer = "adaptive" explain = "every_set"',
        )
    out: list[ConditionSpec] = []
    labels: set[str] = set()
    for name, table in tables.items():
        key = f"conditions.{name}"
        if not NAME_PATTERN.fullmatch(name) or name in (AUTO, POOLED):
            raise v.fail(
                key,
                f"condition name {name!r} cannot be used",
                hint=f"use 1-64 letters, digits, '-' or '_', not starting with '-', "
                f"and not {AUTO!r} or {POOLED!r}",
            )
        if not isinstance(table, dict):
            raise v.fail(key, f"must be a table [{key}], got {value_kind(table)}")
        unknown = [k for k in table if k not in CONDITION_KEYS]
        if unknown:
            raise unknown_key(unknown, CONDITION_KEYS, f"{key}.", f"[{key}]", v.where)
        missing = [k for k in CONDITION_REQUIRED if k not in table]
        if missing:
            raise v.fail(
                f"{key}.{missing[0]}",
                "missing key",
                hint=f"[{key}] needs {', '.join(CONDITION_REQUIRED)}",
            )
        label = _label(v, f"{key}.label", labels)
        explainer = v.choice(f"{key}.explainer", EXPLAINER_NAMES)
        approval = _ethics_approval(v, key, EXPLAINERS[explainer].simulation_only)
        out.append(
            ConditionSpec(
                name, label, explainer, v.choice(f"{key}.explain", tuple(ExplainWhen)), approval
            )
        )
    return tuple(out)


def _ethics_approval(v: Validator, key: str, simulation_only: bool) -> str | None:
    """A condition's ``ethics_approval``: required (a one-line reference, e.g. the board and
    protocol number) when its explainer is simulation-only, since it shows people another
    robot's trajectories (a deception); refused otherwise (it would approve nothing)."""
    explainer = v.get(f"{key}.explainer")
    if "ethics_approval" not in v.get(key):
        if simulation_only:
            raise v.fail(
                f"{key}.explainer",
                f"the {explainer!r} explainer shows participants "
                "trajectories of a robot that is not theirs (a deception): a study "
                "giving it to people must state its ethics approval",
                hint=f'add ethics_approval = "<board, protocol number>" to [{key}], '
                f"or simulate it only: lfdtui simulate --explainer {explainer}",
            )
        return None
    if not simulation_only:
        raise v.fail(
            f"{key}.ethics_approval",
            f"the {explainer!r} explainer needs no ethics approval of its own",
            hint="remove the key",
        )
    approval = v.string(f"{key}.ethics_approval")
    if (
        terminal_control(approval) is not None
        or "\n" in approval
        or len(approval) > MAX_APPROVAL_LENGTH
    ):
        raise v.fail(
            f"{key}.ethics_approval",
            f"is one line of at most {MAX_APPROVAL_LENGTH} printable characters",
        )
    return approval


def _label(v: Validator, key: str, seen: set[str]) -> str:
    """A condition's display label: a short one-line text no other condition has."""
    label = v.string(key)
    if len(label) > MAX_LABEL_LENGTH or terminal_control(label) is not None or "\n" in label:
        raise v.fail(
            key,
            f"a label is one line of at most {MAX_LABEL_LENGTH} printable characters",
            hint='e.g. "EF"',
        )
    if label in seen:
        raise v.fail(
            key,
            f"another condition has the label {label!r}",
            hint="each condition needs its own label",
        )
    seen.add(label)
    return label


def _budget_rule(v: Validator) -> BudgetRule:
    """``[budget]``."""
    return BudgetRule(
        preferred_reach=v.integer("budget.preferred_reach", minimum=0),
        slack=v.number("budget.slack", minimum=1.0, rule="slack >= 1"),
        extra=v.integer("budget.extra", minimum=0),
        rule=v.choice("budget.rule", BUDGET_RULES),
        min_chance=v.number(
            "budget.min_chance", minimum=0.0, maximum=1.0, rule="0 <= min_chance <= 1"
        ),
    )


def _protocol(v: Validator) -> dict[str, Any]:
    """``[demonstrations]`` and ``[protocol]``, keyed by their `StudyConfig` field names (checked
    in this order, so a file with several errors names the same one first as before)."""
    out: dict[str, Any] = {
        "demos_per_set": v.integer("demonstrations.per_set", minimum=1),
        "explanations_shown": v.integer("protocol.explanations_shown", minimum=1),
        "action_predictions": v.integer("protocol.action_predictions", minimum=1),
        "goal_predictions": v.integer("protocol.goal_predictions", minimum=1),
        "performance_threshold": v.number(
            "protocol.performance_threshold",
            minimum=0.0,
            maximum=1.0,
            exclusive_minimum=True,
            rule="0 < performance_threshold <= 1",
        ),
        "max_sets": v.integer("protocol.max_sets", minimum=1),
    }
    out["min_sets"] = v.integer("protocol.min_sets", minimum=2, maximum=out["max_sets"])
    out["allow_continue_after_max"] = v.boolean("protocol.allow_continue_after_max")
    out["performance"] = v.choice("protocol.performance", PERFORMANCE_DEFINITIONS)
    out["prediction_cells"] = v.choice("protocol.prediction_cells", PREDICTION_CELLS)
    return out


def _placeholder_values(
    protocol: dict[str, Any], slip: float, budget: BudgetRule, display: dict[str, bool]
) -> dict[str, Any]:
    """The value of every `PLACEHOLDERS` name for the texts."""
    return {
        "demos_per_set": protocol["demos_per_set"],
        "explanations_shown": protocol["explanations_shown"],
        "action_predictions": protocol["action_predictions"],
        "goal_predictions": protocol["goal_predictions"],
        "threshold_percent": percent_text(protocol["performance_threshold"]),
        "max_sets": protocol["max_sets"],
        "intended_percent": percent_text(1.0 - slip),
        "slip_percent": percent_text(slip),
        "slip_side_percent": percent_text(slip / 2),
        "preferred_reach": budget.preferred_reach,
        "min_sets": protocol["min_sets"],
        "success_meaning": SUCCESS_MEANINGS[protocol["performance"]],
        "budget_depends_on": BUDGET_DEPENDS_ON[budget.rule],
        "screen_shows": screen_shows(display),
        "after_task_choice": AFTER_TASK_CHOICE[protocol["allow_continue_after_max"]].format(
            max_sets=protocol["max_sets"]
        ),
    }


def _texts(v: Validator, values: dict[str, Any]) -> Texts:
    """``[texts]``, placeholders filled from `values`."""
    return Texts(
        explanatory_statement=v.text("texts.explanatory_statement", values),
        consent=v.text("texts.consent", values),
        instructions=v.pages("texts.instructions", values),
        demographics=tuple(SurveyItem(**item) for item in v.items("texts.demographics", values)),
        survey=tuple(SurveyItem(**item) for item in v.items("texts.survey", values)),
        debrief=v.text("texts.debrief", values),
        feedback=v.text("texts.feedback", values, allow_empty=True),
        practice_notice=v.text("texts.practice_notice", values, allow_empty=True),
        to_task=v.text("texts.to_task", values, allow_empty=True),
        after_predictions=v.text("texts.after_predictions", values, allow_empty=True),
    )


def _check_maps(
    v: Validator,
    map_name: str,
    practice_map: str,
    protocol: dict[str, Any],
    map_key: str = "world.map",
) -> None:
    """Both maps load, and the task map (set by `map_key`) has a start cell for every
    prediction and explanation a set asks for."""
    grid_map = _check_map(map_name, f"{v.where}: {map_key}")
    _check_map(practice_map, f"{v.where}: practice.map")
    n_starts = len(grid_map.start_states)
    for key, field_name in (
        ("protocol.action_predictions", "action_predictions"),
        ("protocol.goal_predictions", "goal_predictions"),
        ("protocol.explanations_shown", "explanations_shown"),
    ):
        if protocol[field_name] > n_starts:
            raise StudyError(
                f"{protocol[field_name]} is more than the map's {n_starts} start cells",
                where=v.at(key),
                hint=f"use at most {n_starts} on map {map_name!r}",
            )


def _completion(v: Validator) -> tuple[str, str]:
    """``[completion]`` code (empty, or 1-64 of A-Za-z0-9_-) and redirect_url (empty or an
    absolute http(s) URL)."""
    code = v.string("completion.code", allow_empty=True).strip()
    if code and not NAME_PATTERN.fullmatch(code):
        raise v.fail(
            "completion.code",
            f"{code!r} is not a completion code",
            hint="use 1-64 letters, digits, '-' or '_' (as the platform gave it)",
        )
    url = v.string("completion.redirect_url", allow_empty=True).strip()
    parts = urllib.parse.urlsplit(url)
    if url and (
        parts.scheme not in ("http", "https") or not parts.netloc or any(ch.isspace() for ch in url)
    ):
        raise v.fail(
            "completion.redirect_url",
            f"{url!r} is not an http(s) address",
            hint="e.g. https://app.prolific.com/submissions/complete?cc=CODE",
        )
    return code, url


def _platform_parameters(v: Validator) -> tuple[str, ...]:
    """``[platform]`` parameters: distinct URL parameter names (e.g. STUDY_ID)."""
    names = v.get("platform.parameters")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise v.fail(
            "platform.parameters",
            f"must be a list of names, got {value_kind(names)}",
            hint='e.g. ["STUDY_ID", "SESSION_ID"]',
        )
    for name in names:
        if not PARAMETER_PATTERN.fullmatch(name):
            raise v.fail(
                "platform.parameters",
                f"{name!r} is not a URL parameter name",
                hint="a letter, then letters, digits or '_'",
            )
    if len(set(names)) != len(names):
        raise v.fail("platform.parameters", "names a parameter twice")
    return tuple(names)


def _resolve_map(value: str, folder: Path | None, where: str = "map") -> str:
    from lfdtui.world.grid import shipped_maps

    if value in shipped_maps():
        return value
    try:
        path = Path(value).expanduser()
        if not path.is_absolute():
            path = (folder if folder is not None else Path.cwd()) / path
        return str(path.resolve())
    except (RuntimeError, ValueError, OSError) as exc:  # ~nosuchuser, a NUL byte, a loop
        raise StudyError(
            f"{value[:80]!r} is not a usable map path ({exc})",
            where=where,
            hint="give a shipped map name or the path of a map file",
        ) from None


def _check_map(map_name: str, key_where: str) -> GridMap:
    from lfdtui.world.grid import load_map

    try:
        return load_map(map_name)
    except MapError as exc:
        hint = f"{exc.hint}; " if exc.hint else ""
        raise MapError(exc.message, where=exc.where, hint=f"{hint}set by {key_where}") from None


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """Deep-merge `over` onto a copy of `base`: tables merge, everything else replaces."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


LOGGED_STUDY_KEYS = (
    ("name", "study.name"),
    ("condition", "study.condition"),
    ("animation", "study.animation"),
    ("show_target_hint", "study.show_target_hint"),
    ("show_chance", "study.show_chance"),
    ("assignment", "study.assignment"),
    ("block_size", "study.block_size"),
    ("slip", "world.slip"),
    ("discount", "world.discount"),
    ("learner", "learner.name"),
    ("learner_settings", "learner.settings"),
    ("demos_per_set", "demonstrations.per_set"),
    ("explanations_shown", "protocol.explanations_shown"),
    ("action_predictions", "protocol.action_predictions"),
    ("goal_predictions", "protocol.goal_predictions"),
    ("performance_threshold", "protocol.performance_threshold"),
    ("max_sets", "protocol.max_sets"),
    ("budget.preferred_reach", "budget.preferred_reach"),
    ("budget.slack", "budget.slack"),
    ("budget.extra", "budget.extra"),
    ("practice.policy", "practice.policy"),
)
"""Where each logged configuration value (``StudyConfig.to_dict`` path) lives in a study
file: a logged header's values are validated there, like a study file's."""


def _logged_conditions(logged: list[Any], where: str) -> dict[str, Any]:
    """A logged study's ``conditions`` list as the ``[conditions.NAME]`` tables it came from."""
    if not all(isinstance(c, dict) and isinstance(c.get("name"), str) for c in logged):
        raise StudyError(
            "each condition must be a record with a name", where=f"{where}: conditions"
        )
    return {c["name"]: {k: v for k, v in c.items() if k != "name"} for c in logged}


def validate_logged_study(study: dict[str, Any]) -> None:
    """Run a logged study configuration (a header's ``study``) through the study validation:
    its text, with every value of `LOGGED_STUDY_KEYS` that is logged replaced by the logged
    one. Raises
    StudyError naming the key (``log header: study: world.slip ...``)."""
    where = "log header: study"
    logged_text = study.get("text")
    text = logged_text if isinstance(logged_text, str) else ""
    data = _parse_toml(text, where)
    for path, key in LOGGED_STUDY_KEYS:
        value: Any = study
        for part in path.split("."):
            value = value.get(part) if isinstance(value, dict) else None
        if value is None:
            continue  # not logged: the text's (or the default's) value is validated
        table, name = key.split(".")
        section = data.setdefault(table, {})
        if not isinstance(section, dict):
            raise StudyError("is not a table", where=f"{where}: {table}")
        section[name] = value
    if isinstance(study.get("conditions"), list):
        data["conditions"] = _logged_conditions(study["conditions"], where)
    default_data = _parse_toml(default_study_text(), "default.toml")
    _build(data, default_data, text, "<log header>", where, None, check_maps=False)
