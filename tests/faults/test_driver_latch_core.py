"""The driver's own e-stop latch (rehab_sim.core.driver_rules.DriverLatch, issue 15).

Who may set it, and the one way to clear it: an explicit reset with the limb at rest. A
supervisor that merely publishes a state that is not an e-stop (a restarted one publishes
IDLE) never clears it.
"""

from __future__ import annotations

import pytest

from rehab_sim.core.driver_rules import DriverLatch

REST = [0.0, 0.01]
MOVING = [0.0, 0.3]


def test_a_supervisor_estop_latches_and_its_later_states_do_not_release() -> None:
    latch = DriverLatch()
    assert latch.on_supervisor(False, 0.0, REST) == ''
    assert not latch.latched
    assert 'latched' in latch.on_supervisor(True, 1.0, REST)
    for t in (1.1, 1.2, 9.0):      # IDLE / READY / RUNNING from any supervisor
        assert latch.on_supervisor(False, t, REST) == ''
        assert latch.latched
    assert latch.trips == 1 and latch.reason == 'supervisor e-stop'


def test_reset_releases_only_at_rest() -> None:
    latch = DriverLatch(rest_speed=0.05)
    latch.trip('driver/estop')
    ok, msg = latch.request_reset(0.0, MOVING)
    assert not ok and 'moving' in msg and latch.latched
    ok, msg = latch.request_reset(0.0, [float('nan'), 0.0])   # no valid measurement
    assert not ok and latch.latched
    ok, msg = latch.request_reset(0.0, REST)
    assert ok and not latch.latched and 'driver/estop' in msg


def test_reset_before_the_supervisor_leaves_its_estop_is_armed_then_released() -> None:
    latch = DriverLatch(arm_window=5.0)
    latch.on_supervisor(True, 0.0, REST)
    ok, msg = latch.request_reset(1.0, REST)         # its new state is still on the way
    assert ok and 'armed' in msg and latch.latched
    assert 'released' in latch.on_supervisor(False, 1.1, REST)
    assert not latch.latched


def test_the_other_order_releases_at_once() -> None:
    latch = DriverLatch()
    latch.on_supervisor(True, 0.0, REST)
    latch.on_supervisor(False, 1.0, REST)              # IDLE first (no release by itself)
    assert latch.latched
    ok, msg = latch.request_reset(1.01, REST)
    assert ok and not latch.latched and 'released' in msg


def test_an_armed_reset_expires_and_is_void_once_the_limb_moves() -> None:
    latch = DriverLatch(arm_window=5.0)
    latch.on_supervisor(True, 0.0, REST)
    latch.request_reset(1.0, REST)
    assert latch.on_supervisor(False, 7.0, REST) == ''     # 6 s later: expired
    assert latch.latched
    latch.on_supervisor(True, 8.0, REST)
    latch.request_reset(8.0, REST)
    assert latch.on_supervisor(False, 8.1, MOVING) == ''   # moving when it would release
    assert latch.latched


def test_a_lost_supervisor_latches_and_disarms_and_its_successor_cannot_release() -> None:
    latch = DriverLatch()
    assert latch.supervisor_lost() == ''       # never seen one: nothing to lose
    assert not latch.latched
    latch.on_supervisor(False, 0.0, REST, in_session=True)      # RUNNING
    assert 'supervisor lost' in latch.supervisor_lost()
    assert latch.latched
    # the restarted supervisor publishes IDLE, then READY: still latched
    latch.on_supervisor(False, 1.0, REST)
    latch.on_supervisor(False, 1.1, REST)
    assert latch.latched
    # its reset (explicit, at rest) does release
    ok, _ = latch.request_reset(2.0, REST)
    assert ok and not latch.latched


def test_an_armed_reset_does_not_survive_the_supervisor() -> None:
    latch = DriverLatch()
    latch.on_supervisor(True, 0.0, REST)
    latch.request_reset(0.5, REST)             # armed: waiting for the supervisor's state
    latch.supervisor_lost()
    latch.on_supervisor(False, 1.0, REST)      # a new supervisor's IDLE
    assert latch.latched


def test_a_new_trip_while_armed_disarms() -> None:
    latch = DriverLatch()
    latch.on_supervisor(True, 0.0, REST)
    latch.request_reset(0.5, REST)
    latch.trip('e-stop button')
    latch.on_supervisor(False, 0.6, REST)
    assert latch.latched


@pytest.mark.parametrize('rest, window', [(0.0, 1.0), (0.05, 0.0), (-1.0, 1.0)])
def test_bad_configuration_is_refused(rest: float, window: float) -> None:
    with pytest.raises(ValueError, match='must be > 0'):
        DriverLatch(rest_speed=rest, arm_window=window)


def test_a_supervisor_lost_outside_a_session_does_not_latch() -> None:
    """No exercise runs: a supervisor starved past its lease while the station starts up
    must not leave a driver that only a reset at rest can release. One lost in ESTOP or in
    a session does latch (the test above)."""
    latch = DriverLatch()
    latch.on_supervisor(False, 0.0, REST)      # IDLE, INITIALIZING or READY
    assert latch.supervisor_lost() == '' and not latch.latched
    latch.on_supervisor(False, 1.0, REST, in_session=True)
    latch.on_supervisor(False, 2.0, REST)      # the session ended (DONE)
    assert latch.supervisor_lost() == '' and not latch.latched
    latch.on_supervisor(True, 3.0, REST)       # ESTOP: latched, and stays so when lost
    assert latch.latched
    latch.supervisor_lost()
    assert latch.latched and latch.reason == 'supervisor e-stop'
