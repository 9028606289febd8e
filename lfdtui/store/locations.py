"""Where lfdtui keeps things when not told (the sessions folder), and how it was started.

Every command, the app and the `lfdtui resume ...` hints take the default from here, so that
``$LFDTUI_SESSIONS`` is honoured everywhere; `lfdtui serve` and the app it starts agree on
``$LFDTUI_SERVED`` here. Import-light (no numpy).
"""

from __future__ import annotations

import os
from pathlib import Path

SESSIONS_ENV = "LFDTUI_SESSIONS"
"""The environment variable naming the default sessions folder."""
SESSIONS_FALLBACK = "sessions"
"""The default sessions folder when `SESSIONS_ENV` is not set, relative to the working folder."""
SESSIONS_DEFAULT_TEXT = f"${SESSIONS_ENV} or ./{SESSIONS_FALLBACK}"
"""The default, as the commands' help states it."""
SERVED_ENV = "LFDTUI_SERVED"
"""Set by `lfdtui serve` for its tabs' `lfdtui run` and `lfdtui join` processes."""


def default_sessions_dir() -> Path:
    """`$LFDTUI_SESSIONS`, else ./sessions."""
    return Path(os.environ.get(SESSIONS_ENV, SESSIONS_FALLBACK))


def sessions_dir(given: str | Path | None) -> Path:
    """`given` as a path, else `default_sessions_dir()`."""
    return Path(given) if given is not None else default_sessions_dir()


def served() -> bool:
    """Whether this process is a browser tab's app of `lfdtui serve`."""
    return bool(os.environ.get(SERVED_ENV))
