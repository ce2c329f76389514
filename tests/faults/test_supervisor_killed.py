"""The supervisor killed while RUNNING (issue 15): the driver owns its e-stop latch.

The elbow graph (sim, supervisor, trajectory hold, a PID controller) is brought to RUNNING
in passive mode, then the supervisor gets SIGKILL, as a crash would end it. The driver
notices the lapsed liveliness lease of ``supervisor/state`` and latches its stop (the stop
that holds the limb); a new supervisor that comes up and publishes its states does not
release it; only a reset at rest does (the new supervisor's ``reset``, which calls the
driver's ``driver/reset``), after which the station reaches READY again.

Lock-step (in CI): detection within a generous wall bound, the hold, no release by the new
supervisor, the release by the reset. Real time (``realtime``, make test-all): the driver's
stop within the 250 ms the issue asks for, on the robot clock (the sim stamps its states
with the system clock in real time).
"""

from __future__ import annotations

import math
import time

import pytest

from rehab_interfaces.msg import RobotState, SessionState
from tests.graph.test_control_safety import (
    LIVE_DETECT,
    Recorder,
    _reset_supervisor,
    running_graph,
)
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

pytestmark = pytest.mark.graph

ESTOP = RobotState.STATUS_ESTOP
BAND = 0.05          # rad: the limb held within this of where the stop found it
NO_RELEASE_S = 1.0   # s of robot time watched after the new supervisor is up


def _stamp(m: RobotState) -> float:
    return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec


def _first_latched(ros: RosClient, rec: Recorder, n0: int) -> RobotState:
    ros.spin_until(lambda: any(m.status & ESTOP for _, m in rec.robot[n0:]),
                   timeouts.MESSAGE, 'the driver in its e-stop after the supervisor died')
    return next(m for _, m in rec.robot[n0:] if m.status & ESTOP)


def _states_for(ros: RosClient, rec: Recorder, first: RobotState, seconds: float
                ) -> list[RobotState]:
    t0 = _stamp(first)
    ros.spin_until(lambda: _stamp(rec.robot[-1][1]) - t0 >= seconds,
                   timeouts.MESSAGE + 4 * seconds, f'{seconds} s of robot_state')
    return [m for _, m in rec.robot if t0 <= _stamp(m) <= t0 + seconds]


def _check_held(states: list[RobotState]) -> None:
    assert all(m.status & ESTOP for m in states), 'the driver released its latch'
    q0 = states[0].position[0]
    drift = max(abs(m.position[0] - q0) for m in states)
    assert drift < BAND, f'the limb moved {drift:.3f} rad in the stop'


def _restart_supervisor_and_reset(graph: Graph, ros: RosClient, rec: Recorder,
                                  lockstep: bool) -> None:
    """A new supervisor does not release the driver; its reset at rest does."""
    n_states = len(rec.states)
    graph.start('supervisor_node', name='supervisor', params={
        'robot': 'elbow', 'stale_timeout': 0.5,
        **({'use_sim_time': True} if lockstep else {})})
    ros.spin_until(lambda: len(rec.states) > n_states, timeouts.NODE_START,
                   "the new supervisor's first state")
    n0 = len(rec.robot)
    ros.spin_until(lambda: len(rec.robot) > n0, timeouts.MESSAGE, 'robot_state')
    _check_held(_states_for(ros, rec, rec.robot[n0][1], NO_RELEASE_S))
    # the new supervisor sees the driver's STATUS_ESTOP and latches its own e-stop
    ros.spin_until(lambda: rec.state() in (SessionState.STATE_ESTOP, SessionState.STATE_FAULT),
                   timeouts.MESSAGE, "the new supervisor's ESTOP (driver reports it)")
    for client in (rec.reset, rec.start_session):
        ros.spin_until(client.service_is_ready, timeouts.NODE_START, client.srv_name)
    n1 = len(rec.robot)
    _reset_supervisor(ros, rec)
    ros.spin_until(lambda: any(not m.status & ESTOP for _, m in rec.robot[n1:]),
                   timeouts.MESSAGE, 'the driver released by the reset')
    ros.spin_until(lambda: rec.state() == SessionState.STATE_READY, timeouts.NODE_START,
                   'READY after the reset')


def test_supervisor_killed_lockstep_driver_latches_holds_and_only_a_reset_releases(
        graph: Graph, ros: RosClient) -> None:
    procs, rec = running_graph(graph, ros, mode='lockstep')
    n0 = len(rec.robot)
    t0 = time.monotonic()
    procs['supervisor'].kill()
    first = _first_latched(ros, rec, n0)
    arrival = next(t for t, m in rec.robot[n0:] if m is first)
    print(f'\nLATENCY supervisor killed -> driver e-stop (lock-step): '
          f'{(arrival - t0) * 1e3:.0f} ms wall until its state arrived here')
    _check_held(_states_for(ros, rec, first, 1.0))
    _restart_supervisor_and_reset(graph, ros, rec, lockstep=True)


@pytest.mark.realtime
def test_supervisor_killed_realtime_driver_stops_within_250_ms(
        graph: Graph, ros: RosClient) -> None:
    procs, rec = running_graph(graph, ros)
    n0 = len(rec.robot)
    procs['supervisor'].kill()
    t_dead = time.time()           # kill() returns once the process is gone
    first = _first_latched(ros, rec, n0)
    latency = _stamp(first) - t_dead
    print(f'\nLATENCY supervisor killed -> driver e-stop: {max(latency, 0.0) * 1e3:.1f} ms '
          'robot clock')
    assert latency < max(0.25, LIVE_DETECT), latency
    assert math.isfinite(first.position[0])
    _check_held(_states_for(ros, rec, first, 1.0))
    _restart_supervisor_and_reset(graph, ros, rec, lockstep=False)
