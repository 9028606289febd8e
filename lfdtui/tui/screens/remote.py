"""Served and SSH sessions: the experimenter secret before the experimenter menu, the
completion code, and the page of a tab whose session cannot be opened."""

from __future__ import annotations

from rich.text import Text
from textual.app import App, ComposeResult

from lfdtui.tui.screens.modals import TextDialog
from lfdtui.tui.widgets.text import Plain


class SecretScreen(TextDialog):
    """The experimenter secret (from `lfdtui links secret`), typed hidden; Escape: back."""

    HEADING = "Experimenter"
    PROMPT = "Type the experimenter secret, then press Enter. Escape: back."
    FIELD = {
        "placeholder": "secret",
        "id": "experimenter-secret",
        "password": True,
        "max_length": 64,
    }


def completion_text(code: str, url: str, redirects: bool) -> Text:
    """The study's completion code and address as the debrief and end screens show them;
    `redirects`: the browser is sent to `url` on Enter (a served tab), else it is shown."""
    text = Text()
    if code:
        text.append("\nYour completion code: ")
        text.append(f" {code} ", style="bold reverse")
        text.append("\nEnter it on the recruitment platform to confirm that you took part.\n")
    if url and redirects:
        text.append("\nPress Enter to return to the recruitment platform.\n", style="bold")
    elif url:
        text.append(f"\nTo confirm that you took part, open this address:\n{url}\n", style="bold")
    return text


class MessageApp(App):
    """A served tab that cannot open its session: the reason, in the page (any key closes)."""

    ENABLE_COMMAND_PALETTE = False
    CSS = "Plain { margin: 2 4; }"

    def __init__(self, message: str):
        super().__init__()
        self.message = message

    def compose(self) -> ComposeResult:
        yield Plain(self.message)

    def on_key(self) -> None:
        self.exit()
