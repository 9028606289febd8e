"""Figures in the style of the paper's Figs. 5-9, drawn with matplotlib's Agg canvas (no
pyplot, no display needed) and saved as PNG and SVG.

* Fig. 5 (``fig5_performance``): each participant's robot performance against the number of
  demonstrations (one line per participant, EF blue, NF orange); the shaded band is, at each
  number of demonstrations, the range (min-max) over that condition's participants who gave
  that many; the end marker is ``+`` when the participant reached the performance threshold
  (completed the teaching task) and ``x`` when they stopped without reaching it (end markers
  are nudged sideways, EF left and NF right, so that coinciding ends stay visible).
* Figs. 6-8 (``fig6_performance_metrics``, ``fig7_prediction_accuracy``,
  ``fig8_certainty_time``): per-metric box plots by condition (box = IQR, line = median,
  whiskers 1.5 IQR, open circles = outliers), every participant as a jittered dot, the mean
  as a black cross, and the Mann-Whitney p-value with stars above each panel.
* Fig. 9 (``fig9_survey``): the distribution of the answers (1-7) to each survey item per
  condition as 100% stacked bars, with the mean and the Mann-Whitney p-value. Reverse-scale
  items (Q4 mental demand) are shown raw and marked (R), as in the paper.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from lfdtui.analysis.metrics import CONDITIONS, MetricSpec, Selection
from lfdtui.analysis.stats import StudyStats, clean, stars

COLOURS = {"ef": "#1f77b4", "nf": "#ff7f0e"}
NAMES = {"ef": "EF", "nf": "NF"}
RC = {"svg.hashsalt": "lfdtui", "svg.fonttype": "path", "font.size": 9}


def _save(fig: Figure, stem: Path, mark: str = "") -> list[Path]:
    """Save PNG and SVG; `mark` (e.g. "SIMULATED DATA") is written in the bottom-left corner."""
    if mark:
        fig.text(0.005, 0.005, mark, ha="left", va="bottom", fontsize=7, color="#b00000")
    FigureCanvasAgg(fig)
    png, svg = stem.with_suffix(".png"), stem.with_suffix(".svg")
    fig.savefig(png, dpi=150, metadata={"Software": None})
    fig.savefig(svg, metadata={"Date": None, "Creator": None})
    return [png, svg]


def _p_text(p: float, note: str = "") -> str:
    if p is None or (isinstance(p, float) and math.isnan(p)):
        return "no test" if note else "n/a"
    text = "p < 0.001" if p < 0.001 else f"p = {p:.3f}"
    return f"{text} {stars(p)}"


def performance_figure(selection: Selection, stem: Path, threshold: float | None = None,
                       mark: str = "") -> list[Path]:
    """Fig. 5: performance against the number of demonstrations."""
    with matplotlib.rc_context(RC):
        fig = Figure(figsize=(7.5, 4.5), layout="constrained")
        ax = fig.add_subplot()
        all_x = [s["demonstrations"] for i in selection.included for s in i.summary.sets]
        dodge = 0.012 * (max(all_x) if all_x else 1)
        for offset, condition in zip((-dodge, dodge), CONDITIONS):
            people = [i.summary for i in selection.included if i.condition == condition]
            colour = COLOURS[condition]
            by_x: dict[int, list[float]] = {}
            for summary in people:
                xs = [s["demonstrations"] for s in summary.sets]
                ys = [s["performance"] for s in summary.sets]
                for x, y in zip(xs, ys):
                    by_x.setdefault(x, []).append(y)
                if not xs:
                    continue
                ax.plot(xs, ys, color=colour, alpha=0.55, linewidth=1.0, marker="o", markersize=2.5)
                reached = summary.metrics.get("reached_threshold")
                ax.plot(xs[-1] + offset, ys[-1], linestyle="none", color=colour,
                        marker="P" if reached else "X", markersize=8, markeredgecolor="black",
                        markeredgewidth=0.5)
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
                markersize=8, label="ended: threshold reached")
        ax.plot([], [], linestyle="none", marker="X", color="white", markeredgecolor="black",
                markersize=8, label="ended: not reached")
        ax.set_xlabel("Number of demonstrations")
        ax.set_ylabel("Robot performance (%)")
        ax.set_ylim(-2, 102)
        ax.set_xlim(left=0)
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
            unit = f" ({spec.unit})" if spec.unit else ""
            ax.set_title(f"{spec.label}{unit}\n{_p_text(stats.mwu_p(spec.column), notes.get(spec.column, ''))}",
                         fontsize=8.5)
            ax.grid(True, axis="y", alpha=0.3)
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
        axes = np.atleast_1d(fig.subplots(n, 1, squeeze=False)).ravel()
        for ax, spec in zip(axes, specs):
            labels = []
            for row, condition in enumerate(CONDITIONS):
                values = clean(p.get(spec.column) for p in participants if p.get("condition") == condition)
                labels.append(f"{NAMES[condition]} (n={len(values)})"
                              + (f"  mean {np.mean(values):.2f}" if len(values) else ""))
                left = 0.0
                for level, colour in zip(levels, colours):
                    share = float(np.mean(values == level)) * 100 if len(values) else 0.0
                    ax.barh(row, share, left=left, color=colour, edgecolor="white", height=0.7,
                            label=str(level) if row == 0 else None)
                    if share >= 6:
                        ax.text(left + share / 2, row, f"{share:.0f}", ha="center", va="center", fontsize=7)
                    left += share
            ax.set_yticks(range(len(CONDITIONS)), labels)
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


def write_figures(folder: Path, selection: Selection, stats: StudyStats,
                  specs: Sequence[MetricSpec], threshold: float | None = None) -> list[tuple[str, str, list[Path]]]:
    """Draw every figure into `folder`; returns (name, caption, [png, svg]) per figure."""
    folder.mkdir(parents=True, exist_ok=True)
    participants = [i.summary.metrics for i in selection.included]
    group = {g: [s for s in specs if s.group == g] for g in
             ("performance", "accuracy", "certainty", "time", "perception")}
    time_specs = [s for s in group["time"] if s.column.endswith(("initial_time_s", "final_time_s"))]
    survey_specs = [s for s in group["perception"] if s.column != "perception_mean"]
    out = []
    mark = (f"SIMULATED DATA: {len(selection.simulated)} of {len(selection.included)} "
            "participants simulated; times simulated" if selection.simulated else "")
    captions = {k: v + (" (simulated data)" if mark else "") for k, v in FIGURES}
    out.append(("fig5_performance", captions["fig5_performance"],
                performance_figure(selection, folder / "fig5_performance", threshold, mark)))
    out.append(("fig6_performance_metrics", captions["fig6_performance_metrics"],
                distribution_figure(participants, group["performance"], stats,
                                    "Performance metrics (H1, H2)", folder / "fig6_performance_metrics",
                                    mark=mark)))
    out.append(("fig7_prediction_accuracy", captions["fig7_prediction_accuracy"],
                distribution_figure(participants, group["accuracy"], stats,
                                    "Prediction accuracy (H3)", folder / "fig7_prediction_accuracy",
                                    mark=mark)))
    out.append(("fig8_certainty_time", captions["fig8_certainty_time"],
                distribution_figure(participants, group["certainty"] + time_specs, stats,
                                    "Prediction certainty (H4) and time", folder / "fig8_certainty_time",
                                    mark=mark)))
    out.append(("fig9_survey", captions["fig9_survey"],
                survey_figure(participants, survey_specs, stats, folder / "fig9_survey", mark)))
    return out
