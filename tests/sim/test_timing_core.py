"""The real-time loop's own timing account (rehab_sim.core.timing, ROS-free)."""

from __future__ import annotations

import math

from rehab_sim.core.timing import LoopTiming

MS = 1_000_000


def test_answers_within_a_period_and_the_longest_run_of_misses() -> None:
    t = LoopTiming(period_ns=1 * MS)
    lat = [0.2, 0.3, 1.5, 2.0, 0.1, 3.0, 0.4]          # ms after each tick's deadline
    for k, ms in enumerate(lat):
        t.due(k, k * MS)
        t.answered(k, k * MS + int(ms * MS))
    assert (t.ticks, t.within, t.longest_run) == (7, 4, 2)
    w = t.window()
    assert w['answered'] == 7 and w['window_longest_miss_run'] == 2
    assert math.isclose(w['latency_max_ms'], 3.0) and math.isclose(w['latency_p50_ms'], 0.4)


def test_a_tick_never_answered_is_a_miss_once_the_next_two_are_due() -> None:
    t = LoopTiming(period_ns=1 * MS)
    t.due(0, 0)
    t.due(1, 1 * MS)          # tick 0 may still be answered (late)
    assert t.ticks == 0
    t.answered(1, 1 * MS + 100)
    t.due(2, 2 * MS)          # tick 0 is given up: a miss
    assert (t.ticks, t.within, t.run) == (2, 1, 1)
    t.answered(0, 5 * MS)     # too late to count twice
    assert t.ticks == 2
    assert t.window()['answered'] == 1
