"""The figure process of `analyze` (lfdtui.analysis.drawing): it ends when the analysis ends
without figures, a failure in it is raised in the caller, and it is sent only what the
figures read."""

from __future__ import annotations

import sys

import pytest

from lfdtui.analysis.drawing import FigureDrawer, figure_view
from lfdtui.analysis.metrics import LoadedSession, Selection, SessionSummary
from lfdtui.analysis.stats import StudyStats

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="the figure process needs fork"
)


def test_leaving_without_figures_ends_the_figure_process():
    with FigureDrawer(2) as drawer:
        assert drawer._process.is_alive()
    assert not drawer._process.is_alive() and drawer._process.exitcode == 0


def test_a_failure_in_the_figure_process_is_raised_in_the_caller(tmp_path):
    not_a_folder = tmp_path / "figures"
    not_a_folder.write_text("a file where the figures' folder should be", encoding="utf-8")
    with FigureDrawer(2) as drawer:
        wait = drawer.draw(not_a_folder, Selection([], [], [], []), StudyStats(), [], None)
        with pytest.raises(FileExistsError):
            wait()
    assert drawer._process.exitcode == 0


def test_one_job_draws_in_the_callers_process():
    with FigureDrawer(1) as drawer:
        assert drawer._process is None


def test_the_figure_process_is_sent_metrics_and_sets_only():
    summary = SessionSummary(
        {"condition": "ef"},
        [{"demonstrations": 5, "performance": 80.0}],
        [{"p": 1}],
        [{"d": 1}],
        [{"e": 1}],
    )
    item = LoadedSession("a.jsonl", "complete", summary=summary)
    view = figure_view(Selection([item], [LoadedSession("b.jsonl", "invalid")], [], ["a note"]))
    (only,) = view.included
    assert only.summary.metrics == summary.metrics and only.summary.sets == summary.sets
    assert (only.summary.predictions, only.summary.demonstrations, only.summary.events) == (
        [],
        [],
        [],
    )
    assert view.excluded == [] and view.notes == ["a note"]
    assert item.summary.events == [{"e": 1}]  # the caller's selection is untouched
