"""What the figures' axes and markers show: no impossible values, integer counts, tick labels
as matplotlib writes them, every participant's end marker visible."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from lfdtui.analysis.figures import _spread_ends, _tick_labels, _value_range


def ticks_of(unit: str, *groups) -> tuple[list[float], tuple[float, float]]:
    limits, ticks = _value_range(unit, [np.asarray(g, dtype=float) for g in groups])
    return ticks, limits


def test_a_percentage_axis_shows_no_value_above_100_or_below_0():
    ticks, (low, high) = ticks_of("%", [100, 100, 100], [100, 100])  # all at 100 %
    assert max(ticks) == 100 and min(ticks) >= 0 and len(ticks) >= 3
    assert high < 101 and low < 100 - 5  # not a 96-104 strip
    ticks, _ = ticks_of("%", [0, 3], [1])
    assert min(ticks) == 0 and all(0 <= t <= 100 for t in ticks)
    ticks, _ = ticks_of("%", [40, 67, 100], [100])
    assert 40 <= min(ticks) + 20 and max(ticks) == 100


@pytest.mark.parametrize("unit, low, high", [("0-5", 0, 5), ("1-7", 1, 7)])
def test_answer_scales_are_drawn_whole_with_integer_ticks(unit, low, high):
    ticks, (bottom, top) = ticks_of(unit, [3.2, 4.4], [4.0])
    assert ticks == list(range(low, high + 1)) or set(ticks) <= set(range(low, high + 1))
    assert ticks[0] == low and ticks[-1] == high
    assert bottom < low and top > high


def test_count_axes_get_integer_ticks():
    ticks, _ = ticks_of("demos", [5, 10, 15], [5, 50])
    assert ticks and all(float(t).is_integer() for t in ticks) and min(ticks) >= 0
    ticks, _ = ticks_of("demos", [5, 5], [5])
    assert ticks == [4, 5, 6]


def test_time_axes_never_go_below_zero():
    ticks, _ = ticks_of("s", [0.002, 0.04], [0.1])
    assert min(ticks) >= 0


def test_no_data_gives_an_empty_axis_range():
    ticks, limits = ticks_of("s")
    assert limits == (0.0, 1.0) and ticks == pytest.approx([0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
    assert _tick_labels(ticks) == ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]


@pytest.mark.parametrize(
    "unit, groups",
    [
        ("%", ([100, 100], [98.5])),
        ("%/demo", ([4.6, 5.4], [5])),
        ("1-7", ([2, 6], [4])),
        ("s", ([0.002, 0.04], [0.1])),
        ("", ([-3.5, 2], [0.25])),
        ("demos", ([5, 50], [20])),
    ],
)
def test_tick_labels_are_matplotlibs(unit, groups):
    limits, ticks = _value_range(unit, [np.asarray(g, dtype=float) for g in groups])
    ax = Figure().add_subplot()
    ax.set_ylim(*limits)
    ax.set_yticks(ticks)
    assert _tick_labels(ticks) == ax.yaxis.get_major_formatter().format_ticks(ticks)


def test_coinciding_ends_are_spread_so_each_is_visible():
    ends = [(10, 100.0, True)] * 6 + [(5, 100.0, True), (5, 100.0, False), (50, 40.0, False)]
    left = _spread_ends(ends, -1, dodge=0.6, gap=5)
    assert len(left) == len(ends)
    assert len({(x, y) for x, y, _ in left}) == len(ends)  # no two on one spot
    at_ten = sorted(x for x, y, _ in left if 7 < x <= 10)
    assert len(at_ten) == 6 and all(x < 10 for x in at_ten)  # EF to the left
    assert at_ten[0] > 10 - 0.5 * 5  # within half a set
    assert min(np.diff(at_ten)) > 0.1
    right = _spread_ends(ends, 1, dodge=0.6, gap=5)
    assert all(x > e[0] for (x, _, _), e in zip(sorted(right), sorted(ends), strict=True))
    assert sorted(r for _, _, r in right) == sorted(r for _, _, r in ends)
