"""Dialogs: yes/no confirmation, help for the current screen, the experimenter's controls, the
abort reason, and the blocking 'paused by the experimenter' screen.

Escape only ever closes a dialog without doing anything (it may be a mangled arrow key).
"""

from __future__ import annotations

from rich.table import Table
from rich.text import Text
from textual import events
from textual.app import ComposeResult
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Input

from lfdtui.tui.keys import EXPERIMENTER_CHOICES, EXPERIMENTER_KEY, NO, QUIT_KEYS, YES
from lfdtui.tui.widgets.text import Plain


class Dialog(ModalScreen):
    """A centred box; subclasses fill it and react to keys in `press`."""

    DEFAULT_CSS = ""
    closing = False
    """Set once the dialog is being dismissed (it stays on the stack a moment longer)."""

    def dismiss(self, result=None):
        self.closing = True
        return super().dismiss(result)

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog"):
            yield from self.body()

    def body(self) -> ComposeResult:
        yield from ()

    def press(self, key: str) -> bool:
        return False

    def on_key(self, event: events.Key) -> None:
        if self.app.screen is not self or self.closing:
            # A key queued before this dialog closed (two keys at once over a slow link):
            # closing it twice would pop the study screen itself.
            event.stop()
            event.prevent_default()
            return
        if self.press(event.key):
            event.stop()
            event.prevent_default()


class ConfirmScreen(Dialog):
    """y = yes, n (or Escape) = no. Enter does nothing: a yes is always a deliberate key."""

    def __init__(self, message: str, yes: str = "yes", no: str = "no", title: str = ""):
        super().__init__()
        self.message, self.yes, self.no, self.title_text = message, yes, no, title

    def body(self) -> ComposeResult:
        if self.title_text:
            yield Plain(Text(self.title_text, style="bold"), classes="dialog-title")
        yield Plain(self.message, classes="dialog-text")
        line = Text()
        line.append(f" {YES} ", style="bold reverse")
        line.append(f" {self.yes}    ")
        line.append(f" {NO} ", style="bold reverse")
        line.append(f" {self.no}")
        yield Plain(line, classes="dialog-keys")

    def press(self, key: str) -> bool:
        if key == YES:
            self.dismiss(True)
        elif key in (NO, "escape"):
            self.dismiss(False)
        return True


def key_table(lines: list[tuple[str, str]]) -> Table:
    """Keys and what they do in two columns: a long description wraps under itself."""
    table = Table.grid(padding=(0, 2))
    table.add_column(style="bold", no_wrap=True)
    table.add_column()
    for keys, what in lines:
        table.add_row(keys, what)
    return table


class HelpScreen(Dialog):
    """The keys of the current screen, then the keys that work everywhere. Any key closes it."""

    def __init__(self, title: str, lines: list[tuple[str, str]], general: list[tuple[str, str]]):
        super().__init__()
        self.title_text, self.lines, self.general = title, lines, general

    def body(self) -> ComposeResult:
        yield Plain(
            Text(f"Help: {self.title_text}" if self.title_text else "Help", style="bold"),
            classes="dialog-title",
        )
        yield Plain(key_table(self.lines), classes="dialog-text")
        yield Plain(Text("Everywhere", style="bold"), classes="dialog-title help-everywhere")
        yield Plain(key_table(self.general), classes="dialog-text")
        yield Plain(
            Text("Press any key to close this help.", style="italic"), classes="dialog-keys"
        )

    def press(self, key: str) -> bool:
        if key in (*QUIT_KEYS, EXPERIMENTER_KEY):
            return False
        self.dismiss(None)
        return True


class ExperimenterScreen(Dialog):
    """The experimenter's controls: p pause, a abort (with a reason), anything else: back."""

    def body(self) -> ComposeResult:
        text = Text()
        text.append("Experimenter controls\n\n", style="bold")
        for key, what in (
            (
                EXPERIMENTER_CHOICES["pause"],
                "pause the session (the participant sees a pause screen)",
            ),
            (
                EXPERIMENTER_CHOICES["abort"],
                "abort the session (asks for a reason; cannot be undone)",
            ),
            ("any other key", "back to the study"),
        ):
            text.append(f" {key} ", style="bold reverse")
            text.append(f" {what}\n")
        yield Plain(text, classes="dialog-text")

    def press(self, key: str) -> bool:
        if key in QUIT_KEYS:
            return False
        self.dismiss({k: choice for choice, k in EXPERIMENTER_CHOICES.items()}.get(key))
        return True


class TextDialog(Dialog):
    """A line typed into a dialog: Enter sends it (the dialog's result), Escape: back (None)."""

    HEADING = ""
    PROMPT = ""
    FIELD: dict = {}
    """The Input's options (placeholder, id, max_length, password)."""
    REQUIRED = ""
    """What is said when Enter sends nothing ("": an empty line is sent as it is)."""

    def body(self) -> ComposeResult:
        yield Plain(Text(self.HEADING, style="bold"), classes="dialog-title")
        yield Plain(self.PROMPT, classes="dialog-text")
        yield Input(**self.FIELD)
        if self.REQUIRED:
            yield Plain("", classes="dialog-error")

    def on_mount(self) -> None:
        self.query_one(Input).focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        if self.REQUIRED and not event.value.strip():
            self.query_one(".dialog-error", Plain).update(self.REQUIRED)
            return
        self.dismiss(event.value)

    def press(self, key: str) -> bool:
        if key == "escape":
            self.dismiss(None)
            return True
        return False


class AbortReasonScreen(TextDialog):
    """A typed reason for aborting; Enter sends it (then a confirmation), Escape cancels."""

    HEADING = "Abort the session"
    PROMPT = "Type the reason (it is logged), then press Enter. Escape: back."
    FIELD = {"placeholder": "reason", "id": "abort-reason", "max_length": 500}
    REQUIRED = "A reason is needed."


class PausedScreen(Dialog):
    """Blocks the study until the experimenter resumes it (ctrl+e)."""

    def body(self) -> ComposeResult:
        text = Text(justify="center")
        text.append("Paused by the experimenter\n\n", style="bold")
        text.append("Please wait: the researcher will continue the session.\n\n")
        text.append(f"Experimenter: press {EXPERIMENTER_KEY} to resume.", style="italic")
        yield Plain(text, classes="dialog-text")

    def press(self, key: str) -> bool:
        return key not in (*QUIT_KEYS, EXPERIMENTER_KEY)
