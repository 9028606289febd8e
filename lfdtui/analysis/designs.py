"""Statistics of studies beyond two between-participant conditions: k arms (2 to 6) between
participants, and within-participant designs where each participant has one block per arm.

The input is a per-participant table as `lfdtui.analysis.metrics` makes it (a list of dicts, one
metric per key), with an arm column and, for a within design, a participant id column and a
block column (the block's position in the participant's session: 1, 2, ...), one row per
participant and block. Every test is two-sided and equal to SciPy's (`scipy.stats.kruskal`,
`mannwhitneyu`, `friedmanchisquare`, `wilcoxon` with their defaults); the rank tests share
`lfdtui.analysis.stats` (its method choices, minimum group size and Holm).

Between participants (`between_arms`)
  * **Kruskal-Wallis H** per metric over the arms (tie-corrected; p from chi-square with
    k - 1 degrees of freedom); effect size epsilon^2 = H / (n - 1) (Tomczak & Tomczak 2014).
  * **Pairwise Mann-Whitney U** for every pair of arms (a, b) in the design's order, as
    `stats.mann_whitney(a, b)`: ``U_a``, p, ``r_rb`` and ``r_z``, positive = arm a higher.
Within participants (`within_arms`)
  * **Wilcoxon signed-rank** of the per-participant differences a - b for every pair (a, b)
    (`stats.wilcoxon_signed_rank`, its zero handling); ``W_plus`` is the rank sum of a > b
    and the matched-pairs ``r_rb`` is positive when arm a is higher. With 2 arms this pair is
    the test; with k > 2 arms the omnibus test is **Friedman's chi-square** over the
    participants with a value in every arm (tie-corrected), effect size Kendall's
    W = chi2 / (n (k - 1)).
  * **Order effect** (needs the block column): with 2 arms the period-effect test of the
    two-period crossover (Koch 1972; Hills & Armitage 1979): Mann-Whitney U of the difference
    a - b between the participants who had arm a first and those who had arm b first (with no
    order effect the difference is distributed alike in both; a period effect pi shifts it by
    +pi in one group and -pi in the other). With k > 2 arms: Friedman's test over the block
    positions (each participant's values arranged by block 1..k instead of by arm); with
    counterbalanced orders the arms spread evenly over the positions, so a position effect is
    an order (learning, fatigue) effect.
Holm
  * The omnibus tests (Kruskal-Wallis or Friedman; with 2 arms within, the Wilcoxon test) are
    one family over the distinct metrics, as `stats.analyse` does for its Mann-Whitney tests:
    an alias metric (`stats.alias_target`) names the metric it repeats (``alias_of``), takes
    its ``p_holm`` and is not counted. The pairwise tests of one metric are one family (the
    k(k - 1)/2 pairs); an alias metric's pairs take their target's ``p_holm``. The order
    checks are one family over the distinct metrics.
A design that cannot be analysed (fewer than 2 arms, more than 6, an arm without participants,
a within participant missing an arm's block or having two) raises `LfdError`.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lfdtui.analysis.distributions import rankdata, tie_counts
from lfdtui.analysis.exports import write_csv
from lfdtui.analysis.metrics import MetricSpec
from lfdtui.analysis.stats import (
    MIN_GROUP,
    NAN,
    ZERO_METHODS,
    alias_target,
    clean,
    describe,
    holm,
    mann_whitney,
    stars,
    wilcoxon_columns,
    wilcoxon_signed_rank,
)
from lfdtui.errors import LfdError

MIN_ARMS, MAX_ARMS = 2, 6
ARM, PARTICIPANT, BLOCK = "arm", "participant", "block"
"""The default names of the arm, participant id and block position columns."""
KRUSKAL_WALLIS, FRIEDMAN, WILCOXON = "kruskal_wallis", "friedman", "wilcoxon"
ORDER_MANN_WHITNEY, ORDER_FRIEDMAN = "mann_whitney_by_order", "friedman_by_block"


def chi2_sf(x: float, df: int) -> float:
    """P(X >= x) of a chi-square variable with `df` degrees of freedom (scipy.special)."""
    from scipy.special import chdtrc  # imported on first use: scipy.special costs ~0.5 s

    return float(chdtrc(df, x))


def kruskal_wallis(groups: Sequence[Iterable], min_group: int = MIN_GROUP) -> dict:
    """Kruskal-Wallis H of the finite values of each group (k >= 2 groups), tie-corrected,
    as ``scipy.stats.kruskal``: ``{"n", "df", "H", "p", "stars", "epsilon_squared", "note"}``;
    a note and NaN when a group has fewer than `min_group` values or all values are equal."""
    values = [clean(g) for g in groups]
    sizes = [len(v) for v in values]
    n = sum(sizes)
    out = {
        "n": n,
        "df": len(values) - 1,
        "H": NAN,
        "p": NAN,
        "stars": "",
        "epsilon_squared": NAN,
        "note": "",
    }
    if min(sizes) < min_group:
        out["note"] = (
            f"too few participants (n={'/'.join(map(str, sizes))}; the test needs "
            f"{min_group} per arm)"
        )
        return out
    pooled = np.concatenate(values)
    if np.ptp(pooled) == 0:
        out["note"] = "all values equal; no test"
        return out
    ranks = np.split(rankdata(pooled), np.cumsum(sizes)[:-1])
    h = 12.0 / (n * (n + 1)) * sum(float(r.sum()) ** 2 / len(r) for r in ranks) - 3.0 * (n + 1)
    ties = tie_counts(pooled).astype(float)
    h /= 1.0 - float(np.sum(ties**3 - ties)) / (n**3 - n)
    p = chi2_sf(h, len(values) - 1)
    out.update({"H": h, "p": p, "stars": stars(p), "epsilon_squared": h / (n - 1)})
    return out


def friedman(table: np.ndarray, min_n: int = MIN_GROUP) -> dict:
    """Friedman's chi-square of `table` (n participants, k >= 3 arms; rows with a missing
    value dropped), ranks within each row, tie-corrected, as ``scipy.stats.friedmanchisquare``
    on the columns: ``{"n", "df", "chi2", "p", "stars", "kendall_w", "note"}``."""
    x = np.asarray(table, dtype=float)
    x = x[np.isfinite(x).all(axis=1)]
    n, k = x.shape
    out = {"n": n, "df": k - 1, "chi2": NAN, "p": NAN, "stars": "", "kendall_w": NAN, "note": ""}
    if k < 3:
        raise ValueError(f"Friedman's test needs at least 3 arms, got {k}")
    if n < min_n:
        out["note"] = (
            f"too few participants (n={n} with a value in every arm; the test needs {min_n})"
        )
        return out
    ranks = np.apply_along_axis(rankdata, 1, x)
    ties = sum(float(np.sum(t**3 - t)) for t in (tie_counts(row).astype(float) for row in x))
    correction = 1.0 - ties / (n * k * (k * k - 1))
    if correction <= 0:
        out["note"] = "no participant's values differ between arms; no test"
        return out
    chi2 = (
        12.0 / (n * k * (k + 1)) * float(np.sum(ranks.sum(axis=0) ** 2)) - 3.0 * n * (k + 1)
    ) / correction
    p = chi2_sf(chi2, k - 1)
    out.update({"chi2": chi2, "p": p, "stars": stars(p), "kendall_w": chi2 / (n * (k - 1))})
    return out


# --------------------------------------------------------------------------- the design


@dataclass
class DesignStats:
    """The tests of one design, as rows (dicts) ready for CSV (`write_design_tables`).

    `arms`: the arms in the design's order; `within`: a within-participant design;
    `omnibus`: one row per metric (Kruskal-Wallis, Friedman, or with 2 arms within the
    Wilcoxon test); `pairwise`: one row per metric and pair of arms (Mann-Whitney between,
    Wilcoxon within); `order`: one row per metric (within designs with a block column)."""

    arms: tuple[str, ...]
    within: bool
    omnibus: list[dict] = field(default_factory=list)
    pairwise: list[dict] = field(default_factory=list)
    order: list[dict] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def design_arms(
    participants: Sequence[dict], arms: Sequence[str] | None = None, arm_column: str = ARM
) -> tuple[str, ...]:
    """The design's arms: `arms` (checked: 2-6 distinct names, each with a participant, and
    every row's arm among them) or, when None, the arms the rows name, in order of first
    appearance. LfdError (one line) for a design that cannot be analysed."""
    if any(p.get(arm_column) in (None, "") for p in participants):
        raise LfdError(f"a participant has no {arm_column!r}: every row needs its arm")
    named = [str(p[arm_column]) for p in participants]
    found = tuple(dict.fromkeys(named))
    chosen = found if arms is None else tuple(arms)
    if len(set(chosen)) != len(chosen):
        raise LfdError(f"the design names an arm twice: {', '.join(chosen)}")
    if not MIN_ARMS <= len(chosen) <= MAX_ARMS:
        raise LfdError(
            f"a design needs {MIN_ARMS} to {MAX_ARMS} arms, got {len(chosen)}"
            + (f" ({', '.join(chosen)})" if chosen else "")
        )
    if empty := [a for a in chosen if a not in found]:
        raise LfdError(f"arm {empty[0]!r} has no participants")
    if stray := [a for a in found if a not in chosen]:
        raise LfdError(
            f"a participant's arm {stray[0]!r} is not one of the design's ({', '.join(chosen)})"
        )
    return chosen


def _aliases(participants: Sequence[dict], specs: Sequence[MetricSpec]) -> dict[str, str]:
    """metric -> the metric whose tests it repeats (`stats.alias_target`), as `stats.analyse`
    finds them: only targets among `specs` that are not aliases themselves."""
    columns = {spec.column for spec in specs}
    found = {
        spec.column: target
        for spec in specs
        if (target := alias_target(spec, participants)) in columns - {spec.column}
    }
    return {column: target for column, target in found.items() if target not in found}


def _metric(spec: MetricSpec, aliases: dict[str, str]) -> dict:
    return {
        "metric": spec.column,
        "label": spec.label,
        "group": spec.group,
        "unit": spec.unit,
        "alias_of": aliases.get(spec.column, ""),
    }


def _holm_family(rows: list[dict]) -> None:
    """``p_holm`` on `rows` (one row per metric, one family): Holm over the rows that are not
    aliases; an alias row takes the adjusted p of the metric it aliases."""
    distinct = [row for row in rows if not row["alias_of"]]
    for row, adjusted in zip(distinct, holm([row["p"] for row in distinct]), strict=True):
        row["p_holm"] = adjusted
    by_metric = {row["metric"]: row["p_holm"] for row in distinct}
    for row in rows:
        if row["alias_of"]:
            row["p_holm"] = by_metric[row["alias_of"]]


def _holm_per_metric(rows: list[dict]) -> None:
    """Holm over the pairs of each metric; an alias metric's pairs take their target's."""
    distinct = [row for row in rows if not row["alias_of"]]
    for metric in dict.fromkeys(row["metric"] for row in distinct):
        family = [row for row in distinct if row["metric"] == metric]
        for row, adjusted in zip(family, holm([row["p"] for row in family]), strict=True):
            row["p_holm"] = adjusted
    by_pair = {(row["metric"], row["arm_a"], row["arm_b"]): row["p_holm"] for row in distinct}
    for row in rows:
        if row["alias_of"]:
            row["p_holm"] = by_pair[(row["alias_of"], row["arm_a"], row["arm_b"])]


def _arm_summary(values_by_arm: Mapping[str, Iterable[Any]], arms: Sequence[str]) -> dict:
    """``n_<arm>``, ``median_<arm>``, ``iqr_<arm>`` of each arm's finite values."""
    out = {}
    for arm in arms:
        d = describe(values_by_arm[arm])
        out.update({f"n_{arm}": d["n"], f"median_{arm}": d["median"], f"iqr_{arm}": d["iqr"]})
    return out


def between_arms(
    participants: Sequence[dict],
    specs: Sequence[MetricSpec],
    arms: Sequence[str] | None = None,
    arm_column: str = ARM,
) -> DesignStats:
    """Kruskal-Wallis and pairwise Mann-Whitney U per metric of `specs` over the arms of a
    between-participant design (module docstring); `participants` one row per participant,
    its arm in `arm_column`; `arms` the design's order (default: as the rows first name them)."""
    chosen = design_arms(participants, arms, arm_column)
    result = DesignStats(chosen, within=False)
    aliases = _aliases(participants, specs)
    for spec in specs:
        values = {
            a: clean(p.get(spec.column, NAN) for p in participants if str(p[arm_column]) == a)
            for a in chosen
        }
        kw = kruskal_wallis([values[a] for a in chosen])
        result.omnibus.append(
            {
                **_metric(spec, aliases),
                "test": KRUSKAL_WALLIS,
                "n": kw["n"],
                "df": kw["df"],
                "statistic": kw["H"],
                "p": kw["p"],
                "stars": kw["stars"],
                "effect_size": kw["epsilon_squared"],
                "effect_measure": "epsilon_squared",
                "method": "asymptotic" if not kw["note"] else "",
                "note": kw["note"],
                **_arm_summary(values, chosen),
            }
        )
        for a, b in itertools.combinations(chosen, 2):
            mw = mann_whitney(values[a], values[b])
            result.pairwise.append(
                {
                    **_metric(spec, aliases),
                    "arm_a": a,
                    "arm_b": b,
                    "n_a": mw["n_a"],
                    "n_b": mw["n_b"],
                    "median_a": describe(values[a])["median"],
                    "median_b": describe(values[b])["median"],
                    "U_a": mw["U"],
                    "U_b": mw["U_b"],
                    "z": mw["z"],
                    "p": mw["p"],
                    "stars": mw["stars"],
                    "r_rb": mw["r_rb"],
                    "r_z": mw["r_z"],
                    "method": mw["method"],
                    "note": mw["note"],
                }
            )
    _holm_family(result.omnibus)
    _holm_per_metric(result.pairwise)
    return result


def within_blocks(
    participants: Sequence[dict],
    arms: Sequence[str],
    arm_column: str = ARM,
    participant_column: str = PARTICIPANT,
    block_column: str | None = BLOCK,
) -> dict[str, dict[str, dict]]:
    """participant id -> arm -> that block's row, checked: every participant has exactly one
    row per arm and (with `block_column`) distinct block positions. LfdError (one line)
    naming the participant otherwise."""
    by_participant: dict[str, dict[str, dict]] = {}
    for row in participants:
        pid = "" if row.get(participant_column) is None else str(row[participant_column])
        if not pid:
            raise LfdError(
                f"a row has no {participant_column!r}: a within design pairs each "
                "participant's blocks by it"
            )
        blocks, arm = by_participant.setdefault(pid, {}), str(row[arm_column])
        if arm in blocks:
            raise LfdError(f"participant {pid!r} has two blocks of arm {arm!r}")
        blocks[arm] = row
    for pid, blocks in by_participant.items():
        if missing := [a for a in arms if a not in blocks]:
            raise LfdError(f"participant {pid!r} is missing the block of arm {missing[0]!r}")
        if block_column is not None:
            _check_positions(pid, [blocks[a].get(block_column) for a in arms], block_column)
    return by_participant


def _check_positions(pid: str, positions: list, block_column: str) -> None:
    """LfdError unless `positions` (one participant's blocks) are distinct whole numbers."""
    if any(
        isinstance(b, bool)
        or not isinstance(b, (int, float, np.integer, np.floating))
        or not float(b).is_integer()
        for b in positions
    ):
        raise LfdError(
            f"participant {pid!r} has a block whose {block_column!r} is not a whole number"
        )
    if repeated := [b for b in positions if positions.count(b) > 1]:
        raise LfdError(f"participant {pid!r} has two blocks at {block_column} {int(repeated[0])}")


def _pair_values(
    blocks: dict[str, dict[str, dict]], column: str, a: str, b: str
) -> tuple[list, list]:
    return (
        [blocks[p][a].get(column, NAN) for p in blocks],
        [blocks[p][b].get(column, NAN) for p in blocks],
    )


def _wilcoxon_row(
    spec: MetricSpec, aliases: dict, blocks: dict, a: str, b: str, zero_method: str
) -> dict:
    """The Wilcoxon signed-rank test of a - b over the participants with both values."""
    va, vb = _pair_values(blocks, spec.column, a, b)
    w = wilcoxon_signed_rank(vb, va, zero_method=zero_method)  # "final" - "initial" = a - b
    both = [(x, y) for x, y in zip(va, vb, strict=True) if len(clean([x])) and len(clean([y]))]
    return {
        **_metric(spec, aliases),
        "arm_a": a,
        "arm_b": b,
        "n_pairs": w["n"],
        "n_nonzero": w["n_nonzero"],
        "median_a": describe([x for x, _ in both])["median"],
        "median_b": describe([y for _, y in both])["median"],
        **wilcoxon_columns(w, zero_method),
    }


def _order_row(
    spec: MetricSpec, aliases: dict, blocks: dict, arms: Sequence[str], block_column: str
) -> dict:
    """The order-effect check of one metric (module docstring)."""
    row = {**_metric(spec, aliases)}
    if len(arms) == 2:
        a, b = arms
        firsts = {p: min(blocks[p], key=lambda arm: blocks[p][arm][block_column]) for p in blocks}
        groups = [
            [
                _number(blocks[p][a].get(spec.column)) - _number(blocks[p][b].get(spec.column))
                for p in blocks
                if firsts[p] == first
            ]
            for first in (a, b)
        ]
        mw = mann_whitney(groups[0], groups[1])
        return {
            **row,
            "test": ORDER_MANN_WHITNEY,
            "groups": f"{a} first | {b} first",
            "n": mw["n_a"] + mw["n_b"],
            "n_groups": f"{mw['n_a']} | {mw['n_b']}",
            "statistic": mw["U"],
            "p": mw["p"],
            "stars": mw["stars"],
            "effect_size": mw["r_rb"],
            "effect_measure": "r_rb",
            "method": mw["method"],
            "note": mw["note"],
        }
    table = np.array(
        [
            [
                _number(r.get(spec.column, NAN))
                for r in sorted(blocks[p].values(), key=lambda r: r[block_column])
            ]
            for p in blocks
        ]
    )
    fr = friedman(table)
    return {
        **row,
        "test": ORDER_FRIEDMAN,
        "groups": " | ".join(f"block {i + 1}" for i in range(len(arms))),
        "n": fr["n"],
        "n_groups": "",
        "statistic": fr["chi2"],
        "p": fr["p"],
        "stars": fr["stars"],
        "effect_size": fr["kendall_w"],
        "effect_measure": "kendall_w",
        "method": "asymptotic" if not fr["note"] else "",
        "note": fr["note"],
    }


def _number(value) -> float:
    """`value` as a float, NaN when it is not a finite number."""
    finite = clean([value])
    return float(finite[0]) if len(finite) else NAN


def within_arms(
    participants: Sequence[dict],
    specs: Sequence[MetricSpec],
    arms: Sequence[str] | None = None,
    arm_column: str = ARM,
    participant_column: str = PARTICIPANT,
    block_column: str | None = BLOCK,
    zero_method: str = "wilcox",
) -> DesignStats:
    """Wilcoxon (2 arms) or Friedman with pairwise Wilcoxon (k > 2 arms), and the order-effect
    check when `block_column` is given, per metric of `specs` (module docstring).
    `participants`: one row per participant and block (its arm in `arm_column`, the
    participant id in `participant_column`, the block position 1..k in `block_column`)."""
    if zero_method not in ZERO_METHODS:
        raise LfdError(f"zero_method must be one of {', '.join(ZERO_METHODS)}, got {zero_method!r}")
    chosen = design_arms(participants, arms, arm_column)
    blocks = within_blocks(participants, chosen, arm_column, participant_column, block_column)
    result = DesignStats(chosen, within=True)
    aliases = _aliases(participants, specs)
    for spec in specs:
        pairs = [
            _wilcoxon_row(spec, aliases, blocks, a, b, zero_method)
            for a, b in itertools.combinations(chosen, 2)
        ]
        result.pairwise += pairs
        values = {a: [blocks[p][a].get(spec.column, NAN) for p in blocks] for a in chosen}
        if len(chosen) == 2:
            w = pairs[0]
            omnibus = {
                "test": WILCOXON,
                "n": w["n_pairs"],
                "df": "",
                "statistic": w["W"],
                "p": w["p"],
                "stars": w["stars"],
                "effect_size": w["r_rb"],
                "effect_measure": "r_rb",
                "method": w["method"],
                "note": w["note"],
            }
        else:
            fr = friedman(np.array([[_number(v) for v in values[a]] for a in chosen]).T)
            omnibus = {
                "test": FRIEDMAN,
                "n": fr["n"],
                "df": fr["df"],
                "statistic": fr["chi2"],
                "p": fr["p"],
                "stars": fr["stars"],
                "effect_size": fr["kendall_w"],
                "effect_measure": "kendall_w",
                "method": "asymptotic" if not fr["note"] else "",
                "note": fr["note"],
            }
        result.omnibus.append({**_metric(spec, aliases), **omnibus, **_arm_summary(values, chosen)})
        if block_column is not None:
            result.order.append(_order_row(spec, aliases, blocks, chosen, block_column))
    if block_column is None:
        result.notes.append("no block column: no order-effect check")
    _holm_family(result.omnibus)
    _holm_per_metric(result.pairwise)
    if result.order:
        _holm_family(result.order)
    return result


# --------------------------------------------------------------------------- tables


DESIGN_TABLE_FILES = {
    "omnibus": "design_omnibus.csv",
    "pairwise": "design_pairwise.csv",
    "order": "design_order.csv",
}
DESIGN_TABLE_PURPOSE = {
    "omnibus": "one row per metric: the test over all arms (Kruskal-Wallis between, Friedman "
    "within, Wilcoxon signed-rank within with 2 arms)",
    "pairwise": "one row per metric and pair of arms: Mann-Whitney U between, Wilcoxon "
    "signed-rank within, Holm-adjusted over the pairs of the metric",
    "order": "one row per metric: the order-effect check of a within design",
}
Column = tuple[str, str, str, str]
"""(name, type, unit, description), as `lfdtui.analysis.exports.COLUMNS` holds them."""
_METRIC: list[Column] = [
    ("metric", "string", "", "participants.csv column"),
    ("label", "string", "", "metric name"),
    ("group", "string", "", "metric group (figure)"),
    ("unit", "string", "", "unit of the metric"),
]
_P: list[Column] = [
    ("p", "number", "", "two-sided p-value"),
    ("stars", "string", "", "*** p<0.001, ** p<0.01, * p<0.05, ns"),
]
_TAIL: list[Column] = [
    ("note", "string", "", "why no test was run"),
    (
        "alias_of",
        "string",
        "",
        "the metric whose test this row repeats (same statistic and p; "
        "not counted in Holm); empty for a distinct test",
    ),
]
_PAIR: list[Column] = [
    ("arm_a", "string", "", "first arm of the pair (design order)"),
    ("arm_b", "string", "", "second arm of the pair"),
]
_OMNIBUS: list[Column] = [
    ("test", "string", "", "kruskal_wallis, friedman, or wilcoxon (within, 2 arms)"),
    ("n", "integer", "", "participants tested (within: with a value in every arm)"),
    ("df", "integer", "", "degrees of freedom of the chi-square (arms - 1); empty for wilcoxon"),
    (
        "statistic",
        "number",
        "",
        "Kruskal-Wallis H (tie-corrected), Friedman chi-square "
        "(tie-corrected) or Wilcoxon min(W+, W-)",
    ),
    *_P,
    ("p_holm", "number", "", "Holm-adjusted p over the distinct metrics' omnibus tests"),
    (
        "effect_size",
        "number",
        "",
        "epsilon^2 = H / (n - 1), Kendall's W = chi2 / (n (k - 1)), or r_rb (+ = first arm higher)",
    ),
    ("effect_measure", "string", "", "epsilon_squared, kendall_w or r_rb"),
    ("method", "string", "", "asymptotic (chi-square), or the Wilcoxon test's method"),
    *_TAIL,
]
_BETWEEN_PAIR: list[Column] = [
    *_PAIR,
    ("n_a", "integer", "", "participants of arm a with a value"),
    ("n_b", "integer", "", "participants of arm b with a value"),
    ("median_a", "number", "", "arm a median"),
    ("median_b", "number", "", "arm b median"),
    ("U_a", "number", "", "Mann-Whitney U of arm a (pairs with a higher, ties 1/2)"),
    ("U_b", "number", "", "n_a * n_b - U_a"),
    (
        "z",
        "number",
        "",
        "normal-approximation Z (tie-corrected, no continuity correction); + = arm a higher",
    ),
    *_P,
    ("p_holm", "number", "", "Holm-adjusted p over the pairs of this metric"),
    ("r_rb", "number", "", "rank-biserial correlation 2U_a/(n_a n_b) - 1; + = arm a higher"),
    ("r_z", "number", "", "effect size r = Z / sqrt(n_a + n_b)"),
    ("method", "string", "", "exact or asymptotic p-value"),
    *_TAIL,
]
_WITHIN_PAIR: list[Column] = [
    *_PAIR,
    ("n_pairs", "integer", "", "participants with a value in both arms"),
    ("n_nonzero", "integer", "", "pairs with a non-zero difference a - b"),
    ("median_a", "number", "", "arm a median over the pairs"),
    ("median_b", "number", "", "arm b median over the pairs"),
    ("W", "number", "", "Wilcoxon statistic min(W+, W-)"),
    ("W_plus", "number", "", "rank sum of the pairs with a > b"),
    ("W_minus", "number", "", "rank sum of the pairs with a < b"),
    ("z", "number", "", "normal-approximation Z (asymptotic method only)"),
    *_P,
    ("p_holm", "number", "", "Holm-adjusted p over the pairs of this metric"),
    ("r_rb", "number", "", "matched-pairs rank-biserial (W+ - W-)/(W+ + W-); + = arm a higher"),
    ("method", "string", "", "exact, exact permutation (ties/zeros, n<=13) or asymptotic"),
    (
        "zero_method",
        "string",
        "",
        "zero differences: wilcox (dropped) or pratt (ranked, then left out)",
    ),
    *_TAIL,
]
_ORDER: list[Column] = [
    (
        "test",
        "string",
        "",
        "mann_whitney_by_order (2 arms: the difference a - b, first-arm-a "
        "participants vs first-arm-b) or friedman_by_block (values by block position)",
    ),
    ("groups", "string", "", "the groups compared, in order"),
    ("n", "integer", "", "participants tested"),
    ("n_groups", "string", "", "participants per order group (mann_whitney_by_order)"),
    ("statistic", "number", "", "U of the first group, or the Friedman chi-square"),
    *_P,
    ("p_holm", "number", "", "Holm-adjusted p over the distinct metrics' order checks"),
    ("effect_size", "number", "", "r_rb (+ = the first group's difference higher) or Kendall's W"),
    ("effect_measure", "string", "", "r_rb or kendall_w"),
    ("method", "string", "", "exact or asymptotic p-value"),
    *_TAIL,
]


def design_columns(stats: DesignStats) -> dict[str, list[Column]]:
    """The columns of each table of `stats` (keys of `DESIGN_TABLE_FILES`), in order, with
    type, unit and description for the data dictionary: the omnibus table ends with
    ``n_<arm>``, ``median_<arm>``, ``iqr_<arm>`` per arm."""
    per_arm = [
        column
        for arm in stats.arms
        for column in (
            (f"n_{arm}", "integer", "", f"participants of arm {arm} with a value"),
            (f"median_{arm}", "number", "", f"arm {arm} median"),
            (f"iqr_{arm}", "number", "", f"arm {arm} interquartile range"),
        )
    ]
    return {
        "omnibus": [*_METRIC, *_OMNIBUS, *per_arm],
        "pairwise": [*_METRIC, *(_WITHIN_PAIR if stats.within else _BETWEEN_PAIR)],
        "order": [*_METRIC, *_ORDER],
    }


def write_design_tables(folder: Path, stats: DesignStats) -> dict[str, tuple[Path, int]]:
    """design_omnibus.csv, design_pairwise.csv and (a within design with blocks)
    design_order.csv in `folder`, in the format of `lfdtui.analysis.exports`;
    returns {table: (path, rows)}."""
    folder.mkdir(parents=True, exist_ok=True)
    columns = design_columns(stats)
    tables = {"omnibus": stats.omnibus, "pairwise": stats.pairwise}
    if stats.order:
        tables["order"] = stats.order
    written = {}
    for name, rows in tables.items():
        path = folder / DESIGN_TABLE_FILES[name]
        written[name] = (path, write_csv(path, rows, [c[0] for c in columns[name]]))
    return written
