"""sim_node: the MuJoCo simulator with the virtual patient, the reference driver of the graph.

Thin shell around :class:`rehab_sim.core.sim.Simulator`: parameters -> core config, messages
-> core calls, core state -> messages. The driver contract it honours is
docs/driver_contract.md.

Time model (parameter ``mode``):

* ``lockstep``: publish ``/clock`` and the state of tick k, then spin the executor until
  the ``EffortCommand`` with ``tick == k`` has arrived (and, while a trajectory node
  publishes ``target``, the ``Target`` stamped like state k), at most ``lockstep_timeout``
  of wall time; a timeout is a lock-step miss (counted, STATUS_LOCKSTEP_MISS on the next
  state) and the tick is stepped with the hold / watchdog rule. Start: until the first
  answer arrives, state 0 is re-published every ``lockstep_timeout`` without stepping, so
  a session starts at tick 0 whenever the controller comes up (deterministic). With
  ``wait_for_controller:=false`` the sim instead ticks at the real-time pace with safe
  torque while no ``effort_command`` publisher exists. While nobody is expected to answer
  after the start, ticks are paced at real time (no busy loop, no misses counted).
  A tick waits for the controller while an ``effort_command`` publisher is matched and it
  either answered the previous tick or its liveliness lease (``contract.control_qos``)
  holds. A killed controller stays in the graph for seconds, but it costs one lock-step
  miss only: by the end of that wait its lease has expired, so the following ticks are
  paced and the sim-time watchdog brings safe torque ``watchdog_timeout`` later on the
  wall clock too, instead of one tick per ``lockstep_timeout`` (13 x 0.5 s for a 12 ms
  watchdog at 1 kHz). A live controller that keeps answering is always waited for, even
  if a loaded machine lets its lease lapse for a moment, so runs stay deterministic. The
  ``target`` writer is expected by the same rule.
* ``realtime``: a paced loop on the wall clock at the control rate (spin the executor until
  ``pace_guard`` (0.3 ms; 0 under SCHED_FIFO) before the deadline, then spin on
  ``time.monotonic_ns``); the
  last command is held; a tick whose answer to the previous state is missing while a
  controller is present, or a loop overrun, counts in ``deadline_misses``.

The loop is driven from ``main`` (not a timer): ``EventsExecutor.spin_once`` is called
between ticks, so callbacks and physics share one thread and never race.

Hosted controller (the in-process fast path, ``rehab_control fastpath_node``): a controller
living in this process is registered with :meth:`SimNode.host_controller`. The sim then has
no ``effort_command`` subscription; it asks the controller for the command of each state
right after publishing it (real time: with the newest target; lock-step: once the target of
that stamp is in, by the rule above; tick 0 is held until a target publisher has answered
it) and submits it exactly like a received one. The controller still publishes the command
for the rest of the graph (supervisor, metrics, recorder).
"""

from __future__ import annotations

import dataclasses
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rehab_interfaces.msg import (
    Disturbance,
    EffortCommand,
    ObserverProgress,
    RobotState,
    SessionState,
    Target,
)
from rehab_interfaces.srv import SetPatient
from rehab_sim import contract, convert
from rehab_sim.core.lockstep import ObserverWindow
from rehab_sim.core.patient import (
    PatientError,
    list_profiles,
    load_profile,
    subject,
    trait_changes,
)
from rehab_sim.core.robots import UnknownRobotError, get_robot, robot_names
from rehab_sim.core.sim import FloatArray, SimConfig, SimConfigError, SimState, Simulator
from rehab_sim.core.timing import LoopTiming
from rehab_sim.driver_latch import LatchShell
from rehab_sim.errors import DisturbanceError, MessageError
from rehab_sim.ros_util import StartupError, declare_config, guard_shutdown, note_stop_request

MODES = ('lockstep', 'realtime')
NO_PATIENT = 'none'
# Traits a virtual subject's start-up log line shows (the ones that shape a session most).
_LOGGED_TRAITS = (('strength', 'x healthy'), ('feedback_stiffness', 'N*m/rad'),
                  ('reaction_delay', 's'), ('feedforward_fraction', ''),
                  ('tone_stiffness', 'N*m/rad'), ('noise_variance', '(N*m)^2'))


@dataclass(frozen=True)
class SimNodeConfig:
    """Parameters of sim_node (one ROS parameter per field)."""

    robot: str = field(default='elbow', metadata={
        'description': f'robot model: {", ".join(robot_names())}'})
    patient: str = field(default='healthy', metadata={
        'description': 'virtual patient profile (or a YAML path); "none" for no person'})
    patient_seed: int = field(default=0, metadata={
        'description': "seed of the virtual patient's motor noise and tremor phases (one per "
                       'trial: repetitions of one subject differ only by it)',
        'range': (0, 2 ** 31 - 1)})
    patient_subject: int = field(default=-1, metadata={
        'description': '-1: the person exactly as the profile describes; k >= 0: virtual '
                       'subject k drawn around the profile (between-subject spread of '
                       'strength, stiffness, reaction delay, ...) with population_seed',
        'range': (-1, 100000)})
    population_seed: int = field(default=0, metadata={
        'description': 'seed of the population patient_subject is drawn from (the same seed '
                       'and k give the same person in every session)',
        'range': (0, 2 ** 31 - 1)})
    patient_overrides: str = field(default='', metadata={
        'description': 'YAML mapping of profile fields to override'})
    control_rate: float = field(default=0.0, metadata={
        'description': 'control / publishing rate (0: the robot default); 1 / rate must be a '
                       'whole number of physics steps', 'unit': 'Hz', 'range': (0.0, 10000.0)})
    mode: str = field(default='lockstep', metadata={
        'description': 'time model: lockstep (publishes /clock) or realtime'})
    watchdog_timeout: float = field(default=contract.WATCHDOG_TIMEOUT_S, metadata={
        'description': 'no fresh command for this long -> safe damping', 'unit': 's',
        'range': (0.001, 10.0)})
    lockstep_timeout: float = field(default=contract.LOCKSTEP_TIMEOUT_S, metadata={
        'description': 'lock-step wall-clock wait for the answer to a tick', 'unit': 's',
        'range': (0.001, 60.0)})
    wait_for_controller: bool = field(default=True, metadata={
        'description': 'lock-step: hold tick 0 until the first command answers it'})
    force_noise: float = field(default=0.0, metadata={
        'description': 'std of the raw force sensor noise', 'unit': 'N | N*m',
        'range': (0.0, 100.0)})
    noise_seed: int = field(default=0, metadata={
        'description': 'seed of the sensor noise', 'range': (0, 2 ** 31 - 1)})
    disturbance: str = field(default='', metadata={
        'description': 'YAML list of scheduled disturbances (core/disturbances.py)'})
    disturbance_clock: str = field(default='session', metadata={
        'description': "time base of the disturbance schedule: 'session' (start counts from "
                       "the supervisor's first RUNNING, the exercise start) or 'sim' (from "
                       "tick 0)"})
    patient_noise_clock: str = field(default='session', metadata={
        'description': "'session': the virtual patient's motor noise is off until the "
                       "exercise starts (the first active target) and runs from there as one "
                       "seeded stream, so every condition of a comparison sees the same "
                       "noise along the exercise; 'sim': one stream from tick 0"})
    safe_damping_gain: float = field(default=0.5, metadata={
        'description': 'pure damping b = gain * effort_limit / velocity_limit of '
                       "Simulator.safe_effort; the sim's own stop holds the limb "
                       '(StopHold) and does not use it',
        'range': (0.0, 10.0)})
    soft_limit_margin: float = field(default=0.02, metadata={
        'description': 'soft position-limit zone, fraction of the range',
        'range': (0.0, 0.45)})
    upper_arm: float = field(default=0.0, metadata={
        'description': 'rehabroby upper arm length (0: default 0.30)', 'unit': 'm',
        'range': (0.0, 0.40)})
    forearm: float = field(default=0.0, metadata={
        'description': 'rehabroby forearm length (0: default 0.25)', 'unit': 'm',
        'range': (0.0, 0.30)})
    thigh: float = field(default=0.0, metadata={
        'description': 'lowerlimb thigh length (0: default 0.415)', 'unit': 'm',
        'range': (0.0, 0.465)})
    shank: float = field(default=0.0, metadata={
        'description': 'lowerlimb shank length (0: default 0.415)', 'unit': 'm',
        'range': (0.0, 0.465)})
    foot: float = field(default=0.0, metadata={
        'description': 'lowerlimb foot length (0: default 0.085)', 'unit': 'm',
        'range': (0.0, 0.095)})
    initial_position: tuple[float, ...] = field(default=(), metadata={
        'description': 'joint positions at reset (empty: the robot home posture)',
        'unit': 'rad | m'})
    frame_id: str = field(default='', metadata={'description': 'RobotState header frame'})
    aux_rate: float = field(default=0.0, metadata={
        'description': 'rate of joint_states and interaction_wrench (tools, recording); '
                       '0 = every tick like robot_state, which always carries everything',
        'unit': 'Hz', 'range': (0.0, 10000.0)})
    pace_guard: float = field(default=-1.0, metadata={
        'description': 'real time: the last part of each period is waited out by spinning '
                       'on the monotonic clock instead of sleeping in the executor (timer '
                       'wake-up jitter); larger = steadier ticks, more CPU. -1 = automatic: '
                       '0 under SCHED_FIFO (wake-ups within ~50 us), 0.3 ms otherwise',
        'unit': 's', 'range': (-1.0, 0.001)})
    rt_priority: int = field(default=0, metadata={
        'description': 'real time: SCHED_FIFO priority of the loop thread (1..99, Linux, needs '
                       'root or CAP_SYS_NICE; refused -> a warning and normal scheduling); 0 = '
                       'normal scheduling. Only the loop thread: DDS threads keep theirs',
        'range': (0, 99)})
    diagnostics_period: float = field(default=1.0, metadata={
        'description': 'period of /diagnostics', 'unit': 's', 'range': (0.05, 60.0)})

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f'mode {self.mode!r} unknown; valid: {", ".join(MODES)}')


LENGTH_PARAMS = ('upper_arm', 'forearm', 'thigh', 'shank', 'foot')
#: Real time: at most this many missed ticks are stepped to catch up with the wall clock.
MAX_CATCH_UP = 20
#: Lock-step: the hosted nodes' sim-time clocks are set every this many ticks (they read the
#: clock for diagnostics stamps only; every control decision uses the state's stamp).
CLOCK_EVERY = 10
_SESSION_STATES = (SessionState.STATE_RUNNING, SessionState.STATE_ASSISTING,
                   SessionState.STATE_PAUSED)


def _raise_interrupt(signum: int, frame: object) -> None:
    note_stop_request(signum)
    raise KeyboardInterrupt


def _fine_timer_slack() -> None:
    """Wake-ups within a microsecond of the deadline instead of Linux's default 50 us slack
    (each executor wait of the loop otherwise oversleeps by up to 50 us)."""
    if sys.platform.startswith('linux'):
        import ctypes
        pr_set_timerslack = 29
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_timerslack, 1, 0, 0, 0)


class SimNode(Node):
    """The simulator node. ``run(executor)`` is its loop (see the module docstring)."""

    def __init__(self, hosted_controller: bool = False, hosted_target: bool = False,
                 local_supervisor: bool = False) -> None:
        super().__init__('sim')
        self._local: Callable[[RobotState], EffortCommand] | None = None
        self._target_hook: Callable[[Target], None] | None = None
        self._station: Callable[[SimState, int], None] | None = None
        self.stamp_ns = 0   # stamp of the newest published state, ns
        self._clock_sources: list[Any] = []   # TimeSources set per tick (drive_clocks)
        self._observer_wait_ns = 0      # lock-step: wall time spent waiting for observers
        self._slowest_observer = ''
        cfg = declare_config(self, SimNodeConfig)
        self.cfg = cfg
        try:
            self.robot = get_robot(cfg.robot)
        except UnknownRobotError as exc:
            raise StartupError(str(exc)) from None
        if cfg.control_rate > 0.0:
            try:
                self.robot = dataclasses.replace(self.robot, control_rate=cfg.control_rate)
            except ValueError as exc:
                raise StartupError(f'parameter control_rate: {exc}') from None
        lengths = {}
        for name in LENGTH_PARAMS:
            value = getattr(cfg, name)
            if value > 0.0:
                if name not in self.robot.length_params:
                    raise StartupError(f'parameter {name!r} does not apply to robot '
                                       f'{self.robot.name!r}')
                lengths[name] = value
        try:
            sim_cfg = SimConfig(
                watchdog_timeout=cfg.watchdog_timeout,
                safe_damping_gain=cfg.safe_damping_gain,
                soft_limit_margin=cfg.soft_limit_margin,
                force_noise=cfg.force_noise, noise_seed=cfg.noise_seed,
                lengths=tuple(sorted(lengths.items())),
                initial_position=cfg.initial_position,
                patient_noise_from_start=cfg.patient_noise_clock == 'session')
            self.sim = Simulator(self.robot, sim_cfg, None, cfg.disturbance)
            for key in ('disturbance_clock', 'patient_noise_clock'):
                if getattr(cfg, key) not in ('session', 'sim'):
                    raise SimConfigError(f"{key} must be 'session' or 'sim', got "
                                         f'{getattr(cfg, key)!r}')
            if cfg.disturbance_clock == 'session':
                self.sim.disturbances.wait_for_origin()
            self.sim.set_patient(self._make_patient(cfg.patient, cfg.patient_seed,
                                                    cfg.patient_overrides,
                                                    cfg.patient_subject, cfg.population_seed))
        except (SimConfigError, DisturbanceError, PatientError) as exc:
            raise StartupError(f'{self.get_name()}: {exc}') from None
        self.lockstep = cfg.mode == 'lockstep'
        # Until the exercise's first target (patient_noise_clock 'session').
        self._noise_pending = self.sim.config.patient_noise_from_start
        self._guard_ns = int(round((cfg.pace_guard if cfg.pace_guard >= 0.0 else 0.0003)
                                   * 1e9))
        self._aux_every = (max(1, int(round(self.robot.control_rate / cfg.aux_rate)))
                           if cfg.aux_rate > 0.0 else 1)
        self.period_ns = int(round(1e9 / self.robot.control_rate))
        self.timing = LoopTiming(self.period_ns)   # real time: the loop's own account
        self._msgs = convert.StateMessages(self.robot, cfg.frame_id)
        self._clock_msg = Clock()

        qos = contract.control_qos()
        self.pub_state = self.create_publisher(RobotState, contract.ROBOT_STATE, qos)
        self.pub_joint = self.create_publisher(JointState, contract.JOINT_STATES, qos)
        self.pub_wrench = self.create_publisher(WrenchStamped, contract.INTERACTION_WRENCH,
                                                qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, 10)
        self.pub_clock = (self.create_publisher(Clock, contract.CLOCK,
                                                contract.clock_publisher_qos())
                          if self.lockstep else None)
        # Liveliness of the writers each lock-step tick waits for: None until the first
        # event (a matched writer is then trusted), else the alive count of the last event.
        self._writers_alive: dict[str, int | None] = {'command': None, 'target': None}
        self.sub_cmd = None if hosted_controller else self.create_subscription(
            EffortCommand, contract.EFFORT_COMMAND, self._on_command, qos,
            event_callbacks=SubscriptionEventCallbacks(
                liveliness=lambda info: self._on_liveliness('command', info)))
        self.sub_target = None if hosted_target else self.create_subscription(
            Target, contract.TARGET, self._on_target, qos,
            event_callbacks=SubscriptionEventCallbacks(
                liveliness=lambda info: self._on_liveliness('target', info)))
        self.observers: ObserverWindow | None = None
        if self.lockstep:
            self.observers = ObserverWindow(int(contract.OBSERVER_WINDOW_S * 1e9),
                                            contract.OBSERVER_TIMEOUT_S)
            self.create_subscription(ObserverProgress, contract.OBSERVER_PROGRESS,
                                     self._on_progress, contract.progress_qos())
        self.create_subscription(Disturbance, contract.DISTURBANCE, self._on_disturbance,
                                 contract.status_qos())
        # The driver's own e-stop latch (supervisor/state, its liveliness, driver/estop,
        # driver/reset); the station process hands its supervisor's state over itself.
        # Real time: on a thread of its own, so that no backlog of the loop delays a stop.
        self.latch = LatchShell(self, self.sim.set_estop, lambda: self.sim.state.velocity,
                                subscribe=not local_supervisor, thread=not self.lockstep)
        if not local_supervisor:   # the session's state, for the sim's own bookkeeping
            self.create_subscription(SessionState, contract.SUPERVISOR_STATE,
                                     self._on_session, contract.latched_qos())
        # 'sim/reset', not 'reset': the supervisor owns the station's 'reset' (e-stop reset).
        self.create_service(Trigger, 'sim/reset', self._on_reset)
        self.create_service(SetPatient, 'set_patient', self._on_set_patient)

        self._answered_tick = -1       # tick of the last command received (any verdict)
        self._session_active = False   # supervisor RUNNING / ASSISTING / PAUSED
        self._accepted_ns = 0          # wall time of the last accepted command (real time)
        self._target_seen = False
        self._target_stamp_ns = -1
        self._reset_pending = False
        self._started = False
        self._bad_targets = 0
        self._window_t = time.monotonic()
        self._window_ticks = 0
        self._rate = 0.0
        self._overruns = 0
        self._lockstep_misses = 0
        self._miss_pending = False
        self._last_reject = ''
        self.get_logger().info(
            f'{self.robot.name}: {self.robot.n_joints} joints at {self.robot.control_rate:g} '
            f'Hz ({self.robot.substeps} x {self.robot.physics_dt * 1e3:g} ms physics), mode '
            f'{cfg.mode}, patient {cfg.patient!r} seed {cfg.patient_seed}')

    def host_controller(self, answer: Callable[[RobotState], EffortCommand],
                        on_target: Callable[[Target], None]) -> None:
        """Register the in-process controller: ``answer(state) -> command`` is called once
        per published state; ``on_target`` receives every target before the sim sees it."""
        if self.sub_cmd is not None:
            raise RuntimeError('host_controller needs SimNode(hosted_controller=True)')
        self._local = answer
        self._target_hook = on_target

    def drive_clocks(self, nodes: Sequence[Node]) -> None:
        """In-process: the sim-time clocks of ``nodes`` (the station's hosted nodes) are set
        from each tick directly instead of through their own ``/clock`` subscriptions,
        which would queue three callbacks a tick on this loop's executor."""
        for node in nodes:
            source = node._time_source   # rclpy's TimeSource of the node
            if source.ros_time_is_active and source._clock_sub is not None:
                node.destroy_subscription(source._clock_sub)
                source._clock_sub = None
                self._clock_sources.append(source)

    def host_station(self, step: Callable[[SimState, int], None]) -> None:
        """Register the whole in-process loop (the station process): ``step(state,
        stamp_ns)`` is called once per published state and answers it through
        :meth:`apply_target` and :meth:`apply_command`."""
        if self.sub_cmd is not None or self.sub_target is not None:
            raise RuntimeError('host_station needs SimNode(hosted_controller=True, '
                               'hosted_target=True)')
        self._station = step
        self._local = lambda msg: msg   # marks the loop as hosted (never called)

    def _answer_local(self) -> None:
        if self._station is not None:
            self._station(self.sim.state, self.stamp_ns)
            return
        assert self._local is not None
        self._on_command(self._local(self._msgs.state))

    # ---------------------------------------------------------------------------- patient
    def _make_patient(self, name: str, seed: int, overrides: str, subject_index: int = -1,
                      population_seed: int = 0) -> Any:
        if name == NO_PATIENT or not name:
            return None
        extra: dict[str, Any] = {}
        if overrides.strip():
            try:
                loaded = yaml.safe_load(overrides)
            except yaml.YAMLError as exc:
                raise PatientError(f'patient overrides are not valid YAML: {exc}') from None
            if not isinstance(loaded, dict):
                raise PatientError(f'patient overrides must be a mapping, got {loaded!r}')
            extra = loaded
        try:
            profile = load_profile(name, extra)
        except (PatientError, FileNotFoundError, OSError) as exc:
            text = str(exc)
            if 'valid' not in text:
                text += f' (valid patients: {", ".join(list_profiles())})'
            raise PatientError(f'{text}; or {NO_PATIENT!r} for no person') from None
        if subject_index >= 0:
            person = subject(profile, subject_index, population_seed)
            changed = trait_changes(profile, person)
            shown = ', '.join(f'{k} {changed[k]:.3g} {unit}'.rstrip()
                              for k, unit in _LOGGED_TRAITS
                              if isinstance(changed.get(k), float))
            self.get_logger().info(f'virtual subject {subject_index} of {profile.name!r} '
                                   f'(population seed {population_seed}): {shown}')
            profile = person
        return self.sim.make_patient(profile, seed)

    # -------------------------------------------------------------------------- callbacks
    def _on_command(self, msg: EffortCommand) -> None:
        self.apply_command(*convert.command_from_msg(msg))

    def apply_command(self, tick: int, names: Sequence[str],
                      effort: Sequence[float] | FloatArray) -> None:
        """Submit the command answering ``tick`` (validated and limited by the core)."""
        reason = self.sim.submit_command(tick, names, effort)
        if reason is None:
            self._accepted_ns = time.monotonic_ns()
        if tick == self.sim.tick:
            self._answered_tick = tick
            if not self.lockstep:
                self.timing.answered(tick, time.monotonic_ns())
        if reason is not None:
            self._last_reject = f'tick {tick}: {reason.value}'
            self.get_logger().warning(f'rejected effort_command ({self._last_reject})',
                                      throttle_duration_sec=1.0)

    def _on_target(self, msg: Target) -> None:
        if self._target_hook is not None:
            self._target_hook(msg)   # the hosted controller holds it before we count it
        try:
            task, pos, vel, acc = convert.target_from_msg(msg, self.robot)
        except MessageError as exc:
            self._bad_targets += 1
            self.get_logger().warning(f'target ignored: {exc}', throttle_duration_sec=1.0)
            pos = None
        stamp_ns = convert.time_to_ns(msg.header.stamp)
        if pos is None:
            self._target_seen = True
            self._target_stamp_ns = stamp_ns
            return
        self.apply_target(stamp_ns, bool(msg.active), task, pos, vel, acc)

    def apply_target(self, stamp_ns: int, active: bool, task: bool,
                     pos: Sequence[float] | FloatArray, vel: Sequence[float] | FloatArray,
                     acc: Sequence[float] | FloatArray) -> None:
        """What the person sees: the target stamped ``stamp_ns`` (robot order, SI)."""
        self._target_seen = True
        self._target_stamp_ns = stamp_ns
        if self._noise_pending and active:
            # The exercise starts with the first active target (its tick's stamp): the
            # patient's motor noise runs from there (patient_noise_clock 'session').
            self._noise_pending = False
            origin = 1e-9 * stamp_ns
            now = float(self.sim.state.time)
            self.sim.restart_patient_noise(origin if 0.0 <= origin <= now else now)
        try:
            self.sim.set_target(pos, vel, acc, task_space=task)
        except SimConfigError as exc:
            self._bad_targets += 1
            self.get_logger().warning(f'target ignored: {exc}', throttle_duration_sec=1.0)

    def _on_progress(self, msg: ObserverProgress) -> None:
        if self.observers is not None:
            self.observers.report(msg.node, convert.time_to_ns(msg.header.stamp),
                                  int(msg.processed), time.monotonic())

    def _wait_observers(self, executor: Any, stamp_ns: int) -> None:
        """Lock-step: hold the state stamped ``stamp_ns`` while an observer is more than
        the window behind (core/lockstep.py); a silent one stops being waited for."""
        window = self.observers
        if window is None:
            return
        dropped = len(window.dropped())
        t0 = 0
        while rclpy.ok(context=self.context) and not self._reset_pending:
            slow = window.blocking(stamp_ns, time.monotonic())
            if not slow:
                break
            if not t0:
                t0 = time.monotonic_ns()
                self._slowest_observer = slow
            self._spin_once(executor, 0.01)
        if t0:
            self._observer_wait_ns += time.monotonic_ns() - t0
        if len(window.dropped()) > dropped:
            self.get_logger().warning(
                f'observer(s) {", ".join(window.dropped())} silent for over '
                f'{contract.OBSERVER_TIMEOUT_S:g} s: no longer waited for')

    def _on_disturbance(self, msg: Disturbance) -> None:
        try:
            names, effort = convert.disturbance_from_msg(msg)
            self.sim.hold_disturbance(names, effort)
        except (MessageError, SimConfigError, DisturbanceError) as exc:
            self.get_logger().warning(f'disturbance ignored: {exc}')

    def _on_liveliness(self, writer: str, info: Any) -> None:
        alive = int(info.alive_count)
        before = self._writers_alive[writer]
        self._writers_alive[writer] = alive
        if alive == 0 and (before or 0) > 0:
            self.get_logger().warning(
                f'{writer} publisher lost liveliness: not waited for once it misses a tick')
        elif alive > 0 and before == 0:
            self.get_logger().info(f'{writer} publisher alive again')

    def on_supervisor(self, msg: SessionState) -> None:
        """A state of the supervisor in this process (the station): latch and session."""
        self.latch.on_supervisor(msg)
        self._on_session(msg)

    def destroy_node(self) -> None:
        self.latch.shutdown()
        super().destroy_node()

    def _on_session(self, msg: SessionState) -> None:
        self._session_active = msg.state in _SESSION_STATES
        if msg.state == SessionState.STATE_RUNNING and self.sim.disturbances.origin is None:
            # The supervisor stamps on the robot clock in lock-step (the transition's tick);
            # in real time its stamp is wall time, so the current sim time is used instead.
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            now = float(self.sim.state.time)
            origin = stamp if 0.0 < stamp <= now else now
            self.sim.disturbances.set_origin(origin)
            if self.sim.disturbances.scheduled:
                self.get_logger().info(
                    f'disturbance schedule starts at sim time {origin:.3f} s (session start)')

    def _on_reset(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self._session_active:
            # A reset teleports the limb and sends robot time back to 0 under a running
            # controller and supervisor (issue 15): only outside a session.
            res.success = False
            res.message = ('sim/reset refused: a session is running (stop it or e-stop '
                           'first)')
            self.get_logger().warning(res.message)
            return res
        self.sim.reset()
        self._noise_pending = self.sim.config.patient_noise_from_start
        self._answered_tick = -1
        self._reset_pending = True
        self._started = False
        if self.observers is not None:
            self.observers.reset()
        res.success = True
        res.message = f'{self.robot.name} reset to tick 0'
        self.get_logger().info(res.message)
        return res

    def _on_set_patient(self, req: SetPatient.Request,
                        res: SetPatient.Response) -> SetPatient.Response:
        try:
            patient = self._make_patient(req.profile, int(req.seed), req.overrides_yaml)
            self.sim.set_patient(patient)
        except (PatientError, SimConfigError) as exc:
            res.success = False
            res.message = str(exc)
            return res
        res.success = True
        res.message = f'patient {req.profile!r} seed {req.seed}'
        self.get_logger().info(res.message)
        return res

    # ------------------------------------------------------------------------ publishing
    def _stamp_ns(self, state: SimState) -> int:
        """The stamp of ``state``: its tick on the robot clock in lock-step, the system
        clock in real time (the driver contract), ns."""
        if self.lockstep:
            return convert.tick_stamp_ns(state.tick, self.period_ns)
        return time.time_ns()

    def _publish(self, state: SimState) -> None:
        stamp_ns = self._stamp_ns(state)
        self.stamp_ns = stamp_ns
        out = self._msgs
        if self.pub_clock is not None:
            self._clock_msg.clock = convert.ns_to_time(stamp_ns)
            self.pub_clock.publish(self._clock_msg)
            if state.tick % CLOCK_EVERY == 0:
                for source in self._clock_sources:
                    source.clock_callback(self._clock_msg)
        self.pub_state.publish(out.state_bytes(state, stamp_ns))
        aux = state.tick % self._aux_every == 0
        if aux or (self._local is not None and self._station is None):
            out.fill(state, convert.ns_to_time(stamp_ns))   # message objects: aux, fast path
        if self._local is not None and not self.lockstep:
            self._answer_local()   # real time: answer at once, with the newest target
        if aux:
            self.pub_joint.publish(out.joints)
            self.pub_wrench.publish(out.wrench)

    def _set_rt_priority(self, priority: int) -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (OSError, AttributeError) as exc:
            self.get_logger().warning(f'rt_priority {priority}: SCHED_FIFO refused ({exc}); '
                                      'the loop runs with normal scheduling')
            return
        if self.cfg.pace_guard < 0.0:
            # Measured (docs/realtime.md): a FIFO thread's executor wait wakes within ~50 us
            # of its deadline; spinning the last 0.3 ms would cost 30 % of a core at 1 kHz.
            self._guard_ns = 0
        self.get_logger().info(f'loop thread scheduled SCHED_FIFO priority {priority} (pace '
                               f'guard {self._guard_ns / 1e3:.0f} us)')

    def _diagnostics(self, now: float) -> None:
        elapsed = now - self._window_t
        if elapsed < self.cfg.diagnostics_period:
            return
        self._rate = self._window_ticks / elapsed
        self._window_t, self._window_ticks = now, 0
        st = self.sim.state
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: {self.robot.name} driver'
        status.hardware_id = f'sim:{self.robot.name}'
        if st.status & 16:
            status.level = DiagnosticStatus.ERROR
            status.message = f'fault: {self.sim.fault_reason}'
        elif st.status & (1 | 4 | 8):
            status.level = DiagnosticStatus.WARN
            status.message = 'safe torque (watchdog, e-stop or rejected command)'
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'running'
        values = {
            'mode': self.cfg.mode, 'tick': st.tick, 'control_rate': self.robot.control_rate,
            'achieved_rate': round(self._rate, 2), 'overruns': self._overruns,
            'lockstep_misses': self._lockstep_misses,
            'deadline_misses': st.deadline_misses,
            'rejected_commands': st.commands_rejected, 'last_rejection': self._last_reject,
            'watchdog_trips': st.watchdog_trips, 'ignored_targets': self._bad_targets,
            'status_bits': st.status, 'estop': self.sim.estop,
            'estop_reason': self.latch.core.reason, 'estop_trips': self.latch.core.trips,
            'session_active': self._session_active,
            'observer_wait_s': round(self._observer_wait_ns * 1e-9, 3),
            'slowest_observer': self._slowest_observer,
        }
        if not self.lockstep:
            # The loop as the robot sees it: ticks answered within one period of their
            # deadline, since the start and in this window (core/timing.py).
            t = self.timing
            values.update({'timed_ticks': t.ticks, 'answered_within_period': t.within,
                           'longest_miss_run': t.longest_run,
                           **{k: round(v, 4) for k, v in t.window().items()}})
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [status]
        self.pub_diag.publish(arr)

    # -------------------------------------------------------------------------------- loop
    def _writer_live(self, writer: str, sub: Any) -> bool:
        """A matched publisher whose liveliness lease has not expired."""
        return sub.get_publisher_count() > 0 and self._writers_alive[writer] != 0

    def _controller_present(self) -> bool:
        if self.sub_cmd is None:
            return self._local is not None
        return self._writer_live('command', self.sub_cmd)

    def _expected(self, writer: str, sub: Any, answered_previous: bool) -> bool:
        """Lock-step: wait for ``writer`` on this tick (see the module docstring)?"""
        return sub.get_publisher_count() > 0 and (
            answered_previous or self._writers_alive[writer] != 0)

    def _spin_until(self, executor: Any, done: Any, deadline_ns: int) -> bool:
        """Spin callbacks until ``done()`` or the monotonic deadline; True if done."""
        while not done():
            if self._reset_pending:
                return False
            remaining = deadline_ns - time.monotonic_ns()
            if remaining <= 0:
                return False
            self._spin_once(executor, min(remaining, 50_000_000) / 1e9)
        return True

    def _spin_once(self, executor: Any, timeout_s: float) -> None:
        """One executor slice; an executor error on one callback never stops the driver loop.

        The Jazzy wheels' EventsExecutor occasionally fails to convert a callback argument
        (pybind RuntimeError, seen in CI on an idle machine). That loses one callback, which
        the watchdog and the lock-step wait already cover; dying would lose the robot.
        """
        try:
            executor.spin_once(timeout_sec=timeout_s)
        except RuntimeError as exc:
            self.executor_errors = getattr(self, 'executor_errors', 0) + 1
            self.get_logger().error(
                f'executor error #{self.executor_errors} ignored (one callback lost): {exc}')

    def _pace(self, executor: Any, deadline_ns: int) -> None:
        """Process callbacks until the wall-clock deadline, then spin on monotonic_ns."""
        guard = self._guard_ns
        remaining = deadline_ns - time.monotonic_ns()
        if remaining <= 0:
            # Late already: still serve one pending callback, so that a loop that cannot
            # keep its rate never starves the services (e-stop), timers and subscriptions.
            self._spin_once(executor, 0.0)
            return
        while True:
            remaining = deadline_ns - time.monotonic_ns()
            if remaining <= 0 or self._reset_pending:
                return
            if remaining > guard:
                self._spin_once(executor, (remaining - guard) / 1e9)
            else:
                while time.monotonic_ns() < deadline_ns:
                    pass
                return

    def run(self, executor: Any) -> None:
        _fine_timer_slack()
        if not self.lockstep and self.cfg.rt_priority > 0:
            self._set_rt_priority(self.cfg.rt_priority)
        if self.lockstep:
            self._run_lockstep(executor)
        else:
            self._run_realtime(executor)

    def _answered(self, tick: int, need_target: bool | None = None) -> bool:
        """The command for ``tick`` is in, and its target when one is expected (default:
        while targets have been seen and a target publisher exists)."""
        if self._answered_tick != tick:
            return False
        if need_target is None:
            need_target = (self._target_seen and self.sub_target is not None
                           and self.sub_target.get_publisher_count() > 0)
        return not need_target or (
            self._target_stamp_ns == convert.tick_stamp_ns(tick, self.period_ns))

    def _run_lockstep(self, executor: Any) -> None:
        timeout_ns = int(self.cfg.lockstep_timeout * 1e9)
        self._publish(self.sim.state)
        next_pace = time.monotonic_ns()
        while rclpy.ok(context=self.context):
            now = time.monotonic()
            self._diagnostics(now)
            if self._reset_pending:
                self._reset_pending = False
                self._publish(self.sim.state)
                continue
            k = self.sim.tick
            missed = False
            if self._local is not None:
                if self.sub_target is None and self._session_active:
                    # The whole loop is in this process: during a session it runs as fast
                    # as the cores step, serving one pending callback (a service, a timer)
                    # per tick.
                    self._spin_once(executor, 0.0)
                elif self.sub_target is None:
                    # Outside a session nothing paces it: it ticks at the real-time pace
                    # (the idle ticks before the start and after the end).
                    next_pace = max(next_pace + self.period_ns, time.monotonic_ns())
                    self._pace(executor, next_pace)
                if self._reset_pending:
                    continue
                if not self._lockstep_local(executor, k, timeout_ns):
                    continue
            elif not self._started and self.cfg.wait_for_controller:
                # Hold tick 0 until a command answers it; re-publish in case it was lost.
                if not self._spin_until(executor, lambda: self._answered(0),
                                        time.monotonic_ns() + timeout_ns):
                    if not self._reset_pending:
                        self._publish(self.sim.state)
                    continue
                self._started = True
            elif self._expected('command', self.sub_cmd, self._answered_tick == k - 1):
                self._started = True
                previous_target = convert.tick_stamp_ns(k - 1, self.period_ns)
                need_target = self._target_seen and self._expected(
                    'target', self.sub_target, self._target_stamp_ns == previous_target)
                ok = self._spin_until(
                    executor, lambda k=k, t=need_target: self._answered(k, t),
                    time.monotonic_ns() + timeout_ns)
                if self._reset_pending:
                    continue
                missed = not ok
                if missed:
                    self._lockstep_misses += 1
            else:
                # Nobody commands: tick at the real-time pace with safe torque.
                next_pace = max(next_pace + self.period_ns, time.monotonic_ns())
                self._pace(executor, next_pace)
                if self._reset_pending:
                    continue
            self._wait_observers(executor, convert.tick_stamp_ns(k + 1, self.period_ns))
            if self._reset_pending:
                continue
            state = self.sim.step(missed=missed)
            self._window_ticks += 1
            self._publish(state)

    def _lockstep_local(self, executor: Any, k: int, timeout_ns: int) -> bool:
        """Lock-step tick ``k`` with the hosted controller: wait for the target by the
        rule of the module docstring, then answer. False: nothing to step yet."""
        if self.sub_target is None:
            pass   # the whole loop is in this process: nothing to wait for
        elif not self._started and self.cfg.wait_for_controller:
            if not (self.sub_target.get_publisher_count() > 0 and self._spin_until(
                    executor, lambda: self._target_arrived(0), time.monotonic_ns() +
                    timeout_ns)):
                if not self._reset_pending:
                    self._publish(self.sim.state)
                return False
        elif self._target_seen and self._expected(
                'target', self.sub_target, self._target_arrived(k - 1)):
            if not self._spin_until(executor, lambda: self._target_arrived(k),
                                    time.monotonic_ns() + timeout_ns):
                if self._reset_pending:
                    return False
                self._lockstep_misses += 1   # answered with the newest target instead
        self._started = True
        self._answer_local()
        return True

    def _target_arrived(self, tick: int) -> bool:
        return self._target_stamp_ns == convert.tick_stamp_ns(tick, self.period_ns)

    def _run_realtime(self, executor: Any) -> None:
        period = self.period_ns
        self._publish(self.sim.state)
        deadline = time.monotonic_ns() + period
        while rclpy.ok(context=self.context):
            self._pace(executor, deadline)
            if self._reset_pending:
                self._reset_pending = False
                self._publish(self.sim.state)
                deadline = time.monotonic_ns() + period
                continue
            k = self.sim.tick
            if self._local is not None and k > 0:
                pass   # the hosted controller answered at the publish
            elif self._controller_present() and self._answered_tick != k and k > 0:
                self.sim.count_overrun()   # the answer to state k is late
            # Real time: the watchdog runs on the wall clock (ticks may overrun).
            age = (time.monotonic_ns() - self._accepted_ns) * 1e-9
            # A robot's physics does not wait for a late loop: ticks the loop has missed are
            # stepped now with the held command (not published; counted as overruns), so
            # the plant's time keeps up with the wall clock the stamps come from.
            late = (time.monotonic_ns() - deadline) // period
            for _ in range(min(late, MAX_CATCH_UP)):
                self.sim.step(command_age=age)
                self.sim.count_overrun()
                self._overruns += 1
            deadline += min(late, MAX_CATCH_UP) * period
            state = self.sim.step(command_age=age)
            self._window_ticks += 1
            self.timing.due(state.tick, deadline)
            self._publish(state)
            self._diagnostics(time.monotonic())
            now = time.monotonic_ns()
            deadline += period
            if now > deadline + MAX_CATCH_UP * period:
                # Too far behind to catch up (a stall): re-anchor instead of bursting.
                self._overruns += 1
                self.sim.count_overrun()
                deadline = now + period


def main(args: list[str] | None = None,
         host: Callable[[], tuple[SimNode, list[Node]]] | None = None) -> int:
    """Entry point: like ros_util.run_node, but the node's own paced loop drives the executor.

    ``host`` builds the sim and the nodes it hosts (the in-process fast path); they share
    the executor, and each hosted node's ``shutdown()`` (if any) runs before the nodes are
    destroyed. Exit codes: 0 clean stop (SIGINT/SIGTERM), 2 bad parameters (unknown
    robot/patient...), 1 unexpected crash.
    """
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    guard_shutdown()   # from the start: a runner that dies while the sim builds counts too
    # Hosted nodes publish on shutdown (the controller's zero command): rclpy's own SIGINT
    # handler would invalidate the context first, so SIGINT is a KeyboardInterrupt then.
    rclpy.init(args=args if args is not None else sys.argv,
               signal_handler_options=(SignalHandlerOptions.ALL if host is None
                                       else SignalHandlerOptions.NO))
    node: SimNode | None = None
    hosted: list[Node] = []
    code = 0
    try:
        try:
            if host is None:
                node = SimNode()
            else:
                node, hosted = host()
        except (StartupError, ValueError) as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 2
        signal.signal(signal.SIGTERM, _raise_interrupt)
        if host is not None:
            signal.signal(signal.SIGINT, _raise_interrupt)
        executor = EventsExecutor()
        executor.add_node(node)
        for extra in hosted:
            executor.add_node(extra)
        node.run(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: BLE001 - report and exit non-zero; nothing physical is left on
        if rclpy.ok():
            import traceback
            traceback.print_exc()
            code = 1
        # else: SIGINT shut the context down under a publish (rclpy's own handler runs
        # before the KeyboardInterrupt reaches the loop): that is a clean stop.
    finally:
        for extra in hosted:
            shutdown = getattr(extra, 'shutdown', None)
            if shutdown is not None:
                try:
                    shutdown()
                except Exception as exc:  # noqa: BLE001 - never skip destroying the nodes
                    print(f'error during shutdown of {extra.get_name()}: {exc}',
                          file=sys.stderr)
            extra.destroy_node()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
