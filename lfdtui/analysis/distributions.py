"""The null distributions and rank helpers behind `lfdtui.analysis.stats`, in NumPy and the
standard library. They replace what the analysis took from scipy.stats, whose import alone
(it builds the docstrings of a hundred distributions) cost `analyze` about a second; each
gives scipy's numbers (tested against scipy.stats to 1e-12 in tests/test_analysis_stats.py).

* `rankdata`: average ranks, ties sharing their mid-rank (scipy.stats.rankdata).
* `normal_sf`: the standard normal upper tail 1 - Phi(z), from `math.erfc`.
* `mann_whitney_sf`: exact P(U >= u) of the Mann-Whitney statistic without ties, from the
  counts of U over all C(n1 + n2, n1) arrangements (the coefficients of a Gaussian binomial).
* `shapiro_wilk_w_p`: Shapiro-Wilk W and p by Royston's algorithm AS R94 (1995), with the two
  approximations that algorithm specifies: normal quantiles by Beasley & Springer's AS 111
  (1977) and the normal tail by Hill's AS 66 (1973), so that W and p equal scipy.stats.shapiro
  (which runs the same algorithm), not merely approximate it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike


def rankdata(values: ArrayLike) -> np.ndarray:
    """Ranks 1..n of `values` (shape (n,)), ties given the mean of the ranks they span."""
    x = np.asarray(values, dtype=float)
    order = np.argsort(x, kind="stable")
    ordered = x[order]
    starts = np.flatnonzero(
        np.r_[True, ordered[1:] != ordered[:-1]]
    )  # first index of each tie group
    ends = np.r_[starts[1:], len(x)]  # one past its last
    ranks = np.empty(len(x))
    ranks[order] = np.repeat((starts + ends + 1) / 2.0, ends - starts)
    return ranks


def tie_counts(values: ArrayLike) -> np.ndarray:
    """How many values share each distinct value (shape (distinct,), ascending values)."""
    return np.unique(np.asarray(values, dtype=float), return_counts=True)[1]


def normal_sf(z: float) -> float:
    """1 - Phi(z) of the standard normal, accurate in the far tail (erfc, not 1 - cdf)."""
    return 0.5 * math.erfc(z / math.sqrt(2.0))


def mann_whitney_sf(u: float, n1: int, n2: int) -> float:
    """Exact P(U >= u) under the null for samples of n1 and n2 values without ties: the
    number of arrangements with U >= u over C(n1 + n2, n1). The counts of U = 0..n1*n2 are the
    coefficients of the Gaussian binomial prod_{i=1..m} (1 - q^(n+i)) / (1 - q^i)
    (m = min(n1, n2), n = max), built one factor at a time in exact integers."""
    m, n = min(n1, n2), max(n1, n2)
    counts = np.zeros(m * n + 1, dtype=object)
    counts[0] = 1
    for i in range(1, m + 1):
        step = n + i
        counts[step:] = counts[step:] - counts[:-step]  # times (1 - q^(n+i))
        for k in range(i, len(counts)):  # divided by (1 - q^i)
            counts[k] += counts[k - i]
    at_least = int(sum(counts[max(0, math.ceil(u)) :]))
    return at_least / math.comb(n1 + n2, n1)


# Shapiro-Wilk, Royston (1995) AS R94. Polynomials are in ascending powers.
_SW_LAST_COEFFICIENT = (0.0, 0.221157, -0.147981, -2.071190, 4.434685, -2.706056)  # of u = n^-1/2
_SW_SECOND_LAST = (0.0, 0.042981, -0.293762, -1.752461, 5.682633, -3.582633)
_SW_SMALL_GAMMA = (-2.273, 0.459)  # n <= 11, polynomials in n
_SW_SMALL_MEAN = (0.5440, -0.39978, 0.025054, -0.0006714)
_SW_SMALL_LOG_SD = (1.3822, -0.77857, 0.062767, -0.0020322)
_SW_LARGE_MEAN = (-1.5861, -0.31082, -0.083751, 0.0038915)  # n >= 12, polynomials in log n
_SW_LARGE_LOG_SD = (-0.4803, -0.082676, 0.0030302)
_SW_SMALLEST_P = 1e-19
_SW_SMALLEST_RANGE = 1e-19


def _polynomial(coefficients: Sequence[float], x: float) -> float:
    """c0 + c1 x + c2 x^2 + ... (Horner)."""
    total = 0.0
    for c in reversed(coefficients[1:]):
        total = (total + c) * x
    return coefficients[0] + total


def _normal_quantile_as111(p: np.ndarray) -> np.ndarray:
    """Phi^-1(p) by Beasley & Springer (1977) AS 111 (about 7 digits: the accuracy AS R94's
    coefficients were tabulated with). `p` in (0, 1), shape (k,)."""
    q = p - 0.5
    r = q * q
    central = (
        q
        * (((-25.44106049637 * r + 41.39119773534) * r - 18.61500062529) * r + 2.50662823884)
        / (
            (((3.13082909833 * r - 21.06224101826) * r + 23.08336743743) * r - 8.47351093090) * r
            + 1.0
        )
    )
    tail = np.sqrt(-np.log(np.minimum(p, 1.0 - p)))
    tail = (
        ((2.32121276858 * tail + 4.85014127135) * tail - 2.29796479134) * tail - 2.78718931138
    ) / ((1.63706781897 * tail + 3.54388924762) * tail + 1.0)
    return np.where(np.abs(q) <= 0.42, central, np.where(q < 0, -tail, tail))


def _normal_upper_tail_as66(z: float) -> float:
    """1 - Phi(z) by Hill (1973) AS 66 as AS R94 uses it (upper-tail cut-off at 38)."""
    upper = z > 0
    z = abs(z) if z == z else z
    if not (z <= 7.0 or (upper and z <= 38.0)):
        return 0.0 if upper else 1.0
    y = 0.5 * z * z
    if z <= 1.28:
        tail = 0.5 - z * (
            0.398942280444
            - 0.399903438504
            * y
            / (
                y
                + 5.75885480458
                - 29.8213557808 / (y + 2.62433121679 + 48.6959930692 / (y + 5.92885724438))
            )
        )
    else:
        tail = (
            0.398942280385
            * math.exp(-y)
            / (
                z
                - 3.8052e-8
                + 1.00000615302
                / (
                    z
                    + 3.98064794e-4
                    + 1.98615381364
                    / (
                        z
                        - 0.151679116635
                        + 5.29330324926
                        / (
                            z
                            + 4.8385912808
                            - 15.1508972451
                            / (z + 0.742380924027 + 30.789933034 / (z + 3.99019417011))
                        )
                    )
                )
            )
        )
    return tail if upper else 1.0 - tail


def _shapiro_wilk_coefficients(n: int) -> np.ndarray:
    """AS R94's coefficients a_n, a_(n-1), ..., for the n//2 largest order statistics."""
    if n == 3:
        return np.array([math.sqrt(0.5)])
    m = _normal_quantile_as111((np.arange(1, n // 2 + 1) - 0.375) / (n + 0.25))  # negative
    sum_m2 = 2.0 * float(np.sum(m * m))
    root = math.sqrt(sum_m2)
    u = 1.0 / math.sqrt(n)
    fixed = [_polynomial(_SW_LAST_COEFFICIENT, u) - m[0] / root]
    if n > 5:
        fixed.append(-m[1] / root + _polynomial(_SW_SECOND_LAST, u))
    scale = math.sqrt(
        (sum_m2 - 2.0 * float(np.sum(m[: len(fixed)] ** 2)))
        / (1.0 - 2.0 * sum(a * a for a in fixed))
    )
    a = -m / scale
    a[: len(fixed)] = fixed
    return a


def _shapiro_wilk_p(w: float, n: int) -> tuple[float, float]:
    """(W, p) for W of a sample of n: exact for n = 3, else Royston's normalising transform
    of log(1 - W) (4 <= n <= 11: with the gamma bound; n >= 12: in log n)."""
    if n == 3:
        if w < 0.75:
            return 0.75, 0.0
        return w, 1.0 - 6.0 / math.pi * math.acos(math.sqrt(w))
    y = math.log(1.0 - w)
    if n <= 11:
        gamma = _polynomial(_SW_SMALL_GAMMA, n)
        if y >= gamma:
            return w, _SW_SMALLEST_P
        y = -math.log(gamma - y)
        mean, sd = _polynomial(_SW_SMALL_MEAN, n), math.exp(_polynomial(_SW_SMALL_LOG_SD, n))
    else:
        mean = _polynomial(_SW_LARGE_MEAN, math.log(n))
        sd = math.exp(_polynomial(_SW_LARGE_LOG_SD, math.log(n)))
    return w, _normal_upper_tail_as66((y - mean) / sd)


def shapiro_wilk_w_p(values: ArrayLike) -> tuple[float, float]:
    """Shapiro-Wilk (W, p) of `values` (n >= 3, finite) by AS R94, as scipy.stats.shapiro.
    A sample of (near) zero range gives (1, 1)."""
    x = np.sort(np.asarray(values, dtype=float))
    n = len(x)
    if n < 3:
        raise ValueError(f"Shapiro-Wilk needs at least 3 values, got {n}")
    x = x - x[n // 2]  # centred first: the sums below lose nothing to a large mean
    spread = x[-1] - x[0]
    if spread < _SW_SMALLEST_RANGE:
        return 1.0, 1.0
    if n == 3 and (x[0] == x[1] or x[1] == x[2]):
        return 0.75, 0.0  # exactly (the sums below leave W an ulp either side)
    a = _shapiro_wilk_coefficients(n)
    weights = np.zeros(n)  # antisymmetric over the order statistics, 0 in the middle
    weights[: len(a)] = -a
    weights[n - len(a) :] = a[::-1]
    da = weights - weights.mean()
    dx = x / spread - (x / spread).mean()
    ssa, ssx, sax = float(da @ da), float(dx @ dx), float(da @ dx)
    root = math.sqrt(ssa * ssx)
    one_minus_w = (root - sax) * (root + sax) / (ssa * ssx)
    return _shapiro_wilk_p(1.0 - one_minus_w, n)
