"""The k-arm and within-participant analyses: every statistic and p-value against scipy.stats on
fixed data (the numbers written out), hand-computed small cases, Holm within each family, the
order-effect check, the errors of designs that cannot be analysed, and the CSV tables.

Hand cases
  * Kruskal-Wallis of 1 2 3 | 4 5 6 | 7 8 9: rank sums 6, 15, 24 of N = 9, so
    H = 12 / (9 * 10) * (36 + 225 + 576) / 3 - 3 * 10 = 7.2; with 2 degrees of freedom the
    chi-square tail is exp(-H / 2) = exp(-3.6); epsilon^2 = H / (N - 1) = 0.9.
  * Friedman of 4 participants ranking 3 arms alike: column rank sums 4, 8, 12, so
    chi2 = 12 / (4 * 3 * 4) * (16 + 64 + 144) - 3 * 4 * 4 = 8, p = exp(-4); Kendall's W = 1.
  * Mann-Whitney of 1 2 3 vs 4 5 6: U_a = 0, exact p = 2 / C(6, 3) = 0.1.
  * Wilcoxon of 10 pairs whose 7 non-zero differences are all positive: W = 0, and the exact
    permutation p is 2 / 2^7 = 0.015625.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from scipy import stats as sps

from lfdtui.analysis.designs import (
    DESIGN_TABLE_FILES,
    DESIGN_TABLE_PURPOSE,
    between_arms,
    design_arms,
    design_columns,
    friedman,
    kruskal_wallis,
    within_arms,
    write_design_tables,
)
from lfdtui.analysis.metrics import MetricSpec, metric_specs
from lfdtui.analysis.stats import analyse, holm
from lfdtui.errors import LfdError

EXACT = {"rel": 1e-12, "abs": 0}
A = [3.1, 4.5, 2.2, 5.0, 4.1, 3.3]
B = [5.5, 6.1, 4.9, 7.2, 5.0, 6.6]
C = [4.0, 3.9, 4.4, 5.1, 4.2, 3.0, 4.8]
T1, T2, T3 = [1, 2, 2, 3, 3], [2, 3, 4, 4, 5], [1, 1, 2, 5, 5, 5]
SCORE = MetricSpec("score", "Score", "extra", "pts")
TIED = MetricSpec("tied", "Tied score", "extra", "pts")
COPY = MetricSpec("copy", "Score again", "extra", "pts", alias_of="score")


def between_rows() -> list[dict]:
    """Three arms; `score` is A/B/C, `tied` is T1/T2/T3 padded with a missing value, `copy`
    repeats `score` (an alias)."""
    rows = []
    for arm, scores, tied in (("adaptive", A, T1), ("random", B, T2), ("none", C, T3)):
        tied = list(tied) + [math.nan] * (len(scores) - len(tied))
        rows += [
            {"arm": arm, "score": s, "tied": t, "copy": s}
            for s, t in zip(scores, tied, strict=True)
        ]
    return rows


def test_kruskal_wallis_by_hand():
    kw = kruskal_wallis([[1, 2, 3], [4, 5, 6], [7, 8, 9]])
    assert kw["H"] == pytest.approx(7.2, **EXACT)
    assert kw["p"] == pytest.approx(math.exp(-3.6), **EXACT)
    assert kw["epsilon_squared"] == pytest.approx(0.9, **EXACT)
    assert (kw["n"], kw["df"], kw["stars"]) == (9, 2, "*")


@pytest.mark.parametrize(
    "groups, h, p",
    [
        ((A, B, C), 9.958735733099212, 0.006878409256080988),
        ((T1, T2, T3), 2.0814132104454752, 0.35320501725208786),
    ],
)
def test_kruskal_wallis_equals_scipys(groups, h, p):
    kw = kruskal_wallis(groups)
    assert (kw["H"], kw["p"]) == (pytest.approx(h, **EXACT), pytest.approx(p, **EXACT))
    assert (h, p) == (
        pytest.approx(sps.kruskal(*groups).statistic, **EXACT),
        pytest.approx(sps.kruskal(*groups).pvalue, **EXACT),
    )


def test_kruskal_wallis_notes_instead_of_testing_too_few_or_equal_values():
    assert kruskal_wallis([[1, 2], [3, 4, 5]])["note"].startswith("too few participants (n=2/3")
    assert kruskal_wallis([[2, 2, 2], [2, 2, 2]])["note"] == "all values equal; no test"
    assert math.isnan(kruskal_wallis([[2, 2, 2], [2, 2, 2]])["p"])


def test_friedman_by_hand():
    fr = friedman(np.array([[1, 2, 3]] * 4))
    assert fr["chi2"] == pytest.approx(8.0, **EXACT)
    assert fr["p"] == pytest.approx(math.exp(-4.0), **EXACT)
    assert fr["kendall_w"] == pytest.approx(1.0, **EXACT)


WITHIN3 = np.array(
    [
        [4, 3, 2],
        [5, 3, 3],
        [3, 3, 1],
        [5, 4, 2],
        [4, 2, 2],
        [2, 2, 1],
        [5, 4, 4],
        [3, 1, 2],
        [4, 4, 3],
    ],
    dtype=float,
)


def test_friedman_equals_scipys_with_ties_and_drops_incomplete_rows():
    fr = friedman(WITHIN3)
    assert fr["chi2"] == pytest.approx(13.266666666666652, **EXACT)
    assert fr["p"] == pytest.approx(0.0013157698684974435, **EXACT)
    scipy = sps.friedmanchisquare(*WITHIN3.T)
    assert (fr["chi2"], fr["p"]) == (
        pytest.approx(scipy.statistic, **EXACT),
        pytest.approx(scipy.pvalue, **EXACT),
    )
    with_gap = np.vstack([WITHIN3, [1, math.nan, 2]])
    assert friedman(with_gap) == fr


def test_between_arms_tests_each_metric_and_pair_like_scipy():
    stats = between_arms(between_rows(), [SCORE, TIED, COPY])
    assert stats.arms == ("adaptive", "random", "none") and not stats.within
    score = stats.omnibus[0]
    assert (score["test"], score["n"], score["df"]) == ("kruskal_wallis", 19, 2)
    assert score["statistic"] == pytest.approx(9.958735733099212, **EXACT)
    assert (score["n_adaptive"], score["median_random"]) == (6, pytest.approx(5.8, **EXACT))
    pairs = [
        (r["arm_a"], r["arm_b"], r["U_a"], r["p"]) for r in stats.pairwise if r["metric"] == "score"
    ]
    assert pairs == [
        ("adaptive", "random", 1.5, pytest.approx(0.010271837730705762, **EXACT)),
        ("adaptive", "none", 16.0, pytest.approx(0.5337995337995338, **EXACT)),
        ("random", "none", 40.0, pytest.approx(0.004662004662004662, **EXACT)),
    ]
    for row in stats.pairwise:
        a = [r[row["metric"]] for r in between_rows() if r["arm"] == row["arm_a"]]
        b = [r[row["metric"]] for r in between_rows() if r["arm"] == row["arm_b"]]
        scipy = sps.mannwhitneyu(
            [v for v in a if not math.isnan(v)], [v for v in b if not math.isnan(v)]
        )
        assert (row["U_a"], row["p"]) == (scipy.statistic, pytest.approx(scipy.pvalue, **EXACT))
        assert row["r_rb"] == pytest.approx(2 * row["U_a"] / (row["n_a"] * row["n_b"]) - 1, **EXACT)


def test_between_arms_holm_per_metric_over_its_pairs_and_over_distinct_metrics():
    stats = between_arms(between_rows(), [SCORE, TIED, COPY])
    score = [r for r in stats.pairwise if r["metric"] == "score"]
    # p = 0.01027, 0.5338, 0.004662: 3 * 0.004662, max(that, 2 * 0.01027), 0.5338
    assert [r["p_holm"] for r in score] == [
        pytest.approx(2 * 0.010271837730705762, **EXACT),
        pytest.approx(0.5337995337995338, **EXACT),
        pytest.approx(3 * 0.004662004662004662, **EXACT),
    ]
    copy = [r for r in stats.pairwise if r["metric"] == "copy"]
    assert [r["alias_of"] for r in copy] == ["score"] * 3
    assert [r["p_holm"] for r in copy] == [r["p_holm"] for r in score]
    omnibus = {r["metric"]: r for r in stats.omnibus}
    assert [omnibus[m]["p_holm"] for m in ("score", "tied")] == holm(
        [0.006878409256080988, 0.35320501725208786]
    )
    assert omnibus["copy"]["p_holm"] == omnibus["score"]["p_holm"]


def test_pairwise_mann_whitney_by_hand():
    rows = [
        {"arm": arm, "score": v}
        for arm, values in (("x", [1, 2, 3]), ("y", [4, 5, 6]))
        for v in values
    ]
    (pair,) = between_arms(rows, [SCORE]).pairwise
    assert (pair["U_a"], pair["p"], pair["r_rb"], pair["method"]) == (
        0.0,
        pytest.approx(0.1, **EXACT),
        -1.0,
        "exact",
    )


EF = [4, 5, 3, 5, 4, 2, 5, 3, 4, 5]
NF = [3, 3, 3, 4, 2, 2, 4, 1, 4, 3]


def within_two(order_of=lambda i: ("ef", "nf") if i < 5 else ("nf", "ef")) -> list[dict]:
    """10 participants with an EF and an NF block; the first 5 had EF first."""
    rows = []
    for i, (ef, nf) in enumerate(zip(EF, NF, strict=True)):
        order = order_of(i)
        rows += [
            {"participant": f"P{i:02d}", "arm": arm, "block": order.index(arm) + 1, "score": value}
            for arm, value in (("ef", ef), ("nf", nf))
        ]
    return rows


def test_within_two_arms_is_wilcoxon_of_the_differences_like_scipy():
    stats = within_arms(within_two(), [SCORE])
    (omnibus,), (pair,) = stats.omnibus, stats.pairwise
    assert (omnibus["test"], omnibus["n"], omnibus["statistic"]) == ("wilcoxon", 10, 0.0)
    assert omnibus["p"] == pytest.approx(2 / 2**7, **EXACT)
    scipy = sps.wilcoxon(EF, NF)
    assert (pair["W"], pair["p"]) == (scipy.statistic, pytest.approx(scipy.pvalue, **EXACT))
    assert (pair["n_nonzero"], pair["W_plus"], pair["W_minus"], pair["r_rb"]) == (7, 28.0, 0.0, 1.0)
    assert (pair["arm_a"], pair["arm_b"], pair["median_a"], pair["median_b"]) == (
        "ef",
        "nf",
        4.0,
        3.0,
    )


def test_the_order_check_of_two_arms_compares_the_difference_between_order_groups():
    (order,) = within_arms(within_two(), [SCORE]).order
    d = np.array(EF) - np.array(NF)
    scipy = sps.mannwhitneyu(d[:5], d[5:])
    assert (order["test"], order["groups"], order["n_groups"]) == (
        "mann_whitney_by_order",
        "ef first | nf first",
        "5 | 5",
    )
    assert (order["statistic"], order["p"]) == (14.0, pytest.approx(0.8248484683027386, **EXACT))
    assert (order["statistic"], order["p"]) == (
        scipy.statistic,
        pytest.approx(scipy.pvalue, **EXACT),
    )


def test_the_order_check_sees_a_period_effect_that_the_arm_test_does_not():
    """The second block is 2 points higher whatever its arm; EF and NF differ by nothing."""
    rows = [
        {"participant": f"P{i}", "arm": arm, "block": block, "score": base + 2 * (block == 2)}
        for i, base in enumerate([1, 2, 3, 4, 5, 6, 7, 8])
        for arm, block in ((("ef", 1), ("nf", 2)) if i % 2 else (("ef", 2), ("nf", 1)))
    ]
    stats = within_arms(rows, [SCORE])
    assert stats.omnibus[0]["p"] == pytest.approx(1.0, **EXACT)
    (order,) = stats.order
    # a - b is -2 for the 4 who had EF first and +2 for the others: U = 0, and with the two
    # ties of 4 the normal approximation (continuity corrected) has
    # sigma^2 = 4 * 4 / 12 * (9 - 2 * (4^3 - 4) / (8 * 7))
    sigma = math.sqrt(16 / 12 * (9 - 120 / 56))
    assert (order["statistic"], order["method"]) == (0.0, "asymptotic")
    assert order["p"] == pytest.approx(math.erfc((8 - 0.5) / sigma / math.sqrt(2)), **EXACT)
    assert order["p"] == pytest.approx(sps.mannwhitneyu([-2] * 4, [2] * 4).pvalue, **EXACT)
    assert order["p"] < 0.05


def latin(i: int) -> tuple[str, ...]:
    return (("a", "b", "c"), ("b", "c", "a"), ("c", "a", "b"))[i % 3]


def within_three() -> list[dict]:
    return [
        {"participant": f"P{i}", "arm": arm, "block": latin(i).index(arm) + 1, "score": value}
        for i, values in enumerate(WITHIN3)
        for arm, value in zip("abc", values, strict=True)
    ]


def test_within_three_arms_is_friedman_then_pairwise_wilcoxon_holm_adjusted():
    stats = within_arms(within_three(), [SCORE], arms=("a", "b", "c"))
    (omnibus,) = stats.omnibus
    assert (omnibus["test"], omnibus["n"], omnibus["df"]) == ("friedman", 9, 2)
    assert omnibus["statistic"] == pytest.approx(13.266666666666652, **EXACT)
    assert omnibus["effect_size"] == pytest.approx(13.266666666666652 / 18, **EXACT)
    p = [(r["arm_a"], r["arm_b"], r["W"], r["p"]) for r in stats.pairwise]
    assert p == [
        ("a", "b", 0.0, pytest.approx(0.03125, **EXACT)),
        ("a", "c", 0.0, pytest.approx(0.00390625, **EXACT)),
        ("b", "c", 2.5, pytest.approx(0.15625, **EXACT)),
    ]
    for row, (i, j) in zip(stats.pairwise, [(0, 1), (0, 2), (1, 2)], strict=True):
        assert row["p"] == pytest.approx(sps.wilcoxon(WITHIN3[:, i], WITHIN3[:, j]).pvalue, **EXACT)
    assert [r["p_holm"] for r in stats.pairwise] == [
        pytest.approx(0.0625, **EXACT),
        pytest.approx(0.01171875, **EXACT),
        pytest.approx(0.15625, **EXACT),
    ]


def test_the_order_check_of_three_arms_is_friedman_over_block_positions():
    (order,) = within_arms(within_three(), [SCORE]).order
    by_position = np.array(
        [[values["abc".index(arm)] for arm in latin(i)] for i, values in enumerate(WITHIN3)]
    )
    scipy = sps.friedmanchisquare(*by_position.T)
    assert (order["test"], order["groups"]) == ("friedman_by_block", "block 1 | block 2 | block 3")
    assert (order["statistic"], order["p"]) == (
        pytest.approx(scipy.statistic, **EXACT),
        pytest.approx(scipy.pvalue, **EXACT),
    )
    assert order["statistic"] != pytest.approx(13.266666666666652)


def test_without_a_block_column_there_is_no_order_check():
    rows = [{k: v for k, v in r.items() if k != "block"} for r in within_two()]
    stats = within_arms(rows, [SCORE], block_column=None)
    assert stats.order == [] and stats.notes == ["no block column: no order-effect check"]
    assert stats.omnibus[0]["p"] == pytest.approx(0.015625, **EXACT)


@pytest.mark.parametrize(
    "rows, arms, message",
    [
        ([{"arm": "ef", "score": 1}] * 4, None, "a design needs 2 to 6 arms, got 1 (ef)"),
        (
            [{"arm": str(i), "score": 1} for i in range(7)],
            None,
            "a design needs 2 to 6 arms, got 7",
        ),
        (
            [{"arm": "ef", "score": 1}, {"arm": "nf", "score": 2}],
            ("ef", "nf", "random"),
            "arm 'random' has no participants",
        ),
        (
            [{"arm": "ef", "score": 1}, {"arm": "nf", "score": 2}, {"arm": "sham", "score": 2}],
            ("ef", "nf"),
            "a participant's arm 'sham' is not one of the design's (ef, nf)",
        ),
        ([{"arm": "ef", "score": 1}, {"score": 2}], None, "a participant has no 'arm'"),
    ],
)
def test_a_design_that_cannot_be_analysed_is_a_one_line_error(rows, arms, message):
    for design_stats in (between_arms, within_arms):
        with pytest.raises(LfdError, match="^" + message.replace("(", r"\(").replace(")", r"\)")):
            design_stats(rows, [SCORE], arms=arms)


def test_a_within_participant_missing_or_repeating_a_block_is_a_one_line_error():
    rows = within_two()
    with pytest.raises(LfdError, match="^participant 'P03' is missing the block of arm 'nf'$"):
        within_arms([r for r in rows if (r["participant"], r["arm"]) != ("P03", "nf")], [SCORE])
    with pytest.raises(LfdError, match="^participant 'P00' has two blocks of arm 'ef'$"):
        within_arms(rows + [dict(rows[0])], [SCORE])
    same_block = [{**r, "block": 1} if r["participant"] == "P01" else r for r in rows]
    with pytest.raises(LfdError, match="^participant 'P01' has two blocks at block 1$"):
        within_arms(same_block, [SCORE])
    with pytest.raises(
        LfdError, match="^participant 'P02' has a block whose 'block' is not a whole"
    ):
        within_arms(
            [{**r, "block": "first"} if r["participant"] == "P02" else r for r in rows], [SCORE]
        )
    with pytest.raises(LfdError, match="^a row has no 'participant'"):
        within_arms([{k: v for k, v in r.items() if k != "participant"} for r in rows], [SCORE])


def test_design_arms_keeps_the_given_order_or_the_first_appearance():
    rows = between_rows()
    assert design_arms(rows) == ("adaptive", "random", "none")
    assert design_arms(rows, ("none", "adaptive", "random")) == ("none", "adaptive", "random")


def read_csv(path):
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def test_the_between_tables_are_written_like_the_other_csvs(tmp_path):
    written = write_design_tables(tmp_path, between_arms(between_rows(), [SCORE, TIED]))
    assert {name: rows for name, (_, rows) in written.items()} == {"omnibus": 2, "pairwise": 6}
    omnibus = read_csv(tmp_path / DESIGN_TABLE_FILES["omnibus"])
    assert list(omnibus[0])[-9:] == [
        "n_adaptive",
        "median_adaptive",
        "iqr_adaptive",
        "n_random",
        "median_random",
        "iqr_random",
        "n_none",
        "median_none",
        "iqr_none",
    ]
    assert (omnibus[0]["statistic"], omnibus[0]["p"], omnibus[0]["alias_of"]) == (
        "9.958735733",
        "0.006878409256",
        "",
    )
    pairwise = read_csv(tmp_path / DESIGN_TABLE_FILES["pairwise"])
    assert [(r["arm_a"], r["arm_b"], r["U_a"], r["stars"]) for r in pairwise[:3]] == [
        ("adaptive", "random", "1.5", "*"),
        ("adaptive", "none", "16", "ns"),
        ("random", "none", "40", "**"),
    ]
    assert not (tmp_path / DESIGN_TABLE_FILES["order"]).exists()


def test_the_within_tables_include_the_order_check(tmp_path):
    written = write_design_tables(tmp_path, within_arms(within_two(), [SCORE]))
    assert {name: rows for name, (_, rows) in written.items()} == {
        "omnibus": 1,
        "pairwise": 1,
        "order": 1,
    }
    (pair,) = read_csv(tmp_path / DESIGN_TABLE_FILES["pairwise"])
    assert (pair["W_plus"], pair["p"], pair["zero_method"]) == ("28", "0.015625", "wilcox")
    (order,) = read_csv(tmp_path / DESIGN_TABLE_FILES["order"])
    assert (order["test"], order["statistic"], order["effect_measure"]) == (
        "mann_whitney_by_order",
        "14",
        "r_rb",
    )


def test_arms_named_by_numbers_are_compared_as_their_names():
    rows = [
        {"arm": arm, "score": v} for arm, values in ((1, [1, 2, 3]), (2, [4, 5, 6])) for v in values
    ]
    stats = between_arms(rows, [SCORE])
    assert stats.arms == ("1", "2")
    assert (stats.pairwise[0]["n_a"], stats.pairwise[0]["n_b"]) == (3, 3)
    with pytest.raises(LfdError, match="^a row has no 'participant'"):
        within_arms([{**r, "participant": None} for r in within_two()], [SCORE])


@pytest.mark.parametrize(
    "stats", [between_arms(between_rows(), [SCORE]), within_arms(within_three(), [SCORE])]
)
def test_every_column_written_is_documented_and_every_row_key_is_a_column(stats):
    columns = design_columns(stats)
    assert set(columns) == set(DESIGN_TABLE_FILES) == set(DESIGN_TABLE_PURPOSE)
    for table in ("omnibus", "pairwise", "order"):
        names = [c[0] for c in columns[table]]
        assert len(set(names)) == len(names) and all(len(c) == 4 and c[3] for c in columns[table])
        rows = getattr(stats, table)
        assert all(set(row) == set(names) for row in rows)


def test_two_arms_between_repeat_the_ef_vs_nf_tests_of_the_study_analysis():
    """The pairwise test of a two-arm design is `stats.analyse`'s Mann-Whitney row for row,
    aliases included (its Holm family differs: the pairs of a metric, here one)."""

    def person(condition, perf, demos):
        return {
            "condition": condition,
            "final_performance": perf,
            "final_performance_t_u": perf,
            "performance_definition": "t_u",
            "n_demonstrations": demos,
            "teaching_efficiency": perf / demos,
        }

    people = [
        person("ef", p, d) for p, d in [(100, 10), (90, 15), (100, 20), (80, 10), (95, 25)]
    ] + [person("nf", p, d) for p, d in [(60, 50), (80, 45), (90, 50), (70, 30)]]
    specs = [s for s in metric_specs() if s.column in people[0]]
    study = {row["metric"]: row for row in analyse(people, specs).mann_whitney}
    design = between_arms(people, specs, arms=("ef", "nf"), arm_column="condition")
    assert [row["metric"] for row in design.pairwise] == list(study)
    for row in design.pairwise:
        theirs = study[row["metric"]]
        assert (
            row["U_a"],
            row["U_b"],
            row["z"],
            row["p"],
            row["r_rb"],
            row["r_z"],
            row["method"],
            row["alias_of"],
        ) == (
            theirs["U_ef"],
            theirs["U_nf"],
            theirs["z"],
            theirs["p"],
            theirs["r_rb"],
            theirs["r_z"],
            theirs["method"],
            theirs["alias_of"],
        )
        assert row["p_holm"] == (study[row["alias_of"]] if row["alias_of"] else theirs)["p"]
    assert {row["metric"]: row["alias_of"] for row in design.omnibus}[
        "final_performance"
    ] == "final_performance_t_u"
