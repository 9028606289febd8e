"""Figures in the style of the paper's Figs. 5-9, drawn with matplotlib's Agg canvas (no
pyplot, no display needed) and saved as PNG and SVG.

* Fig. 5 (``fig5_performance``): each participant's robot performance against the number of
  demonstrations (one line per participant, EF blue, NF orange); the shaded band is, at each
  number of demonstrations, the range (min-max) over that condition's participants who gave
  that many; the end marker is ``+`` when the participant reached the performance threshold
  (completed the teaching task) and ``x`` when they stopped without reaching it (end markers
  are nudged sideways, EF left and NF right; ends at the same point sit side by side, within
  half a set, with their count above when there are 3 or more, so each participant is seen).
* Figs. 6-8 (``fig6_performance_metrics``, ``fig7_prediction_accuracy``,
  ``fig8_certainty_time``): per-metric box plots by condition (box = IQR, line = median,
  whiskers 1.5 IQR, open circles = outliers), every participant as a jittered dot, the mean
  as a black cross, and the Mann-Whitney p-value with stars above each panel. Value axes stay
  inside what the unit allows (0-100 %, never below 0 s); the 0-5 and 1-7 scales are drawn
  whole, with a tick per point, so panels side by side compare; counts get integer ticks.
* Fig. 9 (``fig9_survey``): the distribution of the answers (1-7) to each survey item per
  condition as 100% stacked bars, with the mean and the Mann-Whitney p-value. Reverse-scale
  items (Q4 mental demand) are shown raw and marked (R), as in the paper.

Speed: every figure has a fixed layout, worked out in inches from what it holds (titles
wrapped to their panel, margins for tick labels, axis labels and the simulated-data mark), so
no layout engine draws it once more to measure it; titles and axis labels have fixed
positions (automatic placement measures every tick label again). Figs. 6-9 are drawn on one
axes per figure whose data units are inches: frames, ticks, grid lines, boxes, whiskers,
bars and points are a few collections for the whole figure, the tick labels plain texts (a
matplotlib axes per panel, with its tick objects, and ten artists per box plot were most of
the time). PNG text is not hinted and the PNG is compressed lightly (level 3: 5% larger,
half the time of the default 6); SVG text is kept as text (``svg.fonttype: none``: smaller,
faster and editable). The five figures are independent: `write_figures` draws them in
parallel processes when asked to.
"""

from __future__ import annotations

import functools
import math
import multiprocessing
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib import cbook
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties, findfont, get_font
from matplotlib.ft2font import LoadFlags
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator, MultipleLocator
from matplotlib.typing import RcKeyType

from lfdtui.analysis.metrics import MetricSpec, Selection
from lfdtui.analysis.stats import StudyStats, clean, stars
from lfdtui.safetext import plain
from lfdtui.study.vocab import CONDITIONS, Condition

COLOURS: dict[str, str] = {Condition.EF: "#1f77b4", Condition.NF: "#ff7f0e"}
NAMES: dict[str, str] = {c: c.label for c in Condition}
RC: dict[RcKeyType, Any] = {
    "svg.hashsalt": "lfdtui",
    "svg.fonttype": "none",
    "font.size": 9,
    # a fixed title position: automatic placement measures every tick label again
    "axes.titley": 1.0,
    "text.hinting": "no_hinting",
}  # a third less time per PNG text; no visible change at 150 dpi
PNG_COMPRESSION = 3

LINE = 1.2 / 72
"""Inches per point of font size taken by one line of text."""
TICKS = (3.5 + 3.5) / 72
"""Inches between an axis and its tick labels (tick length + pad)."""
MARK_HEIGHT = 0.17
"""Inches kept free at the bottom for the simulated-data mark."""


def _save(fig: Figure, stem: Path, mark: str = "") -> list[Path]:
    """PNG (150 dpi) then SVG; a layout engine, if the figure has one, runs once, for the PNG,
    and its layout is kept for the SVG. `mark` (e.g. "SIMULATED DATA") is written in the
    bottom-left corner."""
    if mark:
        fig.text(0.005, 0.005, mark, ha="left", va="bottom", fontsize=7, color="#b00000")
    FigureCanvasAgg(fig)
    png, svg = stem.with_suffix(".png"), stem.with_suffix(".svg")
    fig.savefig(
        png, dpi=150, metadata={"Software": None}, pil_kwargs={"compress_level": PNG_COMPRESSION}
    )
    fig.set_layout_engine("none")
    fig.savefig(svg, metadata={"Date": None, "Creator": None})
    return [png, svg]


def prepare() -> None:
    """Load what drawing the first figure would load (the PNG and SVG writers, the font), so
    that processes forked afterwards share it instead of each loading it."""
    import matplotlib.backends.backend_svg  # noqa: F401
    import PIL.PngImagePlugin  # noqa: F401

    _text_width("0", 9)


def _inches(
    fig: Figure, left: float, bottom: float, width: float, height: float
) -> tuple[float, float, float, float]:
    """An axes rectangle given in inches from the figure's bottom-left corner, as fractions."""
    fig_width, fig_height = fig.get_size_inches()
    return (left / fig_width, bottom / fig_height, width / fig_width, height / fig_height)


@functools.cache
def _advance(char: str, size: float) -> float:
    """Points the default font advances for `char` at `size` points (unhinted)."""
    font = get_font(findfont(FontProperties()))
    font.set_size(size, 72)
    return font.load_char(ord(char), flags=LoadFlags.NO_HINTING).linearHoriAdvance / 65536


def _text_width(text: str, size: float) -> float:
    """Inches the widest line of `text` takes at `size` points (advances summed, no kerning:
    within a few hundredths of an inch, and no text layout run)."""
    return max(sum(_advance(c, size) for c in line) for line in text.split("\n")) / 72


def _shown(text: str) -> str:
    """Text from a study or a log (a metric's label) as a figure draws it: control characters
    as visible escapes (`plain`: an ESC or BEL made the SVG ill-formed XML) and every ``$``
    escaped, so that matplotlib draws it instead of reading ``$...$`` as maths (an unknown
    ``\\cmd`` there stopped the figure with a ValueError)."""
    return plain(text).replace("$", r"\$")


def _wrap(text: str, inches: float, size: float) -> str:
    """`text` broken at spaces into lines of at most `inches` at `size` points (a word longer
    than that gets a line of its own)."""
    lines: list[str] = []
    for word in text.split(" "):
        if lines and _text_width(f"{lines[-1]} {word}", size) <= inches:
            lines[-1] = f"{lines[-1]} {word}"
        else:
            lines.append(word)
    return "\n".join(lines)


BOUNDED_UNITS = {"%": (0.0, 100.0), "0-5": (0.0, 5.0), "1-7": (1.0, 7.0)}
"""Units whose values cannot leave these bounds: their axes stay inside them."""
FULL_SCALE_UNITS = {"0-5", "1-7"}
"""Short answer scales: always drawn whole, so that panels side by side compare."""
COUNT_UNITS = {"0-5", "demos", "sets"}
"""Units that count things: integer ticks (and the answer scales' points)."""
NON_NEGATIVE_UNITS = {"s", "demos", "sets", "%/demo"}


def _value_range(
    unit: str, values: Sequence[np.ndarray]
) -> tuple[tuple[float, float], list[float]]:
    """(limits, ticks) of a value axis: the data range (with a margin) but never past the
    unit's bounds, so that no tick shows an impossible value; integer ticks for counts, every
    point of a short answer scale; (0, 1) without data, as an empty matplotlib axis."""
    low, high = BOUNDED_UNITS.get(
        unit, (0.0 if unit in NON_NEGATIVE_UNITS else -math.inf, math.inf)
    )
    data = np.concatenate([np.asarray(v, dtype=float) for v in values]) if values else np.array([])
    if unit in FULL_SCALE_UNITS:
        data = np.array([low, high])
    limits = (0.0, 1.0)
    if len(data):
        lo, hi = float(data.min()), float(data.max())
        pad = 0.08 * (hi - lo or max(abs(hi), 1.0))
        if math.isfinite(high - low) and unit not in FULL_SCALE_UNITS:
            pad = max(pad, 0.1 * (high - low))  # all at 100%: 90-100, not 99.2-100
        if unit in COUNT_UNITS:
            pad = max(pad, 1.0)  # at least the neighbouring whole numbers
        lo, hi = max(low, lo - pad), min(high, hi + pad)
        margin = 0.03 * (hi - lo)  # room for markers drawn on a bound, beyond any tick
        limits = (lo - margin, hi + margin)
    if unit in FULL_SCALE_UNITS:
        return limits, [float(t) for t in np.arange(low, high + 1)]
    ticks = MaxNLocator(nbins=6, steps=[1, 2, 5, 10], integer=unit in COUNT_UNITS).tick_values(
        *limits
    )
    return limits, [
        float(t) for t in ticks if low - 1e-9 <= t <= high + 1e-9 and limits[0] <= t <= limits[1]
    ]


def _tick_labels(ticks: Sequence[float]) -> list[str]:
    """Tick labels as matplotlib's axis formatter writes them: the fewest decimals that show
    every tick exactly, a minus sign for negative values."""
    decimals = next(
        (
            d
            for d in range(7)
            if all(abs(round(t, d) - t) <= 1e-9 * max(1.0, abs(t)) for t in ticks)
        ),
        6,
    )
    return [f"{t:.{decimals}f}".replace("-", "\u2212") for t in ticks]


def _p_text(p: float, note: str = "") -> str:
    if p is None or (isinstance(p, float) and math.isnan(p)):
        return "no test" if note else "n/a"
    text = "p < 0.001" if p < 0.001 else f"p = {p:.3f}"
    return f"{text} {stars(p)}"


def _spread_ends(
    ends: list[tuple[float, float, bool]], side: int, dodge: float, gap: float
) -> list[tuple[float, float, bool]]:
    """End markers (x, y, reached) moved sideways (side -1: left, +1: right) so that ends at the
    same point sit in a row, each visible, within less than half the gap between sets."""
    groups: dict[tuple[float, float], list[bool]] = {}
    for x, y, reached in ends:
        groups.setdefault((x, round(y, 6)), []).append(reached)
    out: list[tuple[float, float, bool]] = []
    for (x, y), flags in groups.items():
        step = min(1.6 * dodge, max(0.46 * gap - dodge, 0.0) / max(len(flags) - 1, 1))
        out.extend(
            (x + side * (dodge + k * step), y, reached)
            for k, reached in enumerate(sorted(flags, reverse=True))
        )
    return out


def _count_labels(
    ax, ends: list[tuple[float, float, bool]], side: int, dodge: float, gap: float, colour: str
) -> None:
    """'n' above each row of 3 or more coinciding end markers, so rows are counted at a glance."""
    groups: dict[tuple[float, float], int] = {}
    for x, y, _ in ends:
        groups[(x, round(y, 6))] = groups.get((x, round(y, 6)), 0) + 1
    for (x, y), count in groups.items():
        if count >= 3:
            width = min(1.6 * dodge * (count - 1), max(0.46 * gap - dodge, 0.0))
            ax.annotate(
                str(count),
                (x + side * (dodge + width / 2), y),
                xytext=(0, 6),
                textcoords="offset points",
                ha="center",
                va="bottom",
                fontsize=7,
                color=colour,
                annotation_clip=False,
            )


def _axis_label_coords(
    ax, box: list[float], tick_labels_inches: float, label_size: float = 9.0
) -> None:
    """Put the x label below the tick labels and the y label left of `tick_labels_inches` of
    tick labels, at fixed places (automatic placement measures every tick label again);
    `box` is the axes rectangle in inches (left, bottom, width, height)."""
    pad = 4 / 72  # axes.labelpad
    ax.xaxis.set_label_coords(0.5, -(TICKS + label_size * LINE + pad) / box[3])
    ax.yaxis.set_label_coords(-(TICKS + tick_labels_inches + pad) / box[2], 0.5)


def performance_figure(
    selection: Selection, stem: Path, threshold: float | None = None, mark: str = ""
) -> list[Path]:
    """Fig. 5: performance against the number of demonstrations."""
    with matplotlib.rc_context(RC):
        fig = Figure(figsize=(7.5, 4.5))
        tick_labels = _text_width("100", 9)
        left = 0.1 + 9 * LINE + 4 / 72 + tick_labels + TICKS
        bottom = (MARK_HEIGHT if mark else 0.0) + 0.05 + 2 * 9 * LINE + 4 / 72 + TICKS
        top = 0.1 + 10.8 * LINE + 6 / 72  # the title: axes.titlesize large
        box = [left, bottom, 7.5 - left - 0.2, 4.5 - bottom - top]
        ax = fig.add_axes(_inches(fig, *box))
        _axis_label_coords(ax, box, tick_labels)
        all_x = sorted(
            {s["demonstrations"] for i in selection.included for s in i.usable_summary.sets}
        )
        dodge = 0.012 * (max(all_x) if all_x else 1)
        gap = min(np.diff(all_x)) if len(all_x) > 1 else 5.0
        for side, condition in zip((-1, 1), CONDITIONS, strict=True):
            people = [i.usable_summary for i in selection.included if i.condition == condition]
            colour = COLOURS[condition]
            by_x: dict[int, list[float]] = {}
            ends, lines = [], []
            for summary in people:
                xs = [s["demonstrations"] for s in summary.sets]
                ys = [s["performance"] for s in summary.sets]
                for x, y in zip(xs, ys, strict=True):
                    by_x.setdefault(x, []).append(y)
                if not xs:
                    continue
                lines.append(list(zip(xs, ys, strict=True)))
                ends.append((xs[-1], ys[-1], bool(summary.metrics.get("reached_threshold"))))
            if lines:  # one collection and one line of markers per condition, not one per person
                ax.add_collection(LineCollection(lines, colors=colour, alpha=0.55, linewidths=1.0))
                ax.plot(
                    *zip(*(point for line in lines for point in line), strict=True),
                    linestyle="none",
                    color=colour,
                    alpha=0.55,
                    marker="o",
                    markersize=2.5,
                )
            for reached in (True, False):
                spread = [
                    (x, y) for x, y, r in _spread_ends(ends, side, dodge, gap) if r == reached
                ]
                if spread:
                    ax.plot(
                        *zip(*spread, strict=True),
                        linestyle="none",
                        color=colour,
                        marker="P" if reached else "X",
                        markersize=6.5,
                        markeredgecolor="black",
                        markeredgewidth=0.5,
                        zorder=4,
                        clip_on=False,
                    )
            _count_labels(ax, ends, side, dodge, gap, colour)
            if by_x:
                xs = sorted(by_x)
                ax.fill_between(
                    xs,
                    [min(by_x[x]) for x in xs],
                    [max(by_x[x]) for x in xs],
                    color=colour,
                    alpha=0.15,
                    linewidth=0,
                )
                ax.plot(
                    [], [], color=colour, linewidth=2, label=f"{NAMES[condition]} (n={len(people)})"
                )
        if threshold is not None:
            ax.axhline(threshold, color="grey", linestyle="--", linewidth=0.8)
            ax.plot(
                [],
                [],
                color="grey",
                linestyle="--",
                linewidth=0.8,
                label=f"threshold {threshold:g}%",
            )
        ax.plot(
            [],
            [],
            linestyle="none",
            marker="P",
            color="white",
            markeredgecolor="black",
            markersize=7,
            label="ended: threshold reached",
        )
        ax.plot(
            [],
            [],
            linestyle="none",
            marker="X",
            color="white",
            markeredgecolor="black",
            markersize=7,
            label="ended: not reached",
        )
        ax.set_xlabel(
            "Number of demonstrations (end markers: equal ends side by side, EF left, NF right,"
            " with their count)"
        )
        ax.set_ylabel("Robot performance (%)")
        ax.set_ylim(-2, 105)
        ax.set_yticks(range(0, 101, 20))
        ax.set_xlim(left=0)
        ax.xaxis.set_major_locator(
            MultipleLocator(gap * max(1, math.ceil(len(all_x) / 12)))
            if all_x
            else MaxNLocator(integer=True)
        )
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
        ax.set_title(
            "Robot performance against number of demonstrations (shaded: range per condition)"
        )
        return _save(fig, stem, mark)


PANEL = (1.8, 1.95)
"""Inches of one box-plot panel of Figs. 6-8 (width, height)."""
PANEL_GAP = 0.5
"""Inches between two panels side by side: the right one's value labels."""


def _panel_titles(specs: Sequence[MetricSpec], stats: StudyStats, size: float) -> list[str]:
    """Each panel's title: the metric and unit, wrapped to the panel and its gap, then p."""
    notes = {row["metric"]: row["note"] for row in stats.mann_whitney}
    return [
        _wrap(
            _shown(spec.label + (f" ({spec.unit})" if spec.unit else "")),
            PANEL[0] + PANEL_GAP - 0.1,
            size,
        )
        + f"\n{_p_text(stats.mwu_p(spec.column), notes.get(spec.column, ''))}"
        for spec in specs
    ]


def _panel_boxes(titles: list[str], ncols: int, size: float, mark: bool) -> tuple[tuple, list]:
    """(figure size, one axes rectangle per title), in inches: rows of `ncols` panels, each row
    as high as its tallest title, two lines of tick labels under each panel."""
    nrows = math.ceil(len(titles) / ncols)
    title_rows = [
        max(t.count("\n") + 1 for t in titles[r * ncols : (r + 1) * ncols]) * size * LINE + 6 / 72
        for r in range(nrows)
    ]
    below = TICKS + 2 * 9 * LINE + 0.12  # tick labels and the gap to the next row
    top, bottom, left = 0.1 + 9.5 * LINE + 0.05, (MARK_HEIGHT if mark else 0.0) + 0.02, 0.5
    width = left + ncols * PANEL[0] + (ncols - 1) * PANEL_GAP + 0.3
    height = top + sum(title_rows) + nrows * (PANEL[1] + below) + bottom
    boxes, y = [], height - top
    for r in range(nrows):
        y -= title_rows[r] + PANEL[1]
        boxes += [
            [left + c * (PANEL[0] + PANEL_GAP), y, *PANEL]
            for c in range(min(ncols, len(titles) - r * ncols))
        ]
        y -= below
    return (width, height), boxes


TICK = 3.5 / 72
"""Inches of a tick mark (and of the pad between it and its label)."""
GRID: dict[str, Any] = {"colors": "#b0b0b0", "alpha": 0.3, "linewidths": 0.8, "zorder": 1.5}
"""The grid lines as matplotlib draws them with ``grid(alpha=0.3)`` (above boxes, below data)."""


@dataclass
class _Marks:
    """What the panels of one figure draw, gathered so that each kind is one collection (or
    one line of markers) for the whole figure; coordinates in inches."""

    frame: list = field(default_factory=list)  # segments: frames and tick marks (black)
    grid: list = field(default_factory=list)  # segments: grid lines
    boxes: list = field(default_factory=list)  # (polygon, colour): the interquartile boxes
    whiskers: list = field(default_factory=list)  # segments: whiskers, caps, medians (black)
    fliers: list = field(default_factory=list)  # (x, y): outliers
    dots: list = field(default_factory=list)  # (x, y, colour): every participant's value
    means: list = field(default_factory=list)  # (x, y)

    def draw(self, ax) -> None:
        """Add every collection to the figure-wide axes `ax` (grid under the boxes, whiskers
        under their translucent boxes, values and means on top, as with `Axes.boxplot`)."""
        ax.add_collection(LineCollection(self.grid, **GRID), autolim=False)
        ax.add_collection(
            LineCollection(self.whiskers, colors="black", linewidths=1.0, zorder=2), autolim=False
        )
        ax.add_collection(
            PolyCollection(
                [b for b, _ in self.boxes],
                facecolors=[c for _, c in self.boxes],
                edgecolors="black",
                linewidths=1.0,
                alpha=0.35,
                zorder=2,
            ),
            autolim=False,
        )
        ax.add_collection(
            LineCollection(self.frame, colors="black", linewidths=0.8, zorder=2.5), autolim=False
        )
        if self.fliers:
            ax.plot(
                *zip(*self.fliers, strict=True),
                linestyle="none",
                marker="o",
                markerfacecolor="none",
                markeredgecolor="grey",
                markersize=5,
                zorder=2,
            )
        if self.dots:
            x, y, colours = zip(*self.dots, strict=True)
            ax.scatter(x, y, s=9, c=colours, alpha=0.7, zorder=3, linewidths=0)
        if self.means:
            ax.plot(
                *zip(*self.means, strict=True),
                linestyle="none",
                marker="x",
                color="black",
                markersize=8,
                markeredgewidth=1.8,
                zorder=4,
            )


def _box_plot(marks: _Marks, x: float, half: float, stats: dict, to_y, colour: str) -> None:
    """One box plot at `x`, `half` inches each side, from `cbook.boxplot_stats` (box = IQR,
    line = median, whiskers to the last value within 1.5 IQR, caps half as wide as the box)."""
    q1, q3, med, low, high = (
        float(to_y(stats[k])) for k in ("q1", "q3", "med", "whislo", "whishi")
    )
    marks.boxes.append(([(x - half, q1), (x + half, q1), (x + half, q3), (x - half, q3)], colour))
    marks.whiskers += [
        [(x, q1), (x, low)],
        [(x, q3), (x, high)],
        [(x - half / 2, low), (x + half / 2, low)],
        [(x - half / 2, high), (x + half / 2, high)],
        [(x - half, med), (x + half, med)],
    ]
    marks.fliers += [(x, float(y)) for y in to_y(stats["fliers"])]


def _box_panel(
    ax,
    box: list[float],
    spec: MetricSpec,
    groups: list,
    title: str,
    size: float,
    rng: np.random.Generator,
    marks: _Marks,
) -> None:
    """One panel of Figs. 6-8 at `box` (inches) of the figure-wide axes `ax`, whose data units
    are inches: box plots, jittered values and means of `groups` [(condition, values)], the
    value axis of `spec.unit`, the title. Texts are drawn here, the rest gathered in `marks`."""
    x0, y0, width, height = box
    (lo, hi), ticks = _value_range(spec.unit, [v for _, v in groups])
    k = max(len(groups), 1)

    def to_x(position):  # box-plot positions 1..k, axis from 0.5 to k + 0.5
        return x0 + (np.asarray(position, dtype=float) - 0.5) * width / k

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
    for pos, (c, v), stats in zip(
        range(1, k + 1), groups, cbook.boxplot_stats([v for _, v in groups]), strict=False
    ):
        x = float(to_x(pos))
        _box_plot(marks, x, 0.55 / 2 * width / k, stats, to_y, COLOURS[c])
        marks.dots += [
            (float(a), float(b), COLOURS[c])
            for a, b in zip(to_x(pos + rng.uniform(-0.12, 0.12, len(v))), to_y(v), strict=True)
        ]
        marks.means.append((x, float(to_y(np.mean(v)))))
        marks.frame.append([(x, y0 - TICK), (x, y0)])
        ax.text(x, y0 - 2 * TICK, f"{NAMES[c]}\n(n={len(v)})", ha="center", va="top")
    ax.text(x0 + width / 2, y0 + height + 6 / 72, title, ha="center", va="baseline", fontsize=size)


def distribution_figure(
    participants: Sequence[dict],
    specs: Sequence[MetricSpec],
    stats: StudyStats,
    title: str,
    stem: Path,
    ncols: int = 4,
    mark: str = "",
) -> list[Path]:
    """Figs. 6-8: box plots by condition, means as crosses, p-values with stars. The panels are
    drawn on one figure-wide axes in inches (`_box_panel`), each kind of mark as one collection
    (`_Marks`): a matplotlib axes per panel, with its tick objects, and an artist per box
    part cost most of the figure's time."""
    rng = np.random.default_rng(0)
    size = 8.5
    titles = _panel_titles(specs, stats, size)
    with matplotlib.rc_context(RC):
        figsize, boxes = _panel_boxes(titles, min(ncols, len(specs)), size, bool(mark))
        fig = Figure(figsize=figsize)
        ax = _inch_axes(fig, figsize)
        marks = _Marks()
        for spec, box, panel_title in zip(specs, boxes, titles, strict=True):
            groups = [
                (c, clean(p.get(spec.column) for p in participants if p.get("condition") == c))
                for c in CONDITIONS
            ]
            _box_panel(
                ax, box, spec, [(c, v) for c, v in groups if len(v)], panel_title, size, rng, marks
            )
        marks.draw(ax)
        fig.suptitle(
            title + "  (x = mean; Mann-Whitney U: *** p<0.001, ** p<0.01, * p<0.05, ns)",
            fontsize=9.5,
            y=1 - 0.1 / figsize[1],
            va="top",
        )
        return _save(fig, stem, mark)


def _inch_axes(fig: Figure, figsize: tuple[float, float]):
    """An axes over the whole figure, without axis, whose data units are inches."""
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    ax.set_xlim(0, figsize[0])
    ax.set_ylim(0, figsize[1])
    return ax


def _survey_boxes(labels: list[str], n: int, mark: bool) -> tuple[tuple, list]:
    """(figure size, one bar-axes rectangle per survey item), in inches: the y tick labels
    measured, a title line above each item, the x axis, its label and the legend below."""
    left = 0.1 + _text_width(max(labels, key=lambda t: _text_width(t, 9)), 9) + TICKS
    bar_height, title = 0.8, 8.5 * LINE + 6 / 72 + 0.08
    legend = 2 * 7.5 * LINE + 7.5 * LINE + 0.2  # its title, one row of entries, the frame
    bottom = (MARK_HEIGHT if mark else 0.0) + legend + TICKS + 2 * 9 * LINE + 4 / 72 + 0.1
    top = 0.1 + 9.5 * LINE + 0.05
    width, height = 8.5, top + n * (title + bar_height) + bottom
    boxes = [
        [left, height - top - (k + 1) * (title + bar_height), width - left - 0.3, bar_height]
        for k in range(n)
    ]
    return (width, height), boxes


SURVEY_ROWS = (1.435, -0.435)
"""The bar axis of one Fig. 9 item from bottom to top, in rows (0 = EF at the top, 1 = NF): the
rows' bars (0.7 high) with matplotlib's 5% margins, inverted as `barh` plus `invert_yaxis`."""


def _survey_item(
    ax,
    box: list[float],
    shares: np.ndarray,
    labels: list[str],
    title: str,
    colours: list,
    last: bool,
    frame: list,
    bars: list,
) -> None:
    """One Fig. 9 item at `box` (inches) of the figure-wide axes `ax`: `shares` (condition,
    level) in % as 100% stacked bars with their values, the row labels, the title; the x tick
    labels and axis label when `last`. Frame and tick segments go to `frame`, the bars
    ((polygon, colour)) to `bars` (drawn as collections for the whole figure)."""
    x0, y0, width, height = box
    low, high = SURVEY_ROWS

    def to_y(row):
        return y0 + (low - row) / (low - high) * height

    lefts = np.cumsum(shares, axis=1) - shares
    for row in range(shares.shape[0]):
        bottom, top = to_y(row + 0.35), to_y(row - 0.35)
        for j, colour in enumerate(colours):
            left, right = (
                x0 + lefts[row, j] / 100 * width,
                x0 + (lefts[row, j] + shares[row, j]) / 100 * width,
            )
            bars.append(([(left, bottom), (right, bottom), (right, top), (left, top)], colour))
            if shares[row, j] >= 6:
                ax.text(
                    (left + right) / 2,
                    to_y(row),
                    f"{shares[row, j]:.0f}",
                    ha="center",
                    va="center",
                    fontsize=7,
                )
        frame.append([(x0 - TICK, to_y(row)), (x0, to_y(row))])
        ax.text(x0 - 2 * TICK, to_y(row), labels[row], ha="right", va="center_baseline")
    frame.append(
        [(x0, y0), (x0 + width, y0), (x0 + width, y0 + height), (x0, y0 + height), (x0, y0)]
    )
    for tick in range(0, 101, 20):
        x = x0 + tick / 100 * width
        frame.append([(x, y0 - TICK), (x, y0)])
        if last:
            ax.text(x, y0 - 2 * TICK, str(tick), ha="center", va="top")
    if last:
        ax.text(
            x0 + width / 2,
            y0 - (TICKS + 9 * LINE + 4 / 72),
            "Share of participants (%) giving each answer (1-7)",
            ha="center",
            va="top",
        )
    ax.text(x0, y0 + height + 6 / 72, title, ha="left", va="baseline", fontsize=8.5)


def survey_figure(
    participants: Sequence[dict],
    specs: Sequence[MetricSpec],
    stats: StudyStats,
    stem: Path,
    mark: str = "",
) -> list[Path]:
    """Fig. 9: distribution of the 1-7 answers per survey item and condition, drawn on one
    figure-wide axes in inches (`_survey_item`)."""
    levels = list(range(1, 8))
    cmap = matplotlib.colormaps["RdYlBu"]
    colours = [cmap(i / 6) for i in range(7)]
    notes = {row["metric"]: row["note"] for row in stats.mann_whitney}
    answers = [
        [
            clean(p.get(spec.column) for p in participants if p.get("condition") == c)
            for c in CONDITIONS
        ]
        for spec in specs
    ]
    labels = [
        [
            f"{NAMES[c]} (n={len(v)})" + (f"  mean {np.mean(v):.2f}" if len(v) else "")
            for c, v in zip(CONDITIONS, item, strict=True)
        ]
        for item in answers
    ]
    with matplotlib.rc_context(RC):
        figsize, boxes = _survey_boxes(
            [t for item in labels for t in item] or [""], max(len(specs), 1), bool(mark)
        )
        fig = Figure(figsize=figsize)
        ax = _inch_axes(fig, figsize)
        frame: list = []
        bars: list = []
        for k, (spec, box, item, item_labels) in enumerate(
            zip(specs, boxes, answers, labels, strict=True)
        ):
            shares = np.array(
                [
                    [float(np.mean(v == level)) * 100 if len(v) else 0.0 for level in levels]
                    for v in item
                ]
            )  # (condition, level) %
            p_text = _p_text(stats.mwu_p(spec.column), notes.get(spec.column, ""))
            title = f"{_shown(spec.label)}   {p_text}"
            _survey_item(
                ax, box, shares, item_labels, title, colours, k == len(specs) - 1, frame, bars
            )
        ax.add_collection(
            PolyCollection(
                [b for b, _ in bars],
                facecolors=[c for _, c in bars],
                edgecolors="white",
                linewidths=1.0,
            ),
            autolim=False,
        )
        ax.add_collection(
            LineCollection(frame, colors="black", linewidths=0.8, zorder=2.5), autolim=False
        )
        handles = [
            Patch(facecolor=colour, edgecolor="white", label=str(level))
            for level, colour in zip(levels, colours, strict=True)
        ]
        fig.legend(
            handles=handles,
            loc="lower center",
            ncols=7,
            fontsize=7.5,
            title="answer",
            bbox_to_anchor=(0.5, ((MARK_HEIGHT if mark else 0.0) + 0.05) / figsize[1]),
        )
        fig.suptitle(
            "Survey answers by condition (R: reverse scale, higher = more demanding)",
            fontsize=9.5,
            y=1 - 0.1 / figsize[1],
            va="top",
        )
        return _save(fig, stem, mark)


FIGURES = (
    ("fig5_performance", "Fig. 5: robot performance against number of demonstrations"),
    ("fig6_performance_metrics", "Fig. 6: performance metrics by condition"),
    ("fig7_prediction_accuracy", "Fig. 7: prediction accuracy by condition"),
    ("fig8_certainty_time", "Fig. 8: prediction certainty and time by condition"),
    ("fig9_survey", "Fig. 9: survey answers by condition"),
)


def _draw(drawing: tuple) -> list[Path]:
    """Run one (function, args, kwargs) drawing; a worker process's task."""
    function, args, kwargs = drawing
    return function(*args, **kwargs)


def _draw_all(drawings: list[tuple], jobs: int) -> list[list[Path]]:
    """Every drawing's files, in order; `jobs` > 1 draws them in that many forked processes
    (each figure is independent; fork shares the loaded modules, so nothing is imported again).
    Without fork (not Linux) they are drawn here, one after the other."""
    jobs = min(jobs, len(drawings))
    if jobs < 2 or not sys.platform.startswith("linux"):
        return [_draw(d) for d in drawings]
    with ProcessPoolExecutor(
        max_workers=jobs, mp_context=multiprocessing.get_context("fork")
    ) as pool:
        return list(pool.map(_draw, drawings))


def metric_panels(specs: Sequence[MetricSpec]) -> dict[str, tuple[list[MetricSpec], str]]:
    """Figs. 6-8: figure name -> (its metrics of `specs`, its title)."""
    group = {
        g: [s for s in specs if s.group == g]
        for g in ("performance", "accuracy", "certainty", "time")
    }
    time_specs = [s for s in group["time"] if s.column.endswith(("initial_time_s", "final_time_s"))]
    return {
        "fig6_performance_metrics": (group["performance"], "Performance metrics (H1, H2)"),
        "fig7_prediction_accuracy": (group["accuracy"], "Prediction accuracy (H3)"),
        "fig8_certainty_time": (
            group["certainty"] + time_specs,
            "Prediction certainty (H4) and time",
        ),
    }


def simulated_mark(selection: Selection) -> str:
    """The corner mark of a figure of simulated participants ("" for human data)."""
    return (
        f"SIMULATED DATA: {len(selection.simulated)} of {len(selection.included)} "
        "participants simulated; times simulated"
        if selection.simulated
        else ""
    )


def write_figures(
    folder: Path,
    selection: Selection,
    stats: StudyStats,
    specs: Sequence[MetricSpec],
    threshold: float | None = None,
    jobs: int = 1,
) -> list[tuple[str, str, list[Path]]]:
    """Draw every figure into `folder` (over `jobs` processes, see `_draw_all`); returns
    (name, caption, [png, svg]) per figure, in the order of `FIGURES`."""
    folder.mkdir(parents=True, exist_ok=True)
    participants = [i.usable_summary.metrics for i in selection.included]
    survey_specs = [s for s in specs if s.group == "perception" and s.column != "perception_mean"]
    mark = simulated_mark(selection)
    captions = {k: v + (" (simulated data)" if mark else "") for k, v in FIGURES}
    panels = metric_panels(specs)
    drawings: dict[str, tuple[Callable[..., list[Path]], tuple[Any, ...], dict[str, Any]]] = {
        "fig5_performance": (
            performance_figure,
            (selection, folder / "fig5_performance", threshold, mark),
            {},
        ),
        "fig9_survey": (
            survey_figure,
            (participants, survey_specs, stats, folder / "fig9_survey", mark),
            {},
        ),
    }
    for name, (panel_specs, title) in panels.items():
        drawings[name] = (
            distribution_figure,
            (participants, panel_specs, stats, title, folder / name),
            {"mark": mark},
        )
    names = [name for name, _ in FIGURES]
    return [
        (name, captions[name], files)
        for name, files in zip(names, _draw_all([drawings[n] for n in names], jobs), strict=True)
    ]
