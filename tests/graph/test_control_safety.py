"""The safety chain in real-time mode: sim_node paces itself at 1 kHz (elbow).

Each test brings the graph to RUNNING in passive mode (non-zero effort), then causes one
event and measures, on the test's monotonic clock, the time from the event to the first
zero-effort command (or the ESTOP state). Measured values are printed for the report.
The killed-controller test also runs in lock-step, where the sim alone must go safe.
"""

from __future__ import annotations

import bisect
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import pytest
from std_srvs.srv import Trigger

from rehab_interfaces.msg import Disturbance, EffortCommand, RobotState, SessionState
from rehab_interfaces.srv import StartSession
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import Graph, NodeProcess, RosClient

# A dead controller or sim is detected by the supervisor within its 200 ms liveliness
# lease plus 150 ms for its 20 ms poll and the delivery of the event and of the e-stop on
# a 2-core machine that this 1 kHz graph alone keeps busy (measured 190-240 ms, up to
# 325 ms under load) - still below the 0.5 s staleness fallback of these tests. On an
# overloaded machine (load average above 2 / 8 per core) the middleware's own threads are
# starved too; the bound is then relaxed to 0.5 / 1 s and a failure names the load.
_LOAD = os.getloadavg()[0] / (os.cpu_count() or 1)
LIVE_DETECT = (contract.LIVELINESS_LEASE_S + 0.15 if _LOAD <= 2.0
               else (0.5 if _LOAD <= 8.0 else 1.0))
TICK = 0.001           # elbow control period, s
WATCHDOG_S = 0.012     # the sim's command watchdog in the killed-controller test, s


class Recorder:
    """Effort commands, states and supervisor states with their local arrival time, and
    this process's clients of the supervisor.

    The callbacks and the queries stay cheap (running maximum, bisection on the arrival
    times, incremental scans): the test process must keep up with two 1 kHz topics while
    it polls, or its own reader history overflows and it loses the samples it measures.
    Every endpoint of this process is created before the nodes start: a new endpoint in
    the running graph means discovery traffic to every node, and with Fast DDS's shared
    memory transport that has stalled the 1 kHz sim for ~0.3 s (a lapsed liveliness lease:
    a correct e-stop, but not the event under test).
    """

    def __init__(self, ros: RosClient) -> None:
        self.commands: list[tuple[float, EffortCommand]] = []
        self.command_times: list[float] = []
        self.last_command_tick = -1
        self.states: list[tuple[float, SessionState]] = []
        self.robot: list[tuple[float, RobotState]] = []
        ros.node.create_subscription(EffortCommand, contract.EFFORT_COMMAND,
                                     self._on_command, contract.control_qos())
        ros.node.create_subscription(SessionState, contract.SUPERVISOR_STATE,
                                     lambda m: self.states.append((time.monotonic(), m)),
                                     contract.latched_qos())
        ros.node.create_subscription(RobotState, contract.ROBOT_STATE,
                                     lambda m: self.robot.append((time.monotonic(), m)),
                                     contract.control_qos())
        self.start_session = ros.node.create_client(StartSession, 'start_session')
        self.estop = ros.node.create_client(Trigger, 'estop')
        self.reset = ros.node.create_client(Trigger, 'reset')
        self.disturbance = ros.node.create_publisher(Disturbance, contract.DISTURBANCE,
                                                     contract.status_qos())

    def _on_command(self, msg: EffortCommand) -> None:
        now = time.monotonic()
        self.commands.append((now, msg))
        self.command_times.append(now)
        self.last_command_tick = max(self.last_command_tick, msg.tick)

    def state(self) -> int:
        return self.states[-1][1].state if self.states else -1

    def commands_after(self, t0: float) -> list[tuple[float, EffortCommand]]:
        return self.commands[bisect.bisect_left(self.command_times, t0):]

    def first_zero_command_after(self, t0: float) -> float:
        for t, c in self.commands_after(t0):
            if all(e == 0.0 for e in c.effort):
                return t
        return math.inf

    def first_estop_command_after(self, t0: float) -> float:
        for t, c in self.commands_after(t0):
            if c.state == SessionState.STATE_ESTOP:
                assert all(e == 0.0 for e in c.effort)
                return t
        return math.inf

    def first_state_after(self, t0: float, state: int) -> float:
        for t, s in self.states:
            if t >= t0 and s.state == state:
                return t
        return math.inf


def running_graph(graph: Graph, ros: RosClient, sim_params: dict[str, Any] | None = None,
                  mode: str = 'realtime') -> tuple[dict[str, NodeProcess], Recorder]:
    """sim (``mode``), supervisor, trajectory (hold) and a PID controller, RUNNING.

    The supervisor's staleness bound is raised to 0.5 s so that a loaded CI machine does
    not e-stop on a slow tick; a dead node is still caught by the 200 ms liveliness lease.
    Its escalation of a degraded driver is raised from 0.25 s to 5 s: in real time this
    graph of separate processes runs with every command refused for over 1 s at a time on
    the 2-core machine (issue 13), which would e-stop before the fault each test injects.
    In lock-step the supervisor and the controller run on the sim's /clock.
    """
    sim_time = {'use_sim_time': True} if mode == 'lockstep' else {}
    rec = Recorder(ros)
    procs = {
        'sim': graph.start('sim_node', name='sim', params={
            'robot': 'elbow', 'patient': 'relaxed', 'mode': mode,
            'initial_position': [0.0], **(sim_params or {})}),
        'supervisor': graph.start('supervisor_node', name='supervisor',
                                  params={'robot': 'elbow', 'stale_timeout': 0.5,
                                          'degraded_timeout': 5.0, **sim_time}),
        'trajectory': graph.start('trajectory_node', name='trajectory',
                                  params={'robot': 'elbow', 'kind': 'hold'}),
        'controller': graph.start('controller_node', name='controller',
                                  params={'robot': 'elbow', 'controller': 'pid',
                                          'gains.kp': [2.0], 'gains.ki': [0.0],
                                          'gains.kd': [0.1], 'gains.gravity_moment': [0.3],
                                          **sim_time}),
    }
    for client in (rec.start_session, rec.estop, rec.reset):
        ros.spin_until(client.service_is_ready, timeouts.NODE_START, client.srv_name)
    for attempt in range(1, SETUP_ATTEMPTS + 1):
        stalled = _bring_to_running(ros, rec)
        if not stalled:
            return procs, rec
        # Not the event under test: a node went silent (a loaded 2-core machine can stall
        # a process for ~0.3 s). The session runner restarts such a trial; so do we.
        print(f'\nSETUP attempt {attempt} of {SETUP_ATTEMPTS}: {stalled}')
        assert attempt < SETUP_ATTEMPTS, stalled
        _reset_supervisor(ros, rec)
    raise AssertionError('unreachable')


#: Attempts to bring the graph to RUNNING when a node stalls during the set-up.
SETUP_ATTEMPTS = 3
#: The supervisor's reasons for which a set-up is retried: a node's data went silent.
_STALL_REASONS = ('lost liveliness', 'no data for', 'stale data', 'disappeared')


def _call(ros: RosClient, client: Any, request: Any) -> Any:
    future = client.call_async(request)
    ros.spin_until(future.done, timeouts.SERVICE_CALL, f'the {client.srv_name} answer')
    return future.result()


def _bring_to_running(ros: RosClient, rec: Recorder) -> str:
    """READY -> start -> RUNNING, the controller obeying it and its states seen here.

    Returns '' when done, or the supervisor's reason when a node stalled meanwhile (an
    e-stop latched, or the start refused, because a node's data went silent); any other
    refusal fails the test.
    """
    ros.spin_until(lambda: rec.state() == SessionState.STATE_READY, timeouts.NODE_START,
                   'supervisor READY')
    res = _call(ros, rec.start_session, StartSession.Request(
        session_id='safety', mode=SessionState.MODE_PASSIVE, trial=1))
    if not res.success:
        assert any(r in res.message for r in _STALL_REASONS), res.message
        return res.message
    stopped = (SessionState.STATE_ESTOP, SessionState.STATE_FAULT)
    ros.spin_until(lambda: rec.state() in (SessionState.STATE_RUNNING, *stopped),
                   timeouts.MESSAGE, 'RUNNING')
    # The controller obeys: its commands carry RUNNING (passive hold against gravity).
    ros.spin_until(lambda: rec.state() in stopped or any(
        c.state == SessionState.STATE_RUNNING for _, c in rec.commands[-20:]),
        timeouts.NODE_START, 'a command obeying RUNNING')
    if rec.state() not in stopped:
        # This process sees the states too (its robot_state reader is matched and keeps
        # up): a measurement after an event needs the states from the event on.
        running = next(c.tick for _, c in reversed(rec.commands)
                       if c.state == SessionState.STATE_RUNNING)
        ros.spin_until(lambda: rec.state() in stopped or (
            bool(rec.robot) and rec.robot[-1][1].tick > running),
            timeouts.DISCOVERY, 'robot_state here after the start')
    if rec.state() in stopped:
        reason = rec.states[-1][1].reason
        assert any(r in reason for r in _STALL_REASONS), reason
        return reason
    return ''


def _reset_supervisor(ros: RosClient, rec: Recorder) -> None:
    """Reset the latched e-stop: retried (bounded) until the robot has come to rest."""
    deadline = time.monotonic() + timeouts.NODE_START
    while rec.state() in (SessionState.STATE_ESTOP, SessionState.STATE_FAULT):
        if _call(ros, rec.reset, Trigger.Request()).success:
            break
        assert time.monotonic() < deadline, 'the supervisor reset kept being refused'
        n = len(rec.robot)
        ros.spin_until(lambda n=n: len(rec.robot) >= n + 50, timeouts.MESSAGE,
                       '50 more robot states before the next reset')
    ros.spin_until(lambda: rec.state() != SessionState.STATE_ESTOP, timeouts.MESSAGE,
                   'the supervisor out of ESTOP')


def test_start_refused_until_the_controller_is_alive_then_ready_means_startable(
        graph: Graph, ros: RosClient) -> None:
    """Start-up readiness: without a controller the supervisor stays out of READY and a
    start is refused with what it waits for (not a "lost" publisher); once the controller
    is up and its liveliness asserted, READY is reached and the first start is accepted."""
    rec = Recorder(ros)
    graph.start('sim_node', name='sim', params={
        'robot': 'elbow', 'patient': 'relaxed', 'mode': 'realtime', 'initial_position': [0.0]})
    graph.start('supervisor_node', name='supervisor',
                params={'robot': 'elbow', 'stale_timeout': 0.5})
    ros.spin_until(rec.start_session.service_is_ready, timeouts.NODE_START, 'start_session')
    ros.spin_until(lambda: rec.state() == SessionState.STATE_INITIALIZING, timeouts.NODE_START,
                   'INITIALIZING (robot data, no controller)')
    request = StartSession.Request(session_id='early', mode=SessionState.MODE_PASSIVE, trial=1)
    future = rec.start_session.call_async(request)
    ros.spin_until(future.done, timeouts.SERVICE_CALL, 'the start_session answer')
    early = future.result()
    assert not early.success
    assert 'effort_command publisher not discovered yet' in early.message, early.message
    assert 'lost' not in early.message, early.message
    graph.start('trajectory_node', name='trajectory', params={'robot': 'elbow', 'kind': 'hold'})
    graph.start('controller_node', name='controller',
                params={'robot': 'elbow', 'controller': 'pid', 'gains.kp': [2.0],
                        'gains.ki': [0.0], 'gains.kd': [0.1], 'gains.gravity_moment': [0.3]})
    ros.spin_until(lambda: rec.state() == SessionState.STATE_READY, timeouts.NODE_START,
                   'supervisor READY')
    future = rec.start_session.call_async(request)
    ros.spin_until(future.done, timeouts.SERVICE_CALL, 'the start_session answer')
    assert future.result().success, future.result().message


def _stamp_s(stamp: Any) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


@pytest.mark.slow  # wall-clock latency bound: Fast DDS stalls of 0.3-3 s on a loaded 2-core
# machine break it (issue #5 note); run with `pytest -m slow tests/graph`
def test_estop_service_zeroes_the_effort(graph: Graph, ros: RosClient) -> None:
    """The e-stop service: the controller's next commands are zero and obey ESTOP.

    Latency on the robot clock (real time: the sim stamps states with the system clock):
    from the call to the stamp of the first state answered with ESTOP, i.e. the robot tick
    from which the controller commands zero. The arrival here is printed as well; it adds
    this process's own delay in reading two 1 kHz topics.
    """
    _, rec = running_graph(graph, ros)
    t0 = time.monotonic()
    t0_wall = time.time()
    future = rec.estop.call_async(Trigger.Request())
    ros.spin_until(future.done, timeouts.SERVICE_CALL, 'the estop answer')
    assert future.result().success
    ros.spin_until(lambda: rec.first_estop_command_after(t0) < math.inf, timeouts.MESSAGE,
                   'a zero-effort command obeying ESTOP')
    arrival = rec.first_estop_command_after(t0)
    first = next(c for t, c in rec.commands_after(t0) if c.state == SessionState.STATE_ESTOP)
    latency = _stamp_s(first.header.stamp) - t0_wall
    print(f'\nLATENCY estop service -> zero effort: {max(latency, 0.0) * 1e3:.1f} ms robot '
          f'clock, {(arrival - t0) * 1e3:.1f} ms until it arrived here')
    assert latency < LIVE_DETECT, f'load per core {_LOAD:.1f}'
    ros.spin_for(0.2)
    late = [c for t, c in rec.commands if t > arrival + 0.01]
    assert late and all(c.effort[0] == 0.0 for c in late)
    assert rec.state() == SessionState.STATE_ESTOP
    # A reset re-initialises to READY: the driver's STATUS_ESTOP, which only echoes the
    # released e-stop for a moment, does not latch it again.
    t_reset = time.monotonic()
    _reset_supervisor(ros, rec)
    ros.spin_until(lambda: rec.state() == SessionState.STATE_READY, timeouts.NODE_START,
                   'READY after the reset')
    t_idle = rec.first_state_after(t_reset, SessionState.STATE_IDLE)
    assert rec.first_state_after(t_idle, SessionState.STATE_ESTOP) == math.inf, \
        [s.reason for t, s in rec.states if t >= t_reset]


@pytest.mark.slow  # wall-clock latency bound: Fast DDS stalls of 0.3-3 s on a loaded 2-core
# machine break it (issue #5 note); run with `pytest -m slow tests/graph`
def test_limit_violation_latches_estop(graph: Graph, ros: RosClient) -> None:
    _, rec = running_graph(graph, ros)
    pub = rec.disturbance
    ros.wait_for_subscriber(contract.DISTURBANCE)
    t0 = time.monotonic()
    pub.publish(Disturbance(name=['elbow'], effort=[6.0]))
    ros.spin_until(lambda: rec.state() == SessionState.STATE_ESTOP, timeouts.MESSAGE, 'ESTOP')
    reason = rec.states[-1][1].reason
    assert 'limit violation' in reason and 'elbow' in reason, reason
    # Latency on the robot clock (real-time: it paces the wall clock) from the violating
    # robot_state (the ESTOP transition is stamped with it) to the first command obeying it.
    estop = next(m for t, m in rec.states if t >= t0 and m.state == SessionState.STATE_ESTOP)
    t_violation = estop.header.stamp.sec + 1e-9 * estop.header.stamp.nanosec
    ros.spin_until(lambda: rec.first_estop_command_after(t0) < math.inf,
                   timeouts.MESSAGE, 'a command obeying ESTOP')
    cmd = next(c for _, c in rec.commands_after(t0) if c.state == SessionState.STATE_ESTOP)
    assert all(e == 0.0 for e in cmd.effort)
    latency = cmd.header.stamp.sec + 1e-9 * cmd.header.stamp.nanosec - t_violation
    # The same on the test's wall clock, when the violating state was among those received.
    t_state = next((t for t, m in rec.robot if m.header.stamp == estop.header.stamp), None)
    t_cmd = rec.first_estop_command_after(t0)
    wall = f'{(t_cmd - t_state) * 1e3:.1f} ms wall' if t_state is not None else 'wall n/a'
    # Negative: the controller was lagging and already answered older states with zero.
    print(f'\nLATENCY limit violation -> zero effort: {max(latency, 0.0) * 1e3:.1f} ms robot '
          f'clock, {wall}')
    assert latency < 0.25
    pub.publish(Disturbance(name=['elbow'], effort=[0.0]))


SAFE_TORQUE = RobotState.STATUS_WATCHDOG | RobotState.STATUS_ESTOP


@dataclass
class AfterKill:
    """What this process saw of the sim once the controller was killed."""

    last_command: int                       # (bound on) the last tick it answered
    states: list[tuple[float, RobotState]]  # robot_state received after the kill
    bound: int                              # tick from which every state must be safe

    def first_safe(self) -> tuple[float, RobotState]:
        return next((t, m) for t, m in self.states
                    if m.tick > self.last_command and m.status & SAFE_TORQUE)

    def unsafe_late(self) -> list[tuple[int, int]]:
        """(tick, status) of states at or past the bound without safe torque."""
        return [(m.tick, m.status) for _, m in self.states
                if m.tick >= self.bound and not m.status & SAFE_TORQUE]

    def around(self, tick: int) -> str:
        """The (tick, status) received up to ``tick``, for a failure message."""
        return str([(m.tick, m.status) for _, m in self.states if tick - 30 <= m.tick <= tick])


class _Scan:
    """Incremental scan of the states received after index ``start`` (each looked at once)."""

    def __init__(self, rec: Recorder, start: int) -> None:
        self.rec, self.next = rec, start

    def first(self, predicate: Callable[[float, RobotState], bool]) -> RobotState | None:
        robot = self.rec.robot
        while self.next < len(robot):
            t, m = robot[self.next]
            if predicate(t, m):
                return m
            self.next += 1
        return None


def _after_kill(ros: RosClient, rec: Recorder, n0: int, bound_ticks: int,
                last_answered: Callable[[], int | None]) -> AfterKill:
    """Wait until a state ``bound_ticks`` past the last tick the dead controller answered
    has arrived here, and return what was seen.

    ``last_answered()`` bounds that tick from above with what this process has seen (None
    until it can): the commands received here alone may lack the dead controller's very
    last one. The check is on the robot clock: every state at or past the bound must be in
    safe torque (WATCHDOG; or ESTOP, which masks it once the supervisor's e-stop reaches
    the sim), whichever states this process happened to receive - a reader of two 1 kHz
    topics on a loaded machine may miss some, which must not change the verdict. After the
    wait an observation window lets what was in flight arrive, and the bound is taken again.
    """
    deadline = time.monotonic() + timeouts.MESSAGE

    def remaining() -> float:
        return max(deadline - time.monotonic(), 0.0)

    ros.spin_until(lambda: last_answered() is not None, remaining(),
                   'the last tick the dead controller answered')
    while True:
        last = last_answered()
        assert last is not None
        goal = last + bound_ticks
        scan = _Scan(rec, n0)
        ros.spin_until(lambda s=scan, g=goal: s.first(lambda t, m: m.tick >= g) is not None,
                       remaining(), f'a robot_state {bound_ticks} ticks after the last '
                       'answered one')
        ros.spin_for(0.1)
        if last_answered() == last:
            return AfterKill(last, rec.robot[n0:], goal)


@pytest.mark.slow  # wall-clock latency bound: Fast DDS stalls of 0.3-3 s on a loaded 2-core
# machine break it (issue #5 note); run with `pytest -m slow tests/graph`
def test_killed_controller_detected_and_sim_goes_safe(graph: Graph, ros: RosClient) -> None:
    """Real time: the supervisor's e-stop within the liveliness bound, and the sim's own
    watchdog within its timeout of the last command it accepted.

    On the robot clock (ticks, paced on the wall clock) the bound from the last command's
    tick is 2 x watchdog + 2 ticks: the sim accepts a command at most ``watchdog_timeout``
    old (older ones are rejected as stale), holds it at most ``watchdog_timeout`` of wall
    time after accepting it, switches at the next tick boundary and reports it on the state
    of the tick after. The WATCHDOG bit is reported even when that last command was a
    rejected late one (then it is REJECTED_COMMAND | WATCHDOG).
    """
    procs, rec = running_graph(graph, ros, {'watchdog_timeout': WATCHDOG_S})
    n0 = len(rec.robot)
    t0 = time.monotonic()
    procs['controller'].kill()
    t_dead = time.time()   # kill() returns once the process is gone
    ros.spin_until(lambda: rec.first_state_after(t0, SessionState.STATE_ESTOP) < math.inf,
                   timeouts.MESSAGE, 'ESTOP after the controller died')
    detect = rec.first_state_after(t0, SessionState.STATE_ESTOP) - t0
    reason = next(s.reason for t, s in rec.states
                  if t >= t0 and s.state == SessionState.STATE_ESTOP)
    print(f'\nLATENCY controller killed -> supervisor ESTOP: {detect * 1e3:.1f} ms ({reason})')
    assert detect < LIVE_DETECT, f'load per core {_LOAD:.1f}'
    assert 'effort_command' in reason
    # Real time stamps states with the system clock: the dead controller answered none
    # stamped after its death, so the tick before the first of those bounds its last one.
    published_after = _Scan(rec, n0)

    def last_answered() -> int | None:
        m = published_after.first(lambda t, m: _stamp_s(m.header.stamp) >= t_dead)
        return None if m is None else max(m.tick - 1, rec.last_command_tick)

    after = _after_kill(ros, rec, n0, round((2 * WATCHDOG_S + 2 * TICK) / TICK),
                        last_answered)
    _, first = after.first_safe()
    print(f'LATENCY last command -> sim safe torque: '
          f'{(first.tick - rec.last_command_tick) * TICK * 1e3:.1f} ms robot clock (first '
          f'safe state received here, status {first.status})')
    assert not after.unsafe_late(), after.unsafe_late()[:5]


def test_killed_controller_lockstep_sim_goes_safe_on_its_own(graph: Graph,
                                                            ros: RosClient) -> None:
    """Lock-step: the dead controller costs the sim one lock-step miss, then it paces its
    ticks (the controller's lease has expired), so its sim-time watchdog brings safe torque
    ``watchdog_timeout`` + 1 tick after the last command (reported on the tick after) and,
    on the wall clock, one ``lockstep_timeout`` plus the watchdog later - not one tick per
    ``lockstep_timeout``. The supervisor confirms a lost lease only after its lock-step
    staleness bound (2 s), so here the sim is on its own."""
    procs, rec = running_graph(graph, ros, {'watchdog_timeout': WATCHDOG_S}, mode='lockstep')
    n0 = len(rec.robot)
    before = rec.robot[n0 - 1][1].deadline_misses   # since the start of the sim
    t0 = time.monotonic()
    procs['controller'].kill()
    # The sim waited in vain for the answer to the tick after the last answered one and
    # stepped it as a miss: the first state counting that miss is last answered + 2.
    missed = _Scan(rec, n0)

    def last_answered() -> int | None:
        m = missed.first(lambda t, m: m.deadline_misses > before)
        return None if m is None else max(m.tick - 2, rec.last_command_tick)

    after = _after_kill(ros, rec, n0, round((WATCHDOG_S + 2 * TICK) / TICK), last_answered)
    t_first, first = after.first_safe()
    print(f'\nLATENCY last command -> sim safe torque: '
          f'{(first.tick - after.last_command) * TICK * 1e3:.1f} ms sim time, controller '
          f'killed -> a safe state here: {(t_first - t0) * 1e3:.1f} ms wall '
          f'(status {first.status})')
    assert not after.unsafe_late(), after.unsafe_late()[:5]
    # Its own watchdog, not the supervisor's e-stop (2 s away): WATCHDOG from the bound on.
    estop = min((m.tick for _, m in after.states if m.status & RobotState.STATUS_ESTOP),
                default=math.inf)
    own = [m for _, m in after.states if after.bound <= m.tick < estop]
    assert own and all(m.status & RobotState.STATUS_WATCHDOG for m in own), \
        after.around(after.bound)
    # No wait of lockstep_timeout per tick: the tick the dead controller left unanswered is
    # a miss, and on a loaded machine the lost-liveliness event may come in after that wait
    # and cost one or two more (seen in CI: 2); waiting per tick would be the whole
    # watchdog bound, 12 or more.
    assert own[-1].deadline_misses - before <= 3, (before, own[-1].deadline_misses)


@pytest.mark.slow  # wall-clock latency bound: Fast DDS stalls of 0.3-3 s on a loaded 2-core
# machine break it (issue #5 note); run with `pytest -m slow tests/graph`
def test_killed_sim_detected(graph: Graph, ros: RosClient) -> None:
    procs, rec = running_graph(graph, ros)
    t0 = time.monotonic()
    procs['sim'].kill()
    ros.spin_until(lambda: rec.first_state_after(t0, SessionState.STATE_ESTOP) < math.inf,
                   timeouts.MESSAGE, 'ESTOP after the sim died')
    detect = rec.first_state_after(t0, SessionState.STATE_ESTOP) - t0
    reason = next(s.reason for t, s in rec.states
                  if t >= t0 and s.state == SessionState.STATE_ESTOP)
    print(f'\nLATENCY sim killed -> supervisor ESTOP: {detect * 1e3:.1f} ms ({reason})')
    assert detect < LIVE_DETECT, f'load per core {_LOAD:.1f}'
    assert 'robot_state' in reason
    # Nothing drives the controller any more: no command follows the e-stop.
    assert procs['controller'].alive()
