"""The paper's statistics: Shapiro-Wilk, Mann-Whitney U (EF vs NF), Wilcoxon signed-rank
(initial vs final prediction accuracy within a condition), significance stars. The numbers
are scipy.stats' (same method choices, same p-values), computed here and in
`lfdtui.analysis.distributions` without importing scipy.stats (about a second of every
`analyze` went to that import).

Conventions
  * Missing values (NaN: a metric a participant has no data for) are dropped per metric.
  * **Stars** as in the paper: p < 0.001 ``***``, < 0.01 ``**``, < 0.05 ``*``, else ``ns``.
  * **Mann-Whitney U**, two-sided, as ``scipy.stats.mannwhitneyu(ef, nf)`` with its default
    method choice (exact when a group has <= 8 values and there are no ties: twice the exact
    P(U >= max(U_EF, U_NF)) of `distributions.mann_whitney_sf`; else the normal approximation
    with tie and continuity correction; ``method`` says which). ``U`` is EF's
    statistic ``U_EF`` (= the number of (EF, NF) pairs in which the EF value is larger, ties
    counting 1/2); ``U_NF = n_EF * n_NF - U_EF``.
    Effect sizes, both signed so that positive means EF tends to be higher:
      - ``r_rb``, the rank-biserial correlation ``2 * U_EF / (n_EF * n_NF) - 1`` (Kerby 2014);
      - ``r_z = Z / sqrt(N)`` (Rosenthal), Z from the normal approximation with tie
        correction and no continuity correction, N = n_EF + n_NF.
  * **Wilcoxon signed-rank**, two-sided, on final - initial of the same participant, with
    ``scipy.stats.wilcoxon``'s default method choice and zero handling (zero differences
    dropped, "wilcox"; exact without ties/zeros and n <= 50, exact over all sign flips when
    there are ties/zeros and n <= 13, else the normal approximation with tie correction and,
    as scipy's default ``correction=False``, no continuity correction). The exact p-values
    come from `wilcoxon_exact_p`, the exact null distribution of W+ (a small dynamic
    programme over doubled mid-ranks), equal to scipy's exact and permutation p-values but
    without enumerating the 2^n sign patterns. ``W`` = min(W+, W-) (what scipy reports); ``W+``
    is the rank sum of the positive (final > initial) differences. Effect size: matched-pairs
    rank-biserial ``r_rb = (W+ - W-) / (W+ + W-)`` (positive = final higher).
  * ``zero_method`` ("wilcox", the default, or "pratt"; ``analyze --zero-method``) decides
    how zero differences are handled; every Wilcoxon row names it.
  * **Holm** (1979) step-down adjusted p-values ``p_holm`` beside the raw ones, within each
    family of distinct tests: the Mann-Whitney tests of one analysis, and the Wilcoxon tests.
    An *alias* (`alias_target`: ``final_performance`` repeats ``final_performance_<the
    definition in force>``, ``sets`` ranks the participants as ``n_demonstrations`` does) is
    the same test: its row names the metric it aliases (``alias_of``), carries that metric's
    ``p_holm`` and is not counted in the family. The paper reports raw p-values only, without
    any correction for multiple comparisons.
  * **Shapiro-Wilk** per metric, per condition and pooled: Royston's AS R94, as
    ``scipy.stats.shapiro`` (`distributions.shapiro_wilk_w_p`).
  * A test needs at least `MIN_GROUP` values per group (pairs for Wilcoxon) and not all
    values equal; otherwise the row carries the descriptive statistics and a ``note`` instead.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from lfdtui.analysis.distributions import (
    mann_whitney_sf,
    normal_sf,
    rankdata,
    shapiro_wilk_w_p,
    tie_counts,
)
from lfdtui.analysis.metrics import KINDS, MetricSpec
from lfdtui.study.vocab import CONDITIONS, Condition, condition_label

MIN_GROUP = 3
NAN = float("nan")


def stars(p: float) -> str:
    """Significance stars at 0.05 / 0.01 / 0.001 (``ns`` above 0.05, empty when p is NaN)."""
    if p is None or not isinstance(p, (int, float)) or math.isnan(p):
        return ""
    if p < 0.001:
        return "***"
    if p < 0.01:
        return "**"
    if p < 0.05:
        return "*"
    return "ns"


def clean(values: Iterable) -> np.ndarray:
    """The finite numeric values of `values` as a float array (NaN, None, '' dropped)."""
    out = []
    for v in values:
        if isinstance(v, bool):
            v = float(v)
        if isinstance(v, (int, float, np.integer, np.floating)) and math.isfinite(float(v)):
            out.append(float(v))
    return np.asarray(out, dtype=float)


def describe(values: Iterable) -> dict:
    """n, mean, sd (ddof 1), median, q1, q3, iqr, min, max of the finite values."""
    x = clean(values)
    n = len(x)
    if n == 0:
        return {
            "n": 0,
            "mean": NAN,
            "sd": NAN,
            "median": NAN,
            "q1": NAN,
            "q3": NAN,
            "iqr": NAN,
            "min": NAN,
            "max": NAN,
        }
    q1, med, q3 = (float(v) for v in np.percentile(x, [25, 50, 75]))
    return {
        "n": n,
        "mean": float(x.mean()),
        "sd": float(x.std(ddof=1)) if n > 1 else NAN,
        "median": med,
        "q1": q1,
        "q3": q3,
        "iqr": q3 - q1,
        "min": float(x.min()),
        "max": float(x.max()),
    }


def shapiro_wilk(values: Iterable) -> dict:
    """Shapiro-Wilk W and p (n >= 3, not all equal), else NaN and a note."""
    x = clean(values)
    out: dict[str, Any] = {"n": len(x), "W": NAN, "p": NAN, "normal": "", "note": ""}
    if len(x) < 3:
        out["note"] = f"too few values (n={len(x)}; Shapiro-Wilk needs 3)"
    elif np.ptp(x) == 0:
        out["note"] = "all values equal"
    else:
        w, p = shapiro_wilk_w_p(x)
        out.update({"W": w, "p": p})
        out["normal"] = "yes" if out["p"] >= 0.05 else "no"
    return out


def _tie_term(values: np.ndarray) -> float:
    """sum(t^3 - t) over the groups of t tied values."""
    counts = tie_counts(values).astype(float)
    return float(np.sum(counts**3 - counts))


def _mann_whitney_p(u1: float, n1: int, n2: int, method: str, sigma: float) -> float:
    """Two-sided p of U_EF = `u1`: exact (no ties), or normal with continuity correction
    (`sigma`: U's tie-corrected standard deviation), from the larger of U_EF and U_NF."""
    u = max(u1, n1 * n2 - u1)
    if method == "exact":
        return min(1.0, 2.0 * mann_whitney_sf(u, n1, n2))
    return min(1.0, 2.0 * normal_sf((u - n1 * n2 / 2.0 - 0.5) / sigma))


def mann_whitney(a: Iterable, b: Iterable, min_group: int = MIN_GROUP) -> dict:
    """Two-sided Mann-Whitney U of `a` (EF) vs `b` (NF) with effect sizes (module docstring)."""
    x, y = clean(a), clean(b)
    n1, n2 = len(x), len(y)
    out: dict[str, Any] = {
        "n_a": n1,
        "n_b": n2,
        "U": NAN,
        "U_b": NAN,
        "p": NAN,
        "stars": "",
        "z": NAN,
        "r_rb": NAN,
        "r_z": NAN,
        "method": "",
        "note": "",
    }
    if n1 < min_group or n2 < min_group:
        out["note"] = (
            f"too few participants (n={n1} and {n2}; the test needs {min_group} per group)"
        )
        return out
    both = np.concatenate([x, y])
    if np.ptp(both) == 0:
        out["note"] = "all values equal; no test"
        return out
    ties = len(np.unique(both)) < len(both)
    method = "asymptotic" if (n1 > 8 and n2 > 8) or ties else "exact"
    u1 = float(np.sum(rankdata(both)[:n1])) - n1 * (n1 + 1) / 2.0
    n = n1 + n2
    sigma = math.sqrt(n1 * n2 / 12.0 * ((n + 1) - _tie_term(both) / (n * (n - 1))))
    z = (u1 - n1 * n2 / 2.0) / sigma if sigma > 0 else NAN
    out.update(
        {
            "U": u1,
            "U_b": n1 * n2 - u1,
            "p": _mann_whitney_p(u1, n1, n2, method, sigma),
            "z": z,
            "r_rb": 2.0 * u1 / (n1 * n2) - 1.0,
            "r_z": z / math.sqrt(n),
            "method": method,
        }
    )
    out["stars"] = stars(out["p"])
    return out


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the given order; NaN (no test) stays NaN and
    does not count in the family. The i-th smallest of m p-values becomes
    max_{j <= i} min(1, (m - j + 1) p_(j))."""
    p = np.asarray(pvalues, dtype=float)
    out = np.full(len(p), NAN)
    tested = np.flatnonzero(~np.isnan(p))
    order = tested[np.argsort(p[tested], kind="stable")]
    m = len(order)
    running = 0.0
    for j, index in enumerate(order):
        running = max(running, min(1.0, (m - j) * p[index]))
        out[index] = running
    return out.tolist()


ZERO_METHODS = ("wilcox", "pratt")
"""Zero differences in the Wilcoxon test: dropped before ranking ("wilcox", scipy's default)
or ranked and then left out of both sums ("pratt", Pratt 1959)."""


def wilcoxon_exact_p(
    d: ArrayLike, zero_method: str = "wilcox", alternative: str = "two-sided"
) -> float:
    """Exact p-value of the signed-rank statistic W+ of the differences `d`, ties and zeros
    included: the null distribution over all 2^n sign patterns, by a subset-sum count over the
    doubled mid-ranks (integers, at most n(n+1)). Zeros are dropped before ranking ("wilcox") or
    ranked and then left out of both sums ("pratt"). Equal to scipy's exact and exact
    permutation p-values; O(n^3) time, O(n^2) memory.
    """
    x = np.asarray(d, dtype=float)
    if zero_method == "wilcox":
        x = x[x != 0]
    elif zero_method != "pratt":
        raise ValueError(f"zero_method must be 'wilcox' or 'pratt', got {zero_method!r}")
    doubled = np.rint(2 * rankdata(np.abs(x))).astype(np.int64)[x != 0]
    observed = int(doubled[x[x != 0] > 0].sum())
    counts = np.zeros(int(doubled.sum()) + 1)
    counts[0] = 1.0
    for rank in doubled:
        counts[rank:] = counts[rank:] + counts[:-rank]
    total = 2.0 ** len(doubled)
    p_greater = float(counts[observed:].sum()) / total
    p_less = float(counts[: observed + 1].sum()) / total
    if alternative == "greater":
        return p_greater
    if alternative == "less":
        return p_less
    if alternative != "two-sided":
        raise ValueError(
            f"alternative must be 'two-sided', 'less' or 'greater', got {alternative!r}"
        )
    return min(1.0, 2.0 * min(p_greater, p_less))


def _wilcoxon_z(d: np.ndarray, w_plus: float, zero_method: str) -> float:
    """(W+ - E W+) / sd(W+) of the differences `d` (scipy's normal approximation: tie
    correction over the non-zero |d|; with "pratt" the zeros' ranks taken out of both
    moments, Cureton 1967; no continuity correction)."""
    zeros = int(np.sum(d == 0))
    n = len(d) if zero_method == "pratt" else len(d) - zeros
    mean = n * (n + 1) * 0.25
    var24 = n * (n + 1) * (2.0 * n + 1)  # 24 * var(W+) before ties
    if zero_method == "pratt":
        mean -= zeros * (zeros + 1) * 0.25
        var24 -= zeros * (zeros + 1) * (2.0 * zeros + 1)
    ties = tie_counts(np.abs(d[d != 0])).astype(float)
    sd = math.sqrt((var24 - float(np.sum(ties**3 - ties)) / 2) / 24)
    return (w_plus - mean) / sd


def wilcoxon_columns(result: dict, zero_method: str) -> dict:
    """The test's columns of a Wilcoxon row of a table (after its pairs' descriptives):
    W, W+, W-, z, p, stars, r_rb, the method, the zero method and the note of `result`
    (`wilcoxon_signed_rank`)."""
    fields = ("W", "W_plus", "W_minus", "z", "p", "stars", "r_rb", "method")
    return {**{k: result[k] for k in fields}, "zero_method": zero_method, "note": result["note"]}


def wilcoxon_signed_rank(
    initial: Iterable, final: Iterable, min_pairs: int = MIN_GROUP, zero_method: str = "wilcox"
) -> dict:
    """Two-sided Wilcoxon signed-rank test of `final` vs `initial` (paired by position;
    pairs with a missing value are dropped); `zero_method` one of `ZERO_METHODS`."""
    pairs = [
        (float(i), float(f))
        for i, f in zip(initial, final, strict=True)
        if len(clean([i])) and len(clean([f]))
    ]
    out: dict[str, Any] = {
        "n": len(pairs),
        "n_nonzero": 0,
        "W": NAN,
        "W_plus": NAN,
        "W_minus": NAN,
        "p": NAN,
        "stars": "",
        "z": NAN,
        "r_rb": NAN,
        "method": "",
        "note": "",
    }
    if len(pairs) < min_pairs:
        out["note"] = f"too few pairs (n={len(pairs)}; the test needs {min_pairs})"
        return out
    d = np.array([f - i for i, f in pairs])
    nonzero = d[d != 0]
    out["n_nonzero"] = int(len(nonzero))
    if len(nonzero) == 0:
        out["note"] = "no participant changed (all differences zero); no test"
        return out
    ranks = rankdata(np.abs(d))[d != 0] if zero_method == "pratt" else rankdata(np.abs(nonzero))
    w_plus, w_minus = float(ranks[nonzero > 0].sum()), float(ranks[nonzero < 0].sum())
    ties_or_zeros = len(nonzero) < len(d) or len(np.unique(np.abs(nonzero))) < len(nonzero)
    if len(d) > 50 or (ties_or_zeros and len(d) > 13):
        method = "asymptotic"
    else:
        method = "exact permutation" if ties_or_zeros else "exact"
    out.update(
        {
            "W": min(w_plus, w_minus),
            "W_plus": w_plus,
            "W_minus": w_minus,
            "r_rb": (w_plus - w_minus) / (w_plus + w_minus),
            "method": method,
        }
    )
    if method == "asymptotic":
        z = _wilcoxon_z(d, w_plus, zero_method)
        out.update({"p": min(1.0, 2.0 * normal_sf(abs(z))), "z": -abs(z)})
    else:
        out["p"] = wilcoxon_exact_p(d, zero_method)
    out["stars"] = stars(out["p"])
    return out


# --------------------------------------------------------------------------- the study


@dataclass
class StudyStats:
    """All statistics of one analysis, as rows (dicts) ready for CSV and tables."""

    descriptives: list[dict] = field(default_factory=list)
    normality: list[dict] = field(default_factory=list)
    mann_whitney: list[dict] = field(default_factory=list)
    wilcoxon: list[dict] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    counts: dict = field(default_factory=dict)
    design: Any = None
    """A study whose arms are not EF and NF: its `lfdtui.analysis.designs.DesignStats`
    (Kruskal-Wallis and pairwise Mann-Whitney over the arms, `analysis.arms`); else None."""

    def mwu_p(self, column: str) -> float:
        for row in self.mann_whitney:
            if row["metric"] == column:
                return row["p"]
        return NAN


def _values(participants: Sequence[dict], column: str, condition: str | None = None) -> list:
    return [
        p.get(column, NAN)
        for p in participants
        if condition is None or p.get("condition") == condition
    ]


def _numbers(values: Sequence) -> np.ndarray:
    """`values` as floats, position by position (anything not a number is NaN)."""
    return np.array(
        [
            float(v)
            if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
            else NAN
            for v in values
        ],
        dtype=float,
    )


def alias_target(spec: MetricSpec, participants: Sequence[dict]) -> str:
    """The column `spec` is an alias of in these participants, or "": its ``alias_of``
    template names one column for every participant, and the two columns have values for the
    same participants in the same order with the same ties (so every rank test on them is the
    same test)."""
    if not spec.alias_of or not participants:
        return ""
    try:
        targets = {spec.alias_of.format_map(p) for p in participants}
    except (KeyError, ValueError):
        return ""
    if len(targets) != 1:
        return ""
    target = targets.pop()
    mine, theirs = (_numbers(_values(participants, c)) for c in (spec.column, target))
    present = np.isfinite(mine)
    if not np.array_equal(present, np.isfinite(theirs)):
        return ""
    return target if np.array_equal(rankdata(mine[present]), rankdata(theirs[present])) else ""


def _holm_distinct(rows: list[dict]) -> None:
    """``p_holm`` on every row: Holm over the rows that are not aliases; an alias takes the
    adjusted p of the row it aliases."""
    distinct = [row for row in rows if not row.get("alias_of")]
    for row, adjusted in zip(distinct, holm([row["p"] for row in distinct]), strict=True):
        row["p_holm"] = adjusted
    by_metric = {row["metric"]: row for row in distinct}
    for row in rows:
        if row.get("alias_of"):
            row["p_holm"] = by_metric[row["alias_of"]]["p_holm"]


def analyse(
    participants: Sequence[dict],
    specs: Sequence[MetricSpec],
    zero_method: str = "wilcox",
    conditions: Sequence[str] = CONDITIONS,
    labels: dict[str, str] | None = None,
) -> StudyStats:
    """Descriptives, normality, Mann-Whitney U per metric, Wilcoxon per condition and kind
    (zero differences by `zero_method`); Holm-adjusted p-values within each family of
    distinct tests (aliases, `alias_target`, take their metric's).

    `conditions` are the study's arms in study order (`labels`: name -> label); a study
    whose arms are other than EF and NF gets no EF vs NF Mann-Whitney tests: its between-arm
    tests are `lfdtui.analysis.arms.analyse_study`'s (`StudyStats.design`)."""
    conditions = tuple(conditions)
    if conditions != CONDITIONS:
        return _analyse_arms(participants, specs, zero_method, conditions, labels or {})
    result = StudyStats()
    counts = {c: sum(1 for p in participants if p.get("condition") == c) for c in CONDITIONS}
    result.counts = counts
    present = [c for c in CONDITIONS if counts[c]]
    if not participants:
        result.notes.append("no participants to analyse")
    elif len(present) == 1:
        result.notes.append(
            f"only one condition ({condition_label(present[0])}, n={counts[present[0]]}) in "
            "these sessions: descriptive statistics only, no between-condition test"
        )
    elif min(counts.values()) < MIN_GROUP:
        result.notes.append(
            f"too few participants for the between-condition tests "
            f"(EF n={counts[Condition.EF]}, NF n={counts[Condition.NF]}; each needs {MIN_GROUP}): "
            "descriptive statistics only"
        )
    columns = {spec.column for spec in specs}
    aliases = {
        spec.column: target
        for spec in specs
        if (target := alias_target(spec, participants)) in columns - {spec.column}
    }
    aliases = {column: target for column, target in aliases.items() if target not in aliases}
    for spec in specs:
        for condition in CONDITIONS + ("all",):
            values = _values(participants, spec.column, None if condition == "all" else condition)
            if condition != "all" and not counts[condition]:
                continue
            result.descriptives.append(
                {
                    "metric": spec.column,
                    "label": spec.label,
                    "group": spec.group,
                    "condition": condition,
                    **describe(values),
                }
            )
            if condition == "all" and len(present) < 2:
                continue
            sw = shapiro_wilk(values)
            result.normality.append(
                {"metric": spec.column, "label": spec.label, "condition": condition, **sw}
            )
        ef, nf = (_values(participants, spec.column, c) for c in CONDITIONS)
        de, dn = describe(ef), describe(nf)
        mw = mann_whitney(ef, nf)
        result.mann_whitney.append(
            {
                "metric": spec.column,
                "label": spec.label,
                "group": spec.group,
                "unit": spec.unit,
                "n_ef": de["n"],
                "n_nf": dn["n"],
                "median_ef": de["median"],
                "iqr_ef": de["iqr"],
                "mean_ef": de["mean"],
                "sd_ef": de["sd"],
                "median_nf": dn["median"],
                "iqr_nf": dn["iqr"],
                "mean_nf": dn["mean"],
                "sd_nf": dn["sd"],
                "U_ef": mw["U"],
                "U_nf": mw["U_b"],
                "z": mw["z"],
                "p": mw["p"],
                "stars": mw["stars"],
                "r_rb": mw["r_rb"],
                "r_z": mw["r_z"],
                "method": mw["method"],
                "note": mw["note"],
                "alias_of": aliases.get(spec.column, ""),
            }
        )
    for condition in CONDITIONS:
        if not counts[condition]:
            continue
        group = [p for p in participants if p.get("condition") == condition]
        result.wilcoxon += _wilcoxon_rows(group, condition, condition_label(condition), zero_method)
    for family in (result.mann_whitney, result.wilcoxon):
        _holm_distinct(family)
    return result


def _analyse_arms(
    participants: Sequence[dict],
    specs: Sequence[MetricSpec],
    zero_method: str,
    arms: tuple[str, ...],
    labels: dict[str, str],
) -> StudyStats:
    """`analyse` for a study whose arms `arms` are not EF and NF: descriptives and normality
    per arm (and pooled), and Wilcoxon initial vs final per arm."""
    result = StudyStats()
    counts = {a: sum(1 for p in participants if p.get("condition") == a) for a in arms}
    result.counts = counts
    present = tuple(a for a in arms if counts[a])
    shown = ", ".join(f"{condition_label(a, labels)} n={counts[a]}" for a in arms)
    if not participants:
        result.notes.append("no participants to analyse")
    elif len(present) < 2:
        result.notes.append(
            f"only one condition ({shown}) in these sessions: descriptive "
            "statistics only, no between-condition test"
        )
    elif min(counts.values()) < MIN_GROUP:
        result.notes.append(
            f"too few participants for some between-condition tests ({shown}; "
            f"each needs {MIN_GROUP}): those tests give a note"
        )
    for spec in specs:
        for condition in arms + ("all",):
            values = _values(participants, spec.column, None if condition == "all" else condition)
            if condition != "all" and not counts[condition]:
                continue
            result.descriptives.append(
                {
                    "metric": spec.column,
                    "label": spec.label,
                    "group": spec.group,
                    "condition": condition,
                    **describe(values),
                }
            )
            if condition == "all" and len(present) < 2:
                continue
            result.normality.append(
                {
                    "metric": spec.column,
                    "label": spec.label,
                    "condition": condition,
                    **shapiro_wilk(values),
                }
            )
    for condition in present:
        group = [p for p in participants if p.get("condition") == condition]
        result.wilcoxon += _wilcoxon_rows(
            group, condition, condition_label(condition, labels), zero_method
        )
    _holm_distinct(result.wilcoxon)
    return result


def _wilcoxon_rows(
    group: Sequence[dict], condition: str, label: str, zero_method: str
) -> list[dict]:
    """Wilcoxon initial vs final accuracy of each prediction kind of one condition's `group`."""
    rows = []
    for kind in KINDS:
        initial = _values(group, f"{kind}_initial_accuracy")
        final = _values(group, f"{kind}_final_accuracy")
        paired = [
            (i, f)
            for i, f in zip(initial, final, strict=True)
            if len(clean([i])) and len(clean([f]))
        ]
        di = describe([i for i, _ in paired])
        df = describe([f for _, f in paired])
        w = wilcoxon_signed_rank(initial, final, zero_method=zero_method)
        rows.append(
            {
                "condition": condition,
                "metric": f"{kind}_accuracy",
                "label": f"{label} {kind.capitalize()} Pred.",
                "n_pairs": w["n"],
                "n_nonzero": w["n_nonzero"],
                "mean_initial": di["mean"],
                "sd_initial": di["sd"],
                "median_initial": di["median"],
                "mean_final": df["mean"],
                "sd_final": df["sd"],
                "median_final": df["median"],
                **wilcoxon_columns(w, zero_method),
            }
        )
    return rows
