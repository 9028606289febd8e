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

Speed: each figure is laid out once (constrained layout, for the PNG) and the SVG reuses that
layout; titles have a fixed position (automatic placement measures every tick label again);
SVG text is kept as text (``svg.fonttype: none``: smaller, faster and editable). The five
figures are independent: `write_figures` draws them in parallel processes when asked to.
"""

from __future__ import annotations

import math
import multiprocessing
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Sequence

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator, MultipleLocator

from lfdtui.analysis.metrics import MetricSpec, Selection
from lfdtui.analysis.stats import StudyStats, clean, stars
from lfdtui.study.vocab import CONDITIONS, Condition

COLOURS = {Condition.EF: "#1f77b4", Condition.NF: "#ff7f0e"}
NAMES = {c: c.upper() for c in Condition}
RC = {"svg.hashsalt": "lfdtui", "svg.fonttype": "none", "font.size": 9,
      "axes.titley": 1.0}   # a fixed title position: automatic placement measures every tick label again


def _save(fig: Figure, stem: Path, mark: str = "") -> list[Path]:
    """PNG (150 dpi) then SVG; the layout is computed once, for the PNG, and kept for the SVG.
    `mark` (e.g. "SIMULATED DATA") is written in the bottom-left corner."""
    if mark:
        fig.text(0.005, 0.005, mark, ha="left", va="bottom", fontsize=7, color="#b00000")
    FigureCanvasAgg(fig)
    png, svg = stem.with_suffix(".png"), stem.with_suffix(".svg")
    fig.savefig(png, dpi=150, metadata={"Software": None})
    fig.set_layout_engine("none")
    fig.savefig(svg, metadata={"Date": None, "Creator": None})
    return [png, svg]


BOUNDED_UNITS = {"%": (0.0, 100.0), "0-5": (0.0, 5.0), "1-7": (1.0, 7.0)}
"""Units whose values cannot leave these bounds: their axes stay inside them."""
FULL_SCALE_UNITS = {"0-5", "1-7"}
"""Short answer scales: always drawn whole, so that panels side by side compare."""
COUNT_UNITS = {"0-5", "demos", "sets"}
"""Units that count things: integer ticks (and the answer scales' points)."""
NON_NEGATIVE_UNITS = {"s", "demos", "sets", "%/demo"}


def _value_axis(ax, unit: str, values: Sequence[np.ndarray]) -> None:
    """Limit the value axis to the data range (with a margin) but never past the unit's bounds,
    so that no tick shows an impossible value; integer ticks for counts."""
    low, high = BOUNDED_UNITS.get(unit, (0.0 if unit in NON_NEGATIVE_UNITS else -math.inf, math.inf))
    data = np.concatenate([np.asarray(v, dtype=float) for v in values]) if values else np.array([])
    if unit in FULL_SCALE_UNITS:
        data = np.array([low, high])
    if len(data):
        lo, hi = float(data.min()), float(data.max())
        pad = 0.08 * (hi - lo or max(abs(hi), 1.0))
        if math.isfinite(high - low) and unit not in FULL_SCALE_UNITS:
            pad = max(pad, 0.1 * (high - low))    # all at 100%: 90-100, not 99.2-100
        if unit in COUNT_UNITS:
            pad = max(pad, 1.0)                   # at least the neighbouring whole numbers
        lo, hi = max(low, lo - pad), min(high, hi + pad)
        margin = 0.03 * (hi - lo)   # room for markers drawn on a bound, beyond any tick
        ax.set_ylim(lo - margin, hi + margin)
    if unit in FULL_SCALE_UNITS:
        ax.set_yticks(np.arange(low, high + 1))
        return
    ax.yaxis.set_major_locator(MaxNLocator(nbins=6, steps=[1, 2, 5, 10],
                                           integer=unit in COUNT_UNITS))
    ax.set_yticks([t for t in ax.get_yticks() if low - 1e-9 <= t <= high + 1e-9
                   and ax.get_ylim()[0] <= t <= ax.get_ylim()[1]])


def _p_text(p: float, note: str = "") -> str:
    if p is None or (isinstance(p, float) and math.isnan(p)):
        return "no test" if note else "n/a"
    text = "p < 0.001" if p < 0.001 else f"p = {p:.3f}"
    return f"{text} {stars(p)}"


def _spread_ends(ends: list[tuple[float, float, bool]], side: int, dodge: float,
                 gap: float) -> list[tuple[float, float, bool]]:
    """End markers (x, y, reached) moved sideways (side -1: left, +1: right) so that ends at the
    same point sit in a row, each visible, within less than half the gap between sets."""
    groups: dict[tuple[float, float], list[bool]] = {}
    for x, y, reached in ends:
        groups.setdefault((x, round(y, 6)), []).append(reached)
    out = []
    for (x, y), flags in groups.items():
        step = min(1.6 * dodge, max(0.46 * gap - dodge, 0.0) / max(len(flags) - 1, 1))
        out.extend((x + side * (dodge + k * step), y, reached)
                   for k, reached in enumerate(sorted(flags, reverse=True)))
    return out


def _count_labels(ax, ends: list[tuple[float, float, bool]], side: int, dodge: float, gap: float,
                  colour: str) -> None:
    """'n' above each row of 3 or more coinciding end markers, so rows are counted at a glance."""
    groups: dict[tuple[float, float], int] = {}
    for x, y, _ in ends:
        groups[(x, round(y, 6))] = groups.get((x, round(y, 6)), 0) + 1
    for (x, y), count in groups.items():
        if count >= 3:
            width = min(1.6 * dodge * (count - 1), max(0.46 * gap - dodge, 0.0))
            ax.annotate(str(count), (x + side * (dodge + width / 2), y), xytext=(0, 6),
                        textcoords="offset points", ha="center", va="bottom", fontsize=7,
                        color=colour, annotation_clip=False)


def performance_figure(selection: Selection, stem: Path, threshold: float | None = None,
                       mark: str = "") -> list[Path]:
    """Fig. 5: performance against the number of demonstrations."""
    with matplotlib.rc_context(RC):
        fig = Figure(figsize=(7.5, 4.5), layout="constrained")
        ax = fig.add_subplot()
        all_x = sorted({s["demonstrations"] for i in selection.included for s in i.summary.sets})
        dodge = 0.012 * (max(all_x) if all_x else 1)
        gap = min(np.diff(all_x)) if len(all_x) > 1 else 5.0
        for side, condition in zip((-1, 1), CONDITIONS):
            people = [i.summary for i in selection.included if i.condition == condition]
            colour = COLOURS[condition]
            by_x: dict[int, list[float]] = {}
            ends = []
            for summary in people:
                xs = [s["demonstrations"] for s in summary.sets]
                ys = [s["performance"] for s in summary.sets]
                for x, y in zip(xs, ys):
                    by_x.setdefault(x, []).append(y)
                if not xs:
                    continue
                ax.plot(xs, ys, color=colour, alpha=0.55, linewidth=1.0, marker="o", markersize=2.5)
                ends.append((xs[-1], ys[-1], bool(summary.metrics.get("reached_threshold"))))
            for reached in (True, False):
                spread = [(x, y) for x, y, r in _spread_ends(ends, side, dodge, gap) if r == reached]
                if spread:
                    ax.plot(*zip(*spread), linestyle="none", color=colour, marker="P" if reached else "X",
                            markersize=6.5, markeredgecolor="black", markeredgewidth=0.5, zorder=4,
                            clip_on=False)
            _count_labels(ax, ends, side, dodge, gap, colour)
            if by_x:
                xs = sorted(by_x)
                ax.fill_between(xs, [min(by_x[x]) for x in xs], [max(by_x[x]) for x in xs],
                                color=colour, alpha=0.15, linewidth=0)
                ax.plot([], [], color=colour, linewidth=2,
                        label=f"{NAMES[condition]} (n={len(people)})")
        if threshold is not None:
            ax.axhline(threshold, color="grey", linestyle="--", linewidth=0.8)
            ax.plot([], [], color="grey", linestyle="--", linewidth=0.8, label=f"threshold {threshold:g}%")
        ax.plot([], [], linestyle="none", marker="P", color="white", markeredgecolor="black",
                markersize=7, label="ended: threshold reached")
        ax.plot([], [], linestyle="none", marker="X", color="white", markeredgecolor="black",
                markersize=7, label="ended: not reached")
        ax.set_xlabel("Number of demonstrations (end markers: equal ends side by side, EF left, NF right,"
                      " with their count)")
        ax.set_ylabel("Robot performance (%)")
        ax.set_ylim(-2, 105)
        ax.set_yticks(range(0, 101, 20))
        ax.set_xlim(left=0)
        ax.xaxis.set_major_locator(MultipleLocator(gap * max(1, math.ceil(len(all_x) / 12)))
                                   if all_x else MaxNLocator(integer=True))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
        ax.set_title("Robot performance against number of demonstrations (shaded: range per condition)")
        return _save(fig, stem, mark)


def distribution_figure(participants: Sequence[dict], specs: Sequence[MetricSpec], stats: StudyStats,
                        title: str, stem: Path, ncols: int = 4, mark: str = "") -> list[Path]:
    """Figs. 6-8: box plots by condition, means as crosses, p-values with stars."""
    rng = np.random.default_rng(0)
    n = len(specs)
    ncols = min(ncols, n)
    nrows = math.ceil(n / ncols)
    notes = {row["metric"]: row["note"] for row in stats.mann_whitney}
    with matplotlib.rc_context(RC):
        fig = Figure(figsize=(2.3 * ncols + 0.5, 2.9 * nrows + 0.4), layout="constrained")
        axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
        for ax, spec in zip(axes, specs):
            groups = [(c, clean(p.get(spec.column) for p in participants if p.get("condition") == c))
                      for c in CONDITIONS]
            groups = [(c, v) for c, v in groups if len(v)]
            positions = list(range(1, len(groups) + 1))
            if groups:
                box = ax.boxplot([v for _, v in groups], positions=positions, widths=0.55,
                                 patch_artist=True, showfliers=True,
                                 flierprops={"marker": "o", "markerfacecolor": "none",
                                             "markeredgecolor": "grey", "markersize": 5},
                                 medianprops={"color": "black"})
                for patch, (c, _) in zip(box["boxes"], groups):
                    patch.set_facecolor(COLOURS[c])
                    patch.set_alpha(0.35)
                for pos, (c, v) in zip(positions, groups):
                    ax.scatter(pos + rng.uniform(-0.12, 0.12, len(v)), v, s=9, color=COLOURS[c],
                               alpha=0.7, zorder=3, linewidths=0)
                    ax.plot(pos, float(np.mean(v)), marker="x", color="black", markersize=8,
                            markeredgewidth=1.8, zorder=4)
                ax.set_xticks(positions, [f"{NAMES[c]}\n(n={len(v)})" for c, v in groups])
            else:
                ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
                ax.set_xticks([])
            _value_axis(ax, spec.unit, [v for _, v in groups])
            unit = f" ({spec.unit})" if spec.unit else ""
            ax.set_title(f"{spec.label}{unit}\n{_p_text(stats.mwu_p(spec.column), notes.get(spec.column, ''))}",
                         fontsize=8.5)
            ax.grid(True, axis="y", alpha=0.3)
            ax.xaxis.set_label_coords(0.5, 0.0)     # no axis labels: skip placing them
            ax.yaxis.set_label_coords(0.0, 0.5)
        for ax in axes[n:]:
            ax.set_visible(False)
        fig.suptitle(title + "  (x = mean; Mann-Whitney U: *** p<0.001, ** p<0.01, * p<0.05, ns)",
                     fontsize=9.5)
        return _save(fig, stem, mark)


def survey_figure(participants: Sequence[dict], specs: Sequence[MetricSpec], stats: StudyStats,
                  stem: Path, mark: str = "") -> list[Path]:
    """Fig. 9: distribution of the 1-7 answers per survey item and condition."""
    levels = list(range(1, 8))
    cmap = matplotlib.colormaps["RdYlBu"]
    colours = [cmap(i / 6) for i in range(7)]
    n = max(len(specs), 1)
    notes = {row["metric"]: row["note"] for row in stats.mann_whitney}
    with matplotlib.rc_context(RC):
        fig = Figure(figsize=(8.5, 1.25 * n + 1.4), layout="constrained")
        axes = np.atleast_1d(fig.subplots(n, 1, squeeze=False, sharex=True)).ravel()
        rows = np.arange(len(CONDITIONS))
        for ax, spec in zip(axes, specs):
            answers = [clean(p.get(spec.column) for p in participants if p.get("condition") == c)
                       for c in CONDITIONS]
            shares = np.array([[float(np.mean(v == level)) * 100 if len(v) else 0.0 for level in levels]
                               for v in answers])                       # (condition, level) %
            lefts = np.cumsum(shares, axis=1) - shares
            for j, (level, colour) in enumerate(zip(levels, colours)):
                ax.barh(rows, shares[:, j], left=lefts[:, j], color=colour, edgecolor="white",
                        height=0.7, label=str(level))
            for row, j in zip(*np.nonzero(shares >= 6)):
                ax.text(lefts[row, j] + shares[row, j] / 2, row, f"{shares[row, j]:.0f}",
                        ha="center", va="center", fontsize=7)
            labels = [f"{NAMES[c]} (n={len(v)})" + (f"  mean {np.mean(v):.2f}" if len(v) else "")
                      for c, v in zip(CONDITIONS, answers)]
            ax.set_yticks(rows, labels)
            ax.invert_yaxis()
            ax.set_xlim(0, 100)
            ax.set_title(f"{spec.label}   {_p_text(stats.mwu_p(spec.column), notes.get(spec.column, ''))}",
                         fontsize=8.5, loc="left")
        axes[-1].set_xlabel("Share of participants (%) giving each answer (1-7)")
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=7, fontsize=7.5, title="answer")
        fig.suptitle("Survey answers by condition (R: reverse scale, higher = more demanding)", fontsize=9.5)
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
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("fork")) as pool:
        return list(pool.map(_draw, drawings))


def write_figures(folder: Path, selection: Selection, stats: StudyStats,
                  specs: Sequence[MetricSpec], threshold: float | None = None,
                  jobs: int = 1) -> list[tuple[str, str, list[Path]]]:
    """Draw every figure into `folder` (over `jobs` processes, see `_draw_all`); returns
    (name, caption, [png, svg]) per figure, in the order of `FIGURES`."""
    folder.mkdir(parents=True, exist_ok=True)
    participants = [i.summary.metrics for i in selection.included]
    group = {g: [s for s in specs if s.group == g] for g in
             ("performance", "accuracy", "certainty", "time", "perception")}
    time_specs = [s for s in group["time"] if s.column.endswith(("initial_time_s", "final_time_s"))]
    survey_specs = [s for s in group["perception"] if s.column != "perception_mean"]
    mark = (f"SIMULATED DATA: {len(selection.simulated)} of {len(selection.included)} "
            "participants simulated; times simulated" if selection.simulated else "")
    captions = {k: v + (" (simulated data)" if mark else "") for k, v in FIGURES}
    panels = {"fig6_performance_metrics": (group["performance"], "Performance metrics (H1, H2)"),
              "fig7_prediction_accuracy": (group["accuracy"], "Prediction accuracy (H3)"),
              "fig8_certainty_time": (group["certainty"] + time_specs,
                                      "Prediction certainty (H4) and time")}
    drawings = {"fig5_performance": (performance_figure,
                                     (selection, folder / "fig5_performance", threshold, mark), {}),
                "fig9_survey": (survey_figure, (participants, survey_specs, stats,
                                                folder / "fig9_survey", mark), {})}
    for name, (panel_specs, title) in panels.items():
        drawings[name] = (distribution_figure, (participants, panel_specs, stats, title, folder / name),
                          {"mark": mark})
    names = [name for name, _ in FIGURES]
    return [(name, captions[name], files)
            for name, files in zip(names, _draw_all([drawings[n] for n in names], jobs))]
