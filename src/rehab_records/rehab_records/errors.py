"""Exceptions of rehab_records: each says what was wrong and where."""

from __future__ import annotations

from rehab_sim.core.pseudonym import PseudonymError  # the rule's home is the base package

__all__ = ['PseudonymError', 'RecordsError', 'SessionFolderError']


class RecordsError(RuntimeError):
    """The store cannot do what was asked (unreachable, newer schema, conflicting record)."""


class SessionFolderError(ValueError):
    """A session folder is incomplete or malformed (no metrics.json, bad config.yaml...)."""


class ExportError(RuntimeError):
    """An export cannot be written or does not validate."""
