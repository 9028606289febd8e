"""The terminal driver of ``lfdtui run`` / ``resume`` / ``replay``: Textual's Linux driver, but

- it draws on **stdout** (Textual's draws on stderr), so ``lfdtui run 2>errors.log`` works:
  only stdin and stdout must be the terminal, and stderr stays free for messages;
- it asks the **terminal** for its size (``os.get_terminal_size`` on stdout, then stdin),
  never ``$COLUMNS`` / ``$LINES``: a stale value left by a wrapper or an inner shell made the
  app draw for the wrong size (``shutil.get_terminal_size`` prefers the variables);
- it blanks its screen before leaving it, so no frame is left above the prompt (after
  resizes tmux carried the last frame's top rows over to the shell's screen);
- a hangup ends the app even when it was started with SIGHUP ignored (``nohup``, some
  launchers): without its terminal a session has nobody to answer it, and every event was
  already fsynced, so the log is left valid and resumable (`restore_hangup`).

Both drivers here (`StdoutDriver` in a terminal, `BoundedWebDriver` in a served browser tab)
lay out for at most `lfdtui.tui.size_bound.max_size()` columns and rows, whatever the
terminal, the browser or an in-band resize sequence typed into the input claims: a 30000 x
30000 window grew the app by gigabytes in seconds. A bigger terminal shows the app in its
top-left corner.
"""

from __future__ import annotations

import os
import signal
import sys

from textual import events
from textual.drivers.linux_driver import LinuxDriver
from textual.drivers.web_driver import WebDriver
from textual.geometry import Size

from lfdtui.tui.size_bound import bounded


def terminal_size(default: tuple[int, int] = (80, 24)) -> tuple[int, int]:
    """(columns, rows) of the terminal on stdout, else stdin, else `default`."""
    for stream in (sys.__stdout__, sys.__stdin__):
        if stream is None:  # (no such stream: a daemon's, say)
            continue
        try:
            size = os.get_terminal_size(stream.fileno())
        except (AttributeError, ValueError, OSError):
            continue
        if size.columns > 0 and size.lines > 0:
            return size.columns, size.lines
    return default


def forget_size_variables() -> None:
    """Drop ``$COLUMNS`` / ``$LINES`` from this process: the terminal's own size is the truth,
    and a stale value misled every reader of the variables (Rich, ``shutil``): with
    ``COLUMNS=100`` a resize to 100 columns left the app's last frame above the shell prompt
    after quitting."""
    for name in ("COLUMNS", "LINES"):
        os.environ.pop(name, None)


def restore_hangup() -> None:
    """Let SIGHUP end the process (its default) even if it was ignored when we started."""
    if signal.getsignal(signal.SIGHUP) == signal.SIG_IGN:
        signal.signal(signal.SIGHUP, signal.SIG_DFL)


class BoundedSize:
    """A driver mixin: every resize event (from the size the driver detects or from an
    in-band sequence in the input) is clamped to `max_size()`."""

    def process_message(self, message) -> None:
        if isinstance(message, events.Resize):
            message = bounded_resize(message)
        super().process_message(message)  # type: ignore[misc]


def bounded_resize(event: events.Resize) -> events.Resize:
    """`event` with its size clamped to `max_size()` (itself when already within)."""
    size = Size(*bounded(event.size.width, event.size.height))
    if size == event.size:
        return event
    return events.Resize(size, size, pixel_size=event.pixel_size)


class StdoutDriver(BoundedSize, LinuxDriver):
    """Textual's Linux driver drawing on stdout and sizing itself from the terminal."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._file = sys.__stdout__
        self._size = self._get_terminal_size()  # the app's size until the first resize

    def _get_terminal_size(self) -> tuple[int, int]:
        return bounded(*terminal_size())

    def stop_application_mode(self) -> None:
        # Blank the app's screen before leaving it: after resizes, tmux carried the top rows
        # of the last frame over to the shell's screen, above the prompt.
        self.write("\x1b[H\x1b[2J")
        super().stop_application_mode()


class BoundedWebDriver(BoundedSize, WebDriver):
    """Textual's web driver (a served browser tab), its sizes clamped to `max_size()`."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if self._size is not None:  # from $COLUMNS / $ROWS
            self._size = bounded(*self._size)

    def on_meta(self, packet_type: str, payload: dict[str, object]) -> None:
        if packet_type == "resize":
            width, height = payload.get("width"), payload.get("height")
            if type(width) is not int or type(height) is not int:
                return  # not a size: ignored
            columns, rows = bounded(width, height)
            payload = {**payload, "width": columns, "height": rows}
        super().on_meta(packet_type, payload)


def driver_class() -> type | None:
    """The driver for a terminal session: None (Textual's choice) for a served browser tab
    (``TEXTUAL_DRIVER`` is set) or where the Linux driver does not apply."""
    if os.environ.get("TEXTUAL_DRIVER") or sys.platform == "win32":
        return None
    return StdoutDriver
