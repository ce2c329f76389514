"""sim_node safety over DDS (lock-step except the real-time watchdog test): bad commands
rejected and counted, lock-step misses and the watchdog, e-stop from the supervisor, the
reset and set_patient services."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from std_srvs.srv import Trigger

from rehab_interfaces.msg import EffortCommand, RobotState, SessionState
from rehab_interfaces.srv import SetPatient
from rehab_sim import contract
from rehab_sim.core.sim import SimConfig, Simulator
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

pytestmark = pytest.mark.graph

STATUS_WATCHDOG, STATUS_LIMIT, STATUS_ESTOP = 1, 2, 4
STATUS_REJECTED, STATUS_FAULT, STATUS_MISS = 8, 16, 32


def _states_until(ros: RosClient, states: list[RobotState], tick: int) -> dict[int, RobotState]:
    ros.spin_until(lambda: any(s.tick >= tick for s in states), timeouts.SESSION,
                   f'robot_state tick {tick}')
    return {s.tick: s for s in states}


class _Answerer:
    """Answers robot_state from the test process; ``policy(state) -> command | None``.

    In lock-step every state is answered. With ``newest_only`` (a real-time sim) every state
    is still kept in ``states`` but only the newest is answered (a keep-last-1 reader): a
    test process lagging on a loaded machine would otherwise answer a queue of states older
    than the sim's watchdog and have every command refused. ``answered`` is the last state
    answered with a command.
    """

    def __init__(self, ros: RosClient, policy: Any, newest_only: bool = False) -> None:
        self.pub = ros.node.create_publisher(EffortCommand, contract.EFFORT_COMMAND,
                                             contract.control_qos())
        self.states: list[RobotState] = []
        self.answered: RobotState | None = None
        self.policy = policy
        if newest_only:
            ros.node.create_subscription(RobotState, contract.ROBOT_STATE, self.states.append,
                                         contract.control_qos(1000))
            ros.node.create_subscription(RobotState, contract.ROBOT_STATE, self._answer,
                                         contract.control_qos(1))
        else:
            ros.node.create_subscription(RobotState, contract.ROBOT_STATE, self._on,
                                         contract.control_qos(1000))

    def _on(self, msg: RobotState) -> None:
        self.states.append(msg)
        self._answer(msg)

    def _answer(self, msg: RobotState) -> None:
        cmd = self.policy(msg)
        if cmd is not None:
            self.answered = msg
            self.pub.publish(cmd)


def _command(state: RobotState, effort: list[float], names: list[str] | None = None,
             tick: int | None = None) -> EffortCommand:
    cmd = EffortCommand()
    cmd.header = state.header
    cmd.tick = state.tick if tick is None else tick
    cmd.name = list(state.name) if names is None else names
    cmd.effort = effort
    return cmd


def test_bad_commands_rejected_counted_and_never_applied(graph: Graph, ros: RosClient) -> None:
    bad = {
        20: lambda s: _command(s, [-0.9], names=['shoulder']),
        40: lambda s: _command(s, [-0.9, -0.9]),
        60: lambda s: _command(s, [math.nan]),
        80: lambda s: _command(s, [math.inf]),
        100: lambda s: _command(s, [-0.9], tick=s.tick + 5),  # from the future
    }

    def policy(s: RobotState) -> EffortCommand:
        make = bad.get(s.tick)
        return make(s) if make else _command(s, [0.1])

    answer = _Answerer(ros, policy)
    graph.start('sim_node', name='sim', params={
        'robot': 'elbow', 'patient': 'none', 'initial_position': [1.0],
        'lockstep_timeout': 2.0})
    by_tick = _states_until(ros, answer.states, 130)
    # Lock-step is deterministic: the simulator core fed the same commands (the bad ones
    # rejected) gives the effort the node must have applied on every tick.
    core = Simulator('elbow', SimConfig(initial_position=(1.0,)))
    expected = {}
    for k in range(130):
        core.submit_command(k + 5 if k == 100 else k, ['shoulder'] if k == 20 else ['elbow'],
                            [-0.9, -0.9] if k == 40 else [math.nan] if k == 60 else
                            [math.inf] if k == 80 else [-0.9] if k == 100 else [0.1])
        expected[k + 1] = core.step()
    for i, tick in enumerate(sorted(bad), start=1):
        after = by_tick[tick + 1]
        assert after.commands_rejected == i, tick
        assert after.status & STATUS_REJECTED, tick
        # the safe stop (it holds the forearm against gravity and brakes its slow fall),
        # never the bad -0.9 nor the old 0.1
        assert after.effort[0] == pytest.approx(float(expected[tick + 1].effort[0]),
                                                abs=1e-9), tick
        assert after.effort[0] * after.velocity[0] <= 0.0, tick
        assert after.effort[0] >= 0.225 * math.sin(after.position[0]) - 1e-3, tick
        assert abs(after.effort[0] - 0.1) > 1e-3
        assert not by_tick[tick + 2].status & STATUS_REJECTED     # next good one accepted
        assert by_tick[tick + 2].effort[0] == pytest.approx(0.1)
    assert by_tick[130].commands_rejected == len(bad)
    assert all(abs(s.effort[0]) <= 1.2 for s in answer.states)


def test_lockstep_miss_then_watchdog_within_the_configured_time(graph: Graph,
                                                                ros: RosClient) -> None:
    stop_at = 30

    def policy(s: RobotState) -> EffortCommand | None:
        return _command(s, [0.4, 0.4]) if s.tick < stop_at else None

    answer = _Answerer(ros, policy)
    graph.start('sim_node', name='sim', params={
        'robot': 'finger', 'patient': 'none', 'watchdog_timeout': 0.01,
        'lockstep_timeout': 0.02})
    by_tick = _states_until(ros, answer.states, stop_at + 20)
    assert not by_tick[stop_at].status & STATUS_WATCHDOG
    assert by_tick[stop_at + 1].status & STATUS_MISS      # answer to stop_at never came
    first = min(t for t in by_tick if t > stop_at and by_tick[t].status & STATUS_WATCHDOG)
    # last command answered tick stop_at - 1; 10 ms at 1 kHz later the watchdog holds
    assert first - (stop_at - 1) == pytest.approx(11, abs=1)
    assert by_tick[first].watchdog_trips == 1
    s = by_tick[first + 5]
    assert all(e * v <= 0.0 for e, v in zip(s.effort, s.velocity, strict=True))
    assert s.deadline_misses >= 5


def test_realtime_watchdog_trips_in_wall_time(graph: Graph, ros: RosClient) -> None:
    sending = [True]

    def policy(s: RobotState) -> EffortCommand | None:
        return _command(s, [0.3]) if sending[0] else None

    answer = _Answerer(ros, policy, newest_only=True)
    graph.start('sim_node', name='sim', params={
        'robot': 'elbow', 'patient': 'none', 'mode': 'realtime', 'watchdog_timeout': 0.05,
        'initial_position': [1.0]})
    ros.spin_until(lambda: any(s.effort and s.effort[0] == pytest.approx(0.3)
                               for s in answer.states[-20:]), timeouts.NODE_START,
                   'commanded effort applied')
    sending[0] = False
    n0 = len(answer.states)
    assert answer.answered is not None
    last_cmd_stamp = answer.answered.header.stamp
    ros.spin_until(lambda: any(s.status & STATUS_WATCHDOG for s in answer.states[n0:]),
                   timeouts.MESSAGE, 'STATUS_WATCHDOG')
    trip = next(s for s in answer.states[n0:] if s.status & STATUS_WATCHDOG)
    dt = (trip.header.stamp.sec - last_cmd_stamp.sec) + \
        (trip.header.stamp.nanosec - last_cmd_stamp.nanosec) * 1e-9
    # the sim accepted the last command at or after that state's stamp: never earlier than
    # the configured 50 ms (one tick of slack), later only by the answer's latency (load)
    assert 0.05 - 0.002 <= dt <= 0.05 + 0.1
    # the safe stop, not the held 0.3: beyond holding the forearm's weight it only brakes
    gravity = 0.225 * math.sin(trip.position[0])
    assert abs(trip.effort[0] - 0.3) > 1e-3
    assert (trip.effort[0] - gravity) * trip.velocity[0] <= 1e-3 * abs(trip.velocity[0])


def test_estop_from_supervisor_forces_safe_torque(graph: Graph, ros: RosClient) -> None:
    answer = _Answerer(ros, lambda s: _command(s, [0.8]))
    sup = ros.node.create_publisher(SessionState, contract.SUPERVISOR_STATE,
                                    contract.supervisor_state_qos())
    graph.start('sim_node', name='sim', params={'robot': 'elbow', 'patient': 'none',
                                                'initial_position': [1.0]})
    _states_until(ros, answer.states, 10)
    sup.publish(SessionState(state=SessionState.STATE_ESTOP))
    ros.spin_until(lambda: any(s.status & STATUS_ESTOP for s in answer.states),
                   timeouts.MESSAGE, 'STATUS_ESTOP')
    first = next(s for s in answer.states if s.status & STATUS_ESTOP)
    by_tick = _states_until(ros, answer.states, first.tick + 1000)
    stop = [by_tick[t] for t in range(first.tick, first.tick + 1001)]
    assert all(s.status & STATUS_ESTOP for s in stop)
    # the stop, not the commanded 0.8: it brakes the rising forearm (never pushing it up
    # more than its weight), brings it to rest and holds it there against gravity
    speed = np.abs([s.velocity[0] for s in stop])
    rest = int(np.flatnonzero(speed < 0.01)[0])
    assert rest < 300                                             # 0.3 s
    assert all(-1.2 <= s.effort[0] <= 0.225 * math.sin(s.position[0]) + 1e-3
               for s in stop[:rest] if s.velocity[0] > 0.0)
    q_rest = stop[rest].position[0]
    assert all(abs(s.position[0] - q_rest) < 1e-3 for s in stop[rest:])
    assert stop[-1].effort[0] == pytest.approx(0.225 * math.sin(stop[-1].position[0]),
                                               abs=1e-3)
    # The driver owns its latch: a supervisor state that is no e-stop does not release it
    # (issue 15), driver/reset with the limb at rest does.
    sup.publish(SessionState(state=SessionState.STATE_RUNNING))
    later = _states_until(ros, answer.states, first.tick + 1300)
    assert all(later[t].status & STATUS_ESTOP for t in range(first.tick + 1001,
                                                             first.tick + 1301))
    res = ros.call(Trigger, contract.DRIVER_RESET, resend_every=timeouts.SERVICE_RESEND)
    assert res.success, res.message
    ros.spin_until(lambda: answer.states[-1].effort[0] == pytest.approx(0.8),
                   timeouts.MESSAGE, 'effort restored after driver/reset')


def test_reset_and_set_patient_services(graph: Graph, ros: RosClient) -> None:
    answer = _Answerer(ros, lambda s: _command(s, [0.0]))
    graph.start('sim_node', name='sim', params={'robot': 'elbow', 'patient': 'relaxed'})
    _states_until(ros, answer.states, 50)
    res = ros.call(SetPatient, 'set_patient', SetPatient.Request(profile='no_such'))
    assert not res.success and 'healthy' in res.message
    res = ros.call(SetPatient, 'set_patient', SetPatient.Request(
        profile='healthy', seed=3, overrides_yaml='strength: 0.5'))
    assert res.success, res.message
    n0 = len(answer.states)
    res = ros.call(Trigger, 'sim/reset')
    assert res.success
    ros.spin_until(lambda: any(s.tick == 0 for s in answer.states[n0:]), timeouts.MESSAGE,
                   'tick 0 after reset')
    first = n0 + next(i for i, s in enumerate(answer.states[n0:]) if s.tick == 0)
    ros.spin_until(lambda: any(s.tick == 5 for s in answer.states[first:]), timeouts.MESSAGE,
                   'ticks after reset')
    ticks = [s.tick for s in answer.states[first:]]
    ticks = [t for i, t in enumerate(ticks) if i == 0 or t != ticks[i - 1]]  # re-sent tick 0
    assert ticks[:6] == [0, 1, 2, 3, 4, 5]
    assert answer.states[first].commands_rejected == 0   # counters cleared


def test_lockstep_waits_for_the_target_once_targets_flow(graph: Graph, ros: RosClient) -> None:
    from rehab_interfaces.msg import Target
    targets = ros.node.create_publisher(Target, contract.TARGET, contract.control_qos())
    stop_targets_at = 30

    def policy(s: RobotState) -> EffortCommand | None:
        cmd = _command(s, [0.0])   # command first: the sim must still wait for the target
        if s.tick < stop_targets_at:
            answer.pub.publish(cmd)
            targets.publish(Target(header=s.header, space=Target.SPACE_JOINT, name=['elbow'],
                                   position=[1.0], velocity=[0.0], acceleration=[0.0],
                                   active=True, kind='hold'))
            return None
        return cmd

    answer = _Answerer(ros, policy)
    graph.start('sim_node', name='sim', params={'robot': 'elbow', 'patient': 'healthy',
                                                'lockstep_timeout': 0.3})
    by_tick = _states_until(ros, answer.states, stop_targets_at + 5)
    assert all(by_tick[t].deadline_misses == 0 for t in range(stop_targets_at + 1))
    assert by_tick[stop_targets_at + 1].status & STATUS_MISS   # waited for the target
    assert by_tick[stop_targets_at + 5].deadline_misses >= 5
    assert not by_tick[stop_targets_at + 5].status & STATUS_WATCHDOG  # commands still flow


def test_sim_reset_is_refused_while_a_session_runs(graph: Graph, ros: RosClient) -> None:
    """sim/reset teleports the limb and sends robot time back to 0: never under a running
    session (issue 15, the clock jump), only outside one."""
    answer = _Answerer(ros, lambda s: _command(s, [0.0]))
    sup = ros.node.create_publisher(SessionState, contract.SUPERVISOR_STATE,
                                    contract.supervisor_state_qos())
    graph.start('sim_node', name='sim', params={'robot': 'elbow', 'patient': 'none',
                                                'initial_position': [1.0]})
    diags = ros.collector(DiagnosticArray, contract.DIAGNOSTICS, 10)

    def sim_sees(active: bool) -> None:
        # the sim's /diagnostics tell when it has the state (no ordering between a topic
        # and a service request)
        n0 = len(diags)
        ros.spin_until(lambda: any(kv.key == 'session_active' and kv.value == str(active)
                                   for d in diags[n0:] for st in d.status
                                   for kv in st.values), timeouts.MESSAGE + 2.0,
                       f'the sim to see session_active {active}')

    _states_until(ros, answer.states, 20)
    for state in (SessionState.STATE_RUNNING, SessionState.STATE_ASSISTING,
                  SessionState.STATE_PAUSED):
        sup.publish(SessionState(state=state))
        sim_sees(True)
        res = ros.call(Trigger, 'sim/reset')
        assert not res.success and 'session is running' in res.message, res.message
    tick = answer.states[-1].tick
    _states_until(ros, answer.states, tick + 20)
    assert all(b.tick > a.tick for a, b in zip(answer.states, answer.states[1:],
                                                strict=False)), 'robot time went back'
    sup.publish(SessionState(state=SessionState.STATE_DONE))
    sim_sees(False)
    res = ros.call(Trigger, 'sim/reset')
    assert res.success, res.message
