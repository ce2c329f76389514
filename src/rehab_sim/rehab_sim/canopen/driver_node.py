"""canopen_driver_node: the driver contract (docs/driver_contract.md) on CiA 402 drives.

Thin shell: parameters -> :class:`~rehab_sim.canopen.core.master.CyclicMaster` and
:class:`~rehab_sim.canopen.bus.MasterBus`; ``effort_command`` and ``supervisor/state`` ->
master calls; the state of each SYNC -> ``robot_state`` (+ ``joint_states``,
``interaction_wrench`` at ``aux_rate``) and ``/diagnostics``. The same names, QoS,
limits, watchdog and e-stop behaviour as sim_node in real time; ``sim/reset`` resets the
tick and the counters and clears a latched fault only with the limb at rest (it never
moves the robot). The sim-only inputs (``target``, ``disturbance``, ``set_patient``) are
not offered.

The loop (one control tick, :mod:`rehab_sim.canopen.core.master` has the frame order)::

    prepare -> RPDOs + SYNC -> wait for the TPDOs (pdo_timeout of the period)
    -> publish the state -> spin callbacks until just before the next SYNC

``mode: realtime`` paces it on the wall clock (hardware). ``mode: lockstep`` is for
emulated drives only (their plant steps per SYNC): ``/clock`` and exact tick stamps, the
SYNC of tick k+1 waits for the command (and target) answering tick k, as sim_node's
lock-step does (docs/hardware.md, "Time models").

Start-up: the hardware description is validated (exit 2 with every bad key and its
reason), each node is configured by SDO (exit 2 naming the node and object that failed),
NMT start; the first state follows. On SIGINT/SIGTERM: zero torque, brakes on, power
stages off, NMT pre-operational, exit 0.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rehab_interfaces.msg import (
    EffortCommand,
    ObserverProgress,
    RobotState,
    Target,
)
from rehab_sim import contract, convert
from rehab_sim.core.driver_rules import Status
from rehab_sim.core.lockstep import ObserverWindow
from rehab_sim.core.robots import UnknownRobotError, get_robot, robot_names
from rehab_sim.core.sim import SimState
from rehab_sim.driver_latch import LatchShell
from rehab_sim.ros_util import StartupError, declare_config, install_stop_handlers, stop_requested

from .bus import ConfigurationError, MasterBus
from .core.hardware import HardwareError
from .core.master import CycleState, CyclicMaster
from .files import load_hardware

__all__ = ['CanopenDriverConfig', 'CanopenDriverNode', 'main']

MODES = ('realtime', 'lockstep')


@dataclass(frozen=True)
class CanopenDriverConfig:
    """Parameters of canopen_driver_node (one ROS parameter per field)."""

    robot: str = field(default='elbow', metadata={
        'description': f'robot: {", ".join(robot_names())}'})
    hardware: str = field(default='', metadata={
        'description': "hardware description YAML: a shipped name ('' = the robot's, "
                       'rehab_sim/canopen/config/) or a path'})
    can_channel: str = field(default='', metadata={
        'description': "bus channel ('' = the description's bus.channel)"})
    mode: str = field(default='realtime', metadata={
        'description': "time model: 'realtime' (hardware: the wall clock paces the SYNC) or "
                       "'lockstep' (emulated drives only: the SYNC of tick k+1 waits for the "
                       'command answering tick k; publishes /clock)'})
    lockstep_timeout: float = field(default=contract.LOCKSTEP_TIMEOUT_S, metadata={
        'description': 'lock-step: wall-clock wait for the answer to a tick (and for TPDOs)',
        'unit': 's', 'range': (0.001, 60.0)})
    wait_for_controller: bool = field(default=True, metadata={
        'description': 'lock-step: hold tick 0 until the first command answers it'})
    control_rate: float = field(default=0.0, metadata={
        'description': "SYNC / control rate (0: the robot's)", 'unit': 'Hz',
        'range': (0.0, 4000.0)})
    watchdog_timeout: float = field(default=contract.WATCHDOG_TIMEOUT_S, metadata={
        'description': 'no fresh command for this long -> safe damping', 'unit': 's',
        'range': (0.001, 10.0)})
    safe_damping_gain: float = field(default=0.5, metadata={
        'description': 'safe damping b = gain * effort_limit / velocity_limit',
        'range': (0.0, 10.0)})
    soft_limit_margin: float = field(default=0.02, metadata={
        'description': 'soft position-limit zone, fraction of the range',
        'range': (0.0, 0.45)})
    stop_time: float = field(default=0.1, metadata={
        'description': 'safe damping at most this long, then the hold (brake / position)',
        'unit': 's', 'range': (0.0, 5.0)})
    rest_velocity: float = field(default=0.05, metadata={
        'description': 'every joint slower than this: at rest (hold, reset)',
        'unit': 'rad/s | m/s', 'range': (0.0, 10.0)})
    frame_id: str = field(default='', metadata={'description': 'RobotState header frame'})
    aux_rate: float = field(default=0.0, metadata={
        'description': 'rate of joint_states and interaction_wrench; 0 = every tick',
        'unit': 'Hz', 'range': (0.0, 10000.0)})
    pace_guard: float = field(default=0.0001, metadata={
        'description': 'the last part of each period is waited out on the monotonic clock',
        'unit': 's', 'range': (0.0, 0.001)})
    diagnostics_period: float = field(default=1.0, metadata={
        'description': 'period of /diagnostics', 'unit': 's', 'range': (0.05, 60.0)})

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f'mode {self.mode!r} unknown; valid: {", ".join(MODES)} '
                             '(lockstep only with emulated drives, docs/hardware.md)')


def _state_msg(state: CycleState) -> SimState:
    empty = np.zeros(0)
    return SimState(
        tick=state.tick, time=0.0, position=state.position, velocity=state.velocity,
        effort=state.effort, interaction=state.interaction, motor_current=state.motor_current,
        sensor_value=state.sensor_value, task_position=empty, task_velocity=empty,
        patient_effort=empty, disturbance=np.zeros(len(state.position)), status=state.status,
        commands_rejected=state.commands_rejected, watchdog_trips=state.watchdog_trips,
        deadline_misses=state.deadline_misses)


class CanopenDriverNode(Node):
    """The driver node; :meth:`run` is its loop."""

    def __init__(self) -> None:
        super().__init__('canopen_driver')
        cfg = declare_config(self, CanopenDriverConfig)
        self.cfg = cfg
        try:
            robot = get_robot(cfg.robot)
        except UnknownRobotError as exc:
            raise StartupError(str(exc)) from None
        rate = cfg.control_rate or robot.control_rate
        try:
            self.hw = load_hardware(cfg.hardware or robot.name, robot, rate)
        except HardwareError as exc:
            raise StartupError(str(exc)) from None
        self.robot = self.hw.robot
        self.period_ns = int(round(1e9 / rate))
        self.master = CyclicMaster(
            self.hw, rate, watchdog_timeout=cfg.watchdog_timeout,
            safe_damping_gain=cfg.safe_damping_gain, soft_limit_margin=cfg.soft_limit_margin,
            stop_time=cfg.stop_time, rest_velocity=cfg.rest_velocity)
        self.bus = MasterBus(self.hw, self.master, cfg.can_channel)
        if cfg.mode == 'lockstep':
            # A loaded machine must slow a lock-step session down, not fault it: the wall-
            # clock rules (heartbeat consumer, the drives' set-point watchdog) get at least
            # the lock-step wait.
            self.master.monitor.heartbeat_consumer = max(
                self.master.monitor.heartbeat_consumer, cfg.lockstep_timeout)
            self.bus.drive_watchdog_ms = max(self.hw.drive_rpdo_timeout_ms,
                                             int(2000 * cfg.lockstep_timeout))
        self._msgs = convert.StateMessages(robot, cfg.frame_id)
        self._aux_every = (max(1, int(round(rate / cfg.aux_rate))) if cfg.aux_rate > 0.0
                           else 1)
        qos = contract.control_qos()
        self.pub_state = self.create_publisher(RobotState, contract.ROBOT_STATE, qos)
        self.pub_joint = self.create_publisher(JointState, contract.JOINT_STATES, qos)
        self.pub_wrench = self.create_publisher(WrenchStamped, contract.INTERACTION_WRENCH, qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, 10)
        self.lockstep = cfg.mode == 'lockstep'
        self.pub_clock = (self.create_publisher(Clock, contract.CLOCK,
                                                contract.clock_publisher_qos())
                          if self.lockstep else None)
        self._clock_msg = Clock()
        self._cmd_alive: int | None = None
        self.sub_cmd = self.create_subscription(
            EffortCommand, contract.EFFORT_COMMAND, self._on_command, qos,
            event_callbacks=SubscriptionEventCallbacks(liveliness=self._on_liveliness))
        # Lock-step waits for the target of each tick too (the emulated person sees it).
        self._target_stamp_ns = -1
        self._target_seen = False
        self.sub_target = self.create_subscription(Target, contract.TARGET, self._on_target,
                                                   qos) if self.lockstep else None
        # Lock-step: never more than the observers' window ahead of the slowest observer
        # (metrics, recorder), as sim_node (rehab_sim.core.lockstep).
        self.observers: ObserverWindow | None = None
        if self.lockstep:
            self.observers = ObserverWindow(int(contract.OBSERVER_WINDOW_S * 1e9),
                                            contract.OBSERVER_TIMEOUT_S)
            self.create_subscription(ObserverProgress, contract.OBSERVER_PROGRESS,
                                     self._on_progress, contract.progress_qos())
        # The driver's own e-stop latch (supervisor/state and its liveliness, driver/estop,
        # driver/reset), as sim_node's: in real time on a thread of its own.
        self._velocity: Any = np.zeros(len(self.hw.joints))
        self.latch = LatchShell(self, self._set_estop, lambda: self._velocity,
                                thread=not self.lockstep)
        for i, ch in enumerate(self.hw.sensors):
            if ch.source == 'topic':
                self.create_subscription(
                    WrenchStamped, ch.topic,
                    lambda msg, i=i, f=ch.field: self._on_sensor_topic(i, f, msg),
                    contract.control_qos())
        self.create_service(Trigger, 'sim/reset', self._on_reset)
        self._answered_tick = -1
        self._accepted_ns = 0
        self._last_reject = ''
        self._overruns = 0
        self._window_t = time.monotonic()
        self._window_ticks = 0
        self._rate = 0.0
        self._reported_fault = ''
        self._reset_pending = False
        self.executor_errors = 0
        try:
            self.bus.connect()
            self.bus.configure(log=self.get_logger().info)
        except (ConfigurationError, OSError, ValueError) as exc:
            self.latch.shutdown()   # its thread must end before the process does
            self.bus.shutdown()
            raise StartupError(f'{self.get_name()}: {exc}') from None
        self.get_logger().info(
            f'{robot.name}: {len(self.hw.joints)} drive(s) on {self.hw.bus.interface} '
            f'{self.bus.channel} at {rate:g} Hz SYNC, bus load {100 * self.hw.bus_load:.0f} % '
            f'worst case, hardware {self.hw.source}')

    # -------------------------------------------------------------------------- callbacks
    def _on_command(self, msg: EffortCommand) -> None:
        tick, names, effort = convert.command_from_msg(msg)
        with self.bus.lock:
            reason = self.master.submit(tick, names, effort)
            current = self.master.tick
        if reason is None:
            self._accepted_ns = time.monotonic_ns()
        else:
            self._last_reject = f'tick {tick}: {reason.value}'
            self.get_logger().warning(f'rejected effort_command ({self._last_reject})',
                                      throttle_duration_sec=1.0)
        if tick == current:
            self._answered_tick = tick

    def _on_liveliness(self, info: Any) -> None:
        self._cmd_alive = int(info.alive_count)

    def _on_progress(self, msg: ObserverProgress) -> None:
        if self.observers is not None:
            self.observers.report(msg.node, convert.time_to_ns(msg.header.stamp),
                                  int(msg.processed), time.monotonic())

    def _wait_observers(self, executor: Any, stamp_ns: int) -> None:
        window = self.observers
        if window is None:
            return
        while rclpy.ok(context=self.context) and not stop_requested():
            if not window.blocking(stamp_ns, time.monotonic()):
                return
            self._spin_once(executor, 0.01)

    def _on_target(self, msg: Target) -> None:
        self._target_seen = True
        self._target_stamp_ns = convert.time_to_ns(msg.header.stamp)

    def _set_estop(self, active: bool) -> None:
        with self.bus.lock:
            self.master.estop = active

    def _on_sensor_topic(self, index: int, path: str, msg: WrenchStamped) -> None:
        group, axis = path.split('.')
        value = float(getattr(getattr(msg.wrench, group), axis))
        with self.bus.lock:
            self.master.on_topic_sensor(index, value)

    def _on_reset(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        with self.bus.lock:
            ok, message = self.master.reset(time.monotonic())
        if ok:
            self._answered_tick = -1
            self._reported_fault = ''
        res.success = ok
        res.message = f'{self.robot.name}: {message}'
        # Two call sites: rclpy refuses one call site logging at two severities.
        if ok:
            self.get_logger().info(res.message)
        else:
            self.get_logger().warning(res.message)
        return res

    # ------------------------------------------------------------------------------ loop
    def _spin_once(self, executor: Any, timeout_s: float) -> None:
        try:
            executor.spin_once(timeout_sec=timeout_s)
        except RuntimeError as exc:
            # The Jazzy wheels' EventsExecutor now and then fails on one callback
            # argument; losing one callback is covered by the watchdog.
            self.executor_errors += 1
            self.get_logger().error(f'executor error ignored: {exc}')

    def _pace(self, executor: Any, deadline_ns: int) -> None:
        guard = int(self.cfg.pace_guard * 1e9)
        while not stop_requested():
            remaining = deadline_ns - time.monotonic_ns()
            if remaining <= 0:
                return
            if remaining > guard:
                self._spin_once(executor, (remaining - guard) / 1e9)
            else:
                while time.monotonic_ns() < deadline_ns:
                    pass
                return

    def run(self, executor: Any) -> None:
        if self.lockstep:
            self._run_lockstep(executor)
        else:
            self._run_realtime(executor)

    # ----------------------------------------------------------------- lock-step (emulated)
    def _answered(self, tick: int, need_target: bool) -> bool:
        if self._answered_tick != tick:
            return False
        return not need_target or self._target_stamp_ns == tick * self.period_ns

    def _spin_until(self, executor: Any, done: Any, deadline_ns: int) -> bool:
        while not done():
            if stop_requested():
                return False
            remaining = deadline_ns - time.monotonic_ns()
            if remaining <= 0:
                return False
            self._spin_once(executor, min(remaining, 50_000_000) / 1e9)
        return True

    def _lockstep_cycle(self, missed: bool) -> CycleState:
        """One SYNC in lock-step: every TPDO is waited for (up to lockstep_timeout)."""
        with self.bus.lock:
            if missed:
                self.master.deadline_misses += 1
            # Sim time for the hold timing: the same commands give the same frames.
            frames = self.master.prepare(self.master.tick * self.period_ns * 1e-9, None)
        self.bus.send(frames)
        self.bus.sync()
        self.bus.wait_delivered(time.monotonic() + self.cfg.lockstep_timeout)
        with self.bus.lock:
            state = self.master.end_cycle(time.monotonic())
        if missed:
            state.status |= int(Status.LOCKSTEP_MISS)
        self._publish_lockstep(state)
        return state

    def _publish_lockstep(self, state: CycleState) -> None:
        stamp = convert.ns_to_time(convert.tick_stamp_ns(state.tick, self.period_ns))
        assert self.pub_clock is not None
        self._clock_msg.clock = stamp
        self.pub_clock.publish(self._clock_msg)
        self._publish(state, stamp)
        self._last_state = state
        self._window_ticks += 1
        self._diagnostics(time.monotonic(), state)
        fault = self.master.fault
        if fault is not None and fault.describe() != self._reported_fault:
            self._reported_fault = fault.describe()
            self.get_logger().error(f'FAULT latched: {self._reported_fault}')

    def _run_lockstep(self, executor: Any) -> None:
        """Tick k+1's SYNC waits for the command answering tick k (and for the target of
        tick k while a trajectory publishes one), at most ``lockstep_timeout``; a timeout is
        a lock-step miss. Tick 0 is held until answered (``wait_for_controller``). Without
        a live command writer the SYNC is paced at the control rate."""
        timeout_ns = int(self.cfg.lockstep_timeout * 1e9)
        state = self._lockstep_cycle(False)
        started = False
        next_pace = time.monotonic_ns()
        while rclpy.ok(context=self.context) and not stop_requested():
            k = state.tick
            need_target = (self._target_seen and self.sub_target is not None
                           and self.sub_target.get_publisher_count() > 0)
            writers = self.sub_cmd.get_publisher_count() > 0
            missed = False
            if not started and self.cfg.wait_for_controller:
                if not self._spin_until(executor, lambda k=k, t=need_target: self._answered(
                        k, t), time.monotonic_ns() + timeout_ns):
                    self._publish_lockstep(state)     # re-send state 0 (it may be lost)
                    continue
                started = True
            elif writers and (self._answered_tick == k - 1 or self._cmd_alive != 0):
                started = True
                missed = not self._spin_until(
                    executor, lambda k=k, t=need_target: self._answered(k, t),
                    time.monotonic_ns() + timeout_ns)
            else:
                next_pace = max(next_pace + self.period_ns, time.monotonic_ns())
                self._pace(executor, next_pace)
            self._wait_observers(executor, convert.tick_stamp_ns(k + 1, self.period_ns))
            state = self._lockstep_cycle(missed)

    # ------------------------------------------------------------------------ real time
    def _run_realtime(self, executor: Any) -> None:
        period = self.period_ns
        window = self.hw.pdo_timeout * period / 1e9
        deadline = time.monotonic_ns()
        while rclpy.ok(context=self.context) and not stop_requested():
            age = (time.monotonic_ns() - self._accepted_ns) * 1e-9
            now = time.monotonic()
            with self.bus.lock:
                k = self.master.tick
                if (self.sub_cmd.get_publisher_count() > 0 and self._answered_tick != k
                        and self.master.gate.has_command):
                    self.master.deadline_misses += 1     # the answer to state k is late
                frames = self.master.prepare(now, age if self._accepted_ns else None)
            self.bus.send(frames)
            stamp = self.get_clock().now().to_msg()
            self.bus.sync()
            self.bus.wait_delivered(now + window)
            with self.bus.lock:
                state = self.master.end_cycle(time.monotonic())
                fault = self.master.fault
            self._publish(state, stamp)
            if fault is not None and fault.describe() != self._reported_fault:
                self._reported_fault = fault.describe()
                self.get_logger().error(f'FAULT latched: {self._reported_fault}; torque off, '
                                        'brakes on until sim/reset with the limb at rest')
            self._window_ticks += 1
            self._diagnostics(time.monotonic(), state)
            deadline += period
            if time.monotonic_ns() > deadline:
                self._overruns += 1
                with self.bus.lock:
                    self.master.deadline_misses += 1
                deadline = time.monotonic_ns() + period
            self._pace(executor, deadline)

    def _publish(self, state: CycleState, stamp: Any) -> None:
        self._velocity = state.velocity
        out = self._msgs
        out.fill(_state_msg(state), stamp)
        self.pub_state.publish(out.state)
        if state.tick % self._aux_every == 0:
            self.pub_joint.publish(out.joints)
            self.pub_wrench.publish(out.wrench)

    def _diagnostics(self, now: float, st: CycleState) -> None:
        elapsed = now - self._window_t
        if elapsed < self.cfg.diagnostics_period:
            return
        self._rate = self._window_ticks / elapsed
        self._window_t, self._window_ticks = now, 0
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: {self.robot.name} driver'
        status.hardware_id = f'canopen:{self.hw.bus.interface}:{self.bus.channel}'
        fault = self.master.fault
        if fault is not None:
            status.level = DiagnosticStatus.ERROR
            status.message = f'fault: {fault.describe()}'
        elif st.status & (1 | 4 | 8):
            status.level = DiagnosticStatus.WARN
            status.message = 'safe torque (watchdog, e-stop or rejected command)'
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'running'
        drives = ', '.join(f'{j.node_id}:{s.value if s else "?"}'
                           for j, s in zip(self.hw.joints, st.drive_states, strict=True))
        values = {
            'mode': self.cfg.mode, 'tick': st.tick, 'control_rate': 1e9 / self.period_ns,
            'achieved_rate': round(self._rate, 2), 'overruns': self._overruns,
            'deadline_misses': st.deadline_misses, 'late_pdo_cycles':
                self.master.monitor.late_cycles,
            'rejected_commands': st.commands_rejected, 'last_rejection': self._last_reject,
            'watchdog_trips': st.watchdog_trips, 'status_bits': st.status,
            'estop': self.master.estop, 'estop_reason': self.latch.core.reason,
            'holding': st.holding, 'drives': drives,
            'brakes': ''.join('1' if b else '0' for b in self.master.brakes),
            'emcy_count': len(self.bus.emcys), 'send_failures': self.bus.send_failures,
            'fault': fault.describe() if fault else '', 'bus_load': round(self.hw.bus_load, 3),
        }
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [status]
        self.pub_diag.publish(arr)

    def shutdown(self) -> None:
        self.latch.shutdown()
        self.bus.shutdown()


def main(args: list[str] | None = None) -> int:
    """Entry point. Exit codes: 0 clean stop, 2 bad parameters / hardware / configuration,
    1 unexpected crash (the drives' own set-point watchdog then stops them)."""
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=args if args is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    install_stop_handlers()
    node: CanopenDriverNode | None = None
    code = 0
    try:
        try:
            node = CanopenDriverNode()
        except (StartupError, ValueError) as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 2
        executor = EventsExecutor()
        executor.add_node(node)
        node.run(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: BLE001 - report; the drives' watchdog stops them
        import traceback
        traceback.print_exc()
        code = 1
    finally:
        if node is not None:
            try:
                node.shutdown()
            except Exception as exc:  # noqa: BLE001 - never skip destroying the node
                print(f'error during shutdown: {exc}', file=sys.stderr)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
