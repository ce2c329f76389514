"""Exceptions of rehab_control: each says what was wrong and where."""

from __future__ import annotations


class ConfigError(ValueError):
    """A controller/trajectory configuration or saved state is invalid.

    The message names the offending key (field) and, where useful, the valid choices.
    """


class SongError(ValueError):
    """A song file is malformed; the message names the file and the note index."""


class ControlInputError(ValueError):
    """A control input is malformed (wrong shape, non-finite value, bad dt).

    Raised before any internal state changes, so an adaptive controller never absorbs a
    NaN; the node shell reports it as a controller fault and commands zero effort.
    """


class TrajectoryError(ValueError):
    """A trajectory generator was given inconsistent way-points or timing."""
