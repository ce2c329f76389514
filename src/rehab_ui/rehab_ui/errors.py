"""Errors of rehab_ui; each says what was wrong and where."""

from __future__ import annotations

__all__ = ['CommandError', 'UiConfigError']


class CommandError(ValueError):
    """A console command refused before it reached the robot.

    ``status`` is the HTTP status the server answers with (400 invalid, 401 no secret,
    403 wrong secret or origin, 404 unknown command, 409 not possible in this state,
    429 too many).
    """

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = int(status)
        self.message = message


class UiConfigError(ValueError):
    """ui_node cannot start with this configuration."""
