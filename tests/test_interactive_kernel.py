"""A participant's session never waits on the compiler: the study app fits with the NumPy
kernel (logged in each fit), batches keep ``auto``, and replays and resumes fit as the log
did."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from helpers import SMALL_STUDY
from lfdtui.sim.teachers import BasicTeacher, run_simulated_session
from lfdtui.store.log_reader import read_log
from lfdtui.store.session import Session, logged_kernel, replay
from lfdtui.tui import pilot as P
from lfdtui.tui.app import LfdApp


def kernels(path) -> list[str]:
    return [
        e["learner_settings"]["kernel"] for e in read_log(path).events if e["type"] == "learned"
    ]


APP_SESSION = textwrap.dedent("""
    import asyncio, json, sys
    import numpy as np
    from helpers import SMALL_STUDY
    from lfdtui.sim.teachers import BasicTeacher
    from lfdtui.study.config import study_from_text
    from lfdtui.tui import pilot as P
    from lfdtui.tui.app import LfdApp

    async def main():
        app = LfdApp(config=study_from_text(SMALL_STUDY), sessions_dir=sys.argv[1],
                     participant="K1", condition="ef", seed=3)
        async with app.run_test(size=(80, 24)) as pilot:
            await P.settle(pilot, app)
            await P.drive_with_teacher(pilot, app, BasicTeacher(np.random.default_rng(1)))
        app.session.close()
        print(json.dumps({"log": str(app.session.path), "numba": "numba" in sys.modules}))

    asyncio.run(main())
""")


def test_a_session_in_the_app_never_loads_the_compiled_loops(tmp_path):
    """In a fresh process (no loops compiled or loaded yet): a whole session through the app
    fits twice with the NumPy kernel, and numba is never imported."""
    from pathlib import Path

    tests = Path(__file__).parent
    out = subprocess.run(
        [sys.executable, "-c", APP_SESSION, str(tmp_path)],
        cwd=tests,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["numba"] is False
    assert kernels(result["log"]) == ["numpy", "numpy"]
    # this process (the loops compiled by conftest) replays it with the logged kernel
    assert replay(result["log"]).differences == []


async def test_an_app_session_resumed_goes_on_with_its_logged_kernel(small_config, tmp_path):
    app = LfdApp(
        config=small_config, sessions_dir=tmp_path, participant="K2", condition="nf", seed=5
    )
    teacher = BasicTeacher(np.random.default_rng(4))
    async with app.run_test(size=(80, 24)) as pilot:
        await P.settle(pilot, app)
        while not any(e["type"] == "learned" for e in read_log(app.session.path).events):
            await P.press_event(pilot, app, *teacher.act(app.session.engine))
    app.session.close()
    # a resume that asks for nothing in particular: the logged fit decides
    session, _ = Session.resume(tmp_path, "K2", small_config)
    try:
        while session.step.name != "ended":
            session.submit(*teacher.act(session.engine))
    finally:
        session.close()
    assert kernels(session.path) == ["numpy", "numpy"]
    assert replay(session.path).differences == []


def test_simulated_sessions_keep_the_studys_auto_kernel(small_config, tmp_path):
    path = run_simulated_session(small_config, tmp_path, "S1", "ef", seed=2)
    assert kernels(path) == ["compiled", "compiled"]  # auto on a 130-state map
    assert logged_kernel(read_log(path).events) == "compiled"
    assert replay(path).differences == []


def test_logged_kernel_reads_the_first_fit_and_ignores_what_is_not_a_kernel():
    learned = {"type": "learned", "learner_settings": {"kernel": "numpy"}}
    assert (
        logged_kernel(
            [
                {"type": "step"},
                learned,
                {"type": "learned", "learner_settings": {"kernel": "compiled"}},
            ]
        )
        == "numpy"
    )
    assert logged_kernel([{"type": "step"}]) is None
    for odd in ({"kernel": "auto"}, {"kernel": 3}, "numpy", {}):
        assert logged_kernel([{"type": "learned", "learner_settings": odd}]) is None


def test_a_studys_own_kernel_wins_over_the_use(tmp_path):
    from lfdtui.study.config import study_from_text
    from lfdtui.study.engine import StudyEngine

    config = study_from_text(SMALL_STUDY + '[learner.settings]\nkernel = "compiled"\n')
    assert StudyEngine(config, "ef", 1, kernel="numpy").learner.kernel == "compiled"
    config = study_from_text(SMALL_STUDY)
    assert StudyEngine(config, "ef", 1, kernel="numpy").learner.kernel == "numpy"
    assert StudyEngine(config, "ef", 1).learner.kernel == "auto"


WARM_UP = textwrap.dedent("""
    import json, sys
    from lfdtui.learn.maxent import warm_up_fits_in_background
    before = "scipy.optimize" in sys.modules
    warm_up_fits_in_background().join(timeout=120)
    print(json.dumps([before, "scipy.optimize" in sys.modules, "numba" in sys.modules]))
""")


def test_the_warm_up_prepares_the_fit_without_the_compiled_loops():
    out = subprocess.run(
        [sys.executable, "-c", WARM_UP], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == [False, True, False]


@pytest.mark.parametrize("entry", ["run_new", "run_app"])
def test_the_apps_entry_points_start_the_warm_up(monkeypatch, small_config, tmp_path, entry):
    from lfdtui.tui import app as app_module

    started = []
    monkeypatch.setattr(app_module, "warm_up_fits_in_background", lambda: started.append(1))
    monkeypatch.setattr(app_module.LfdApp, "run", lambda self, **options: None)
    monkeypatch.setattr(app_module, "_in_terminal", dict)
    if entry == "run_new":
        app_module.run_new(small_config, tmp_path, "W1", "ef", 1, False)
    else:
        session = Session.start(small_config, tmp_path, "W2", "ef", seed=1)
        app_module.run_app(session)
    assert started == [1]
