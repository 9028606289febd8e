"""Simulated sessions are written once, whole and atomically, when they end (their seed
rebuilds them: no fsync per event); a killed `simulate` run is finished by the same command
again, with the conditions the first run reserved."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
from typer.testing import CliRunner

from lfdtui.cli.main import app
from lfdtui.sim.batch import plan_sessions
from lfdtui.sim.teachers import BasicTeacher, drive_session
from lfdtui.store.integrity import verify_log
from lfdtui.store.ledger import SECRET_NAME, Ledger
from lfdtui.store.log import partial_log_name
from lfdtui.store.log_reader import find_sessions
from lfdtui.store.session import Session, replay

runner = CliRunner()


def test_a_write_once_session_has_no_file_until_it_is_closed(small_config, tmp_path):
    session = Session.start(small_config, tmp_path, "W1", "ef", seed=3, write_once=True)
    drive_session(session, BasicTeacher(np.random.default_rng(1)))
    assert not session.path.exists() and not list(tmp_path.glob("*.jsonl"))
    assert not partial_log_name(session.path).exists()
    session.close()
    assert session.path.exists() and not partial_log_name(session.path).exists()
    checked = verify_log(session.path)
    assert checked.problems == [] and checked.log.complete
    assert replay(session.path).differences == []
    record = [r for r in Ledger(tmp_path).records() if r["participant"] == "W1"][-1]
    assert record["completed_utc"] is not None
    assert record["lines"] == len(checked.log.raw_lines)  # the chain head, kept once


def test_it_matches_the_same_session_written_line_by_line(small_config, tmp_path):
    paths = []
    for folder, once in (("once", True), ("lines", False)):
        session = Session.start(
            small_config, tmp_path / folder, "W2", "nf", seed=4, write_once=once
        )
        try:
            drive_session(session, BasicTeacher(np.random.default_rng(2)))
        finally:
            session.close()
        paths.append(session.path)
    events = [verify_log(p).log.events for p in paths]

    def strip(e):
        return {k: v for k, v in e.items() if k not in ("t_utc", "t_mono", "prev", "fit_seconds")}

    assert [strip(e) for e in events[0]] == [strip(e) for e in events[1]]


def test_a_killed_simulate_run_is_finished_by_the_same_command(tmp_path):
    out = tmp_path / "sim"
    argv = [sys.executable, "-m", "lfdtui", "simulate", "-n", "4", "--seed", "5", "--out", str(out)]
    process = subprocess.Popen(
        argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    try:
        deadline = time.monotonic() + 240
        while (
            not list(out.glob("*.jsonl")) and process.poll() is None and time.monotonic() < deadline
        ):
            time.sleep(0.05)
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    written = list(out.glob("*.jsonl"))
    assert written, "no session was written before the kill"
    for path in written:  # whole logs only: nothing half-written
        checked = verify_log(path)
        assert checked.problems == [] and checked.log.complete
    reserved = {r["participant"]: r["condition"] for r in Ledger(out).records()}
    again = runner.invoke(app, ["simulate", "-n", "4", "--seed", "5", "--out", str(out)])
    assert again.exit_code == 0, again.output
    assert f"{len(written)} of the 4 sessions are here already" in again.stderr
    assert again.stdout.strip().splitlines()[-1].startswith("simulated 4 sessions (basic)")
    logs = [find_sessions(out, f"sim-5-{i:03d}") for i in range(4)]
    assert all(len(found) == 1 for found in logs)
    assert not list(out.glob(".*.part"))
    for found in logs:
        checked = verify_log(found[0])
        assert checked.problems == [] and checked.log.complete
        assert checked.log.header["condition"] == reserved[checked.log.header["participant"]]
    # the same conditions as a run that was never killed
    (tmp_path / "clean").mkdir(mode=0o700)  # with the same study secret (the block order)
    shutil.copy2(out / SECRET_NAME, tmp_path / "clean" / SECRET_NAME)
    clean = plan_sessions(tmp_path / "clean", 4, "auto", 5)
    assert [s.condition for s in clean] == [reserved[f"sim-5-{i:03d}"] for i in range(4)]


def test_simulate_refuses_a_folder_with_another_teachers_sessions(tmp_path):
    out = tmp_path / "sim"
    first = runner.invoke(app, ["simulate", "-n", "1", "--seed", "2", "--out", str(out)])
    assert first.exit_code == 0, first.output
    other = runner.invoke(
        app, ["simulate", "-n", "1", "--seed", "2", "--teacher", "null", "--out", str(out)]
    )
    assert other.exit_code == 2
    assert (
        "participant sim-2-000 already has a session here from another run (teacher basic, "
        in other.stderr
    )


def test_the_progress_bar_is_off_when_stderr_is_not_a_terminal(tmp_path):
    result = runner.invoke(
        app, ["simulate", "-n", "1", "--seed", "3", "--out", str(tmp_path / "s")]
    )
    assert result.exit_code == 0 and "simulate" not in result.stderr and "ETA" not in result.stderr
    assert result.stdout.count("wrote ") == 1
    assert (
        "(with " in result.stdout
        and "valid demonstrations given by then, on average)" in result.stdout
    )


def test_the_bench_row_compares_written_logs_with_the_power_path():
    from lfdtui.cli.bench_targets import simulate_rows

    (row,) = simulate_rows(1)
    assert row["target"] == "<= 2x" and row["baseline"].startswith("the power path")
    assert row["seconds"] > 0 and row["baseline_seconds"] > 0
    assert row["ratio"] == row["seconds"] / row["baseline_seconds"]
    assert row["met"] == (row["ratio"] <= 2)
    assert row["line_by_line_cpu_seconds"] > 0 and row["line_by_line_wall_seconds"] > 0


def test_a_kill_as_a_write_once_log_closes_never_leaves_a_log_the_ledger_cannot_vouch_for(
    small_config, tmp_path, monkeypatch
):
    """The chain head goes into the ledger before the log is put in place: killed as it does,
    the folder has no log and a record that is a ghost (the same command runs that session
    again), never a whole log without its head."""
    session = Session.start(small_config, tmp_path, "K1", "ef", seed=3, write_once=True)
    drive_session(session, BasicTeacher(np.random.default_rng(3)))

    def killed(*args, **kwargs):
        raise KeyboardInterrupt  # the process dies as the head goes to the ledger

    monkeypatch.setattr(Ledger, "record_head", killed)
    try:
        session.close()
    except KeyboardInterrupt:
        pass
    monkeypatch.undo()
    for path in find_sessions(tmp_path, "K1"):  # whatever is there is vouched for
        assert verify_log(path).problems == []
    [record] = Ledger(tmp_path).records()
    assert not find_sessions(tmp_path, "K1") and Ledger(tmp_path).is_ghost(record)
