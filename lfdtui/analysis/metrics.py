"""Per-participant metrics from a session log, and the reading/validation of many logs.

Every metric of SPEC.md "Metrics", computed from the logged records only (nothing is
re-learnt). Definitions and the choices made where the paper leaves room:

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
    *Final* = the last ``learned`` record.
  * **number of demonstrations** (``n_demonstrations``): the valid demonstrations the final
    robot learnt from (``demonstrations`` of the last ``learned`` record). A complete session
    always ends on a full set, so this equals every valid demonstration logged; for an
    incomplete session the valid ones of an unfinished set are counted separately
    (``valid_demonstrations``).
  * **teaching efficiency** = final performance (%) / number of demonstrations, in
    percentage points per demonstration.
  * **early teaching efficiency** = teaching efficiency after 4 sets (20 demonstrations with
    the default 5 per set): performance after set 4 (%) / its demonstrations. *Choice:* a
    participant who stopped before 4 sets (the task can end after set 1 here, unlike in the
    paper) is scored at their last set, i.e. their early efficiency equals their teaching
    efficiency (``early_set_used`` says which set, ``early_truncated`` flags it). The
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
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Sequence

from lfdtui.errors import LfdError
from lfdtui.study.budget import BudgetTable
from lfdtui.study.config import PERFORMANCE_DEFINITIONS, BudgetRule
from lfdtui.study.log import SessionLog
from lfdtui.world import GridWorld, parse_map

NAN = float("nan")
CONDITIONS = ("ef", "nf")
KINDS = ("action", "goal")
PHASES = ("initial", "final")
EARLY_SETS = 4
LIKERT_MAX = 7

# Status of a log after reading it.
COMPLETE, INCOMPLETE, ABORTED, DECLINED, INVALID, DUPLICATE = (
    "complete", "incomplete", "aborted", "declined", "invalid", "duplicate")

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
    group: str          # performance | accuracy | certainty | time | perception | extra
    unit: str = ""
    higher_is_better: bool | None = True


def simulated_time_labels(specs: Sequence[MetricSpec]) -> list[MetricSpec]:
    """`specs` with every time metric labelled "(simulated)" (simulated sessions analysed)."""
    return [replace(s, label=s.label + " (simulated)") if s.group == "time" else s for s in specs]


def metric_specs(survey_items: Sequence[dict] = DEFAULT_SURVEY) -> list[MetricSpec]:
    """The metrics compared EF vs NF (Mann-Whitney U), in table order."""
    specs = [
        MetricSpec("final_performance", "Robot performance", "performance", "%"),
        *(MetricSpec(f"final_performance_{name}", f"Robot performance ({name})", "performance", "%")
          for name in PERFORMANCE_DEFINITIONS),
        MetricSpec("n_demonstrations", "Number of demonstrations", "performance", "demos", False),
        MetricSpec("teaching_efficiency", "Teaching efficiency", "performance", "%/demo"),
        MetricSpec("early_teaching_efficiency", "Early teaching efficiency", "performance", "%/demo"),
    ]
    for kind in KINDS:
        for phase in PHASES:
            specs.append(MetricSpec(f"{kind}_{phase}_accuracy",
                                    f"{phase.capitalize()} {kind} pred. accuracy", "accuracy", "0-5"))
    for kind in KINDS:
        for phase in PHASES:
            specs.append(MetricSpec(f"{kind}_{phase}_certainty",
                                    f"{phase.capitalize()} {kind} pred. certainty", "certainty", "1-7"))
    for kind in KINDS:
        specs.append(MetricSpec(f"{kind}_time_s", f"{kind.capitalize()} pred. time", "time", "s", False))
        for phase in PHASES:
            specs.append(MetricSpec(f"{kind}_{phase}_time_s",
                                    f"{phase.capitalize()} {kind} pred. time", "time", "s", False))
    for item in survey_items:
        label = item.get("label") or item["id"].upper()
        reverse = bool(item.get("reverse"))
        specs.append(MetricSpec(item["id"], f"{item['id'].upper()} {label}" + (" (R)" if reverse else ""),
                                "perception", "1-7", None if reverse else True))
    specs.append(MetricSpec("perception_mean", "Perception (mean, Q4 reversed)", "perception", "1-7"))
    specs.append(MetricSpec("sets", "Demonstration sets", "extra", "sets", False))
    specs.append(MetricSpec("invalid_demonstrations", "Invalid demonstrations", "extra", "demos", False))
    return specs


# --------------------------------------------------------------------------- one log


def _items_of(header: dict, key: str) -> list[dict] | None:
    try:
        items = header["study"]["texts"][key]
        return [{"id": str(i["id"]), "label": str(i.get("label") or ""),
                 "reverse": bool(i.get("reverse", False)), "text": str(i.get("text", "")),
                 "low": str(i.get("low", "")), "high": str(i.get("high", ""))} for i in items]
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
    return {world.map.cell(int(s)): "preferred" if table.targets_preferred[s] else "non_preferred"
            for s in world.start_states}


def logged_performances(event: dict, header: dict, cache: dict) -> dict[str, float]:
    """The three performances (fractions) of a ``learned`` record; a schema-1 record's are
    derived (see the module docstring). `cache` keeps the rule's targets across records."""
    if isinstance(event.get("performances"), dict):
        return {name: float(event["performances"][name]) for name in PERFORMANCE_DEFINITIONS}
    if "targets" not in cache:
        cache["targets"] = rule_targets(header)
    cells = [((r, c), kind) for r, row in enumerate(event.get("outcome") or [])
             for c, kind in enumerate(row) if kind is not None]
    targets = cache["targets"]
    hits = sum(targets.get(cell) == kind for cell, kind in cells) if targets else NAN
    return {"t_u": float(event["performance"]),
            "any_goal": float(event.get("goal_reach_rate", NAN)),
            "rule_target": hits / len(cells) if cells else NAN}


def end_status(log: SessionLog) -> tuple[str, str | None]:
    """(status, how) from the log's last ``end`` event (a resume clears a quit)."""
    how = None
    declined = False
    for event in log.events:
        kind = event.get("type")
        if kind == "end":
            how = event.get("how")
        elif kind == "resumed":
            how = None
        elif kind == "consent" and event.get("agree") is False:
            declined = True
    if how == "completed":
        return COMPLETE, how
    if how == "declined" or declined:
        return DECLINED, how
    if how == "aborted":
        return ABORTED, how
    return INCOMPLETE, how  # quit (resumable) or no end event (cut off)


def _mean(values: list[float]) -> float:
    return sum(values) / len(values) if values else NAN


def _pct(value: Any) -> float:
    return 100.0 * float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else NAN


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
    names = [teacher["name"]] if isinstance(teacher, dict) and isinstance(teacher.get("name"), str) else []
    flagged = header.get("simulated")
    simulated = (flagged is True if isinstance(flagged, bool)
                 else str(header.get("participant", "")).startswith(SIMULATED_ID_PREFIX))
    resumed_by = [e["teacher"]["name"] for e in log.events if e.get("type") == "resumed"
                  and isinstance(e.get("teacher"), dict) and isinstance(e["teacher"].get("name"), str)]
    names += [n for n in resumed_by if n not in names]
    if simulated:
        return SIMULATED, ",".join(names) or "unknown"
    return (PARTLY_SIMULATED if resumed_by else HUMAN), ",".join(names)


def summarise_log(log: SessionLog, file: str = "", status: str | None = None,
                  with_events: bool = True) -> SessionSummary:
    """One pass over `log`: per-participant metrics plus per-set, per-prediction,
    per-demonstration and per-event rows. `file` is the name shown in the tables (never an
    absolute path). Raises KeyError/TypeError/ValueError on records missing required fields."""
    header = log.header
    participant = str(header["participant"])
    condition = str(header["condition"])
    if status is None:
        status, how = end_status(log)
    else:
        how = end_status(log)[1]
    per_set = int(_study_value(header, "demos_per_set", 5))
    n_expected = {"action": int(_study_value(header, "action_predictions", 5)),
                  "goal": int(_study_value(header, "goal_predictions", 5))}
    items = survey_items_of(header)
    base = {"participant": participant, "condition": condition}

    sets: list[dict] = []
    predictions: list[dict] = []
    demos: list[dict] = []
    events: list[dict] = []
    open_key: tuple | None = None     # the prediction whose window is open now
    open_since = 0.0
    spent: dict[tuple, float] = {}     # seconds each prediction's window has been open so far
    first_open: dict[tuple, float] = {}
    demo_open_t: float | None = None
    current: dict | None = None      # the demonstration in progress
    attempt_counter = 0
    first_task_end_set: int | None = None
    after_task_continue = 0
    survey: dict | None = None
    feedback = ""
    demographics: dict = {}
    resumes = quits = 0
    first_demo_t: float | None = None
    last_t = 0.0
    rule_cache: dict = {}
    for event in log.events:
        kind = event["type"]
        t = float(event["t_mono"])
        last_t = t
        if with_events:
            detail = {k: v for k, v in event.items()
                      if k not in ("type", "seq", "t_utc", "t_mono", "prev", "name", "phase", "index",
                                   "set", "step")
                      and k not in BULKY_KEYS}
            events.append({**base, "seq": event["seq"], "type": kind, "t_mono": t,
                           "t_utc": event.get("t_utc", ""),
                           "name": event.get("name", event.get("step", "")) if kind in ("step", "continue") else "",
                           "phase": event.get("phase", ""), "index": event.get("index", ""),
                           "set": event.get("set", ""),
                           "detail": json.dumps(detail, separators=(",", ":"), ensure_ascii=False) if detail else ""})
        if kind == "step":
            name = event.get("name")
            if open_key is not None:  # a step record closes the previous window
                spent[open_key] = spent.get(open_key, 0.0) + t - open_since
                open_key = None
            if name in ("action_prediction", "goal_prediction"):
                open_key = (name.split("_")[0], event.get("phase"), event.get("index"))
                open_since = t
                first_open.setdefault(open_key, t)
            elif name in ("demonstration", "practice"):
                demo_open_t = t
                if name == "demonstration" and first_demo_t is None:
                    first_demo_t = t
        elif kind == "choose_start":
            attempt_counter += 1
            cell = event["cell"]
            current = {**base, "attempt_number": attempt_counter, "practice": None,
                       "set": "", "attempt": "", "start_row": cell[0], "start_col": cell[1],
                       "target": event.get("target", ""), "budget": event.get("budget", ""),
                       "distance_preferred": event.get("distance_preferred", ""),
                       "distance_non_preferred": event.get("distance_non_preferred", ""),
                       "moves": 0, "slips": 0, "t_open": demo_open_t if demo_open_t is not None else t,
                       "t_start": t}
        elif kind == "move":
            if current is not None:
                current["moves"] += 1
                current["slips"] += bool(event.get("slipped"))
        elif kind == "demo_end":
            practice = bool(event.get("practice"))
            states = event.get("states") or []
            row = current if current is not None else {**base, "attempt_number": attempt_counter + 1,
                                                       "start_row": "", "start_col": "", "target": "",
                                                       "budget": "", "distance_preferred": "",
                                                       "distance_non_preferred": "", "moves": 0,
                                                       "slips": 0, "t_open": t, "t_start": t}
            if current is None:
                attempt_counter += 1
            end = states[-1] if states else ["", ""]
            valid = bool(event["valid"])
            row.update({"practice": practice, "set": event.get("set", "") if not practice else "",
                        "attempt": event.get("attempt", ""), "valid": valid,
                        "reason": event.get("reason", ""), "goal": event.get("goal") or "",
                        "end_row": end[0], "end_col": end[1],
                        "length": max(len(states) - 1, 0) if states else row["moves"],
                        "t_end": t, "duration_s": round(t - row["t_open"], 6)})
            valid_so_far = sum(1 for d in demos if d["valid"] and not d["practice"])
            row["valid_index"] = valid_so_far + 1 if valid and not practice else ""
            demos.append(row)
            current = None
        elif kind == "learned":
            number = int(event["set"])
            task_ended = bool(event.get("task_ended"))
            voluntary = first_task_end_set is not None and number > first_task_end_set
            if task_ended and first_task_end_set is None:
                first_task_end_set = number
            performances = logged_performances(event, header, rule_cache)
            sets.append({**base, "set": number, "demonstrations": int(event["demonstrations"]),
                         "performance": _pct(event["performance"]),
                         "goal_reach": _pct(event.get("goal_reach_rate")),
                         **{f"performance_{k}": _pct(v) for k, v in performances.items()},
                         "threshold_reached": bool(event.get("threshold_reached")),
                         "task_ended": task_ended, "voluntary": voluntary,
                         "learner": event.get("learner", ""), "iterations": event.get("iterations", ""),
                         "converged": event.get("converged", ""),
                         "gradient_norm": event.get("gradient_norm", ""), "t_mono": t})
        elif kind in ("predict_action", "predict_goal"):
            pkind = kind.split("_")[1]
            phase, index = event.get("phase"), event.get("index")
            key = (pkind, phase, index)
            time_s = spent.pop(key, 0.0) + (t - open_since if open_key == key else 0.0)
            t_open = first_open.get(key, t)
            if open_key == key:
                open_key = None
            cell = event.get("cell") or ["", ""]
            certainty = event["certainty"]
            if not isinstance(certainty, int) or isinstance(certainty, bool) or not 1 <= certainty <= LIKERT_MAX:
                raise ValueError(f"seq {event['seq']}: certainty {certainty!r} is not 1-7")
            predictions.append({**base, "kind": pkind, "phase": phase, "index": index,
                                "row": cell[0], "col": cell[1], "answer": event.get(pkind, ""),
                                "correct_answer": event.get("correct_answer", ""),
                                "correct": bool(event["correct"]), "certainty": certainty,
                                "t_open": t_open, "t_answer": t, "time_s": round(time_s, 6)})
        elif kind == "after_task":
            after_task_continue += event.get("choice") == "continue"
        elif kind == "survey":
            survey = dict(event["answers"])
            feedback = str(event.get("feedback", ""))
        elif kind == "demographics":
            demographics = dict(event["answers"])
        elif kind == "resumed":
            resumes += 1
        elif kind == "quit":
            quits += 1
        if kind in ("quit", "end", "abort") and open_key is not None:  # the window closes
            spent[open_key] = spent.get(open_key, 0.0) + t - open_since
            open_key = None

    study_demos = [d for d in demos if not d["practice"]]
    valid_demos = [d for d in study_demos if d["valid"]]
    invalid = [d for d in study_demos if not d["valid"]]
    last = sets[-1] if sets else None
    final_perf = last["performance"] if last else NAN
    n_demos = last["demonstrations"] if last else 0
    early = next((s for s in sets if s["set"] == EARLY_SETS), last)
    reached = next((s for s in sets if s["threshold_reached"]), None)
    max_sets = int(_study_value(header, "max_sets", 10))
    if reached is not None:
        task_end = "threshold"
    elif last is not None and last["task_ended"]:
        task_end = "max_sets"
    else:
        task_end = ""
    origin, teacher_names = provenance(log)
    m: dict[str, Any] = {
        **base, "status": status, "end_how": how or "", "file": file,
        "provenance": origin, "teacher": teacher_names,
        "study_name": header.get("study_name", ""), "study_sha256": str(header.get("study_sha256", ""))[:12],
        "seed": header.get("seed", ""), "started_utc": header.get("started_utc", ""),
        "lfdtui_version": (header.get("versions") or {}).get("lfdtui", ""),
    }
    for key, value in demographics.items():
        m[f"demographic_{key}"] = value
    m.update({
        "sets": len(sets),
        "n_demonstrations": n_demos,
        "valid_demonstrations": len(valid_demos),
        "invalid_demonstrations": len(invalid),
        "invalid_budget": sum(1 for d in invalid if d["reason"] == "budget"),
        "invalid_abandoned": sum(1 for d in invalid if d["reason"] == "abandoned"),
        "invalid_interrupted": sum(1 for d in invalid if d["reason"] == "interrupted"),
        "practice_attempts": sum(1 for d in demos if d["practice"]),
        "slips": sum(d["slips"] for d in study_demos),
        "final_performance": final_perf,
        "final_goal_reach": last["goal_reach"] if last else NAN,
        **{f"final_performance_{name}": last[f"performance_{name}"] if last else NAN
           for name in PERFORMANCE_DEFINITIONS},
        "performance_definition": str((header.get("study") or {}).get("performance", "t_u")),
        "max_performance": max((s["performance"] for s in sets), default=NAN),
        "unconverged_fits": sum(1 for s in sets if s["converged"] is False),
        "reached_100": bool(last) and final_perf >= 100.0 - 1e-9,
        "teaching_efficiency": _div(final_perf, n_demos),
        "early_teaching_efficiency": _div(early["performance"], early["demonstrations"]) if early else NAN,
        "early_teaching_efficiency_20": _div(early["performance"], EARLY_SETS * per_set) if early else NAN,
        "early_set_used": early["set"] if early else "",
        "early_truncated": bool(early) and early["set"] < EARLY_SETS,
        "reached_threshold": reached is not None,
        "sets_to_threshold": reached["set"] if reached else "",
        "demos_to_threshold": reached["demonstrations"] if reached else "",
        "task_end": task_end,
        "stopped_at_max_sets": reached is None and len(sets) >= max_sets,
        "ended_at_max_sets": len(sets) >= max_sets,
        "voluntary_continuation": after_task_continue > 0,
        "voluntary_sets": sum(1 for s in sets if s["voluntary"]),
        "teaching_time_s": round(last["t_mono"] - first_demo_t, 6) if last and first_demo_t is not None else NAN,
    })
    for pkind in KINDS:
        total = 0.0
        complete_phases = 0
        for phase in PHASES:
            rows = [p for p in predictions if p["kind"] == pkind and p["phase"] == phase]
            done = len(rows) >= n_expected[pkind] and bool(rows)
            m[f"{pkind}_{phase}_n"] = len(rows)
            m[f"{pkind}_{phase}_accuracy"] = sum(p["correct"] for p in rows) if done else NAN
            m[f"{pkind}_{phase}_certainty"] = _mean([p["certainty"] for p in rows]) if done else NAN
            time_s = round(sum(p["time_s"] for p in rows), 6) if done else NAN
            m[f"{pkind}_{phase}_time_s"] = time_s
            if done:
                total += time_s
                complete_phases += 1
        m[f"{pkind}_time_s"] = round(total, 6) if complete_phases == len(PHASES) else NAN
    favourable = []
    for item in items:
        value = survey.get(item["id"]) if survey else None
        value = value if isinstance(value, int) and not isinstance(value, bool) else NAN
        m[item["id"]] = value
        if item["reverse"]:
            m[f"{item['id']}_reversed"] = (LIKERT_MAX + 1 - value) if not math.isnan(value) else NAN
            favourable.append(m[f"{item['id']}_reversed"])
        else:
            favourable.append(value)
    m["perception_mean"] = (_mean(favourable) if favourable and not any(math.isnan(v) for v in favourable)
                            else NAN)
    m["feedback"] = feedback
    m.update({"resumes": resumes, "quits": quits, "events": len(log.events), "duration_s": last_t})
    for row in demos:
        row.pop("t_start", None)
    return SessionSummary(m, sets, predictions, demos, events)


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

    @property
    def usable(self) -> bool:
        return self.summary is not None


def _short_problems(problems: list[str], limit: int = 3) -> str:
    text = "; ".join(problems[:limit])
    if len(problems) > limit:
        text += f"; and {len(problems) - limit} more"
    return text


def load_session(path: str | Path, name: str | None = None, with_events: bool = True,
                 include_unverified: bool = False, replay: bool = False) -> LoadedSession:
    """Read and verify one log (every `log check` check: schema, sequence, clock, protocol
    order, hash chain and ledger head, header and value ranges; with `replay` also a full
    replay), then summarise it.

    Never raises for a bad log: the outcome is in ``status`` (invalid with a ``reason``).
    A log that fails a check is invalid unless `include_unverified`: then it is analysed,
    its name marked ``[unverified]`` and the failure kept in ``unverified``.
    """
    path = Path(path)
    name = name or path.name
    try:
        checked = _verified(path, replay)
    except LfdError as error:  # LogError: unreadable / not a session log
        where = error.where or ""
        line = where.rsplit(":", 1)[-1] if ":" in where else ""
        reason = f"line {line}: {error.message}" if line.isdigit() else error.message
        return LoadedSession(name, INVALID, reason)
    except Exception as exc:  # noqa: BLE001 - a garbled log must not stop the others
        return LoadedSession(name, INVALID, f"cannot check the log: {type(exc).__name__}: {exc}")
    log = checked.log
    header = log.header
    loaded = LoadedSession(name, INVALID, participant=str(header.get("participant", "")),
                           condition=str(header.get("condition", "")),
                           started_utc=str(header.get("started_utc", "")),
                           study_sha256=str(header.get("study_sha256", "")), notes=list(checked.notes))
    if checked.problems and not include_unverified:
        loaded.reason = _short_problems(checked.problems)
        return loaded
    if checked.problems:
        loaded.unverified = _short_problems(checked.problems)
        loaded.file = name = f"{name} [unverified]"
    if loaded.condition not in CONDITIONS:
        loaded.reason = f"unknown condition {loaded.condition!r} (expected ef or nf)"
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
        reasons = [e.get("reason", "") for e in log.events if e.get("type") == "abort"]
        loaded.reason = "aborted by the experimenter" + (f": {reasons[-1]}" if reasons and reasons[-1] else "")
    elif status == INCOMPLETE:
        loaded.reason = ("quit, resumable" if how == "quit" else "no end event (cut off), resumable")
    return loaded


def _verified(path: Path, replay: bool):
    """`verify_log`, and with `replay` the replay's differences added as problems."""
    from lfdtui.study.integrity import verify_log
    from lfdtui.study.session import replay as replay_log

    checked = verify_log(path)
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


def load_sessions(paths: Sequence[Path], jobs: int = 1, with_events: bool = True,
                  include_unverified: bool = False, replay: bool = False) -> list[LoadedSession]:
    """`load_session` for every path, in order; `jobs` > 1 spreads the files over processes."""
    names = display_names(list(paths))
    tasks = [(str(p), n, with_events, include_unverified, replay) for p, n in zip(paths, names)]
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


@dataclass
class Selection:
    """The participants analysed, and what was left out and why."""

    included: list[LoadedSession]
    excluded: list[LoadedSession]      # invalid, incomplete/aborted (without the flag), duplicates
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


def select_sessions(loaded: Sequence[LoadedSession], include_incomplete: bool = False,
                    include_simulated: bool = False) -> Selection:
    """Decide who is analysed: complete sessions; incomplete (quit / cut off) and aborted ones
    only with `include_incomplete`. Declined consent is kept apart. Simulated and partly
    simulated sessions are left out when there are human ones (unless `include_simulated`),
    so a human analysis never mixes in a teacher's play; a folder of only simulated sessions
    (a pilot) is analysed, and said to be simulated. A participant id that
    occurs in several usable logs is analysed once (complete first, then the earliest start);
    the others are excluded as duplicates."""
    included, excluded, declined, notes = [], [], [], []
    candidates = []
    for item in loaded:
        if item.status == DECLINED:
            declined.append(item)
        elif item.status == INVALID:
            excluded.append(item)
        elif item.status in (INCOMPLETE, ABORTED) and not include_incomplete:
            item.reason = f"{item.reason}; left out (use --include-incomplete)"
            excluded.append(item)
        else:
            candidates.append(item)
    candidates = _separate_simulated(candidates, excluded, notes, include_simulated)
    by_id: dict[str, list[LoadedSession]] = {}
    for item in candidates:
        by_id.setdefault(item.participant, []).append(item)
    for pid, items in by_id.items():
        items.sort(key=lambda i: (_STATUS_RANK.get(i.status, 9), i.started_utc, i.file))
        included.append(items[0])
        for other in items[1:]:
            other.status, other.reason = DUPLICATE, (f"participant {pid} is already analysed "
                                                     f"from {items[0].file}")
            excluded.append(other)
    included.sort(key=lambda i: (i.condition, i.participant))
    shas = sorted({i.study_sha256 for i in included if i.study_sha256})
    if len(shas) > 1:
        notes.append(f"the analysed sessions come from {len(shas)} different study configurations "
                     f"(study_sha256 {', '.join(s[:12] for s in shas)}); check they are comparable")
    unconverged = {i.participant: i.summary.metrics["unconverged_fits"] for i in included
                   if i.summary is not None and i.summary.metrics.get("unconverged_fits")}
    if unconverged:
        notes.append(f"the learner did not converge in {sum(unconverged.values())} fit(s) of "
                     f"{len(unconverged)} participant(s) ({', '.join(sorted(unconverged))}); "
                     "see converged and gradient_norm in sets.csv")
    unverified = [i for i in included if i.unverified]
    if unverified:
        notes.append(f"{len(unverified)} session(s) that failed verification are included "
                     "(--include-unverified), marked [unverified]: " + "; ".join(
                         f"{i.file}: {i.unverified}" for i in unverified))
    partial = [i for i in included if i.status != COMPLETE]
    if partial:
        notes.append(f"{len(partial)} incomplete or aborted session(s) are included "
                     "(--include-incomplete): their metrics use the data up to where they stopped")
    return Selection(included, excluded, declined, notes)


def _separate_simulated(candidates: list[LoadedSession], excluded: list[LoadedSession],
                        notes: list[str], include_simulated: bool) -> list[LoadedSession]:
    """Leave simulated sessions out of a human analysis (see `select_sessions`)."""
    machine = [c for c in candidates if c.provenance != HUMAN]
    humans = [c for c in candidates if c.provenance == HUMAN]
    teachers = ", ".join(sorted({t for c in machine for t in c.teacher.split(",") if t})) or "unknown"
    if not machine:
        return candidates
    if humans and not include_simulated:
        for item in machine:
            item.reason = (f"{item.provenance} (teacher {item.teacher or 'unknown'}); left out of "
                           "the human analysis (use --include-simulated)")
            excluded.append(item)
        notes.append(f"{len(machine)} simulated or partly simulated session(s) (teacher "
                     f"{teachers}) left out of this analysis of {len(humans)} human session(s); "
                     "--include-simulated adds them")
        return humans
    partly = sum(1 for c in machine if c.provenance == PARTLY_SIMULATED)
    notes.append(f"SIMULATED DATA: {len(machine)} of {len(candidates)} analysed session(s) are "
                 f"simulated ({partly} of them partly: finished by a teacher; teacher {teachers}); "
                 "their prediction and teaching times are simulated (the population's response-"
                 "time model), not measured human times")
    return candidates
