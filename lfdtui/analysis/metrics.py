"""Per-participant metrics from a session log, and the reading/validation of many logs.

Every per-participant metric of the study (docs/guide/analysis.md), computed from the
logged records only (nothing is re-learnt). Definitions and the choices made where the paper leaves
room:

Teaching
  * **robot performance** (%, after each set and final): ``100 * performance`` of the
    ``learned`` record, i.e. the share of non-goal, non-wall states whose noise-free rollout of
    the learnt policy ends in ``T_u`` (the terminal states of the participant's
    demonstrations), under the definition the study configured (``[protocol] performance``,
    default ``t_u``; schema-1 logs always ``t_u``). All three definitions are kept beside it
    (``performance_t_u``, ``performance_any_goal``, ``performance_rule_target`` per set,
    ``final_performance_*`` per participant, each tested EF vs NF). A schema-1 log has no
    ``performances``: its ``t_u`` is ``performance``, ``any_goal`` is ``goal_reach_rate``, and
    ``rule_target`` is recomputed from the logged outcome grid and the logged budget rule.
    *Final* = the last ``learned`` record. ``reached_100``: the final performance is 100%;
    ``max_performance``: the highest over every set, so a participant who was at 100% after
    some set and dropped has ``reached_100`` false but `ever_reached_100`.
  * **number of demonstrations** (``n_demonstrations``): the valid demonstrations the final
    robot learnt from (``demonstrations`` of the last ``learned`` record). A complete session
    always ends on a full set, so this equals every valid demonstration logged; for an
    incomplete session the valid ones of an unfinished set are counted separately
    (``valid_demonstrations``).
  * **teaching efficiency** = final performance (%) / number of demonstrations, in
    percentage points per demonstration.
  * **early teaching efficiency** = teaching efficiency after 4 sets (20 demonstrations with
    the default 5 per set): performance after set 4 (%) / its demonstrations. A session of the
    default study has at least 4 sets (``min_sets = 4``, the paper's "earliest point at which
    participants could complete the task"). *Choice:* a participant with fewer sets (a study
    with a smaller ``min_sets``, a schema-1 log, whose task could end after set 1, or an
    unfinished session) is scored at their last set, i.e. their early efficiency equals their
    teaching efficiency (``early_set_used`` says which set, ``early_truncated`` flags it). The
    alternative that charges the full 20 demonstrations, ``performance at min(4, sets) / 20``,
    is exported as ``early_teaching_efficiency_20`` (not tested).
  * Sena & Howard (2020) *efficacy* (share of the ways of doing the task that the robot
    realises successfully) is, on this task, exactly the robot performance (the share of start
    states that succeed), and their *efficiency* (efficacy / demonstrations) is exactly the
    teaching efficiency; they are not exported twice.

Prediction (kind = action or goal, phase = initial or final)
  * **accuracy**: correct answers (0-5) in the sub-task; **certainty**: mean of the 1-7
    ratings; **time**: the sum over its predictions of the time each prediction's window was
    open: from the ``step`` record that opened it to the answer event that closed it (in
    ``t_mono``). If the participant quit with the window open, the window closes at the quit
    and reopens at the ``step`` record written on resume (``t_mono`` itself never counts the
    pause). ``{kind}_time_s`` sums initial + final.
    A sub-task that was not finished (fewer answers than the study asks) gives empty values,
    never a partial score; ``{kind}_{phase}_n`` says how many answers there are.

Provenance (``provenance``, ``teacher``)
  * **simulated**: the header says ``"simulated": true`` (schema 2; the teacher and its
    population are in the header), or, in a schema-1 log (no such key), the participant id
    starts with ``sim-`` (the id pattern `lfdtui simulate` has always used); **partly
    simulated**: a human session whose rest a teacher played (``resume --teacher``: its
    ``resumed`` record names the teacher); **human** otherwise. A schema-1 log finished with
    ``resume --teacher`` carries no trace of it and reads as human.
  * Time metrics of simulated sessions come from the population's response-time model (the
    simulated clock), never from a person: every output labels them "simulated".

Perception
  * Survey answers raw, one column per item id (``q1``-``q4`` in the default study). For an
    item marked ``reverse`` in the study (Q4 mental demand), ``{id}_reversed = 8 - answer``
    is added. Tests and figures use the raw answers, as the paper's Fig. 9 does (reversing
    changes only the sign of the effect size, not U or p); the reversed value is used where
    items are combined: ``perception_mean`` = mean of Q1-Q3 and reversed Q4 (higher = better).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from lfdtui.errors import LfdError
from lfdtui.store.integrity import header_conditions
from lfdtui.store.log_reader import SessionLog
from lfdtui.study.budget import BudgetTable
from lfdtui.study.conditions import DEFAULT_CONDITIONS, condition_labels, conditions_of_record
from lfdtui.study.config import PERFORMANCE_DEFINITIONS, BudgetRule
from lfdtui.study.design import block_columns, block_index
from lfdtui.study.vocab import (
    LOGGED_PHASES,
    SCALE,
    SCALE_TEXT,
    AfterTaskChoice,
    EventType,
    PerformanceDefinition,
    SessionEnd,
    StepName,
)
from lfdtui.world import GridWorld, parse_map

NAN = float("nan")
KINDS = ("action", "goal")
PHASES: tuple[str, ...] = LOGGED_PHASES
EARLY_SETS = 4

# Status of a log after reading it.
COMPLETE, INCOMPLETE, ABORTED, DECLINED, INVALID, DUPLICATE = (
    "complete",
    "incomplete",
    "aborted",
    "declined",
    "invalid",
    "duplicate",
)
MISSING, UNLISTED = "missing", "unlisted"
"""A log the folder's ledger names but that is gone; a log the ledger does not name."""

DEFAULT_SURVEY = (
    {"id": "q1", "label": "Robot Satisfaction", "reverse": False},
    {"id": "q2", "label": "Understanding Perception", "reverse": False},
    {"id": "q3", "label": "Teaching Perception", "reverse": False},
    {"id": "q4", "label": "Mental Demand", "reverse": True},
)
BULKY_KEYS = ("policy", "outcome", "reward", "explanations", "trajectories", "states", "actions")
"""Fields left out of the per-event export (they stay in the log; demonstrations.csv has the
demonstrations' lengths and ends)."""


# --------------------------------------------------------------------------- metric specs


@dataclass(frozen=True)
class MetricSpec:
    """A per-participant metric that is compared between conditions."""

    column: str
    label: str
    group: str  # performance | accuracy | certainty | time | perception | extra
    unit: str = ""
    higher_is_better: bool | None = True
    alias_of: str = ""
    """The column this metric always repeats (the same test), as a template filled from each
    participant's metrics (``final_performance_{performance_definition}``); "" for none. See
    `lfdtui.analysis.stats.alias_target`."""


def ever_reached_100(metrics: dict) -> bool:
    """Whether the robot was at 100% after any set (the whole performance history)."""
    best = metrics.get("max_performance", NAN)
    return isinstance(best, (int, float)) and best >= 100.0 - 1e-9


def simulated_time_labels(specs: Sequence[MetricSpec]) -> list[MetricSpec]:
    """`specs` with every time metric labelled "(simulated)" (simulated sessions analysed)."""
    return [replace(s, label=s.label + " (simulated)") if s.group == "time" else s for s in specs]


def metric_specs(survey_items: Sequence[dict] = DEFAULT_SURVEY) -> list[MetricSpec]:
    """The metrics compared EF vs NF (Mann-Whitney U), in table order."""
    specs = [
        MetricSpec(
            "final_performance",
            "Robot performance",
            "performance",
            "%",
            alias_of="final_performance_{performance_definition}",
        ),
        *(
            MetricSpec(
                f"final_performance_{name}", f"Robot performance ({name})", "performance", "%"
            )
            for name in PERFORMANCE_DEFINITIONS
        ),
        MetricSpec("n_demonstrations", "Number of demonstrations", "performance", "demos", False),
        MetricSpec("teaching_efficiency", "Teaching efficiency", "performance", "%/demo"),
        MetricSpec(
            "early_teaching_efficiency", "Early teaching efficiency", "performance", "%/demo"
        ),
    ]
    for kind in KINDS:
        for phase in PHASES:
            specs.append(
                MetricSpec(
                    f"{kind}_{phase}_accuracy",
                    f"{phase.capitalize()} {kind} pred. accuracy",
                    "accuracy",
                    "0-5",
                )
            )
    for kind in KINDS:
        for phase in PHASES:
            specs.append(
                MetricSpec(
                    f"{kind}_{phase}_certainty",
                    f"{phase.capitalize()} {kind} pred. certainty",
                    "certainty",
                    "1-7",
                )
            )
    for kind in KINDS:
        specs.append(
            MetricSpec(f"{kind}_time_s", f"{kind.capitalize()} pred. time", "time", "s", False)
        )
        for phase in PHASES:
            specs.append(
                MetricSpec(
                    f"{kind}_{phase}_time_s",
                    f"{phase.capitalize()} {kind} pred. time",
                    "time",
                    "s",
                    False,
                )
            )
    for item in survey_items:
        label = item.get("label") or item["id"].upper()
        reverse = bool(item.get("reverse"))
        specs.append(
            MetricSpec(
                item["id"],
                f"{item['id'].upper()} {label}" + (" (R)" if reverse else ""),
                "perception",
                "1-7",
                None if reverse else True,
            )
        )
    specs.append(
        MetricSpec("perception_mean", "Perception (mean, Q4 reversed)", "perception", "1-7")
    )
    specs.append(
        MetricSpec(
            "sets", "Demonstration sets", "extra", "sets", False, alias_of="n_demonstrations"
        )
    )  # sets x per_set demonstrations
    specs.append(
        MetricSpec("invalid_demonstrations", "Invalid demonstrations", "extra", "demos", False)
    )
    return specs


# --------------------------------------------------------------------------- one log


def _items_of(header: dict, key: str) -> list[dict] | None:
    try:
        items = header["study"]["texts"][key]
        return [
            {
                "id": str(i["id"]),
                "label": str(i.get("label") or ""),
                "reverse": bool(i.get("reverse", False)),
                "text": str(i.get("text", "")),
                "low": str(i.get("low", "")),
                "high": str(i.get("high", "")),
            }
            for i in items
        ]
    except (KeyError, TypeError, AttributeError):
        return None


def survey_items_of(header: dict) -> list[dict]:
    """The survey items (id, label, reverse, text, low, high) of a log's study, or the
    default Q1-Q4 when the header does not have them."""
    return _items_of(header, "survey") or [dict(i) for i in DEFAULT_SURVEY]


def demographic_items_of(header: dict) -> list[dict]:
    return _items_of(header, "demographics") or []


def _study_value(header: dict, key: str, default: Any) -> Any:
    study = header.get("study")
    value = study.get(key, default) if isinstance(study, dict) else default
    return value if isinstance(value, (int, float)) and not isinstance(value, bool) else default


def rule_targets(header: dict) -> dict[tuple[int, int], str] | None:
    """(row, col) -> the goal kind the logged budget rule targets from that start; None
    when the header does not say (a log written by another tool)."""
    try:
        study = header["study"]
        world = GridWorld(parse_map(header["map_text"], "logged map"), float(study["slip"]))
        table = BudgetTable(world, BudgetRule(**study["budget"]))
    except (KeyError, TypeError, ValueError, LfdError):
        return None
    return {
        world.map.cell(int(s)): "preferred" if table.targets_preferred[s] else "non_preferred"
        for s in world.start_states
    }


def logged_performances(event: dict, header: dict, cache: dict) -> dict[str, float]:
    """The three performances (fractions) of a ``learned`` record; a schema-1 record's are
    derived (see the module docstring). `cache` keeps the rule's targets across records."""
    if isinstance(event.get("performances"), dict):
        return {name: float(event["performances"][name]) for name in PERFORMANCE_DEFINITIONS}
    if "targets" not in cache:
        cache["targets"] = rule_targets(header)
    cells = [
        ((r, c), kind)
        for r, row in enumerate(event.get("outcome") or [])
        for c, kind in enumerate(row)
        if kind is not None
    ]
    targets = cache["targets"]
    hits = sum(targets.get(cell) == kind for cell, kind in cells) if targets else NAN
    return {
        PerformanceDefinition.T_U: float(event["performance"]),
        PerformanceDefinition.ANY_GOAL: float(event.get("goal_reach_rate", NAN)),
        PerformanceDefinition.RULE_TARGET: hits / len(cells) if cells else NAN,
    }


def end_status(log: SessionLog) -> tuple[str, str | None]:
    """(status, how) from the log's last ``end`` event (a resume clears a quit)."""
    how = None
    declined = False
    for event in log.events:
        kind = event.get("type")
        if kind == EventType.END:
            how = event.get("how")
        elif kind == EventType.RESUMED:
            how = None
        elif kind == EventType.CONSENT and event.get("agree") is False:
            declined = True
    if how == SessionEnd.COMPLETED:
        return COMPLETE, how
    if how == SessionEnd.DECLINED or declined:
        return DECLINED, how
    if how == SessionEnd.ABORTED:
        return ABORTED, how
    return INCOMPLETE, how  # quit (resumable) or no end event (cut off)


def _mean(values: list[float]) -> float:
    return sum(values) / len(values) if values else NAN


def _pct(value: Any) -> float:
    return (
        100.0 * float(value)
        if isinstance(value, (int, float)) and not isinstance(value, bool)
        else NAN
    )


def _div(a: float, b: float) -> float:
    return a / b if b and not math.isnan(a) else NAN


@dataclass
class SessionSummary:
    """Everything the analysis takes from one log: the participant's metrics and tidy rows."""

    metrics: dict
    sets: list[dict]
    predictions: list[dict]
    demonstrations: list[dict]
    events: list[dict]


HUMAN, SIMULATED, PARTLY_SIMULATED = "human", "simulated", "partly simulated"
SIMULATED_ID_PREFIX = "sim-"


def provenance(log: SessionLog) -> tuple[str, str]:
    """(human | simulated | partly simulated, the teacher names) of a log (module docstring)."""
    header = log.header
    teacher = header.get("teacher")
    names = (
        [teacher["name"]]
        if isinstance(teacher, dict) and isinstance(teacher.get("name"), str)
        else []
    )
    flagged = header.get("simulated")
    simulated = (
        flagged is True
        if isinstance(flagged, bool)
        else str(header.get("participant", "")).startswith(SIMULATED_ID_PREFIX)
    )
    resumed_by = [
        e["teacher"]["name"]
        for e in log.events
        if e.get("type") == EventType.RESUMED
        and isinstance(e.get("teacher"), dict)
        and isinstance(e["teacher"].get("name"), str)
    ]
    names += [n for n in resumed_by if n not in names]
    if simulated:
        return SIMULATED, ",".join(names) or "unknown"
    return (PARTLY_SIMULATED if resumed_by else HUMAN), ",".join(names)


class EventWalker:
    """One pass over a log's events, one handler per event type (`HANDLERS`), collecting
    the per-set, per-prediction, per-demonstration and per-event rows and the few counts the
    metrics need. Times are ``t_mono`` seconds."""

    def __init__(self, header: dict, base: dict, with_events: bool = True):
        self.header, self.base, self.with_events = header, base, with_events
        self.sets: list[dict] = []
        self.predictions: list[dict] = []
        self.demos: list[dict] = []
        self.events: list[dict] = []
        self.windows = PredictionWindows()
        self.demo_open_t: float | None = None  # when the demonstration step opened
        self.current: dict | None = None  # the demonstration in progress
        self.attempts = 0
        self.first_task_end_set: int | None = None
        self.after_task_continue = 0
        self.survey: dict | None = None
        self.feedback = ""
        self.demographics: dict = {}
        self.resumes = self.quits = 0
        self.first_demo_t: float | None = None
        self.last_t = 0.0
        self.rule_cache: dict = {}

    def walk(self, events: Iterable[dict]) -> EventWalker:
        for event in events:
            kind = event["type"]
            t = float(event["t_mono"])
            self.last_t = t
            if self.with_events:
                self.events.append(event_row(event, self.base, t))
            handler = self.HANDLERS.get(kind) if isinstance(kind, str) else None
            if handler is not None:
                handler(self, event, t)
            if kind in (
                EventType.QUIT,
                EventType.END,
                EventType.ABORT,
            ):  # an open prediction window closes
                self.windows.close(t)
        for row in self.demos:
            row.pop("t_start", None)
        return self

    def on_step(self, event: dict, t: float) -> None:
        name = event.get("name")
        self.windows.close(t)  # a step record closes the previous window
        if name in (StepName.ACTION_PREDICTION, StepName.GOAL_PREDICTION):
            self.windows.open((name.split("_")[0], event.get("phase"), event.get("index")), t)
        elif name in (StepName.DEMONSTRATION, StepName.PRACTICE):
            self.demo_open_t = t
            if name == StepName.DEMONSTRATION and self.first_demo_t is None:
                self.first_demo_t = t

    def on_choose_start(self, event: dict, t: float) -> None:
        self.attempts += 1
        cell = event["cell"]
        self.current = {
            **self.base,
            "attempt_number": self.attempts,
            "practice": None,
            "set": "",
            "attempt": "",
            "start_row": cell[0],
            "start_col": cell[1],
            "target": event.get("target", ""),
            "budget": event.get("budget", ""),
            "distance_preferred": event.get("distance_preferred", ""),
            "distance_non_preferred": event.get("distance_non_preferred", ""),
            "moves": 0,
            "slips": 0,
            "t_open": self.demo_open_t if self.demo_open_t is not None else t,
            "t_start": t,
        }

    def on_move(self, event: dict, t: float) -> None:
        if self.current is not None:
            self.current["moves"] += 1
            self.current["slips"] += bool(event.get("slipped"))

    def on_demo_end(self, event: dict, t: float) -> None:
        row = self.current
        if row is None:  # a demonstration end without its start (a schema-1 oddity)
            self.attempts += 1
            row = {
                **self.base,
                "attempt_number": self.attempts,
                "start_row": "",
                "start_col": "",
                "target": "",
                "budget": "",
                "distance_preferred": "",
                "distance_non_preferred": "",
                "moves": 0,
                "slips": 0,
                "t_open": t,
                "t_start": t,
            }
        valid_so_far = sum(1 for d in self.demos if d["valid"] and not d["practice"])
        self.demos.append(demonstration_row(row, event, t, valid_so_far))
        self.current = None

    def on_learned(self, event: dict, t: float) -> None:
        number = int(event["set"])
        task_ended = bool(event.get("task_ended"))
        voluntary = self.first_task_end_set is not None and number > self.first_task_end_set
        if task_ended and self.first_task_end_set is None:
            self.first_task_end_set = number
        performances = logged_performances(event, self.header, self.rule_cache)
        self.sets.append(set_row(event, self.base, t, performances, task_ended, voluntary))

    def on_prediction(self, event: dict, t: float) -> None:
        pkind = event["type"].split("_")[1]
        time_s, t_open = self.windows.take((pkind, event.get("phase"), event.get("index")), t)
        self.predictions.append(prediction_row(event, self.base, pkind, t, t_open, time_s))

    def on_after_task(self, event: dict, t: float) -> None:
        self.after_task_continue += event.get("choice") == AfterTaskChoice.CONTINUE

    def on_survey(self, event: dict, t: float) -> None:
        self.survey = dict(event["answers"])
        self.feedback = str(event.get("feedback", ""))

    def on_demographics(self, event: dict, t: float) -> None:
        self.demographics = dict(event["answers"])

    def on_resumed(self, event: dict, t: float) -> None:
        self.resumes += 1

    def on_quit(self, event: dict, t: float) -> None:
        self.quits += 1

    HANDLERS = {
        "step": on_step,
        "choose_start": on_choose_start,
        "move": on_move,
        "demo_end": on_demo_end,
        "learned": on_learned,
        "predict_action": on_prediction,
        "predict_goal": on_prediction,
        "after_task": on_after_task,
        "survey": on_survey,
        "demographics": on_demographics,
        "resumed": on_resumed,
        "quit": on_quit,
    }
    """The handler of each event type; the other types only add their events.csv row."""


class PredictionWindows:
    """How long each prediction's window has been open (seconds), across quits and resumes:
    a window opens at its ``step`` record and closes at the next step, a quit/end/abort, or
    its answer. Keys are (kind, phase, index)."""

    def __init__(self):
        self.open_key: tuple | None = None
        self.open_since = 0.0
        self.spent: dict[tuple, float] = {}
        self.first_open: dict[tuple, float] = {}

    def open(self, key: tuple, t: float) -> None:
        self.open_key, self.open_since = key, t
        self.first_open.setdefault(key, t)

    def close(self, t: float) -> None:
        if self.open_key is not None:
            self.spent[self.open_key] = self.spent.get(self.open_key, 0.0) + t - self.open_since
            self.open_key = None

    def take(self, key: tuple, t: float) -> tuple[float, float]:
        """(seconds open in all, when it first opened) of the window `key` answered at `t`."""
        time_s = self.spent.pop(key, 0.0) + (t - self.open_since if self.open_key == key else 0.0)
        if self.open_key == key:
            self.open_key = None
        return time_s, self.first_open.get(key, t)


_EVENT_COLUMNS = ("type", "seq", "t_utc", "t_mono", "prev", "name", "phase", "index", "set", "step")
_NOT_DETAIL = frozenset(_EVENT_COLUMNS) | frozenset(BULKY_KEYS)
_DETAIL_JSON = json.JSONEncoder(separators=(",", ":"), ensure_ascii=False).encode
"""json.dumps(..., separators=(",", ":"), ensure_ascii=False), its encoder built once."""


def event_row(event: dict, base: dict, t: float) -> dict:
    """The events.csv row of one record: its own columns, the rest (not bulky) as JSON."""
    kind = event["type"]
    detail = {k: v for k, v in event.items() if k not in _NOT_DETAIL}
    return {
        **base,
        "seq": event["seq"],
        "type": kind,
        "t_mono": t,
        "t_utc": event.get("t_utc", ""),
        "name": (
            event.get("name", event.get("step", ""))
            if kind in (EventType.STEP, EventType.CONTINUE)
            else ""
        ),
        "phase": event.get("phase", ""),
        "index": event.get("index", ""),
        "set": event.get("set", ""),
        "detail": _DETAIL_JSON(detail) if detail else "",
    }


def demonstration_row(row: dict, event: dict, t: float, valid_so_far: int) -> dict:
    """`row` (the attempt as started) completed by its ``demo_end`` record at `t`."""
    practice = bool(event.get("practice"))
    states = event.get("states") or []
    end = states[-1] if states else ["", ""]
    valid = bool(event["valid"])
    row.update(
        {
            "practice": practice,
            "set": event.get("set", "") if not practice else "",
            "attempt": event.get("attempt", ""),
            "valid": valid,
            "reason": event.get("reason", ""),
            "goal": event.get("goal") or "",
            "end_row": end[0],
            "end_col": end[1],
            "length": max(len(states) - 1, 0) if states else row["moves"],
            "t_end": t,
            "duration_s": round(t - row["t_open"], 6),
        }
    )
    row["valid_index"] = valid_so_far + 1 if valid and not practice else ""
    return row


def set_row(
    event: dict,
    base: dict,
    t: float,
    performances: dict[str, float],
    task_ended: bool,
    voluntary: bool,
) -> dict:
    """The sets.csv row of one ``learned`` record (performances in %)."""
    return {
        **base,
        "set": int(event["set"]),
        "demonstrations": int(event["demonstrations"]),
        "performance": _pct(event["performance"]),
        "goal_reach": _pct(event.get("goal_reach_rate")),
        **{f"performance_{k}": _pct(v) for k, v in performances.items()},
        "threshold_reached": bool(event.get("threshold_reached")),
        "task_ended": task_ended,
        "voluntary": voluntary,
        "learner": event.get("learner", ""),
        "iterations": event.get("iterations", ""),
        "converged": event.get("converged", ""),
        "gradient_norm": event.get("gradient_norm", ""),
        "t_mono": t,
    }


def prediction_row(
    event: dict, base: dict, pkind: str, t: float, t_open: float, time_s: float
) -> dict:
    """The predictions.csv row of one answer; raises ValueError for a certainty not 1-7."""
    cell = event.get("cell") or ["", ""]
    certainty = event["certainty"]
    if not isinstance(certainty, int) or isinstance(certainty, bool) or certainty not in SCALE:
        raise ValueError(f"seq {event['seq']}: certainty {certainty!r} is not {SCALE_TEXT}")
    return {
        **base,
        "kind": pkind,
        "phase": event.get("phase"),
        "index": event.get("index"),
        "row": cell[0],
        "col": cell[1],
        "answer": event.get(pkind, ""),
        "correct_answer": event.get("correct_answer", ""),
        "correct": bool(event["correct"]),
        "certainty": certainty,
        "t_open": t_open,
        "t_answer": t,
        "time_s": round(time_s, 6),
    }


def summarise_log(
    log: SessionLog, file: str = "", status: str | None = None, with_events: bool = True
) -> SessionSummary:
    """One pass over `log`: per-participant metrics plus per-set, per-prediction,
    per-demonstration and per-event rows. `file` is the name shown in the tables (never an
    absolute path). Raises KeyError/TypeError/ValueError on records missing required fields."""
    header = log.header
    base = {
        "participant": str(header["participant"]),
        "condition": str(header["condition"]),
        **block_columns(header),
    }
    logged_status, how = end_status(log)
    walk = EventWalker(header, base, with_events).walk(log.events)
    m: dict[str, Any] = {
        **base,
        **identity_metrics(log, logged_status if status is None else status, how, file),
    }
    m.update({f"demographic_{key}": value for key, value in walk.demographics.items()})
    m.update(
        teaching_metrics(walk.sets, walk.demos, header, walk.first_demo_t, walk.after_task_continue)
    )
    m.update(prediction_metrics(walk.predictions, header))
    m.update(perception_metrics(walk.survey, survey_items_of(header)))
    m["feedback"] = walk.feedback
    m.update(
        {
            "resumes": walk.resumes,
            "quits": walk.quits,
            "events": len(log.events),
            "duration_s": walk.last_t,
        }
    )
    return SessionSummary(m, walk.sets, walk.predictions, walk.demos, walk.events)


def identity_metrics(log: SessionLog, status: str, how: str | None, file: str) -> dict:
    """Who, which study, how the session ended, and who played it (module docstring)."""
    header = log.header
    origin, teacher_names = provenance(log)
    return {
        "status": status,
        "end_how": how or "",
        "file": file,
        "provenance": origin,
        "teacher": teacher_names,
        "study_name": header.get("study_name", ""),
        "study_sha256": str(header.get("study_sha256", ""))[:12],
        "seed": header.get("seed", ""),
        "started_utc": header.get("started_utc", ""),
        "lfdtui_version": (header.get("versions") or {}).get("lfdtui", ""),
    }


def teaching_metrics(
    sets: list[dict],
    demos: list[dict],
    header: dict,
    first_demo_t: float | None,
    after_task_continue: int,
) -> dict:
    """Robot performance, demonstrations, teaching efficiency and how the task ended, from
    the set rows and demonstration rows (module docstring, "Teaching")."""
    study_demos = [d for d in demos if not d["practice"]]
    invalid = [d for d in study_demos if not d["valid"]]
    last = sets[-1] if sets else None
    final_perf = last["performance"] if last else NAN
    n_demos = last["demonstrations"] if last else 0
    early = next((s for s in sets if s["set"] == EARLY_SETS), last)
    reached = next((s for s in sets if s["threshold_reached"]), None)
    max_sets = int(_study_value(header, "max_sets", 10))
    per_set = int(_study_value(header, "demos_per_set", 5))
    return {
        "sets": len(sets),
        "n_demonstrations": n_demos,
        "valid_demonstrations": sum(1 for d in study_demos if d["valid"]),
        "invalid_demonstrations": len(invalid),
        **{
            f"invalid_{reason}": sum(1 for d in invalid if d["reason"] == reason)
            for reason in ("budget", "abandoned", "interrupted")
        },
        "practice_attempts": sum(1 for d in demos if d["practice"]),
        "slips": sum(d["slips"] for d in study_demos),
        "final_performance": final_perf,
        "final_goal_reach": last["goal_reach"] if last else NAN,
        **{
            f"final_performance_{name}": last[f"performance_{name}"] if last else NAN
            for name in PERFORMANCE_DEFINITIONS
        },
        "performance_definition": str(
            (header.get("study") or {}).get("performance", PerformanceDefinition.T_U)
        ),
        "max_performance": max((s["performance"] for s in sets), default=NAN),
        "unconverged_fits": sum(1 for s in sets if s["converged"] is False),
        "reached_100": bool(last) and final_perf >= 100.0 - 1e-9,
        "teaching_efficiency": _div(final_perf, n_demos),
        "early_teaching_efficiency": _div(early["performance"], early["demonstrations"])
        if early
        else NAN,
        "early_teaching_efficiency_20": _div(early["performance"], EARLY_SETS * per_set)
        if early
        else NAN,
        "early_set_used": early["set"] if early else "",
        "early_truncated": early is not None and early["set"] < EARLY_SETS,
        "reached_threshold": reached is not None,
        "sets_to_threshold": reached["set"] if reached else "",
        "demos_to_threshold": reached["demonstrations"] if reached else "",
        "task_end": _task_end(last, reached),
        "stopped_at_max_sets": reached is None and len(sets) >= max_sets,
        "ended_at_max_sets": len(sets) >= max_sets,
        "voluntary_continuation": after_task_continue > 0,
        "voluntary_sets": sum(1 for s in sets if s["voluntary"]),
        "teaching_time_s": (
            round(last["t_mono"] - first_demo_t, 6) if last and first_demo_t is not None else NAN
        ),
    }


def _task_end(last: dict | None, reached: dict | None) -> str:
    """Why the teaching task ended: the threshold, the set limit, or '' (it did not)."""
    if reached is not None:
        return "threshold"
    return "max_sets" if last is not None and last["task_ended"] else ""


def prediction_metrics(predictions: list[dict], header: dict) -> dict:
    """Accuracy, certainty and time per prediction kind and phase, empty (NaN) for a sub-task
    with fewer answers than the study asks (module docstring, "Prediction")."""
    m: dict[str, Any] = {}
    for pkind in KINDS:
        expected = int(_study_value(header, f"{pkind}_predictions", 5))
        total = 0.0
        complete_phases = 0
        for phase in PHASES:
            rows = [p for p in predictions if p["kind"] == pkind and p["phase"] == phase]
            done = len(rows) >= expected and bool(rows)
            m[f"{pkind}_{phase}_n"] = len(rows)
            m[f"{pkind}_{phase}_accuracy"] = sum(p["correct"] for p in rows) if done else NAN
            m[f"{pkind}_{phase}_certainty"] = _mean([p["certainty"] for p in rows]) if done else NAN
            time_s = round(sum(p["time_s"] for p in rows), 6) if done else NAN
            m[f"{pkind}_{phase}_time_s"] = time_s
            if done:
                total += time_s
                complete_phases += 1
        m[f"{pkind}_time_s"] = round(total, 6) if complete_phases == len(PHASES) else NAN
    return m


def perception_metrics(survey: dict | None, items: Sequence[dict]) -> dict:
    """The survey answers raw, reversed items' ``{id}_reversed`` and ``perception_mean``
    (module docstring, "Perception")."""
    m: dict[str, Any] = {}
    favourable = []
    for item in items:
        value = survey.get(item["id"]) if survey else None
        value = value if isinstance(value, int) and not isinstance(value, bool) else NAN
        m[item["id"]] = value
        if item["reverse"]:
            m[f"{item['id']}_reversed"] = (
                (SCALE.start + SCALE.stop - 1 - value) if not math.isnan(value) else NAN
            )
            favourable.append(m[f"{item['id']}_reversed"])
        else:
            favourable.append(value)
    m["perception_mean"] = (
        _mean(favourable) if favourable and not any(math.isnan(v) for v in favourable) else NAN
    )
    return m


def participant_metrics(log: SessionLog) -> dict:
    """The per-participant metrics of one parsed log (see the module docstring)."""
    return summarise_log(log, with_events=False).metrics


# --------------------------------------------------------------------------- many logs


@dataclass
class LoadedSession:
    """One input file after reading, validation and (when usable) summarising."""

    file: str
    status: str
    reason: str = ""
    participant: str = ""
    condition: str = ""
    started_utc: str = ""
    study_sha256: str = ""
    summary: SessionSummary | None = None
    notes: list[str] = field(default_factory=list)
    survey_items: list[dict] = field(default_factory=list)
    demographic_items: list[dict] = field(default_factory=list)
    threshold_pct: float | None = None
    unverified: str = ""
    """Why the log failed verification, when it is analysed anyway (--include-unverified)."""
    provenance: str = HUMAN
    teacher: str = ""
    arms: dict[str, str] = field(default_factory=dict)
    """The logged study's conditions, name -> label, in study order (EF and NF for a study
    record without ``conditions``)."""
    block: int | None = None
    """The within design's block this log is (1-based), None between participants."""

    @property
    def usable(self) -> bool:
        return self.summary is not None

    @property
    def usable_summary(self) -> SessionSummary:
        """The summary of a usable session (every one a `Selection` includes is)."""
        if self.summary is None:
            raise ValueError(f"{self.file} is not usable: {self.reason or self.status}")
        return self.summary


def study_arms(sessions: Sequence[LoadedSession]) -> dict[str, str]:
    """The conditions of the studies of `sessions`, name -> label, in study order (those of
    a later study that an earlier one lacks after them); EF and NF when there are none."""
    arms: dict[str, str] = {}
    for item in sessions:
        for name, label in item.arms.items():
            arms.setdefault(name, label)
    return arms or dict(condition_labels(DEFAULT_CONDITIONS))


def _short_problems(problems: list[str], limit: int = 3) -> str:
    text = "; ".join(problems[:limit])
    if len(problems) > limit:
        text += f"; and {len(problems) - limit} more"
    return text


def load_session(
    path: str | Path,
    name: str | None = None,
    with_events: bool = True,
    include_unverified: bool = False,
    replay: bool = False,
    allow_old: bool = False,
) -> LoadedSession:
    """Read and verify one log (every `log check` check: schema, sequence, clock, protocol
    order, hash chain and ledger head, header and value ranges; with `replay` also a full
    replay), then summarise it.

    Never raises for a bad log: the outcome is in ``status`` (invalid with a ``reason``).
    A log that fails a check is invalid unless `include_unverified`: then it is analysed,
    its name marked ``[unverified]`` and the failure kept in ``unverified``. `allow_old`:
    see `lfdtui.store.integrity.verify_log`.
    """
    path = Path(path)
    name = name or path.name
    try:
        checked = _verified(path, replay, allow_old)
    except LfdError as error:  # LogError: unreadable / not a session log
        where = error.where or ""
        line = where.rsplit(":", 1)[-1] if ":" in where else ""
        reason = f"line {line}: {error.message}" if line.isdigit() else error.message
        return LoadedSession(name, INVALID, reason)
    except Exception as exc:  # noqa: BLE001 - a garbled log must not stop the others
        return LoadedSession(name, INVALID, f"cannot check the log: {type(exc).__name__}: {exc}")
    log = checked.log
    header = log.header
    loaded = LoadedSession(
        name,
        INVALID,
        participant=str(header.get("participant", "")),
        condition=str(header.get("condition", "")),
        started_utc=str(header.get("started_utc", "")),
        study_sha256=str(header.get("study_sha256", "")),
        notes=list(checked.notes),
        block=block_index(header),
    )
    if checked.problems and not include_unverified:
        loaded.reason = _short_problems(checked.problems)
        return loaded
    if checked.problems:
        loaded.unverified = _short_problems(checked.problems)
        loaded.file = name = f"{name} [unverified]"
    conditions = header_conditions(header)
    study = header.get("study")
    logged = study.get("conditions") if isinstance(study, dict) else None
    try:
        loaded.arms = condition_labels(
            conditions_of_record(logged if isinstance(logged, list) else None)
        )
    except TypeError:  # a malformed record: its check named it
        loaded.arms = {}
    if loaded.condition not in conditions:
        loaded.reason = (
            f"unknown condition {loaded.condition!r} (expected {' or '.join(map(str, conditions))})"
        )
        return loaded
    status, how = end_status(log)
    try:
        loaded.summary = summarise_log(log, name, status, with_events)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        loaded.reason = f"cannot compute the metrics: {type(exc).__name__}: {exc}"
        return loaded
    loaded.status = status
    loaded.provenance, loaded.teacher = provenance(log)
    loaded.survey_items = survey_items_of(header)
    loaded.demographic_items = demographic_items_of(header)
    threshold = _study_value(header, "performance_threshold", None)
    loaded.threshold_pct = 100.0 * threshold if threshold is not None else None
    if status == DECLINED:
        loaded.reason = "declined consent"
    elif status == ABORTED:
        reasons = [e.get("reason", "") for e in log.events if e.get("type") == EventType.ABORT]
        loaded.reason = "aborted by the experimenter" + (
            f": {reasons[-1]}" if reasons and reasons[-1] else ""
        )
    elif status == INCOMPLETE:
        loaded.reason = (
            "quit, resumable" if how == SessionEnd.QUIT else "no end event (cut off), resumable"
        )
    return loaded


def _verified(path: Path, replay: bool, allow_old: bool):
    """`verify_log`, and with `replay` the replay's differences added as problems."""
    from lfdtui.store.integrity import verify_log
    from lfdtui.store.session import replay as replay_log

    checked = verify_log(path, allow_old)
    if replay and not checked.problems:
        checked.problems.extend(f"replay: {d}" for d in replay_log(path).differences)
    return checked


def _load_one(args: tuple) -> LoadedSession:
    return load_session(Path(args[0]), *args[1:])


def display_names(paths: Sequence[Path]) -> list[str]:
    """Names for the tables: the file name, or a relative path when two files share a name.
    Never an absolute path."""
    names = [p.name for p in paths]
    if len(set(names)) == len(names):
        return names
    try:
        root = Path(os.path.commonpath([str(p.resolve().parent) for p in paths]))
    except ValueError:
        root = None
    out = []
    for p in paths:
        try:
            out.append(p.resolve().relative_to(root).as_posix() if root else p.name)
        except ValueError:
            out.append(p.name)
    return out


def load_sessions(
    paths: Sequence[Path],
    jobs: int = 1,
    with_events: bool = True,
    include_unverified: bool = False,
    replay: bool = False,
    allow_old: bool = False,
) -> list[LoadedSession]:
    """`load_session` for every path, in order; `jobs` > 1 spreads the files over processes."""
    names = display_names(list(paths))
    tasks = [
        (str(p), n, with_events, include_unverified, replay, allow_old)
        for p, n in zip(paths, names, strict=True)
    ]
    if jobs > 1 and (len(tasks) >= 2 * jobs or (replay and len(tasks) >= 2)):
        chunk = max(1, len(tasks) // (jobs * 8))
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            return list(pool.map(_load_one, tasks, chunksize=chunk))
    return [_load_one(t) for t in tasks]


def find_logs(inputs: Iterable[Path]) -> tuple[list[Path], list[str]]:
    """The session logs named by `inputs` (folders are searched recursively for ``*.jsonl``),
    sorted and without repeats; plus a message for every input that does not exist."""
    found: list[Path] = []
    missing: list[str] = []
    for item in inputs:
        item = Path(item)
        if item.is_dir():
            found.extend(sorted(p for p in item.rglob("*.jsonl") if p.is_file()))
        elif item.is_file():
            found.append(item)
        else:
            missing.append(f"{item}: no such file or folder")
    seen, unique = set(), []
    for p in found:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique, missing


def ledger_inventory(
    paths: list[Path], inputs: Iterable[Path], include_unlisted: bool = False
) -> tuple[list[Path], list[LoadedSession], list[str]]:
    """Start from the ledgers: every folder holding logs (or a ledger, under a folder input)
    is compared with its ledger (`lfdtui.store.integrity.folder_inventory`). Returns the paths
    to read (logs the ledger does not name left out unless `include_unlisted`), the left-out
    entries (MISSING: named but gone; UNLISTED) and notes."""
    from lfdtui.store.integrity import folder_inventory, missing_log_problem

    folders = {p.parent for p in paths}
    for item in inputs:
        if Path(item).is_dir():
            folders.update(p.parent for p in Path(item).rglob("assignments.json"))
    keep, left_out, notes = list(paths), [], []
    for folder in sorted(folders):
        here = [p for p in paths if p.parent == folder]
        inventory = folder_inventory(folder, [p.name for p in here])
        if inventory is None:
            continue
        for record in inventory.missing:
            left_out.append(
                LoadedSession(
                    record["log"],
                    MISSING,
                    missing_log_problem(record),
                    participant=record["participant"],
                    condition=record["condition"],
                )
            )
        unlisted = [p for p in here if p.name in inventory.unnamed]
        if unlisted and include_unlisted:
            notes.append(
                f"{len(unlisted)} log(s) the ledger of {folder.name} does not name are "
                "included (--include-unlisted): " + ", ".join(p.name for p in unlisted)
            )
        elif unlisted:
            keep = [p for p in keep if p not in unlisted]
            left_out += [
                LoadedSession(
                    p.name,
                    UNLISTED,
                    "the ledger beside it does not name this "
                    "log (planted, renamed or from another folder?); left out "
                    "(use --include-unlisted)",
                )
                for p in unlisted
            ]
        if inventory.never_started:
            notes.append(
                f"{inventory.never_started} assignment(s) in the ledger of "
                f"{folder.name} never wrote a log (a session killed as it started)"
            )
    return keep, left_out, notes


@dataclass
class Selection:
    """The participants analysed, and what was left out and why."""

    included: list[LoadedSession]
    excluded: list[LoadedSession]  # invalid, incomplete/aborted (without the flag), duplicates
    declined: list[LoadedSession]
    notes: list[str]

    @property
    def all(self) -> list[LoadedSession]:
        return self.included + self.excluded + self.declined

    @property
    def simulated(self) -> list[LoadedSession]:
        """The analysed sessions that are simulated or partly simulated."""
        return [i for i in self.included if i.provenance != HUMAN]


_STATUS_RANK = {COMPLETE: 0, INCOMPLETE: 1, ABORTED: 2}


def select_sessions(
    loaded: Sequence[LoadedSession],
    include_incomplete: bool = False,
    include_simulated: bool = False,
) -> Selection:
    """Decide who is analysed: complete sessions; incomplete (quit / cut off) and aborted ones
    only with `include_incomplete`. Declined consent is kept apart. Simulated and partly
    simulated sessions are left out when there are human ones (unless `include_simulated`),
    so a human analysis never mixes in a teacher's play; a folder of only simulated sessions
    (a pilot) is analysed, and said to be simulated. A participant id that
    occurs in several usable logs is analysed once (complete first, then the earliest start);
    the others are excluded as duplicates."""
    included, excluded, declined = [], [], []
    notes: list[str] = []
    candidates = []
    for item in loaded:
        if item.status == DECLINED:
            declined.append(item)
        elif item.status in (INVALID, MISSING, UNLISTED):
            excluded.append(item)
        elif item.status in (INCOMPLETE, ABORTED) and not include_incomplete:
            item.reason = f"{item.reason}; left out (use --include-incomplete)"
            excluded.append(item)
        else:
            candidates.append(item)
    candidates = _separate_simulated(candidates, excluded, notes, include_simulated)
    by_id: dict[tuple[str, int | None], list[LoadedSession]] = {}
    for item in candidates:  # a within participant: one log per block
        by_id.setdefault((item.participant, item.block), []).append(item)
    for (pid, block), items in by_id.items():
        items.sort(key=lambda i: (_STATUS_RANK.get(i.status, 9), i.started_utc, i.file))
        included.append(items[0])
        whose = f"participant {pid}" + ("" if block is None else f" block {block}")
        for other in items[1:]:
            other.status, other.reason = (
                DUPLICATE,
                (f"{whose} is already analysed from {items[0].file}"),
            )
            excluded.append(other)
    included.sort(key=lambda i: (i.condition, i.participant, i.block or 0))
    shas = sorted({i.study_sha256 for i in included if i.study_sha256})
    if len(shas) > 1:
        notes.append(
            f"the analysed sessions come from {len(shas)} different study configurations "
            f"(study_sha256 {', '.join(s[:12] for s in shas)}); check they are comparable"
        )
    unconverged = {
        i.participant: i.summary.metrics["unconverged_fits"]
        for i in included
        if i.summary is not None and i.summary.metrics.get("unconverged_fits")
    }
    if unconverged:
        notes.append(
            f"the learner did not converge in {sum(unconverged.values())} fit(s) of "
            f"{len(unconverged)} participant(s) ({', '.join(sorted(unconverged))}); "
            "see converged and gradient_norm in sets.csv"
        )
    unverified = [i for i in included if i.unverified]
    if unverified:
        notes.append(
            f"{len(unverified)} session(s) that failed verification are included "
            "(--include-unverified), marked [unverified]: "
            + "; ".join(f"{i.file}: {i.unverified}" for i in unverified)
        )
    partial = [i for i in included if i.status != COMPLETE]
    if partial:
        notes.append(
            f"{len(partial)} incomplete or aborted session(s) are included "
            "(--include-incomplete): their metrics use the data up to where they stopped"
        )
    return Selection(included, excluded, declined, notes)


def _separate_simulated(
    candidates: list[LoadedSession],
    excluded: list[LoadedSession],
    notes: list[str],
    include_simulated: bool,
) -> list[LoadedSession]:
    """Leave simulated sessions out of a human analysis (see `select_sessions`)."""
    machine = [c for c in candidates if c.provenance != HUMAN]
    humans = [c for c in candidates if c.provenance == HUMAN]
    teachers = (
        ", ".join(sorted({t for c in machine for t in c.teacher.split(",") if t})) or "unknown"
    )
    if not machine:
        return candidates
    if humans and not include_simulated:
        for item in machine:
            item.reason = (
                f"{item.provenance} (teacher {item.teacher or 'unknown'}); left out of "
                "the human analysis (use --include-simulated)"
            )
            excluded.append(item)
        notes.append(
            f"{len(machine)} simulated or partly simulated session(s) (teacher "
            f"{teachers}) left out of this analysis of {len(humans)} human session(s); "
            "--include-simulated adds them"
        )
        return humans
    partly = sum(1 for c in machine if c.provenance == PARTLY_SIMULATED)
    notes.append(
        f"SIMULATED DATA: {len(machine)} of {len(candidates)} analysed session(s) are "
        f"simulated ({partly} of them partly: finished by a teacher; teacher {teachers}); "
        "their prediction and teaching times are simulated (the population's response-"
        "time model), not measured human times"
    )
    return candidates
