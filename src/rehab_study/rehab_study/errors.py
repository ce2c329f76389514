"""Errors of rehab_study: each says what was wrong and where."""

from __future__ import annotations

__all__ = ['StudyError', 'StudyMismatch']


class StudyError(RuntimeError):
    """A study could not run (bad arguments, no scheduler, a broken results file)."""


class StudyMismatch(StudyError, ValueError):
    """An --out folder holds another study (protocol, subjects or seed differ)."""
