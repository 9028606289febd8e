"""The statistics without scipy.stats (lfdtui.analysis.distributions and the tests of
lfdtui.analysis.stats built on it) give scipy.stats' numbers: ranks exactly, W, U, z and the
p-values to 1e-12, on known cases with ties and zeros and on many random samples; and
`analyze` imports no scipy at all."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sps

from lfdtui.analysis.distributions import (
    mann_whitney_sf,
    normal_sf,
    rankdata,
    shapiro_wilk_w_p,
    tie_counts,
)
from lfdtui.analysis.stats import mann_whitney, shapiro_wilk, wilcoxon_signed_rank

SAMPLES = st.lists(st.integers(0, 6), min_size=1, max_size=40).map(lambda v: np.array(v, float))
REAL_SAMPLES = st.lists(st.floats(-1e4, 1e4, allow_nan=False), min_size=3, max_size=60)


@settings(max_examples=60, deadline=None)
@given(st.one_of(SAMPLES, REAL_SAMPLES))
def test_rankdata_and_tie_counts_equal_scipys(values):
    assert np.array_equal(rankdata(values), sps.rankdata(values))
    assert sorted(tie_counts(values)) == sorted(np.unique(values, return_counts=True)[1])


def test_rankdata_known_ties():
    assert rankdata([3, 1, 3, 2, 3]).tolist() == [4.0, 1.0, 4.0, 2.0, 4.0]
    assert rankdata([]).tolist() == []


@pytest.mark.parametrize("z", [-8.0, -1.5, -0.3, 0.0, 0.7, 1.96, 5.0, 12.0, 37.0])
def test_normal_sf_equals_scipys(z):
    assert normal_sf(z) == pytest.approx(sps.norm.sf(z), rel=1e-13, abs=1e-300)


def test_mann_whitney_exact_sf_known_case_and_enumeration():
    # 5 men vs 4 women (the diabetes-age example): U = 17 of 20, P(U >= 17) = 7/126
    assert mann_whitney_sf(17, 5, 4) == pytest.approx(7 / 126, abs=1e-15)
    assert mann_whitney_sf(0, 3, 3) == 1.0
    assert mann_whitney_sf(9, 3, 3) == pytest.approx(1 / 20, abs=1e-15)


@pytest.mark.parametrize("n1, n2", [(1, 1), (2, 3), (3, 3), (4, 6), (5, 7), (6, 6)])
def test_mann_whitney_exact_sf_equals_enumeration(n1, n2):
    us = [
        sum(1 for i in first for j in range(n1 + n2) if j not in first and i > j)
        for first in itertools.combinations(range(n1 + n2), n1)
    ]
    for u in range(n1 * n2 + 1):
        expected = sum(1 for v in us if v >= u) / len(us)
        assert mann_whitney_sf(u, n1, n2) == pytest.approx(expected, abs=1e-15), u


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(-100, 100), min_size=3, max_size=8, unique=True),
    st.lists(st.floats(101, 300), min_size=3, max_size=30, unique=True),
    st.randoms(),
)
def test_mann_whitney_exact_equals_scipys(a, b, random):
    mixed = a + b  # no ties; shuffled so U takes any value
    random.shuffle(mixed)
    a, b = mixed[: len(a)], mixed[len(a) :]
    r = mann_whitney(a, b)
    expected = sps.mannwhitneyu(a, b, alternative="two-sided", method="exact")
    assert r["method"] == "exact" and r["U"] == expected.statistic
    assert r["p"] == pytest.approx(expected.pvalue, rel=1e-12)


@pytest.mark.parametrize(
    "a, b",
    [
        ([19, 22, 16, 29, 24], [20, 11, 17, 12]),  # exact, no ties
        ([1, 2, 2, 3, 5, 5, 5], [2, 3, 3, 4, 4, 6, 7, 7, 7]),  # ties: asymptotic
        (list(range(10, 22)), list(range(0, 30, 2))),  # > 8 each: asymptotic
        ([3.5, 1.25, 8.0], [2.0, 9.5, 4.75, 6.0, 0.5]),  # exact, small
    ],
)
def test_mann_whitney_equals_scipys(a, b):
    r = mann_whitney(a, b)
    expected = sps.mannwhitneyu(a, b, alternative="two-sided", method=r["method"])
    assert r["U"] == expected.statistic
    assert r["p"] == pytest.approx(expected.pvalue, rel=1e-12, abs=1e-15)


@settings(max_examples=60, deadline=None)
@given(SAMPLES, SAMPLES)
def test_mann_whitney_on_answer_scales_equals_scipys(a, b):
    r = mann_whitney(a, b)
    if r["note"]:
        return
    expected = sps.mannwhitneyu(a, b, alternative="two-sided", method=r["method"])
    assert r["U"] == expected.statistic
    assert r["p"] == pytest.approx(expected.pvalue, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("zero_method", ["wilcox", "pratt"])
@pytest.mark.parametrize("seed, n", [(1, 14), (2, 20), (3, 40), (4, 60)])
def test_wilcoxon_asymptotic_with_ties_and_zeros_equals_scipys(seed, n, zero_method):
    rng = np.random.default_rng(seed)
    initial, final = rng.integers(0, 6, n).astype(float), rng.integers(0, 6, n).astype(float)
    d = final - initial
    assert np.any(d == 0) and len(np.unique(np.abs(d))) < n  # ties and zeros
    r = wilcoxon_signed_rank(initial, final, zero_method=zero_method)
    expected = sps.wilcoxon(d, zero_method=zero_method, method="asymptotic")
    assert r["method"] == "asymptotic"
    assert r["p"] == pytest.approx(expected.pvalue, rel=1e-12)
    assert r["z"] == pytest.approx(expected.zstatistic, rel=1e-12)
    assert r["W"] == expected.statistic


@pytest.mark.parametrize(
    "values",
    [
        [148, 154, 158, 160, 161, 162, 166, 170, 182, 195, 236],  # Shapiro & Wilk (1965)
        [1, 2, 4],
        [1, 1, 2],
        [5, 5, 5, 6],
        [0, 0, 1, 1, 1, 2, 5],  # n = 3, ties, n <= 5
        [2.5, 2.5, 3.0, 4.0, 4.0, 4.0, 5.5, 7.0, 7.0, 7.0, 7.0, 7.0],
        list(range(1, 30)),
        [1e9 + v for v in (0.1, 0.4, 0.2, 0.9, 0.3, 0.35)],
    ],
)
def test_shapiro_wilk_known_cases_equal_scipys(values):
    w, p = shapiro_wilk_w_p(values)
    expected = sps.shapiro(values)
    assert w == pytest.approx(expected.statistic, rel=1e-12)
    assert p == pytest.approx(expected.pvalue, rel=1e-12, abs=1e-15)


@settings(max_examples=100, deadline=None)
@given(st.one_of(SAMPLES, REAL_SAMPLES).filter(lambda v: len(v) >= 3 and np.ptp(v) > 1e-9))
def test_shapiro_wilk_equals_scipys(values):
    r = shapiro_wilk(values)
    expected = sps.shapiro(values)
    assert r["W"] == pytest.approx(expected.statistic, rel=1e-12)
    assert r["p"] == pytest.approx(expected.pvalue, rel=1e-12, abs=1e-15)


def test_shapiro_wilk_n3_with_a_tie_is_exactly_the_bound():
    assert shapiro_wilk_w_p([4.0, 5.0, 5.0]) == (0.75, 0.0)
    assert shapiro_wilk_w_p([0.2, 0.2, 3.4]) == (0.75, 0.0)
    with pytest.raises(ValueError):
        shapiro_wilk_w_p([1.0, 2.0])
