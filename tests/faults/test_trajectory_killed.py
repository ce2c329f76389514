"""The trajectory node killed while RUNNING (issue 15): stale targets end the session.

Without its trajectory the controller would hold the last target it got: the limb kept
there with no exercise, no end and no deviation check, and the session RUNNING for ever.
The supervisor watches the target stream once a target has come, as it watches the state
and the commands: silence past its staleness bound latches ESTOP, and the driver then
holds the limb where its stop brought it to rest.

Lock-step: the controller answers each state after its ``target_timeout`` with the held
target, so the loop goes on slowly and the supervisor's lock-step bound (5 s wall)
decides. Measured here: ESTOP 5.0 s wall after the kill.

In ``make test-all`` only: in a CI rehearsal (2026-12-25) the supervisor said nothing for
15 s after the SIGKILL, its 20 ms wall tick blocked, most likely in its
``count_publishers`` graph query while DDS removed the dead participant; the core rule is
in CI (tests/control/test_monitor.py, test_a_trajectory_that_goes_quiet_in_a_session_...).
"""

from __future__ import annotations

import time

import pytest

from rehab_interfaces.msg import SessionState
from tests.faults.test_supervisor_killed import _check_held, _first_latched, _stamp
from tests.graph.test_control_safety import running_graph
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

pytestmark = pytest.mark.graph

#: The supervisor's lock-step staleness bound (supervisor_node lockstep_stale_timeout).
LOCKSTEP_STALE_S = 5.0
#: Robot time the hold is watched for: with no target each tick waits the controller's
#: lock-step target_timeout (0.05 s wall), so this is about 10 s of wall time.
HOLD_S = 0.2
#: controller_node target_timeout in lock-step (its default): the wait of each tick.
TARGET_WAIT_S = 0.05


@pytest.mark.slow
def test_trajectory_killed_lockstep_estops_on_stale_targets_and_holds(
        graph: Graph, ros: RosClient) -> None:
    procs, rec = running_graph(graph, ros, mode='lockstep')
    assert rec.state() == SessionState.STATE_RUNNING
    n_states, n_robot = len(rec.states), len(rec.robot)
    t0 = time.monotonic()
    procs['trajectory'].kill()
    ros.spin_until(lambda: rec.state() == SessionState.STATE_ESTOP,
                   LOCKSTEP_STALE_S + timeouts.MESSAGE, 'ESTOP after the trajectory died')
    waited = time.monotonic() - t0
    reason = next(m.reason for _, m in rec.states[n_states:]
                  if m.state == SessionState.STATE_ESTOP)
    assert 'target stale' in reason, reason
    print(f'\ntrajectory killed -> ESTOP after {waited:.1f} s wall: {reason}')
    first = _first_latched(ros, rec, n_robot)
    t_first = _stamp(first)
    t_wall = time.monotonic()
    try:
        ros.spin_until(lambda: _stamp(rec.robot[-1][1]) - t_first >= HOLD_S,
                       timeouts.MESSAGE + 2.0 * 1000.0 * HOLD_S * TARGET_WAIT_S,
                       f'{HOLD_S} s of robot_state')
    finally:
        print(f'{len(rec.robot)} states, {_stamp(rec.robot[-1][1]) - t_first:.3f} s robot time in '
              f'{time.monotonic() - t_wall:.1f} s wall')
    _check_held([m for _, m in rec.robot if t_first <= _stamp(m) <= t_first + HOLD_S])
