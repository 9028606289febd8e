"""Errors a user can act on: each names the file, line/column or key at fault."""

from __future__ import annotations


class LfdError(Exception):
    """An error caused by user input, printed without a traceback.

    `where` is a location such as ``maps/foo.txt:3:7`` or ``study.toml: demonstrations.per_set``;
    `hint` says what to do about it.
    """

    def __init__(self, message: str, where: str | None = None, hint: str | None = None):
        self.message = message
        self.where = where
        self.hint = hint
        super().__init__(self.__str__())

    def __str__(self) -> str:
        text = f"{self.where}: {self.message}" if self.where else self.message
        if self.hint:
            text += f" ({self.hint})"
        return text


class MapError(LfdError):
    """A map file is not a valid grid world."""


class DemoError(LfdError):
    """A demonstrations file is malformed or impossible under the dynamics."""


class SimulationError(LfdError):
    """A simulated participant could not finish its session."""
