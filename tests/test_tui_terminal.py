"""The app in real and degraded terminals: NO_COLOR, 16 colours, ASCII, and a real terminal
(tmux) driven with send-keys and read with capture-pane."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
import time

import pytest

from helpers import SMALL_STUDY, Tmux, need_program
from lfdtui.store.log_reader import find_sessions, read_log
from lfdtui.study.config import default_study, study_from_text
from lfdtui.study.vocab import StepName
from lfdtui.tui.app import LfdApp
from lfdtui.tui.pilot import prepare_session, press_key, settle
from lfdtui.tui.widgets.grid import ASCII, PALETTE, ROLES, UNICODE


@pytest.mark.parametrize("glyphs", [UNICODE, ASCII], ids=["unicode", "ascii"])
def test_every_cell_kind_has_its_own_glyph(glyphs):
    singles = [
        glyphs.wall,
        glyphs.free,
        glyphs.preferred,
        glyphs.non_preferred,
        glyphs.robot,
        glyphs.cursor,
        glyphs.target,
        glyphs.start,
        glyphs.fail,
    ]
    assert len(set(singles + list(glyphs.arrows))) == len(singles) + 4
    assert all(len(g) == 1 for g in singles + list(glyphs.arrows))
    if glyphs is ASCII:
        assert all(ord(g) < 128 for g in singles + list(glyphs.arrows))
    assert set(PALETTE) == set(ROLES)


async def _demo_scene(app_kwargs, tmp_path, env_no_color=False):
    """Rendered grid lines of a demonstration in progress (trail, robot) and of the cursor."""
    config = study_from_text(SMALL_STUDY)
    session = prepare_session(config, tmp_path, "NC1", "ef", 9, StepName.DEMONSTRATION)
    try:
        app = LfdApp(session, **app_kwargs)
        async with app.run_test(size=(80, 24)) as pilot:
            await settle(pilot, app)
            grid = app.screen.query_one("#grid")
            choosing = [grid.render_line(y).text for y in range(grid.size.height)]
            await press_key(pilot, app, "enter")
            for key in ("up", "up", "left"):
                if session.engine.demo.start is not None:
                    await press_key(pilot, app, key)
            driving = [grid.render_line(y).text for y in range(grid.size.height)]
            strips = [grid.render_line(y) for y in range(grid.size.height)]
            return app, choosing, driving, strips
    finally:
        session.close()


async def test_no_color_still_distinguishes_every_cell_kind(tmp_path, monkeypatch):
    monkeypatch.setenv("NO_COLOR", "1")  # read when the App is created
    app, choosing, driving, _ = await _demo_scene({}, tmp_path)
    assert app.no_color
    g = app.glyphs
    text_choosing, text_driving = "\n".join(choosing), "\n".join(driving)
    for glyph in (g.wall, g.free, g.preferred, g.non_preferred, g.cursor):
        assert glyph in text_choosing
    assert g.robot in text_driving and g.cursor not in text_driving
    assert any(arrow in text_driving for arrow in g.arrows)  # the trail


async def test_ascii_rendering_is_plain_ascii(tmp_path):
    app, choosing, driving, _ = await _demo_scene({"ascii_only": True}, tmp_path)
    for line in choosing + driving:
        assert all(ord(ch) < 128 for ch in line), line
    assert "P" in "".join(choosing) and "N" in "".join(choosing) and "+" in "".join(choosing)
    assert "@" in "".join(driving)


SIXTEEN_COLOURS = textwrap.dedent("""
    import asyncio, json, sys, tempfile
    from pathlib import Path
    from rich.color import ColorSystem
    from textual import constants
    from lfdtui.study.vocab import StepName
    from lfdtui.study.config import study_from_text
    from lfdtui.tui.app import LfdApp
    from lfdtui.tui.pilot import prepare_session, settle

    config = study_from_text(sys.argv[1])
    session = prepare_session(config, Path(tempfile.mkdtemp()), "C16", "ef", 9,
                              StepName.DEMONSTRATION)

    async def go():
        app = LfdApp(session)
        async with app.run_test(size=(80, 24)) as pilot:
            await settle(pilot, app)
            grid = app.screen.query_one("#grid")
            lines, colours = [], {}
            for y in range(grid.size.height):
                strip = grid.render_line(y)
                lines.append(strip.text)
                for segment in strip:
                    glyph = segment.text.strip()
                    if glyph and segment.style and segment.style.color:
                        standard = segment.style.color.downgrade(ColorSystem.STANDARD)
                        colours[glyph[0]] = standard.number
            print(json.dumps({"system": constants.COLOR_SYSTEM, "lines": lines,
                              "colours": colours, "glyphs": [app.glyphs.preferred,
                              app.glyphs.non_preferred, app.glyphs.wall, app.glyphs.cursor]}))
    asyncio.run(go())
    session.close()
""")


def test_sixteen_colour_terminal_keeps_glyphs_and_goal_colours_apart(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("COLORTERM", "NO_COLOR")}
    env.update(TERM="xterm", TEXTUAL_COLOR_SYSTEM="standard")  # read when textual is imported
    out = subprocess.run(
        [sys.executable, "-c", SIXTEEN_COLOURS, SMALL_STUDY],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report["system"] == "standard"
    preferred, non_preferred, wall, cursor = report["glyphs"]
    text = "\n".join(report["lines"])
    for glyph in (preferred, non_preferred, wall, cursor):
        assert glyph in text
    assert report["colours"][preferred] != report["colours"][non_preferred]


# ------------------------------------------------------------------ a real terminal
TMUX_STUDY = """
[study]
animation = "none"
[world]
slip = 0.0
[practice]
map = "practice.txt"
[demonstrations]
per_set = 2
[texts]
instructions = ["The only page of instructions."]
"""


def test_real_terminal_in_tmux(tmp_path):
    tmux = Tmux(need_program("tmux"), f"lfdtui-test-{os.getpid()}")
    (tmp_path / "practice.txt").write_text(".P\n", encoding="utf-8")
    (tmp_path / "study.toml").write_text(TMUX_STUDY, encoding="utf-8")
    sessions = tmp_path / "sessions"
    command = (
        f"{sys.executable} -m lfdtui run --pilot --participant TM1 --condition ef --seed 1 "
        f"--sessions {sessions} --study {tmp_path / 'study.toml'}; sleep 30"
    )
    tmux.start(command)
    try:
        tmux.wait_for("Explanatory statement")
        tmux.wait_for("Enter more below")  # it does not fit 80 x 24
        tmux.keys("Enter")  # shows the rest first
        tmux.wait_for("Enter continue")
        assert "Concerns about the conduct" in tmux.screen()
        tmux.keys("Enter")
        tmux.consent_to_practice()
        tmux.wait_for("PRACTICE")
        tmux.keys("C-e")  # survives tmux
        tmux.wait_for("Experimenter controls")
        tmux.keys("x")  # any other key: back
        tmux.wait_for("Choose a start cell")
        tmux.keys("Enter")
        tmux.wait_for("Moves used: 0 /")
        tmux.keys("Right")
        tmux.wait_for("PRACTICE FEEDBACK")
        tmux.keys("C-c")
        tmux.wait_for("can be resumed with")
        tmux.keys("n")
        tmux.wait_gone("can be resumed with")
        tmux.keys("C-q")
        tmux.wait_for("Quit?")
        tmux.keys("y")
        screen = tmux.wait_for("Resume it with: lfdtui resume")
    finally:
        tmux("kill-server")
    # The printed command works as it is: it names the sessions folder and the study file.
    assert (
        f"Resume it with: lfdtui resume --sessions {sessions} --study {tmp_path / 'study.toml'} TM1"
    ) in screen.replace("\n", "")
    log = read_log(find_sessions(sessions, "TM1")[-1])
    kinds = [e["type"] for e in log.events]
    assert log.header["terminal_size"] == [80, 24]
    assert {"type": "consent", "agree": True}.items() <= [
        e for e in log.events if e["type"] == "consent"
    ][0].items()
    demo = [e for e in log.events if e["type"] == "demo_end"]
    assert len(demo) == 1 and demo[0]["valid"] and demo[0]["practice"]
    assert kinds[-2:] == ["quit", "end"] and log.events[-1]["how"] == "quit"


def study_in_tmux(tmp_path, name: str, command: str) -> Tmux:
    """A private tmux server running `command` in an 80 x 24 pane, with TMUX_STUDY and its
    practice map written to `tmp_path` first."""
    tmux = Tmux(need_program("tmux"), f"lfdtui-{name}-{os.getpid()}")
    (tmp_path / "practice.txt").write_text(".P\n", encoding="utf-8")
    (tmp_path / "study.toml").write_text(TMUX_STUDY, encoding="utf-8")
    tmux.start(command)
    return tmux


def run_command(participant: str, sessions, study) -> str:
    """`lfdtui run` of a pilot session of `participant` (condition ef, seed 1)."""
    return (
        f"{sys.executable} -m lfdtui run --pilot --participant {participant} --condition ef "
        f"--seed 1 --sessions {sessions} --study {study}"
    )


def _pane_lines(tmux: Tmux) -> list[str]:
    return tmux.screen().rstrip("\n").split("\n")


def test_real_size_wins_over_columns_and_lines_and_stderr_may_be_a_file(tmp_path):
    """`COLUMNS=100 LINES=20 lfdtui run 2>err.log` in an 80 x 24 pane draws for
    80 x 24 (no enlarge panel, the key bar on the last line); a resize redraws; after quitting
    nothing of the app is left above the prompt."""
    sessions = tmp_path / "sessions"
    tmux = study_in_tmux(
        tmp_path,
        "size",
        f"cd {tmp_path} && COLUMNS=100 LINES=20 "
        f"{run_command('SZ1', sessions, 'study.toml')} 2>err.log; "
        "echo EXITED $?; sleep 30",
    )
    try:
        screen = tmux.wait_for("Explanatory statement")
        assert "enlarge" not in screen
        lines = _pane_lines(tmux)
        assert len(lines) == 24 and "ctrl+q quit" in lines[-1]
        for columns, rows in ((100, 30), (90, 26), (100, 30)):
            tmux("resize-window", "-t", "study", "-x", str(columns), "-y", str(rows))
            tmux.wait_until(
                lambda screen, rows=rows: _drawn_at(screen, rows), f"the app redrawn at {rows} rows"
            )
        tmux.keys("C-q")
        tmux.wait_for("Quit?")
        tmux.keys("y")
        screen = tmux.wait_for("EXITED 0")
    finally:
        tmux("kill-server")
    for leftover in ("Explanatory statement", "ctrl+q", "participant SZ1", "Quit?"):
        assert leftover not in screen, screen
    # ./sessions is the default folder there: only the study file needs naming
    assert "Resume it with: lfdtui resume --study study.toml SZ1" in screen.replace("\n", "")
    assert (tmp_path / "err.log").exists() and "Traceback" not in (tmp_path / "err.log").read_text()
    assert read_log(find_sessions(sessions, "SZ1")[-1]).header["terminal_size"] == [80, 24]


def _drawn_at(screen: str, rows: int) -> bool:
    """The app fills `rows` rows of the pane, its footer on the last."""
    lines = screen.rstrip("\n").split("\n")
    return len(lines) == rows and "ctrl+q quit" in lines[-1]


def test_a_hangup_ends_the_app_even_when_sighup_was_ignored(tmp_path):
    """Started with SIGHUP ignored (as under nohup), the app still ends when its
    terminal goes away, and leaves a valid, resumable log."""
    sessions = tmp_path / "sessions"
    pid_file = tmp_path / "pid"
    run = run_command("HU1", sessions, tmp_path / "study.toml")
    tmux = study_in_tmux(
        tmp_path, "hup", f"sh -c 'echo $$ > {pid_file}; trap \"\" HUP; exec {run}'"
    )
    try:
        tmux.wait_for("Explanatory statement")
        tmux.keys("Enter", "Enter", "Enter")
        tmux.wait_for("Do you consent")
        pid = int(pid_file.read_text())
    finally:
        tmux("kill-server")  # the terminal goes away: SIGHUP
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and os.path.exists(f"/proc/{pid}"):
        time.sleep(0.1)
    assert not os.path.exists(f"/proc/{pid}"), "the app outlived its terminal"
    path = find_sessions(sessions, "HU1")[-1]
    log = read_log(path)
    assert not log.complete and log.events[-1]["type"] == "step"
    assert log.events[-1]["name"] == StepName.CONSENT
    check = subprocess.run(
        [sys.executable, "-m", "lfdtui", "log", "check", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert check.returncode == 0 and "resumable" in check.stdout, check.stdout + check.stderr


def _screen_lines(app) -> list[str]:
    """Every character on the terminal as the app draws it now, one string per row."""
    return [strip.text for strip in app.screen._compositor.render_strips()]


async def test_ascii_every_screen_of_a_session_is_ascii_and_its_key_bar_fits(tmp_path):
    """With --ascii, every screen of a whole session (dialogs and help
    included) is plain ASCII, texts name the goals as drawn, and the key bar is never cut."""
    import numpy as np

    from lfdtui.sim.teachers import BasicTeacher
    from lfdtui.tui.pilot import press_event

    config = study_from_text(SMALL_STUDY)
    teacher = BasicTeacher(np.random.default_rng([3, 1]))
    seen_steps, problems = set(), []

    def check(app, where):
        lines = _screen_lines(app)
        for row, line in enumerate(lines):
            bad = sorted({ch for ch in line if ord(ch) >= 128})
            if bad:
                problems.append(f"{where} row {row}: {bad} in {line.strip()!r}")
        if app.screen is app.study_screen and not app.busy:
            if "ctrl+q quit" not in lines[-1]:
                problems.append(f"{where}: key bar cut: {lines[-1].strip()!r}")

    app = LfdApp(
        config=config,
        sessions_dir=tmp_path,
        participant="AS1",
        condition="ef",
        seed=3,
        ascii_only=True,
        final_hold=0.0,
    )
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        for _ in range(2000):
            step = app.session.step
            if step.name == StepName.ENDED:
                break
            check(app, step.name)
            if step.name not in seen_steps:  # its help, once per step
                seen_steps.add(step.name)
                await press_key(pilot, app, "question_mark")
                check(app, f"{step.name} help")
                await press_key(pilot, app, "x")
            if step.name == StepName.INSTRUCTIONS and step.info.page == 2:
                text = str(app.study_screen.view.query_one("#page-text").content)
                assert "the letter P, in blue" in text and "the letter N, in green" in text
                assert "pentagon" not in text
            await press_event(pilot, app, *teacher.act(app.session.engine))
        check(app, "end")
        await press_key(pilot, app, "ctrl+q")
    app.session.close()

    assert app_steps_all(seen_steps)
    assert problems == [], "\n".join(problems)


def app_steps_all(seen: set[str]) -> bool:
    """The session went through every kind of screen of an EF session."""
    return {
        StepName.STATEMENT,
        StepName.CONSENT,
        StepName.DEMOGRAPHICS,
        StepName.INSTRUCTIONS,
        StepName.PRACTICE,
        StepName.PRACTICE_FEEDBACK,
        StepName.DEMONSTRATION,
        StepName.PERFORMANCE,
        StepName.EXPLANATION,
        StepName.ACTION_PREDICTION,
        StepName.GOAL_PREDICTION,
        StepName.SURVEY,
        StepName.DEBRIEF,
    } <= seen


async def test_resume_keeps_the_sessions_drawing_mode(tmp_path):
    """The drawing mode is part of the session: a session started with --ascii
    resumes in ASCII without --ascii (and the header says so)."""
    from lfdtui.store.session import Session
    from lfdtui.tui.app import session_ascii

    config = study_from_text(SMALL_STUDY)

    app = LfdApp(
        config=config,
        sessions_dir=tmp_path,
        participant="RA1",
        condition="ef",
        seed=2,
        ascii_only=True,
    )
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        await press_key(pilot, app, "ctrl+q")
        await press_key(pilot, app, "y")
    app.session.close()
    path = app.session.path
    assert read_log(path).header["drawing"] == "ascii"
    session, _ = Session.resume(tmp_path, "RA1", config)
    try:
        assert session_ascii(session.header) is True
        app = LfdApp(session, ascii_only=session_ascii(session.header))
        async with app.run_test(size=(80, 24)) as pilot:
            await settle(pilot, app)
            assert app.glyphs is ASCII
            assert all(ord(ch) < 128 for line in _screen_lines(app) for ch in line)
    finally:
        session.close()
    unicode_header = {"drawing": "unicode"}
    assert session_ascii(unicode_header, ascii_only=True) is True


def test_texts_name_the_goals_as_they_are_drawn():
    """No 'blue' without colours, no 'pentagon' where a letter is drawn."""
    assert UNICODE.look("preferred", colour=True) == "a blue pentagon (⬟)"
    assert UNICODE.look("non_preferred", colour=False) == "a star (★)"
    assert ASCII.look("preferred", colour=True) == "the letter P, in blue"
    assert ASCII.look("non_preferred", colour=False) == "the letter N"


# ------------------------------------------------------------ reading in a real terminal
PAGE_TITLE = re.compile(r"Instructions \S page (\d+) of (\d+)")
TEXT_COLUMNS = 46
"""At 80 x 24 the instructions' text (and its scroll bar) is drawn in the first 46 columns."""


def settled(tmux: Tmux, rounds: int = 3) -> str:
    """The pane once it has not changed for `rounds` looks in a row (0.15 s apart)."""
    screen, same = tmux.screen(), 0
    deadline = time.monotonic() + 20
    while same < rounds and time.monotonic() < deadline:
        time.sleep(0.15)
        now = tmux.screen()
        same = same + 1 if now == screen else 0
        screen = now
    return screen


def text_words(screen: str) -> list[str]:
    """The words of the instructions' text column of a screen (scroll bar glyphs dropped)."""
    rows = screen.split("\n")[1:-2]
    column = " ".join(row[:TEXT_COLUMNS] for row in rows)
    return re.sub(r"[\u2580-\u259f]", " ", column).split()


def page_end(page: str, count: int = 6) -> list[str]:
    """The last `count` words of an instruction page (after its last placeholder)."""
    return page.rsplit("}", 1)[-1].split()[-count:]


def shows(words: list[str], wanted: list[str]) -> bool:
    return any(words[i : i + len(wanted)] == wanted for i in range(len(words)))


def to_instructions(tmux: Tmux) -> None:
    """From the explanatory statement to the first page of instructions (reading on with
    Enter, agreeing with y, answering the demographics 4 and 2)."""
    tmux.wait_for("Explanatory statement")
    for _ in range(12):
        if "Do you consent" in settled(tmux) and "y I agree" in tmux.screen():
            break
        tmux.keys("Enter")
    tmux.keys("y")
    tmux.wait_for("About you")
    tmux.keys("4", "2", "Enter")
    tmux.wait_for("Instructions")


@pytest.mark.parametrize(
    "condition,drawing", [("nf", ""), ("ef", ""), ("ef", "--ascii")], ids=["nf", "ef", "ef-ascii"]
)
def test_enter_never_leaves_an_instruction_page_before_its_end_was_on_screen(
    tmp_path, condition, drawing
):
    """The shipped instructions at 80 x 24, read with Enter only: the key bar offers the next
    page (or the practice) only once the page's last line was on screen, and no page is left
    before that. (A page scrolled to its end used to make the next page count as read.)"""
    pages = default_study().texts.instructions
    command = (
        f"{sys.executable} -m lfdtui run --pilot --participant RD1 --condition "
        f"{condition} --seed 1 {drawing} --sessions {tmp_path / 'sessions'}; sleep 30"
    )
    tmux = Tmux(need_program("tmux"), f"lfdtui-read-{condition}{drawing}-{os.getpid()}")
    tmux.start(command)
    seen: dict[int, list[list[str]]] = {}
    left_early, offered_early = [], []
    try:
        to_instructions(tmux)
        page = 1
        for _ in range(60):
            screen = settled(tmux)
            title = PAGE_TITLE.search(screen.split("\n")[0])
            if title is None:
                break
            shown = int(title.group(1))
            if shown != page and not any(shows(w, page_end(pages[page - 1])) for w in seen[page]):
                left_early.append(page)
            page = shown
            seen.setdefault(page, []).append(text_words(screen))
            end_seen = any(shows(w, page_end(pages[page - 1])) for w in seen[page])
            bar = screen.rstrip("\n").split("\n")[-1]
            if ("next page" in bar or "start the practice" in bar) and not end_seen:
                offered_early.append(page)
            tmux.keys("Enter")
        final = tmux.wait_for("PRACTICE")
    finally:
        tmux("kill-server")
    assert sorted(seen) == list(range(1, len(pages) + 1)), final
    assert offered_early == [] and left_early == [], (offered_early, left_early)


# ------------------------------------------------- the end of a demonstration, drawn first
LEARNING_STUDY = (
    TMUX_STUDY.replace("[practice]", 'map = "world.txt"\n[practice]')
    + """
[protocol]
explanations_shown = 2
action_predictions = 2
goal_predictions = 2
"""
)
LEARNING_MAP = "#######\nN.....P\n"
"""The robot starts in the middle (the cursor's first cell): 3 moves right reach the
preferred goal; up only bumps into the wall."""
HELD_FIT = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from lfdtui.learn import maxent
    from lfdtui.cli.main import main

    release = Path(sys.argv[1])
    fit = maxent.MaxEntIRL.fit

    def fit_once_released(self, world, demos):
        while not release.exists():
            time.sleep(0.05)
        return fit(self, world, demos)

    maxent.MaxEntIRL.fit = fit_once_released
    main(sys.argv[2:])
""")


def grid_rows(screen: str) -> str:
    """The map panel's part of a screen (left of the side panel)."""
    return "\n".join(row[:40] for row in screen.split("\n")[1:-3])


def side_rows(screen: str) -> str:
    return "\n".join(row[40:] for row in screen.split("\n")[1:-3])


def test_the_move_that_ends_a_demonstration_is_drawn_before_the_robot_learns(tmp_path):
    """In a real terminal, with the robot's learning held until the test lets it go: the
    move that completes a set is on screen (robot at the goal, all moves counted, the
    demonstration counted) while the robot learns; and a demonstration whose budget ran out
    shows the robot's last cell and its last key's outcome before the next start is asked."""
    (tmp_path / "world.txt").write_text(LEARNING_MAP, encoding="utf-8")
    (tmp_path / "practice.txt").write_text(".P\n", encoding="utf-8")
    (tmp_path / "study.toml").write_text(LEARNING_STUDY, encoding="utf-8")
    (tmp_path / "held.py").write_text(HELD_FIT, encoding="utf-8")
    release = tmp_path / "release"
    command = (
        f"cd {tmp_path} && {sys.executable} held.py {release} run --pilot --participant "
        f"LE1 --condition ef --seed 1 --sessions sessions --study study.toml; sleep 30"
    )
    tmux = Tmux(need_program("tmux"), f"lfdtui-learn-{os.getpid()}")
    tmux.start(command, env=(f"PYTHONPATH={os.pathsep.join(sys.path)}",))
    try:
        tmux.wait_for("Explanatory statement")
        tmux.keys("Enter", "Enter", "Enter")
        tmux.consent_to_practice()
        tmux.wait_for("Choose a start cell")
        tmux.keys("Enter", "Right")
        tmux.wait_for("Practice feedback")
        tmux.keys("Enter")
        tmux.wait_for("Set 1 · demonstration 1 of 2")
        budget = int(re.search(r"Budget: (\d+) moves", tmux.screen()).group(1))
        tmux.keys("Enter", *["Up"] * budget)  # the budget runs out
        out_of_moves = tmux.wait_for(f"Moves used: {budget} / {budget}", timeout=5)
        tmux.wait_for("Choose a start cell")
        tmux.keys("Enter", "Right", "Right", "Right")  # valid: demonstration 2 of 2
        tmux.wait_for("Set 1 · demonstration 2 of 2")
        tmux.keys("Enter", "Right", "Right", "Right")  # completes the set: the robot learns
        learning = tmux.wait_until(
            lambda screen: (
                "The robot is learning" in screen and ROBOT_ON_GOAL in _squeezed_grid(screen)
            ),
            "the robot drawn on the goal while it learns",
        )
        release.write_text("go", encoding="utf-8")
        tmux.wait_for("Robot performance", timeout=60)
    finally:
        tmux("kill-server")
    assert "●" in grid_rows(out_of_moves), out_of_moves  # the robot, not the cursor
    assert "◇" not in grid_rows(out_of_moves), out_of_moves
    assert "bumped into a wall" in out_of_moves, out_of_moves  # the last key's outcome
    assert "ran out" in " ".join(side_rows(out_of_moves).split()), out_of_moves
    side = " ".join(side_rows(learning).replace("│", " ").split())
    assert "Moves used: 3 / " in side, learning
    assert "this demonstration counts (2 of 2" in side, learning
    assert "Set 1 · demonstration 2 of 2" in side, learning
    assert ROBOT_ON_GOAL in _squeezed_grid(learning), learning  # the robot on the goal


ROBOT_ON_GOAL = "★ · · → → → ●"
"""The known grid row of that session once the robot has walked onto the goal."""


def _squeezed_grid(screen: str) -> list[str]:
    """The grid's rows, each with its cells one space apart."""
    return [" ".join(row.replace("│", " ").split()) for row in grid_rows(screen).split("\n")]


# ------------------------------------------------ the questionnaire's focus, in a terminal
def test_the_questionnaire_marks_where_the_next_key_goes_after_a_missing_answer(tmp_path):
    """The survey, resumed in a real terminal: sent from the free-text box with question 3
    unanswered, the form says so and marks question 3 (a digit answers it), then question 4;
    after the last answer the marker leaves the questions for the free-text box."""
    from lfdtui.tui.pilot import prepare_session

    (tmp_path / "study.toml").write_text(SMALL_STUDY, encoding="utf-8")
    sessions = tmp_path / "sessions"
    prepare_session(study_from_text(SMALL_STUDY), sessions, "QF1", "ef", 5, StepName.SURVEY).close()
    tmux = Tmux(need_program("tmux"), f"lfdtui-form-{os.getpid()}")
    tmux.start(
        f"{sys.executable} -m lfdtui resume --sessions {sessions} --study "
        f"{tmp_path / 'study.toml'} --pilot QF1; sleep 30"
    )

    def marked() -> list[str]:
        return [row.split("▶", 1)[1].split()[0] for row in settled(tmux).split("\n") if "▶" in row]

    try:
        tmux.wait_for("Questionnaire")
        tmux.keys("5", "5", "Down", "Down")  # q1, q2; past q3 and q4 to the box
        assert marked() == []
        tmux.keys("Enter")
        tmux.wait_for("Please answer question 3 first")
        after_refusal = marked()
        tmux.keys("6")
        after_q3 = marked()
        tmux.keys("2")
        after_q4 = marked()
        tmux.keys("o", "k", "Enter")
        tmux.wait_for("Thank you")
    finally:
        tmux("kill-server")
    assert (after_refusal, after_q3, after_q4) == (["3."], ["4."], [])
    survey = [
        e for e in read_log(find_sessions(sessions, "QF1")[-1]).events if e["type"] == "survey"
    ][0]
    assert survey["answers"] == {"q1": 5, "q2": 5, "q3": 6, "q4": 2}
    assert survey["feedback"] == "ok"
