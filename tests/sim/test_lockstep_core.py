"""Lock-step flow control of observers (rehab_sim.core.lockstep, ROS-free)."""

from __future__ import annotations

from rehab_sim.core.lockstep import ObserverWindow

MS = 1_000_000


def test_the_driver_waits_for_an_observer_more_than_the_window_behind() -> None:
    w = ObserverWindow(window_ns=250 * MS, timeout=2.0)
    assert w.blocking(10_000 * MS, wall=0.0) == ''          # nobody reported: never wait
    w.report('/metrics', 1_000 * MS, 1000, wall=0.0)
    assert w.blocking(1_250 * MS, wall=0.1) == ''            # exactly the window ahead
    assert w.blocking(1_251 * MS, wall=0.1) == '/metrics'
    w.report('/metrics', 1_100 * MS, 1100, wall=0.2)
    assert w.blocking(1_340 * MS, wall=0.2) == ''


def test_the_slowest_of_several_observers_holds_the_driver() -> None:
    w = ObserverWindow(window_ns=250 * MS, timeout=2.0)
    w.report('/metrics', 2_000 * MS, 2000, wall=0.0)
    w.report('/recorder', 1_000 * MS, 1000, wall=0.0)
    assert w.blocking(1_500 * MS, wall=0.1) == '/recorder'


def test_a_silent_observer_is_dropped_and_counts_again_when_it_reports() -> None:
    w = ObserverWindow(window_ns=250 * MS, timeout=2.0)
    w.report('/recorder', 1_000 * MS, 1000, wall=0.0)
    assert w.blocking(2_000 * MS, wall=1.9) == '/recorder'   # still within its timeout
    assert w.blocking(2_000 * MS, wall=2.1) == ''            # killed or hung: dropped
    assert w.dropped() == ['/recorder']
    w.report('/recorder', 1_500 * MS, 1500, wall=3.0)
    assert w.dropped() == [] and w.blocking(2_000 * MS, wall=3.0) == '/recorder'


def test_a_restarted_observer_and_a_reset_clock_start_over() -> None:
    w = ObserverWindow(window_ns=250 * MS, timeout=2.0)
    w.report('/metrics', 5_000 * MS, 5000, wall=0.0)
    w.report('/metrics', 10 * MS, 10, wall=0.5)              # a new process: fewer counted
    assert w.blocking(500 * MS, wall=0.5) == '/metrics'
    w.reset()                                                # sim/reset: tick 0 again
    assert w.blocking(500 * MS, wall=0.6) == ''
