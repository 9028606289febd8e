"""Snapshot tests (pytest-textual-snapshot) of the key screens at 80 x 24.

Deterministic: a fixed seed and explicit condition, animation off, no focused text input (so
no blinking cursor). Update after an intended change of the look with
``pytest -n 0 tests/test_tui_snapshots.py --snapshot-update`` and review the SVGs (`-n 0`:
in one process, where the update also deletes the snapshots no test uses any more).
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
from textual.widgets import Input

from lfdtui.study.vocab import StepName
from lfdtui.tui.app import LfdApp
from lfdtui.tui.pilot import prepare_session, press_key, settle


def snapshot_app(config, folder, step, occurrence=1, ascii_only=False):
    session = prepare_session(config, folder, "SNAP", "ef", 7, step, occurrence)
    return LfdApp(session, ascii_only=ascii_only), session


def keys(*names):
    async def run_before(pilot):
        app = pilot.app
        await settle(pilot, app)
        for name in names:
            await press_key(pilot, app, name)
        for field in app.screen.query(Input):  # a focused input's cursor: drawn, not blinking
            field.cursor_blink = False

    return run_before


@pytest.mark.parametrize(
    "step,press",
    [
        (StepName.DEMONSTRATION, ()),
        (StepName.EXPLANATION, ()),
        (StepName.ACTION_PREDICTION, ("left",)),
        (StepName.GOAL_PREDICTION, ("p",)),
        (StepName.SURVEY, ("5", "6")),
    ],
)
def test_snapshot(snap_compare, small_config, tmp_path, step, press):
    app, session = snapshot_app(small_config, tmp_path, step)
    try:
        assert snap_compare(app, terminal_size=(80, 24), run_before=keys(*press))
    finally:
        session.close()


def test_snapshot_demonstration_driving_ascii(snap_compare, small_config, tmp_path):
    app, session = snapshot_app(small_config, tmp_path, StepName.DEMONSTRATION, ascii_only=True)
    try:
        assert snap_compare(app, terminal_size=(80, 24), run_before=keys("enter", "up", "right"))
    finally:
        session.close()


@pytest.mark.parametrize(
    "step,occurrence,press",
    [
        (StepName.STATEMENT, 1, ()),  # does not fit 80 x 24: "Enter more below"
        (StepName.STATEMENT, 1, ("enter",)),  # Enter showed the rest first
        (StepName.INSTRUCTIONS, 4, ()),  # page 4 (the budget rule) does not fit either
    ],
)
def test_snapshot_overflowing_page(snap_compare, small_config, tmp_path, step, occurrence, press):
    app, session = snapshot_app(small_config, tmp_path, step, occurrence)
    try:
        assert snap_compare(app, terminal_size=(80, 24), run_before=keys(*press))
    finally:
        session.close()


@pytest.mark.parametrize(
    "step",
    [
        StepName.CONSENT,
        StepName.INSTRUCTIONS,  # page 1: the legend and the worked example
        StepName.PERFORMANCE,
        StepName.AFTER_TASK,  # after set 2 of at most 3: continue or stop
    ],
)
def test_snapshot_screen(snap_compare, small_config, tmp_path, step):
    config = dataclasses.replace(small_config, max_sets=3)
    app, session = snapshot_app(config, tmp_path, step)
    try:
        assert snap_compare(app, terminal_size=(80, 24), run_before=keys())
    finally:
        session.close()


@pytest.mark.parametrize(
    "press",
    [
        ("ctrl+q",),  # quit? (the session stays resumable)
        ("question_mark",),  # the keys of this screen
        ("enter", "r"),  # start again? (after choosing a start)
        ("ctrl+e",),  # the experimenter's menu
        ("ctrl+e", "p", "y"),  # paused by the experimenter (confirmed)
        ("ctrl+e", "a", *"fire alarm"),  # the reason for aborting
        ("ctrl+e", "a", *"fire alarm", "enter"),  # abort? (cannot be undone)
    ],
    ids=["quit", "help", "restart", "experimenter", "paused", "abort_reason", "abort_confirm"],
)
def test_snapshot_dialog(snap_compare, small_config, tmp_path, monkeypatch, press):
    monkeypatch.chdir(tmp_path)  # the quit dialog's resume command names no tmp path
    app, session = snapshot_app(small_config, Path("sessions"), StepName.DEMONSTRATION)
    try:
        assert snap_compare(app, terminal_size=(80, 24), run_before=keys(*press))
    finally:
        session.close()


def test_snapshot_terminal_too_small(snap_compare, small_config, tmp_path):
    app, session = snapshot_app(small_config, tmp_path, StepName.DEMONSTRATION)
    try:
        assert snap_compare(app, terminal_size=(60, 20), run_before=keys())
    finally:
        session.close()


def test_every_stored_snapshot_is_a_test_of_this_module():
    """No stale snapshot. Run in one process, syrupy fails a run that leaves a stored snapshot
    unused; under xdist (the suite's `-n`) it does not check that, so this test does: every
    file under __snapshots__ is named after a test this module collects."""
    here = Path(__file__).parent
    collected = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "--collect-only",
            "-q",
            "-n",
            "0",
            "-p",
            "no:cacheprovider",
            Path(__file__).name,
        ],
        capture_output=True,
        text=True,
        cwd=here,
        timeout=120,
    )
    assert collected.returncode == 0, collected.stdout + collected.stderr
    tests = {line.split("::", 1)[1] for line in collected.stdout.splitlines() if "::" in line}
    assert [p.name for p in (here / "__snapshots__").iterdir()] == [Path(__file__).stem]
    stored = [p for p in (here / "__snapshots__" / Path(__file__).stem).iterdir()]
    assert stored and all(p.suffix == ".svg" for p in stored), stored
    assert sorted(p.stem for p in stored if p.stem not in tests) == []
