"""The statistics against textbook examples and independent calculations.

* Mann-Whitney U: the diabetes-age example (ages at diagnosis of 5 men and 4 women; Boston
  University SPH "Mann Whitney U Test" module, also the example of scipy's documentation):
  U = 17 (U' = 3), exact two-sided p = 14/126 = 0.1111; checked by enumerating all 126 splits.
  With ties (asymptotic): U by counting pairs, p by the tie-corrected normal formula by hand.
* Wilcoxon signed-rank: Darwin's Zea mays data (cross- minus self-fertilised heights, eighths of
  an inch; Fisher, The Design of Experiments, 1935; Hollander & Wolfe): W = 24 (W- = 10 + 14),
  exact two-sided p = 0.041259765625; checked by enumerating all 2^15 sign patterns.
* Shapiro-Wilk: the 11 weights of Shapiro & Wilk (1965), W = 0.79 (by hand with their table
  coefficients: 0.7888), p < 0.01 (their 1% point for n = 11 is 0.792); and n = 3, where the
  exact p is (6/pi)(asin(sqrt(W)) - asin(sqrt(3/4))).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sps
from scipy.stats import norm

from lfdtui.analysis.metrics import metric_specs
from lfdtui.analysis.stats import (
    analyse,
    describe,
    mann_whitney,
    shapiro_wilk,
    stars,
    wilcoxon_exact_p,
    wilcoxon_signed_rank,
)

MEN = [19, 22, 16, 29, 24]
WOMEN = [20, 11, 17, 12]
ZEA_MAYS = [6, 8, 14, 16, 23, 24, 28, 29, 41, -48, 49, 56, 60, -67, 75]
SW_WEIGHTS = [148, 154, 158, 160, 161, 162, 166, 170, 182, 195, 236]
SW_1965_COEFFICIENTS_N11 = [0.5601, 0.3315, 0.2260, 0.1429, 0.0695]


def u_by_pairs(a, b) -> float:
    return sum(1.0 if x > y else 0.5 if x == y else 0.0 for x in a for y in b)


# ----------------------------------------------------------------------------- stars


@pytest.mark.parametrize(
    "p, expected",
    [
        (0.2, "ns"),
        (0.05, "ns"),
        (0.0499, "*"),
        (0.01, "*"),
        (0.0099, "**"),
        (0.001, "**"),
        (0.000999, "***"),
        (float("nan"), ""),
    ],
)
def test_stars_thresholds_as_in_the_paper(p, expected):
    assert stars(p) == expected


def test_describe_known_values():
    d = describe([1, 2, 3, 4, float("nan"), None, ""])
    assert d["n"] == 4 and d["mean"] == pytest.approx(2.5) and d["median"] == pytest.approx(2.5)
    assert d["sd"] == pytest.approx(math.sqrt(5 / 3))
    assert (d["q1"], d["q3"], d["iqr"]) == pytest.approx((1.75, 3.25, 1.5))
    assert (d["min"], d["max"]) == (1.0, 4.0)


# ----------------------------------------------------------------------------- Mann-Whitney


def test_mann_whitney_textbook_exact():
    r = mann_whitney(MEN, WOMEN)
    assert r["U"] == 17.0 and r["U_b"] == 3.0
    assert r["method"] == "exact"
    assert r["p"] == pytest.approx(14 / 126, abs=1e-12)  # 0.1111
    assert r["stars"] == "ns"
    # independent: the exact null distribution by enumerating every split of the 9 ages
    ages = MEN + WOMEN
    extreme = 0
    splits = list(itertools.combinations(range(9), 5))
    for chosen in splits:
        a = [ages[i] for i in chosen]
        b = [ages[i] for i in range(9) if i not in chosen]
        if abs(u_by_pairs(a, b) - 10) >= abs(17 - 10):
            extreme += 1
    assert len(splits) == 126 and extreme == 14
    # effect sizes by hand: r_rb = 2*17/20 - 1; Z = (17 - 10) / sqrt(5*4*10/12)
    assert r["r_rb"] == pytest.approx(0.7)
    z = 7 / math.sqrt(5 * 4 * 10 / 12)
    assert r["z"] == pytest.approx(z) and r["r_z"] == pytest.approx(z / 3)


def test_mann_whitney_with_ties_matches_the_normal_formula_by_hand():
    a = [1, 2, 2, 3, 3, 3, 4, 4, 5]
    b = [2, 3, 4, 4, 5, 5, 5, 6, 6]
    r = mann_whitney(a, b)
    assert r["method"] == "asymptotic"
    u = u_by_pairs(a, b)
    assert r["U"] == u == 17.0
    n1 = n2 = 9
    n = 18
    counts = {v: (a + b).count(v) for v in set(a + b)}
    ties = sum(t**3 - t for t in counts.values())
    sigma = math.sqrt(n1 * n2 / 12 * ((n + 1) - ties / (n * (n - 1))))
    mu = n1 * n2 / 2
    p = 2 * norm.sf((abs(u - mu) - 0.5) / sigma)  # continuity-corrected, two-sided
    assert r["p"] == pytest.approx(p, rel=1e-9)
    assert r["z"] == pytest.approx((u - mu) / sigma)
    assert r["r_rb"] == pytest.approx(2 * u / 81 - 1) and r["r_rb"] < 0  # EF (a) lower
    assert r["stars"] == "*"


def test_mann_whitney_too_few_or_all_equal_gives_a_note():
    r = mann_whitney([1, 2], [3, 4, 5])
    assert math.isnan(r["p"]) and "too few" in r["note"]
    r = mann_whitney([2, 2, 2], [2, 2, 2, float("nan")])
    assert math.isnan(r["p"]) and "all values equal" in r["note"] and r["n_b"] == 3


# ----------------------------------------------------------------------------- Wilcoxon


def test_wilcoxon_textbook_exact_darwin():
    initial = [0.0] * len(ZEA_MAYS)
    r = wilcoxon_signed_rank(initial, ZEA_MAYS)
    assert r["W"] == 24.0 and r["W_minus"] == 24.0 and r["W_plus"] == 96.0
    assert r["method"] == "exact"
    assert r["p"] == pytest.approx(0.041259765625, abs=1e-12)
    assert r["stars"] == "*"
    assert r["r_rb"] == pytest.approx((96 - 24) / 120)
    # independent: every one of the 2^15 sign patterns of the ranks 1..15
    ranks = np.arange(1, 16)
    signs = np.array(list(itertools.product((0, 1), repeat=15)), dtype=bool)
    w_plus = (signs * ranks).sum(axis=1)
    w = np.minimum(w_plus, 120 - w_plus)
    assert np.mean(w <= 24) == pytest.approx(0.041259765625, abs=1e-12)


def test_wilcoxon_with_ties_and_zeros_matches_enumeration():
    initial = [1, 2, 3, 2, 1, 0, 2, 1, 3]
    final = [3, 4, 3, 4, 2, 3, 1, 4, 2]
    r = wilcoxon_signed_rank(initial, final)
    d = np.array(final) - np.array(initial)
    nonzero = d[d != 0]
    from scipy.stats import rankdata

    ranks = rankdata(np.abs(nonzero))  # mid-ranks for ties
    observed = min(ranks[nonzero > 0].sum(), ranks[nonzero < 0].sum())
    signs = np.array(list(itertools.product((0, 1), repeat=len(nonzero))), dtype=bool)
    w_plus = (signs * ranks).sum(axis=1)
    w = np.minimum(w_plus, ranks.sum() - w_plus)
    assert r["n"] == 9 and r["n_nonzero"] == 8 and r["method"] == "exact permutation"
    assert r["W"] == pytest.approx(observed)
    assert r["p"] == pytest.approx(np.mean(w <= observed + 1e-9), abs=1e-12)


def enumerated_p(d, zero_method, alternative):
    """The exact p-value by enumerating every sign pattern of the ranks (independent of the DP)."""
    d = np.asarray(d, dtype=float)
    if zero_method == "wilcox":
        d = d[d != 0]
    ranks = sps.rankdata(np.abs(d))[d != 0]
    observed = ranks[d[d != 0] > 0].sum()
    signs = np.array(list(itertools.product((0, 1), repeat=len(ranks))), dtype=bool)
    w_plus = (signs * ranks).sum(axis=1)
    greater, less = np.mean(w_plus >= observed - 1e-9), np.mean(w_plus <= observed + 1e-9)
    return {"greater": greater, "less": less, "two-sided": min(1.0, 2 * min(greater, less))}[
        alternative
    ]


def test_wilcoxon_exact_p_on_the_textbook_cases():
    assert wilcoxon_exact_p(ZEA_MAYS) == pytest.approx(0.041259765625, abs=1e-15)
    d = np.array([3, 4, 3, 4, 2, 3, 1, 4, 2]) - np.array([1, 2, 3, 2, 1, 0, 2, 1, 3])
    assert wilcoxon_exact_p(d) == pytest.approx(sps.wilcoxon(d).pvalue, abs=1e-12)
    assert wilcoxon_exact_p(d) == pytest.approx(enumerated_p(d, "wilcox", "two-sided"), abs=1e-12)
    with pytest.raises(ValueError):
        wilcoxon_exact_p(d, zero_method="zsplit")


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.integers(-3, 3), min_size=1, max_size=7).filter(any),
    st.sampled_from(["wilcox", "pratt"]),
    st.sampled_from(["two-sided", "less", "greater"]),
)
def test_wilcoxon_exact_p_equals_scipys_permutation_with_ties_and_zeros(
    d, zero_method, alternative
):
    # scipy's own exact path for ties/zeros (all 2^n sign flips), kept small: it is slow
    expected = sps.wilcoxon(d, zero_method=zero_method, alternative=alternative).pvalue
    assert wilcoxon_exact_p(d, zero_method, alternative) == pytest.approx(expected, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.integers(-6, 6), min_size=1, max_size=13).filter(any),
    st.sampled_from(["wilcox", "pratt"]),
    st.sampled_from(["two-sided", "less", "greater"]),
)
def test_wilcoxon_exact_p_equals_enumeration_up_to_13_pairs(d, zero_method, alternative):
    expected = enumerated_p(d, zero_method, alternative)
    assert wilcoxon_exact_p(d, zero_method, alternative) == pytest.approx(expected, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(0.5, 100), min_size=1, max_size=50, unique=True),
    st.lists(st.booleans(), min_size=50, max_size=50),
    st.sampled_from(["two-sided", "less", "greater"]),
)
def test_wilcoxon_exact_p_equals_scipys_exact_without_ties(magnitudes, negative, alternative):
    d = [-m if neg else m for m, neg in zip(magnitudes, negative, strict=False)]
    expected = sps.wilcoxon(d, alternative=alternative, method="exact").pvalue
    assert wilcoxon_exact_p(d, alternative=alternative) == pytest.approx(expected, abs=1e-12)


def test_wilcoxon_signed_rank_p_equals_scipys_default():
    rng = np.random.default_rng(4)
    for n in (5, 9, 14, 30, 60):
        initial, final = rng.integers(0, 6, n), rng.integers(0, 6, n)
        r = wilcoxon_signed_rank(initial, final)
        assert r["p"] == pytest.approx(sps.wilcoxon(final - initial).pvalue, abs=1e-12), n
        assert r["method"] == ("exact permutation" if n <= 13 else "asymptotic")


def test_wilcoxon_drops_incomplete_pairs_and_notes_no_change():
    r = wilcoxon_signed_rank([1, 2, float("nan")], [1, 2, 3])
    assert r["n"] == 2 and "too few pairs" in r["note"] and math.isnan(r["p"])
    r = wilcoxon_signed_rank([1, 2, 3, 4], [1, 2, 3, 4])
    assert "all differences zero" in r["note"] and math.isnan(r["p"])


# ----------------------------------------------------------------------------- Shapiro-Wilk


def test_shapiro_wilk_textbook_1965_weights():
    x = sorted(SW_WEIGHTS)
    b = sum(a * (x[-1 - i] - x[i]) for i, a in enumerate(SW_1965_COEFFICIENTS_N11))
    ss = sum((v - sum(x) / len(x)) ** 2 for v in x)
    w_by_hand = b * b / ss
    assert w_by_hand == pytest.approx(0.7888, abs=1e-4)
    r = shapiro_wilk(SW_WEIGHTS)
    assert r["n"] == 11
    assert round(r["W"], 2) == 0.79  # the paper's value
    assert r["W"] == pytest.approx(w_by_hand, abs=1e-3)
    assert r["p"] < 0.01 and r["normal"] == "no"  # below the 1% point 0.792


def test_shapiro_wilk_n3_exact_p():
    r = shapiro_wilk([1, 2, 4])
    w = 27 / 28  # (0.7071 * 3)^2 / (42/9)
    assert r["W"] == pytest.approx(w, abs=1e-6)
    p = 6 / math.pi * (math.asin(math.sqrt(w)) - math.asin(math.sqrt(0.75)))
    assert r["p"] == pytest.approx(p, abs=1e-6)
    assert r["normal"] == "yes"


def test_shapiro_wilk_too_few_and_constant():
    assert "too few" in shapiro_wilk([1, 2])["note"]
    assert shapiro_wilk([3, 3, 3, 3])["note"] == "all values equal"


# ----------------------------------------------------------------------------- the study


def _person(condition, perf, demos, acc_i, acc_f):
    return {
        "condition": condition,
        "final_performance": perf,
        "n_demonstrations": demos,
        "teaching_efficiency": perf / demos,
        "action_initial_accuracy": acc_i,
        "action_final_accuracy": acc_f,
    }


def test_analyse_two_conditions_runs_every_test():
    people = [
        _person("ef", 100, d, i, f) for d, i, f in [(10, 1, 4), (15, 2, 5), (20, 2, 4), (10, 3, 5)]
    ] + [_person("nf", p, 50, i, f) for p, i, f in [(60, 1, 2), (80, 0, 3), (90, 2, 2), (70, 1, 3)]]
    result = analyse(people, metric_specs())
    assert result.counts == {"ef": 4, "nf": 4} and result.notes == []
    row = next(r for r in result.mann_whitney if r["metric"] == "n_demonstrations")
    assert row["U_ef"] == 0.0 and row["r_rb"] == -1.0 and row["n_ef"] == 4
    assert row["p"] == pytest.approx(mann_whitney([10, 15, 20, 10], [50] * 4)["p"])
    missing = next(r for r in result.mann_whitney if r["metric"] == "q1")
    assert missing["n_ef"] == 0 and "too few" in missing["note"]
    wil = next(
        r for r in result.wilcoxon if r["condition"] == "ef" and r["metric"] == "action_accuracy"
    )
    assert wil["n_pairs"] == 4 and wil["mean_initial"] == pytest.approx(2.0)
    assert wil["mean_final"] == pytest.approx(4.5) and wil["W"] == 0.0
    assert {r["condition"] for r in result.normality} == {"ef", "nf", "all"}


def test_analyse_one_condition_gives_descriptives_and_a_note():
    people = [_person("ef", 100, d, 1, 4) for d in (10, 15, 20)]
    result = analyse(people, metric_specs())
    assert any("only one condition" in n for n in result.notes)
    assert all(math.isnan(r["p"]) and r["note"] for r in result.mann_whitney)
    desc = next(
        r
        for r in result.descriptives
        if r["metric"] == "n_demonstrations" and r["condition"] == "ef"
    )
    assert desc["n"] == 3 and desc["median"] == 15 and desc["mean"] == pytest.approx(15)
    assert not any(r["condition"] == "nf" for r in result.descriptives)


def test_analyse_too_few_per_group_gives_a_note():
    people = [
        _person("ef", 100, 10, 1, 4),
        _person("ef", 90, 15, 2, 3),
        _person("nf", 50, 50, 1, 1),
    ]
    result = analyse(people, metric_specs())
    assert any("too few participants" in n for n in result.notes)
    assert all(math.isnan(r["p"]) for r in result.mann_whitney)
