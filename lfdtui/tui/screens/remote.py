"""Dialogs of served and SSH sessions: the experimenter secret before the experimenter menu."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.widgets import Input

from lfdtui.tui.screens.modals import Dialog
from lfdtui.tui.widgets.text import Plain


class SecretScreen(Dialog):
    """The experimenter secret (from `lfdtui links secret`), typed hidden; Escape: back."""

    def body(self) -> ComposeResult:
        yield Plain(Text("Experimenter", style="bold"), classes="dialog-title")
        yield Plain("Type the experimenter secret, then press Enter. Escape: back.",
                    classes="dialog-text")
        yield Input(placeholder="secret", id="experimenter-secret", password=True,
                    max_length=64)

    def on_mount(self) -> None:
        self.query_one(Input).focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self.dismiss(event.value)

    def press(self, key: str) -> bool:
        if key == "escape":
            self.dismiss(None)
            return True
        return False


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
