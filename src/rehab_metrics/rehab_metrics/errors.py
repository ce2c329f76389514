"""Exceptions of rehab_metrics: each says what was wrong and where."""

from __future__ import annotations


class MetricInputError(ValueError):
    """Input to a metric function is unusable (wrong shape, empty, non-finite).

    The message names the argument and what is wrong with it.
    """


class MalformedMessageError(ValueError):
    """A message fed to the session analyzer is malformed (array lengths disagree, NaN...).

    The analyzer rejects the message, counts it per topic and keeps going; the message says
    which topic and which field.
    """


class AnalysisError(RuntimeError):
    """Offline analysis cannot proceed (no bag, nothing readable, output not writable)."""


class ReportError(RuntimeError):
    """A report cannot be built (no bag and no metrics.json in the session folder...)."""
