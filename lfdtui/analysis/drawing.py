"""The figures drawn beside the rest of an analysis.

`FigureDrawer(jobs)` with ``jobs`` >= 2 forks one process at once, before the logs are read;
it imports matplotlib and the figure code (about half a second of CPU) while the caller
reads and checks the logs. `FigureDrawer.draw` sends it what the figures show and returns at
once; that process then draws the five figures in ``jobs`` processes forked from it (they
share the loaded modules, see `figures.write_figures`) while the caller writes the tables,
and the function `draw` returned waits for them. The two talk over a pipe: no thread runs in
the caller (a later fork there, e.g. to read many logs in parallel, copies no running
thread). With ``jobs`` = 1, or without fork (not Linux), the figures are drawn in the
caller's process when their result is asked for.

This module imports no matplotlib: a caller that draws through the figure process never
loads it.
"""

from __future__ import annotations

import multiprocessing
import sys
from collections.abc import Callable, Sequence
from dataclasses import replace
from multiprocessing.connection import Connection
from pathlib import Path

from lfdtui.analysis.metrics import MetricSpec, Selection
from lfdtui.analysis.stats import StudyStats

Drawn = list[tuple[str, str, list[Path]]]
"""(name, caption, [png, svg]) per figure, as `figures.write_figures` returns them."""


def _import_figures() -> None:
    """The figure process's first task: load matplotlib and the figure code, once for the
    processes it forks."""
    from lfdtui.analysis.figures import prepare

    prepare()


def _serve(connection: Connection, callers_end: Connection) -> None:
    """The figure process: import, then draw what arrives and send back ("drawn", files) or
    ("failed", the exception); nothing arrives when the analysis ends without figures. The
    copy of the caller's end of the pipe is closed first, so that the caller closing its end
    ends the wait."""
    callers_end.close()
    _import_figures()
    try:
        args = connection.recv()
    except EOFError:
        return
    outcome: tuple[str, object]
    try:
        outcome = ("drawn", _write_figures(*args))
    except Exception as error:  # noqa: BLE001 - raised again in the caller
        outcome = ("failed", error)
    try:
        connection.send(outcome)
    except OSError:  # the caller failed and left before waiting
        pass


def _write_figures(
    folder: Path,
    selection: Selection,
    stats: StudyStats,
    specs: Sequence[MetricSpec],
    threshold: float | None,
    jobs: int,
) -> Drawn:
    if stats.design is not None:  # a study whose arms are not EF and NF
        from lfdtui.analysis.design_figures import write_design_figures

        return write_design_figures(folder, selection, stats, specs, jobs=jobs)
    from lfdtui.analysis.figures import write_figures

    return write_figures(folder, selection, stats, specs, threshold, jobs=jobs)


def figure_view(selection: Selection) -> Selection:
    """`selection` with only what the figures read (each analysed participant's metrics and
    sets): the tidy rows and events are not copied to the figure process."""
    included = [
        replace(
            item, summary=replace(item.usable_summary, predictions=[], demonstrations=[], events=[])
        )
        for item in selection.included
    ]
    return replace(selection, included=included, excluded=[], declined=[])


class FigureDrawer:
    """Draws the figures in a process started at construction (``jobs`` >= 2, Linux), or in
    this one (module docstring). Use as a context manager: leaving it stops the process."""

    def __init__(self, jobs: int):
        self.jobs = jobs
        self._connection: Connection | None = None
        self._process = None
        if jobs >= 2 and sys.platform.startswith("linux"):
            context = multiprocessing.get_context("fork")
            self._connection, theirs = context.Pipe()
            self._process = context.Process(
                target=_serve, args=(theirs, self._connection), name="lfdtui-figures"
            )
            self._process.start()  # imports while the logs are read
            theirs.close()

    def draw(
        self,
        folder: Path,
        selection: Selection,
        stats: StudyStats,
        specs: Sequence[MetricSpec],
        threshold: float | None,
    ) -> Callable[[], Drawn]:
        """Start drawing every figure of `selection` into `folder`; returns the function that
        waits for them (and draws them, without a figure process)."""
        args = (folder, figure_view(selection), stats, specs, threshold, self.jobs)
        if self._connection is None:
            return lambda: _write_figures(*args)
        self._connection.send(args)
        return self._result

    def _result(self) -> Drawn:
        assert self._connection is not None, "(only with a figure process)"
        try:
            outcome, value = self._connection.recv()
        except EOFError:
            raise RuntimeError("the figure process ended without sending the figures") from None
        if outcome == "failed":
            raise value
        return value

    def __enter__(self) -> FigureDrawer:
        return self

    def __exit__(self, *exc_info) -> None:
        if self._process is not None:
            assert self._connection is not None  # (made with the process)
            self._connection.close()  # a process still waiting for work ends
            self._process.join()
