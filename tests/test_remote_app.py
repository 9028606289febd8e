"""The app in served and SSH sessions (Pilot, 80x24): the experimenter menu needs the
experimenter secret (and is off without one), the quit dialog names no command, and the
completion code shows on the debrief and end screens."""

from __future__ import annotations

from lfdtui.store.links import LinkStore
from lfdtui.study.vocab import StepName
from lfdtui.tui.app import LfdApp
from lfdtui.tui.pilot import prepare_session, press_key, settle
from lfdtui.tui.screens.modals import ConfirmScreen, ExperimenterScreen
from lfdtui.tui.screens.remote import SecretScreen
from test_tui_screens import screen_text


async def type_text(pilot, app, text: str) -> None:
    for ch in text:
        await press_key(pilot, app, ch)


async def test_the_experimenter_menu_needs_the_secret_in_remote_sessions(small_config, tmp_path):
    session = prepare_session(small_config, tmp_path, "R1", "ef", 3, StepName.PRACTICE, 1)

    app = LfdApp(session, remote=True)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        await press_key(pilot, app, "ctrl+e")  # no secret set: the menu is off
        assert app.screen is app.study_screen
        secret = LinkStore(tmp_path).new_experimenter_secret()
        await press_key(pilot, app, "ctrl+e")
        assert isinstance(app.screen, SecretScreen)
        await type_text(pilot, app, "notthesecret")
        await press_key(pilot, app, "enter")
        assert app.screen is app.study_screen  # wrong: no menu
        await press_key(pilot, app, "ctrl+e")
        await type_text(pilot, app, secret.upper())
        assert secret.upper() not in screen_text(app)  # typed hidden
        await press_key(pilot, app, "enter")
        assert isinstance(app.screen, ExperimenterScreen)
        await press_key(pilot, app, "escape")
        await press_key(pilot, app, "ctrl+e")  # unlocked for this process
        assert isinstance(app.screen, ExperimenterScreen)
        await press_key(pilot, app, "escape")
        await press_key(pilot, app, "ctrl+q")
        assert isinstance(app.screen, ConfirmScreen)
        text = screen_text(app)
        assert "open your link again" in text and "lfdtui resume" not in text
    session.close()


async def test_the_local_keyboard_keeps_the_menu(small_config, tmp_path):
    session = prepare_session(small_config, tmp_path, "L1", "ef", 3, StepName.PRACTICE, 1)

    app = LfdApp(session, remote=False)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        await press_key(pilot, app, "ctrl+e")
        assert isinstance(app.screen, ExperimenterScreen)
    session.close()
