"""Exceptions of rehab_bringup: each names the file and the key that is wrong."""

from __future__ import annotations


class ConfigError(ValueError):
    """A robots / exercises / protocol file is invalid.

    ``str(err)`` reads ``<file>:<line>: <dotted.key>: <what is wrong>`` so an editor can jump
    to it; ``err.path`` and ``err.key`` hold the parts for tests and tools.
    """

    def __init__(self, message: str, path: str = '', key: str = '', line: int | None = None
                 ) -> None:
        self.path = path
        self.key = key
        self.line = line
        self.reason = message
        where = path
        if line is not None and path:
            where = f'{path}:{line}'
        parts = [p for p in (where, key) if p]
        super().__init__(': '.join([*parts, message]))


class AssertionSyntaxError(ValueError):
    """An expected-outcome assertion cannot be parsed; says where in the text."""


class SessionError(RuntimeError):
    """A session could not run to its end (node died, timeout, service refused)."""


class SessionAborted(RuntimeError):
    """The operator interrupted the session (SIGINT / SIGTERM)."""
