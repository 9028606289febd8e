"""A kill while the robot learns loses nothing (issue: the set's last demonstration was
written only after `fit` returned, so a kill during the spinner lost it)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

from helpers import SMALL_STUDY
from lfdtui.store.log_check import check_log
from lfdtui.store.log_reader import read_log
from lfdtui.store.session import Session
from lfdtui.study.config import study_from_text

DRIVE_UNTIL_LEARNING = textwrap.dedent("""
    import sys, time
    import numpy as np
    from lfdtui.learn import maxent
    from lfdtui.sim.teachers import BasicTeacher, drive_session
    from lfdtui.study.config import study_from_text
    from lfdtui.store.session import Session
    from helpers import SMALL_STUDY

    def fit_forever(self, world, demos):
        print("learning", flush=True)
        time.sleep(300)

    maxent.MaxEntIRL.fit = fit_forever
    session = Session.start(study_from_text(SMALL_STUDY), sys.argv[1], "P05", "ef", seed=11)
    drive_session(session, BasicTeacher(np.random.default_rng(2)))
""")


def test_a_kill_during_learning_keeps_the_demonstration_and_resume_relearns(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen(
        [sys.executable, "-c", DRIVE_UNTIL_LEARNING, str(tmp_path)],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
        cwd=Path(__file__).parent.parent,
    )
    try:
        assert proc.stdout.readline().strip() == "learning"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    (path,) = tmp_path.glob("*.jsonl")
    events = read_log(path).events
    study = [e for e in events if e["type"] == "demo_end" and not e["practice"]]
    assert [d["valid"] for d in study] == [True, True]  # both demonstrations of set 1 on disk
    assert [e["type"] for e in events[-2:]] == ["move", "demo_end"]
    assert not any(e["type"] == "learned" for e in events)
    assert check_log(path).ok

    session, notes = Session.resume(tmp_path, "P05", study_from_text(SMALL_STUDY))
    try:
        assert session.step.name == "performance"  # no demonstration asked for again
        assert "learned, step" in " ".join(notes)
        events = read_log(path).events
        assert [e["type"] for e in events[-3:]] == ["learned", "step", "resumed"]
        assert events[-3]["set"] == 1 and events[-3]["demonstrations"] == 2
        assert sum(e["type"] == "demo_end" and not e["practice"] for e in events) == 2
    finally:
        session.close()
    assert check_log(path).ok
