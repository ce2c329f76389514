"""The driver contract (docs/driver_contract.md), runnable against any driver executable.

Set ``REHAB_DRIVER`` / ``REHAB_DRIVER_PARAMS`` (see conftest.py). The suite only uses the
contract's topics, services and QoS: nothing simulator specific.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty
from std_srvs.srv import Trigger

from rehab_interfaces.msg import EffortCommand, RobotState, SessionState
from rehab_sim import contract
from rehab_sim.core.robots import RobotSpec, get_robot
from tests.support import timeouts
from tests.support.ros_harness import Graph, NodeProcess, RosClient

pytestmark = pytest.mark.graph

WATCHDOG, LIMIT, ESTOP, REJECTED, FAULT = 1, 2, 4, 8, 16


class Loop:
    """A test-side controller: answers the newest state with ``self.effort`` (None: silence).

    Every state is kept (``states``, a deep reader) for the checks, but only the newest one
    is answered (a keep-last-1 reader): a real-time driver refuses a command older than its
    50 ms watchdog, and a test process that lags on a loaded machine and answered a queue of
    old states would never catch up (every command refused as stale, as CI once saw).
    """

    def __init__(self, ros: RosClient) -> None:
        self.ros = ros
        self.effort: list[float] | None = None
        self.mangle: Any = None
        self.states: list[RobotState] = []
        self.pub = ros.node.create_publisher(EffortCommand, contract.EFFORT_COMMAND,
                                             contract.control_qos())
        ros.node.create_subscription(RobotState, contract.ROBOT_STATE, self.states.append,
                                     contract.control_qos(1000))
        ros.node.create_subscription(RobotState, contract.ROBOT_STATE, self._answer,
                                     contract.control_qos(1))

    def _answer(self, s: RobotState) -> None:
        if self.effort is None:
            return
        cmd = EffortCommand(header=s.header, tick=s.tick, name=list(s.name),
                            effort=list(self.effort), controller='contract_test')
        if self.mangle is not None:
            cmd = self.mangle(cmd)
            self.mangle = None
        self.pub.publish(cmd)

    def wait(self, predicate: Any, what: str, timeout: float = timeouts.MESSAGE) -> RobotState:
        n0 = len(self.states)
        self.ros.spin_until(lambda: any(predicate(s) for s in self.states[n0:]), timeout, what)
        return next(s for s in self.states[n0:] if predicate(s))

    def next_states(self, count: int) -> list[RobotState]:
        n0 = len(self.states)
        self.ros.spin_until(lambda: len(self.states) >= n0 + count, timeouts.MESSAGE,
                            f'{count} states')
        return self.states[n0:n0 + count]


def _start(graph: Graph, ros: RosClient, driver: tuple[str, dict[str, Any]]
           ) -> tuple[NodeProcess, Loop, RobotSpec]:
    exe, params = driver
    loop = Loop(ros)
    proc = graph.start(exe, name='driver', params=params)
    first = loop.wait(lambda s: True, 'the first robot_state', timeouts.NODE_START)
    return proc, loop, get_robot(first.robot)


def _small(robot: RobotSpec) -> list[float]:
    return [0.05 * lim for lim in robot.effort_limit]


#: The stop that holds (docs/driver_contract.md, "Watchdog, e-stop, faults"): at rest
#: (every joint slower than REST, rad/s | m/s) within STOP_REST_WITHIN s of the first state
#: that reports the stop, then within STOP_BAND (rad | m) of where it came to rest.
REST = 0.05
STOP_REST_WITHIN = 0.5
STOP_BAND = 0.05


def _check_stop_holds(states: list[RobotState], robot: RobotSpec, what: str) -> None:
    """The limb came to rest and stayed there; never beyond the limits on the way."""
    t0 = states[0].header.stamp.sec + 1e-9 * states[0].header.stamp.nanosec
    for s in states:
        assert all(abs(v) <= lim for v, lim in zip(s.velocity, robot.velocity_limit,
                                                   strict=True)), (what, s.tick, s.velocity)
        assert all(abs(e) <= lim + 1e-9 for e, lim in zip(s.effort, robot.effort_limit,
                                                          strict=True)), (what, s.tick)
    rest = next((s for s in states if all(abs(v) < REST for v in s.velocity)), None)
    assert rest is not None, f'{what}: never at rest'
    t_rest = rest.header.stamp.sec + 1e-9 * rest.header.stamp.nanosec
    assert t_rest - t0 <= STOP_REST_WITHIN, (what, t_rest - t0)
    later = [s for s in states if s.tick >= rest.tick]
    drift = max(abs(q - q0) for s in later for q, q0 in zip(s.position, rest.position,
                                                            strict=True))
    assert drift < STOP_BAND, (what, drift)


def _stop_states(loop: Loop, first: RobotState, seconds: float, flag: int) -> list[RobotState]:
    """The states from ``first`` on for ``seconds`` of stamps, all still reporting ``flag``."""
    t0 = first.header.stamp.sec + 1e-9 * first.header.stamp.nanosec

    def stamp(s: RobotState) -> float:
        return s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec

    loop.ros.spin_until(lambda: stamp(loop.states[-1]) - t0 >= seconds,
                        timeouts.MESSAGE + seconds, f'{seconds} s of states in the stop')
    i = next(k for k, s in enumerate(loop.states) if s is first)
    states = [s for s in loop.states[i:] if stamp(s) - t0 <= seconds]
    assert all(s.status & flag for s in states), 'the stop ended early'
    return states


def test_state_is_consistent_and_published_at_the_control_rate(
        graph: Graph, ros: RosClient, driver: tuple[str, dict[str, Any]]) -> None:
    joints = ros.collector(JointState, contract.JOINT_STATES, contract.control_qos())
    wrench = ros.collector(WrenchStamped, contract.INTERACTION_WRENCH, contract.control_qos())
    diag = ros.collector(DiagnosticArray, contract.DIAGNOSTICS)
    proc, loop, robot = _start(graph, ros, driver)
    loop.effort = _small(robot)
    states = loop.next_states(200)
    n = robot.n_joints
    for s in states:
        assert list(s.name) == list(robot.joint_names)
        for field in ('position', 'velocity', 'effort', 'interaction'):
            values = getattr(s, field)
            assert len(values) == n and all(math.isfinite(v) for v in values), field
        assert len(s.sensor_value) == len(s.sensor_name)
        assert len(s.task_position) == len(s.task_name) == len(s.task_velocity)
        assert all(abs(e) <= lim + 1e-9 for e, lim in zip(s.effort, robot.effort_limit,
                                                          strict=True))
    ticks = [s.tick for s in states]
    assert all(b > a for a, b in zip(ticks, ticks[1:], strict=False))
    stamps = [s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in states]
    period = 1.0 / robot.control_rate
    # On average never faster than the control rate; slower only by overruns (load).
    assert (stamps[-1] - stamps[0]) / (ticks[-1] - ticks[0]) >= 0.95 * period
    ros.spin_until(lambda: joints and wrench, timeouts.MESSAGE, 'joint_states, wrench')
    assert list(joints[-1].name) == list(robot.joint_names)
    ros.spin_until(lambda: diag, 2 * timeouts.MESSAGE, '/diagnostics')
    keys = {kv.key for st in diag[-1].status for kv in st.values}
    assert {'achieved_rate', 'overruns', 'rejected_commands', 'watchdog_trips'} <= keys
    assert proc.stop() == 0


def test_no_command_means_a_safe_stop_and_command_is_applied(
        graph: Graph, ros: RosClient, driver: tuple[str, dict[str, Any]]) -> None:
    proc, loop, robot = _start(graph, ros, driver)
    # (from tick 100 on: a hardware driver's first states may precede its first feedback)
    s = loop.wait(lambda s: s.status & WATCHDOG and s.tick >= 100,
                  'STATUS_WATCHDOG without a controller')
    # without a controller the driver holds the limb where it is (it does not fall)
    _check_stop_holds(_stop_states(loop, s, 0.5, WATCHDOG), robot, 'no controller')
    loop.effort = _small(robot)
    s = loop.wait(lambda s: not s.status & WATCHDOG and list(s.effort) == pytest.approx(
        _small(robot)), 'the commanded effort applied', timeouts.NODE_START)
    loop.effort = None    # the controller dies
    trip = loop.wait(lambda s: s.status & WATCHDOG, 'the watchdog after commands stop')
    assert trip.watchdog_trips >= 1


def test_limits_and_rejections(graph: Graph, ros: RosClient,
                               driver: tuple[str, dict[str, Any]]) -> None:
    proc, loop, robot = _start(graph, ros, driver)
    loop.effort = [1e6] * robot.n_joints
    s = loop.wait(lambda s: s.status & LIMIT and not s.status & WATCHDOG, 'STATUS_LIMIT',
                  timeouts.NODE_START)
    assert all(abs(e) <= lim + 1e-9 for e, lim in zip(s.effort, robot.effort_limit,
                                                      strict=True))
    loop.effort = _small(robot)
    for mangle in (lambda c: EffortCommand(header=c.header, tick=c.tick, name=['nope'],
                                           effort=c.effort),
                   lambda c: EffortCommand(header=c.header, tick=c.tick, name=c.name,
                                           effort=[math.nan] * len(c.name)),
                   lambda c: EffortCommand(header=c.header, tick=c.tick, name=c.name,
                                           effort=list(c.effort) + [0.0])):
        before = loop.states[-1].commands_rejected
        loop.mangle = mangle
        s = loop.wait(lambda s, b=before: s.commands_rejected == b + 1, 'a rejection')
        assert all(math.isfinite(e) for e in s.effort)
        assert all(abs(e) <= lim for e, lim in zip(s.effort, robot.effort_limit, strict=True))


def _reset_at_rest(ros: RosClient, loop: Any) -> Any:
    """driver/reset once every joint is at rest (it is refused while one moves): a therapist
    presses reset after the limb has settled, not while the stop still brakes it."""
    n0 = len(loop.states)

    def settled() -> bool:
        recent = loop.states[max(n0, len(loop.states) - 20):]
        return len(recent) == 20 and all(
            max(abs(v) for v in st.velocity) < 0.5 * contract.DRIVER_REST_SPEED for st in recent)
    ros.spin_until(settled, timeouts.MESSAGE, 'the limb at rest in the stop (20 states)')
    return ros.call(Trigger, contract.DRIVER_RESET, resend_every=timeouts.SERVICE_RESEND)


def test_estop_and_reset(graph: Graph, ros: RosClient,
                         driver: tuple[str, dict[str, Any]]) -> None:
    sup = ros.node.create_publisher(SessionState, contract.SUPERVISOR_STATE,
                                    contract.supervisor_state_qos())
    proc, loop, robot = _start(graph, ros, driver)
    loop.effort = _small(robot)
    loop.wait(lambda s: not s.status & WATCHDOG, 'commanded', timeouts.NODE_START)
    sup.publish(SessionState(state=SessionState.STATE_ESTOP))
    first = loop.wait(lambda s: s.status & ESTOP, 'STATUS_ESTOP')
    # the stop brings the limb to rest and holds it there, whatever the controller sends
    _check_stop_holds(_stop_states(loop, first, 1.0, ESTOP), robot, 'e-stop')
    # The driver owns its latch: a supervisor state that is no e-stop (a restarted
    # supervisor publishing READY) does not release it ...
    sup.publish(SessionState(state=SessionState.STATE_READY))
    n0 = len(loop.states)
    loop.next_states(300)
    assert all(s.status & ESTOP for s in loop.states[n0:]), 'released without a reset'
    # ... only driver/reset with the limb at rest does, and the commands apply again.
    res = _reset_at_rest(ros, loop)
    assert res.success, res.message
    loop.wait(lambda s: not s.status & ESTOP and not s.status & WATCHDOG,
              'e-stop released by driver/reset')
    # Its own e-stop, without any supervisor: the service, then the button topic.
    res = ros.call(Trigger, contract.DRIVER_ESTOP, resend_every=timeouts.SERVICE_RESEND)
    assert res.success, res.message
    first = loop.wait(lambda s: s.status & ESTOP, 'STATUS_ESTOP from driver/estop')
    _check_stop_holds(_stop_states(loop, first, 0.5, ESTOP), robot, 'driver/estop')
    res = _reset_at_rest(ros, loop)
    assert res.success, res.message
    loop.wait(lambda s: not s.status & ESTOP, 'released again')
    button = ros.node.create_publisher(Empty, contract.DRIVER_ESTOP_BUTTON,
                                       contract.status_qos())
    ros.spin_until(lambda: button.get_subscription_count() > 0, timeouts.DISCOVERY,
                   'the driver subscribed to driver/estop_button')
    button.publish(Empty())
    loop.wait(lambda s: s.status & ESTOP, 'STATUS_ESTOP from driver/estop_button')
    res = _reset_at_rest(ros, loop)
    assert res.success, res.message
    res = ros.call(Trigger, 'sim/reset')
    assert res.success
    assert proc.stop() == 0
