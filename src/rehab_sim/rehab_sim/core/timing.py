"""The real-time loop's own account of its timing (ROS-free; times in integer ns).

A driver in real time knows when each tick was due (its deadline on the monotonic clock)
and when the command answering that tick's state arrived (a hosted controller answers
within the tick; a controller node over DDS some time later, or never). :class:`LoopTiming`
keeps, per diagnostics window and since the start: how many ticks were answered within one
period of their deadline, the longest run of ticks that were not, and the distribution of
the answer latency (answer time - deadline). That is the loop as the robot sees it, whatever
an outside observer's own scheduling does.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ['LoopTiming']


@dataclass
class LoopTiming:
    """Per-tick answer latency of a real-time loop with period ``period_ns``."""

    period_ns: int
    ticks: int = 0
    within: int = 0
    run: int = 0
    longest_run: int = 0
    window_longest_run: int = 0
    _due: dict[int, int] = field(default_factory=dict)
    _latency: list[int] = field(default_factory=list)

    def due(self, tick: int, deadline_ns: int) -> None:
        """Tick ``tick``'s state went out for the deadline ``deadline_ns``; the tick before
        the previous one is judged now if its answer never came."""
        self._due[tick] = deadline_ns
        for old in [k for k in self._due if k < tick - 1]:
            del self._due[old]
            self._judge(None)

    def answered(self, tick: int, t_ns: int) -> None:
        """The command answering tick ``tick`` arrived at ``t_ns``."""
        deadline = self._due.pop(tick, None)
        if deadline is not None:
            self._judge(t_ns - deadline)

    def _judge(self, latency_ns: int | None) -> None:
        self.ticks += 1
        if latency_ns is not None:
            self._latency.append(latency_ns)
        if latency_ns is not None and latency_ns < self.period_ns:
            self.within += 1
            self.run = 0
            return
        self.run += 1
        self.longest_run = max(self.longest_run, self.run)
        self.window_longest_run = max(self.window_longest_run, self.run)

    def window(self) -> dict[str, float]:
        """The latency of the answers since the last window (ms: p50, p99, max) and the
        longest miss run in it; starts a new window."""
        lat = np.asarray(self._latency, dtype=np.float64) / 1e6
        out = {'answered': float(lat.size),
               'latency_p50_ms': float(np.percentile(lat, 50)) if lat.size else float('nan'),
               'latency_p99_ms': float(np.percentile(lat, 99)) if lat.size else float('nan'),
               'latency_max_ms': float(lat.max()) if lat.size else float('nan'),
               'window_longest_miss_run': float(self.window_longest_run)}
        self._latency = []
        self.window_longest_run = self.run
        return out
