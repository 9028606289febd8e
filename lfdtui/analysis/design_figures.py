"""Box plots of a k-arm or within-participant design (`lfdtui.analysis.designs`), one colour per
arm, in the style of Figs. 6-8 (`lfdtui.analysis.figures`, whose layout helpers it shares):
per metric a panel with a box plot per arm (box = IQR, line = median, whiskers 1.5 IQR, open
circles = outliers), every participant as a jittered dot, the mean as a black cross, and the
omnibus test's p-value with stars above it. In a within design each participant's values are
joined by a thin grey line across the arms. Colours are the Okabe-Ito palette (Okabe & Ito
2008), told apart under the common colour-vision deficiencies; the arm names under the boxes
say which is which without colour.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib import cbook
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from lfdtui.analysis.designs import (
    ARM,
    FRIEDMAN,
    KRUSKAL_WALLIS,
    PARTICIPANT,
    WILCOXON,
    DesignStats,
)
from lfdtui.analysis.figures import (
    LINE,
    MARK_HEIGHT,
    PANEL,
    PANEL_GAP,
    RC,
    TICK,
    TICKS,
    _box_plot,
    _inch_axes,
    _Marks,
    _p_text,
    _save,
    _shown,
    _text_width,
    _tick_labels,
    _value_range,
    _wrap,
)
from lfdtui.analysis.metrics import MetricSpec
from lfdtui.analysis.stats import clean

ARM_COLOURS = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00")
"""Okabe-Ito blue, orange, bluish green, reddish purple, sky blue, vermillion: arm i gets the
i-th (the palette's yellow and black are left out: too faint on white, and the means' colour)."""
TEST_NAMES = {
    KRUSKAL_WALLIS: "Kruskal-Wallis",
    FRIEDMAN: "Friedman",
    WILCOXON: "Wilcoxon signed-rank",
}
WITHIN_LINE: dict[str, Any] = {"colors": "#808080", "alpha": 0.45, "linewidths": 0.6, "zorder": 2.2}


def arm_colours(arms: Sequence[str]) -> dict[str, str]:
    """arm -> its colour, in the design's order (at most 6 arms)."""
    return dict(zip(arms, ARM_COLOURS, strict=False))


LEFT, RIGHT = 0.5, 0.3
"""Inches left of the first panel (its tick labels) and right of the last."""


def _figure_width(ncols: int, panel_width: float) -> float:
    return LEFT + ncols * panel_width + (ncols - 1) * PANEL_GAP + RIGHT


def _layout(
    heading: str, titles: list[str], ncols: int, panel_width: float, size: float, mark: bool
) -> tuple[tuple[float, float], list[list[float]]]:
    """(figure size, one panel rectangle per title) in inches: the `heading`'s lines on top,
    rows of `ncols` panels `panel_width` wide, each row as high as its tallest title, two
    lines of labels below each."""
    nrows = math.ceil(len(titles) / ncols)
    title_rows = [
        max(t.count("\n") + 1 for t in titles[r * ncols : (r + 1) * ncols]) * size * LINE + 6 / 72
        for r in range(nrows)
    ]
    below = TICKS + 2 * 9 * LINE + 0.12
    top = 0.1 + (heading.count("\n") + 1) * 9.5 * LINE + 0.05
    bottom, left = (MARK_HEIGHT if mark else 0.0) + 0.02, LEFT
    width = _figure_width(ncols, panel_width)
    height = top + sum(title_rows) + nrows * (PANEL[1] + below) + bottom
    boxes, y = [], height - top
    for r in range(nrows):
        y -= title_rows[r] + PANEL[1]
        boxes += [
            [left + c * (panel_width + PANEL_GAP), y, panel_width, PANEL[1]]
            for c in range(min(ncols, len(titles) - r * ncols))
        ]
        y -= below
    return (width, height), boxes


def _panel(
    ax,
    box: list[float],
    spec: MetricSpec,
    groups: list[tuple[str, list, np.ndarray]],
    colours: dict[str, str],
    title: str,
    size: float,
    rng: np.random.Generator,
    marks: _Marks,
    joins: list,
) -> None:
    """One metric's panel at `box` (inches) of the figure-wide axes `ax`: a box plot, jittered
    values and the mean per arm of `groups` [(arm, participant ids, values)]; the points of
    each participant id seen in more than one arm go to `joins` as one polyline."""
    x0, y0, width, height = box
    (lo, hi), ticks = _value_range(spec.unit, [v for _, _, v in groups])
    k = max(len(groups), 1)

    def to_y(value):
        return y0 + (np.asarray(value, dtype=float) - lo) / (hi - lo) * height

    marks.frame.append(
        [(x0, y0), (x0 + width, y0), (x0 + width, y0 + height), (x0, y0 + height), (x0, y0)]
    )
    for tick, label in zip(ticks, _tick_labels(ticks), strict=True):
        y = float(to_y(tick))
        marks.frame.append([(x0 - TICK, y), (x0, y)])
        marks.grid.append([(x0, y), (x0 + width, y)])
        ax.text(x0 - 2 * TICK, y, label, ha="right", va="center_baseline")
    if not groups:
        ax.text(x0 + width / 2, y0 + height / 2, "no data", ha="center", va="center")
    points: dict[str, list] = {}
    for pos, (arm, ids, v), stats in zip(
        range(k), groups, cbook.boxplot_stats([v for _, _, v in groups]), strict=False
    ):
        x = x0 + (pos + 0.5) * width / k
        _box_plot(marks, x, 0.55 / 2 * width / k, stats, to_y, colours[arm])
        xs = x + rng.uniform(-0.12, 0.12, len(v)) * width / k
        for pid, a, b in zip(ids, xs, to_y(v), strict=True):
            marks.dots.append((float(a), float(b), colours[arm]))
            points.setdefault(pid, []).append((float(a), float(b)))
        marks.means.append((x, float(to_y(np.mean(v)))))
        marks.frame.append([(x, y0 - TICK), (x, y0)])
        ax.text(x, y0 - 2 * TICK, f"{_shown(arm)}\n(n={len(v)})", ha="center", va="top")
    joins += [line for line in points.values() if len(line) > 1]
    ax.text(x0 + width / 2, y0 + height + 6 / 72, title, ha="center", va="baseline", fontsize=size)


def _groups(
    participants: Sequence[dict],
    column: str,
    arms: Sequence[str],
    arm_column: str,
    participant_column: str,
) -> list[tuple[str, list, np.ndarray]]:
    """[(arm, participant ids, values)] of the arms with a finite value of `column`."""
    out = []
    for arm in arms:
        rows = [
            p for p in participants if str(p.get(arm_column)) == arm and len(clean([p.get(column)]))
        ]
        if rows:
            out.append(
                (
                    arm,
                    [str(p.get(participant_column, id(p))) for p in rows],
                    clean(p.get(column) for p in rows),
                )
            )
    return out


def design_figure(
    participants: Sequence[dict],
    specs: Sequence[MetricSpec],
    stats: DesignStats,
    title: str,
    stem: Path,
    arm_column: str = ARM,
    participant_column: str = PARTICIPANT,
    ncols: int = 4,
    mark: str = "",
) -> list[Path]:
    """Box plots of `specs` by arm, one colour per arm (`arm_colours` of `stats.arms`), with
    the omnibus p-value of `stats` above each panel; a within design (`stats.within`) joins
    each participant's values (rows matched by `participant_column`). Saved as `stem`.png
    (150 dpi) and .svg; `mark` (e.g. "SIMULATED DATA") in the bottom-left corner."""
    rng = np.random.default_rng(0)
    size = 8.5
    colours = arm_colours(stats.arms)
    omnibus = {row["metric"]: row for row in stats.omnibus}
    label_width = max(_text_width(f"{_shown(a)}\n(n=000)", 9) for a in stats.arms) + 0.12
    panel_width = max(PANEL[0], len(stats.arms) * label_width)
    titles = [
        _wrap(
            _shown(spec.label + (f" ({spec.unit})" if spec.unit else "")),
            panel_width + PANEL_GAP - 0.1,
            size,
        )
        + "\n"
        + _p_text(omnibus[spec.column]["p"], omnibus[spec.column]["note"])
        for spec in specs
    ]
    tests = sorted({TEST_NAMES[row["test"]] for row in stats.omnibus})
    ncols = min(ncols, len(specs))
    keep = "\u00a0"  # a no-break space: `_wrap` breaks lines at plain spaces only
    legend = (
        f"(x{keep}={keep}mean; {', '.join(tests)}: ***{keep}p<0.001, **{keep}p<0.01, "
        f"*{keep}p<0.05, ns)"
    )
    heading = _wrap(f"{_shown(title)}  {legend}", _figure_width(ncols, panel_width) - 0.2, 9.5)
    with matplotlib.rc_context(RC):
        figsize, boxes = _layout(heading, titles, ncols, panel_width, size, bool(mark))
        fig = Figure(figsize=figsize)
        ax = _inch_axes(fig, figsize)
        marks = _Marks()
        joins: list[list[tuple[float, float]]] = []  # the lines joining a participant's values
        for spec, box, panel_title in zip(specs, boxes, titles, strict=True):
            groups = _groups(participants, spec.column, stats.arms, arm_column, participant_column)
            _panel(ax, box, spec, groups, colours, panel_title, size, rng, marks, joins)
        if stats.within:
            ax.add_collection(LineCollection(joins, **WITHIN_LINE), autolim=False)
        marks.draw(ax)
        fig.suptitle(heading, fontsize=9.5, y=1 - 0.1 / figsize[1], va="top")
        return _save(fig, stem, mark)


DESIGN_FIGURES = {
    "fig6_performance_metrics": "arms_performance_metrics",
    "fig7_prediction_accuracy": "arms_prediction_accuracy",
    "fig8_certainty_time": "arms_certainty_time",
}
"""A study whose arms are not EF and NF: the file stem of each of Figs. 6-8's counterparts
by arm (Figs. 5 and 9 compare EF with NF only)."""


def write_design_figures(
    folder: Path, selection, stats, specs: Sequence[MetricSpec], jobs: int = 1
) -> list[tuple[str, str, list[Path]]]:
    """Figs. 6-8 by arm (`design_figure`: one colour per arm, the Kruskal-Wallis p above each
    panel) of a study whose arms are not EF and NF (`stats.design`, an `analysis.stats`
    StudyStats); (name, caption, [png, svg]) per figure."""
    from lfdtui.analysis.figures import FIGURES, _draw_all, metric_panels, simulated_mark

    folder.mkdir(parents=True, exist_ok=True)
    participants = [i.summary.metrics for i in selection.included]
    mark = simulated_mark(selection)
    tested = {row["metric"] for row in stats.design.omnibus}
    drawings, named = [], []
    for name, (panel_specs, title) in metric_panels(specs).items():
        chosen = [s for s in panel_specs if s.column in tested]
        drawings.append(
            (
                design_figure,
                (participants, chosen, stats.design, title, folder / DESIGN_FIGURES[name]),
                {"arm_column": "condition", "mark": mark},
            )
        )
        caption = dict(FIGURES)[name].replace("by condition", "by arm")
        named.append((DESIGN_FIGURES[name], caption + (" (simulated data)" if mark else "")))
    return [
        (stem, caption, files)
        for (stem, caption), files in zip(named, _draw_all(drawings, jobs), strict=True)
    ]
