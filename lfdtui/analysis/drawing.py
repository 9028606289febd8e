"""The figures drawn beside the rest of an analysis.

`FigureDrawer(jobs)` with ``jobs`` >= 2 forks one process at once, before the logs are read;
it imports matplotlib and the figure code (about half a second of CPU) while the caller
reads and checks the logs. `FigureDrawer.draw` sends it what the figures show and returns at
once; that process then draws the five figures in ``jobs`` processes forked from it (they
share the loaded modules, see `figures.write_figures`) while the caller writes the tables,
and the function `draw` returned waits for them. With ``jobs`` = 1, or without fork (not Linux), the
figures are drawn in the caller's process when their result is asked for.

This module imports no matplotlib: a caller that draws through the figure process never
loads it.
"""

from __future__ import annotations

import multiprocessing
import sys
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Callable, Sequence

from lfdtui.analysis.metrics import MetricSpec, Selection
from lfdtui.analysis.stats import StudyStats

Drawn = list[tuple[str, str, list[Path]]]
"""(name, caption, [png, svg]) per figure, as `figures.write_figures` returns them."""


def _import_figures() -> None:
    """The figure process's first task: load matplotlib and the figure code, once for the
    processes it forks."""
    from lfdtui.analysis.figures import prepare

    prepare()


def _write_figures(folder: Path, selection: Selection, stats: StudyStats,
                   specs: Sequence[MetricSpec], threshold: float | None, jobs: int) -> Drawn:
    from lfdtui.analysis.figures import write_figures

    return write_figures(folder, selection, stats, specs, threshold, jobs=jobs)


def figure_view(selection: Selection) -> Selection:
    """`selection` with only what the figures read (each analysed participant's metrics and
    sets): the tidy rows and events are not copied to the figure process."""
    included = [replace(item, summary=replace(item.summary, predictions=[], demonstrations=[],
                                              events=[]))
                for item in selection.included]
    return replace(selection, included=included, excluded=[], declined=[])


class FigureDrawer:
    """Draws the figures in a process started at construction (``jobs`` >= 2, Linux), or in
    this one (module docstring). Use as a context manager: leaving it stops the process."""

    def __init__(self, jobs: int):
        self.jobs = jobs
        self._pool: ProcessPoolExecutor | None = None
        if jobs >= 2 and sys.platform.startswith("linux"):
            self._pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork"))
            self._pool.submit(_import_figures)       # forks now; imports while the logs are read

    def draw(self, folder: Path, selection: Selection, stats: StudyStats,
             specs: Sequence[MetricSpec], threshold: float | None) -> Callable[[], Drawn]:
        """Start drawing every figure of `selection` into `folder`; returns the function that
        waits for them (and draws them, without a figure process)."""
        args = (folder, figure_view(selection), stats, specs, threshold, self.jobs)
        if self._pool is None:
            return lambda: _write_figures(*args)
        future: Future = self._pool.submit(_write_figures, *args)
        return future.result

    def __enter__(self) -> "FigureDrawer":
        return self

    def __exit__(self, *exc_info) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
