"""Which samples of the 1 kHz streams reach the pages, and how often.

The robot publishes a state per control tick (500 Hz - 1 kHz); a page needs 30 (at most
60) updates per second and interpolates between them. :class:`Decimator` paces the updates
on a monotonic time passed in (s); :func:`round_values` keeps the JSON small without
changing what is drawn (6 significant digits: 1 um on a 1 m link).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

__all__ = ['MAX_RATE', 'MIN_RATE', 'Decimator', 'clamp_rate', 'round_value', 'round_values']

#: Page update rates the server accepts, Hz.
MIN_RATE = 1.0
MAX_RATE = 60.0


def clamp_rate(rate: float) -> float:
    """``rate`` limited to MIN_RATE..MAX_RATE Hz (NaN -> the 30 Hz default)."""
    if not math.isfinite(rate):
        return 30.0
    return min(MAX_RATE, max(MIN_RATE, float(rate)))


class Decimator:
    """Emit at most ``rate`` updates per second on the monotonic time given to :meth:`due`.

    Late calls do not accumulate a backlog: after a stall the next update is due one
    period after the one just emitted, never a burst of catch-up updates.
    """

    def __init__(self, rate: float) -> None:
        self.rate = clamp_rate(rate)
        self.period = 1.0 / self.rate
        self._next = -math.inf
        self.emitted = 0

    def due(self, now: float) -> bool:
        """True (and the update counted) when an update is due at ``now`` (s)."""
        if now < self._next:
            return False
        # Stay on the period grid while on time; restart it after a stall.
        self._next = self._next + self.period if now - self._next < self.period else (
            now + self.period)
        self.emitted += 1
        return True

    def wait(self, now: float) -> float:
        """Seconds from ``now`` until the next update is due (0 if due already)."""
        return max(0.0, self._next - now)


def round_value(x: float, digits: int = 6) -> float | None:
    """``x`` to ``digits`` significant digits; None for NaN / inf (JSON has neither)."""
    if not math.isfinite(x):
        return None
    if x == 0.0:
        return 0.0
    return round(x, digits - 1 - int(math.floor(math.log10(abs(x)))))


def round_values(values: Iterable[float], digits: int = 6) -> list[float | None]:
    return [round_value(float(v), digits) for v in values]
