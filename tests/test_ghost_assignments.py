"""No ghost assignments (issue: a kill between the ledger's assignment and the header left an
entry without a log, or a 0-byte / half-header log; `log check sessions/*` exited 2 and a
restart counted the participant twice)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from helpers import SMALL_STUDY
from lfdtui.sim.teachers import run_simulated_session
from lfdtui.store.ledger import SECRET_NAME, Ledger
from lfdtui.store.session import Session
from lfdtui.study.config import study_from_text

KILLED_BEFORE_HEADER = textwrap.dedent("""
    import os, signal, sys
    from lfdtui.store import log, log_writer
    from lfdtui.study.config import study_from_text
    from lfdtui.store.session import Session
    from helpers import SMALL_STUDY

    how = sys.argv[2]
    def killed(cls, sessions_dir, header, **options):
        name = log.session_file_name(header["participant"], header["study_name"],
                                     log.parse_utc(header["started_utc"]))
        if how != "none":
            line = log_writer.encode_line({"type": "header", **header})
            data = b"" if how == "empty" else line[:200]
            with open(os.path.join(sessions_dir, name), "wb") as handle:
                handle.write(data)
        os.kill(os.getpid(), signal.SIGKILL)

    log_writer.SessionWriter.create = classmethod(killed)
    Session.start(study_from_text(SMALL_STUDY), sys.argv[1], "P09", "auto", seed=4)
""")


def _killed_start(folder: Path, how: str) -> None:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.run(
        [sys.executable, "-c", KILLED_BEFORE_HEADER, str(folder), how],
        env=env,
        cwd=Path(__file__).parent.parent,
        timeout=120,
    )
    assert proc.returncode == -9


def lfdtui(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "COLUMNS": "400"},
    )


@pytest.mark.parametrize("how", ["none", "empty", "half"])
def test_a_kill_between_assignment_and_header_leaves_no_ghost(tmp_path, how):
    config = study_from_text(SMALL_STUDY)
    other = run_simulated_session(config, tmp_path, "P01", "ef", 1)  # one real session
    _killed_start(tmp_path, how)
    ledger = Ledger(tmp_path)
    ghost = [r for r in ledger.records() if r["participant"] == "P09"]
    assert len(ghost) == 1 and ledger.is_ghost(ghost[0])
    assert ledger.counts()["ef"]["assigned"] + ledger.counts()["nf"]["assigned"] == 1
    if how != "none":
        checked = lfdtui("log", "check", *map(str, sorted(tmp_path.glob("*.jsonl"))))
        assert checked.returncode == 0, checked.stdout + checked.stderr
        assert "never started" in checked.stdout and "ok" in checked.stdout
        assert "error" not in checked.stderr
    # the restart: one record for P09, the same condition, the empty/half log removed
    session = Session.start(config, tmp_path, "P09", "auto", seed=4)
    session.close()
    mine = [r for r in Ledger(tmp_path).records() if r["participant"] == "P09"]
    assert len(mine) == 1 and mine[0]["log"] == session.path.name
    assert mine[0]["condition"] == ghost[0]["condition"]
    assert sorted(p.name for p in tmp_path.glob("*.jsonl")) == sorted(
        [other.name, session.path.name]
    )
    assert sum(c["assigned"] for c in Ledger(tmp_path).counts().values()) == 2


def test_simulate_after_a_ghost_plans_the_same_conditions(tmp_path):
    from lfdtui.sim.batch import plan_sessions

    clean = plan_sessions(tmp_path / "clean", 4, "auto", 0)
    shutil.copy(tmp_path / "clean" / SECRET_NAME, tmp_path)  # the same study secret
    _killed_start(tmp_path, "empty")
    assert plan_sessions(tmp_path, 4, "auto", 0) == clean


SIMULATE_KILLED_BEFORE_ITS_FIRST_LOG = textwrap.dedent("""
    import os, signal, sys
    import lfdtui.sim.batch
    from lfdtui.cli.main import main

    def killed(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGKILL)

    lfdtui.sim.batch.run_simulation = killed
    sys.argv = ["lfdtui", "simulate", "-n", "3", "--seed", "7", "--out", sys.argv[1]]
    main()
""")


def test_a_simulate_killed_before_its_first_log_leaves_no_counted_reservation(tmp_path):
    from lfdtui.sim.batch import plan_sessions

    out = tmp_path / "sim"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.run(
        [sys.executable, "-c", SIMULATE_KILLED_BEFORE_ITS_FIRST_LOG, str(out)],
        env=env,
        cwd=Path(__file__).parent.parent,
        timeout=120,
    )
    assert proc.returncode == -9
    ledger = Ledger(out)
    assert [r["participant"] for r in ledger.records()] == [f"sim-7-{i:03d}" for i in range(3)]
    assert all(ledger.is_ghost(r) for r in ledger.records())
    assert sum(c["assigned"] for c in ledger.counts().values()) == 0
    # another run into the folder plans as in a clean folder with the same study secret
    clean = plan_sessions(tmp_path / "clean", 4, "auto", 8)
    shutil.copy(tmp_path / "clean" / SECRET_NAME, out)
    (out / SECRET_NAME).chmod(0o600)
    assert [s.condition for s in plan_sessions(out, 4, "auto", 8)] == [s.condition for s in clean]
    assert len(list(out.glob(".batch-*.lock"))) == 1  # the killed run's
    from lfdtui.store.ledger import BatchReservation

    with BatchReservation(out) as batch:  # the next batch removes it
        assert [p.name for p in out.glob(".batch-*.lock")] == [f".batch-{batch}.lock"]
    assert not list(out.glob(".batch-*"))
