"""The cyclic CANopen master of one robot: driver rules on top of CiA 402 drives.

ROS-free and CAN-free: the bus shell feeds it decoded frames and asks it for the frames
of the next SYNC; time (s, the shell's monotonic clock) comes in as arguments.

One control tick k (period T = 1 / control_rate), as the shell runs it::

    send RPDOs (outputs())  ->  SYNC_k  ->  begin_cycle()
    TPDOs of SYNC_k arrive  ->  on_tpdo1 / on_tpdo2 / on_io  (until all in, or the window)
    end_cycle(now)          ->  the state of tick k (sampled by the drives at SYNC_k)
    commands arrive         ->  submit()  (until just before SYNC_k+1)
    prepare(now, age)       ->  effort for SYNC_k+1 from the newest command and state k

The set-point a drive latches at SYNC_k is the effort applied on tick k, so the state of
tick k reports the effort prepared before SYNC_k ("actually applied"). The effort source
follows ``rehab_sim.core.driver_rules`` exactly as the simulator does (fault -> off,
e-stop / rejected / stale -> safe damping, else the held command through the limits).

A stop that holds: after safe damping has run ``stop_time`` s, or as soon as every joint
is slower than ``rest_velocity``, the joints hold: a joint with a brake gets the brake
output (0x60FE bit 0) and zero torque; one without a brake switches its drive to profile
position at the posture where the hold began (the drive's own position loop carries the
limb). The hold ends with the next accepted command. A fault is latched: joints with a
brake get quick stop (the drive's power stage off, brake on); brake-less joints whose drive
is healthy keep holding their posture in profile position; only ``reset`` with the limb at
rest clears the latch.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rehab_sim.core.driver_rules import (
    CommandGate,
    DriverLimits,
    EffortSource,
    RejectReason,
    Status,
)

from .cia402 import NEW_SETPOINT, Goal, Mode, State, StatusBit, decode_statusword
from .cia402 import master_controlword as next_controlword
from .faults import Fault, FaultMonitor
from .hardware import Hardware
from .pdo import BRAKE_OUTPUT_BIT, RPDO1, RPDO2

FloatArray = npt.NDArray[np.float64]

__all__ = ['CycleState', 'CyclicMaster', 'DriveFrame']

#: RPDO2 (event driven) is sent on change and at least this often, s.
RPDO2_REFRESH = 0.1
#: After a reset, a drive may still report FAULT this long while its fault reset runs, s.
RESET_GRACE = 0.5


@dataclass
class CycleState:
    """The state of one tick (joint units), what RobotState carries."""

    tick: int
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray
    interaction: FloatArray
    motor_current: FloatArray
    sensor_value: FloatArray
    status: int
    commands_rejected: int
    watchdog_trips: int
    deadline_misses: int
    drive_states: tuple[State | None, ...]
    holding: bool


@dataclass(frozen=True)
class DriveFrame:
    """A frame for the bus: COB-ID and payload."""

    cob_id: int
    data: bytes


class CyclicMaster:
    """Cyclic synchronous torque master of one robot (module docstring).

    Args:
        hw: the validated hardware description (its ``robot`` carries the hardware limits).
        control_rate: SYNC rate, Hz.
        watchdog_timeout: s without a fresh command before safe damping.
        safe_damping_gain: b = gain * effort_limit / velocity_limit.
        soft_limit_margin: soft position zone, fraction of the range.
        stop_time: s of safe damping before the hold engages at the latest.
        rest_velocity: rad/s | m/s below which every joint counts as at rest.
    """

    def __init__(self, hw: Hardware, control_rate: float, *, watchdog_timeout: float = 0.05,
                 safe_damping_gain: float = 0.5, soft_limit_margin: float = 0.02,
                 stop_time: float = 0.1, rest_velocity: float = 0.05) -> None:
        robot = hw.robot
        self.hw = hw
        self.n = robot.n_joints
        self.period = 1.0 / float(control_rate)
        self.rules = DriverLimits(robot, safe_damping_gain, 1.0, soft_limit_margin)
        self.gate = CommandGate(robot.joint_names, self.period, watchdog_timeout)
        self.monitor = FaultMonitor(
            list(hw.node_ids) + list(hw.io_nodes), hw.heartbeat_consumer_ms / 1000.0,
            hw.late_pdo_limit)
        self.stop_time = float(stop_time)
        self.rest_velocity = float(rest_velocity)
        self._index = {j.node_id: i for i, j in enumerate(hw.joints)}
        self._kt = np.array([j.torque_constant for j in robot.joints])
        self._has_current = bool(np.all(np.isfinite(self._kt)))
        self._sensor_index = [(i, s) for i, s in enumerate(hw.sensors)]
        self.estop = False
        self.fault: Fault | None = None
        self.faults_seen: list[Fault] = []
        self.deadline_misses = 0
        self.tick = 0
        n = self.n
        self._pos_counts = np.zeros(n, dtype=np.int64)
        self._vel_counts: list[int | None] = [None] * n
        self._torque_fb = np.zeros(n, dtype=np.int64)
        self._statusword = [0] * n
        self._states: list[State | None] = [None] * n
        self._seen = [False] * n
        self._q = np.zeros(n)
        self._q_prev: FloatArray | None = None
        self._qd = np.zeros(n)
        self._sensor = np.zeros(len(hw.sensors))
        self._delivered: set[int] = set()
        self._got1: set[int] = set()
        self._in_cycle = False
        self._cycles = 0
        self._cw = [0] * n
        self._mode = [int(Mode.CYCLIC_SYNC_TORQUE)] * n
        self._brake = [True] * n
        self._target_counts = [0] * n
        self._rpdo2_sent: list[tuple[int, int] | None] = [None] * n
        self._rpdo2_time = [-1e9] * n
        self._applied = np.zeros(n)         # effort latched at the last SYNC
        self._next = np.zeros(n)            # effort prepared for the next SYNC
        self._status_next = int(Status.WATCHDOG)
        self._status_now = int(Status.WATCHDOG)
        self._safe_since: float | None = None
        self.holding = False
        self._hold_next = False
        self._resetting: set[int] = set()
        self._reset_until = 0.0

    # ------------------------------------------------------------------------- inputs
    def begin_cycle(self) -> None:
        """SYNC_k has been sent: its TPDOs count from now on."""
        if self._cycles > 0:
            self.tick += 1
        self._cycles += 1
        self._delivered = set()
        self._got1 = set()
        self._in_cycle = True
        self._applied = self._next.copy()
        self._status_now = self._status_next
        self.holding = self._hold_next

    def delivered(self) -> bool:
        """Every node's synchronous TPDO of this cycle is in."""
        return len(self._delivered) == len(self.monitor.node_ids)

    def on_tpdo1(self, node_id: int, values: Sequence[int], now: float) -> None:
        """statusword, position actual (counts), torque actual (per mille)."""
        i = self._index.get(node_id)
        if i is None:
            return
        self._statusword[i] = int(values[0])
        self._pos_counts[i] = int(values[1])
        self._torque_fb[i] = int(values[2])
        self._seen[i] = True
        state = decode_statusword(self._statusword[i])
        self._states[i] = state
        if i in self._resetting:
            # A drive being fault-reset reports FAULT for a few cycles more.
            if state not in (State.FAULT, State.FAULT_REACTION_ACTIVE):
                self._resetting.discard(i)
            elif now < self._reset_until:
                return self._deliver(node_id)
            else:
                self._resetting.discard(i)
        self._latch(self.monitor.on_state(node_id, state, now))
        self._deliver(node_id)

    def _deliver(self, node_id: int) -> None:
        if self._in_cycle:
            if self.hw.velocity_source == 'position':
                self._delivered.add(node_id)
            else:
                self._got1.add(node_id)

    def on_tpdo2(self, node_id: int, values: Sequence[int], now: float) -> None:
        """velocity actual (counts/s), error code, mode display."""
        i = self._index.get(node_id)
        if i is None:
            return
        self._vel_counts[i] = int(values[0])
        if self._in_cycle and node_id in self._got1:
            self._delivered.add(node_id)

    def on_io(self, node_id: int, values: Sequence[int], now: float) -> None:
        """The analogue inputs of an I/O node (counts)."""
        for i, ch in self._sensor_index:
            if ch.source == 'io_node' and ch.node_id == node_id:
                self._sensor[i] = ch.value(int(values[ch.channel - 1]))
        if self._in_cycle:
            self._delivered.add(node_id)

    def on_topic_sensor(self, index: int, value: float) -> None:
        """A channel read from a topic (already in sensor units)."""
        self._sensor[index] = float(value) * self.hw.sensors[index].scale

    def on_heartbeat(self, node_id: int, nmt_state: int, now: float) -> None:
        self._latch(self.monitor.on_heartbeat(node_id, nmt_state, now))

    def on_emcy(self, node_id: int, code: int, register: int, now: float) -> None:
        self._latch(self.monitor.on_emcy(node_id, code, register, now))

    def on_error_frame(self, error_class: int, now: float) -> None:
        self._latch(self.monitor.on_error_frame(error_class, now))

    def on_send(self, ok: bool, now: float, detail: str = '') -> None:
        self._latch(self.monitor.on_send(ok, now, detail))

    def submit(self, tick: int, names: Sequence[str],
               effort: Sequence[float]) -> RejectReason | None:
        """A command answering the state of ``tick`` (validated against the current tick)."""
        return self.gate.submit(tick, names, effort, self.tick)

    def start(self, now: float) -> None:
        """The cycle starts: heartbeat clocks run, nodes must be operational."""
        self.monitor.start(now)
        self.monitor.expect_operational = True

    def _latch(self, fault: Fault | None) -> None:
        if fault is None:
            return
        self.faults_seen.append(fault)
        if self.fault is None:
            self.fault = fault

    # ------------------------------------------------------------------------ the cycle
    def end_cycle(self, now: float) -> CycleState:
        """The TPDO window of this SYNC closed: the state of the current tick."""
        self._in_cycle = False
        got = self._delivered
        for f in self.monitor.end_cycle(got, now):
            self._latch(f)
        late = len(got) < len(self.monitor.node_ids)
        if late:
            self.deadline_misses += 1
        hw = self.hw
        q = np.array([j.scaling.position(int(c)) for j, c in zip(hw.joints, self._pos_counts,
                                                                  strict=True)])
        if hw.velocity_source == 'tpdo2':
            qd = np.array([0.0 if v is None else j.scaling.velocity(v)
                           for j, v in zip(hw.joints, self._vel_counts, strict=True)])
        elif self._q_prev is None:
            qd = np.zeros(self.n)
        else:
            fresh = np.array([j.node_id in got for j in hw.joints])
            qd = np.where(fresh, (q - self._q_prev) / self.period, self._qd)
        self._q_prev = q
        self._q, self._qd = q, qd
        status = self._status_now
        if self.fault is not None:
            status = (status & ~(Status.WATCHDOG | Status.REJECTED_COMMAND)) | Status.FAULT
        effort = self._applied.copy()
        for i, j in enumerate(hw.joints):
            if self._mode[i] == Mode.PROFILE_POSITION:
                effort[i] = j.scaling.effort(int(self._torque_fb[i]))
        effort = np.clip(effort, -hw.robot.effort_limit, hw.robot.effort_limit)
        current = effort / self._kt if self._has_current else np.zeros(0)
        state = CycleState(
            tick=self.tick, position=q, velocity=qd, effort=effort,
            interaction=hw.interaction(self._sensor), motor_current=current,
            sensor_value=self._sensor.copy(), status=int(status),
            commands_rejected=self.gate.commands_rejected,
            watchdog_trips=self.gate.watchdog_trips, deadline_misses=self.deadline_misses,
            drive_states=tuple(self._states), holding=self.holding)
        return state

    def prepare(self, now: float, command_age: float | None = None) -> list[DriveFrame]:
        """The effort and frames for the next SYNC (the tick it starts).

        ``command_age``: wall-clock s since the last accepted command (None: by ticks).
        """
        upcoming = self.tick + (1 if self._cycles > 0 else 0)
        source, status = self.gate.select(upcoming, command_age, self.estop,
                                          self.fault is not None)
        q, qd = self._q, self._qd
        if source is EffortSource.COMMAND:
            tau, limited = self.rules.limit(self.gate.command, q, qd)
            if limited:
                status |= Status.LIMIT
            self._safe_since = None
            hold = False
        elif source is EffortSource.SAFE:
            if self._safe_since is None:
                self._safe_since = now
            hold = self._hold_next or (now - self._safe_since >= self.stop_time) or bool(
                np.all(np.abs(qd) < self.rest_velocity))
            tau = np.zeros(self.n) if hold else self.rules.safe_effort(qd)
        else:
            hold = True
            tau = np.zeros(self.n)
        self._hold_next = hold
        frames: list[DriveFrame] = []
        next_effort = np.zeros(self.n)
        for i, j in enumerate(self.hw.joints):
            state = self._states[i]
            faulted = source is EffortSource.OFF
            pp_hold = hold and not j.brake
            drive_faulted = state in (State.FAULT, State.FAULT_REACTION_ACTIVE)
            if faulted and (j.brake or drive_faulted):
                # Brakes hold; a faulted drive is never fault-reset while the latch holds.
                goal = Goal.QUICK_STOP
            else:
                goal = Goal.ENABLED
            mode = Mode.PROFILE_POSITION if pp_hold else Mode.CYCLIC_SYNC_TORQUE
            brake = hold and j.brake
            cw = next_controlword(state, goal, self._cw[i])
            enabled = state is State.OPERATION_ENABLED and goal is Goal.ENABLED
            if pp_hold and (self._mode[i] != Mode.PROFILE_POSITION or not enabled):
                # The posture to hold is where the joint is when the drive's position loop
                # takes over.
                self._target_counts[i] = int(self._pos_counts[i])
            if mode is Mode.PROFILE_POSITION and enabled:
                ack = bool(self._statusword[i] & StatusBit.SETPOINT_ACK)
                if self._mode[i] != Mode.PROFILE_POSITION or not ack:
                    cw |= NEW_SETPOINT
            permille = 0
            if enabled and mode is Mode.CYCLIC_SYNC_TORQUE and not brake:
                permille = j.scaling.torque_permille(float(tau[i]))
                permille = max(-j.max_torque_permille(), min(j.max_torque_permille(),
                                                              permille))
                next_effort[i] = j.scaling.effort(permille)
            self._cw[i] = cw
            self._mode[i] = int(mode)
            self._brake[i] = brake
            frames.append(DriveFrame(RPDO1.cob_id(j.node_id), RPDO1.pack(cw, permille,
                                                                          int(mode))))
            out2 = (BRAKE_OUTPUT_BIT if brake else 0, self._target_counts[i])
            if out2 != self._rpdo2_sent[i] or now - self._rpdo2_time[i] >= RPDO2_REFRESH:
                # Before RPDO1: the drive has the new target when it sees the set-point bit.
                frames.insert(len(frames) - 1, DriveFrame(RPDO2.cob_id(j.node_id),
                                                          RPDO2.pack(*out2)))
                self._rpdo2_sent[i] = out2
                self._rpdo2_time[i] = now
        self._next = next_effort
        self._status_next = int(status)
        return frames

    def shutdown_frames(self) -> list[DriveFrame]:
        """Zero torque, brakes on, power stages off (sent before the driver exits)."""
        frames = []
        for j in self.hw.joints:
            frames.append(DriveFrame(RPDO2.cob_id(j.node_id),
                                     RPDO2.pack(BRAKE_OUTPUT_BIT, 0)))
            frames.append(DriveFrame(RPDO1.cob_id(j.node_id),
                                     RPDO1.pack(0x00, 0, int(Mode.CYCLIC_SYNC_TORQUE))))
        return frames

    # --------------------------------------------------------------------------- reset
    def at_rest(self) -> bool:
        return bool(np.all(np.abs(self._qd) < self.rest_velocity))

    def reset(self, now: float) -> tuple[bool, str]:
        """``sim/reset``: tick 0 and counters cleared; a latched fault only with the limb at
        rest (the drives then get a fault reset). Returns (success, message)."""
        if self.fault is not None and not self.at_rest():
            return False, (f'fault latched ({self.fault.describe()}); the limb is not at rest '
                           f'(|velocity| {np.max(np.abs(self._qd)):.3g} >= '
                           f'{self.rest_velocity:g}): not reset')
        message = 'reset to tick 0'
        if self.fault is not None:
            message += f'; fault cleared ({self.fault.describe()})'
        self.fault = None
        self.faults_seen = []
        self.gate.reset()
        self.deadline_misses = 0
        self.tick = 0
        self._cycles = 0
        self._safe_since = None
        self.monitor.start(now)
        self._resetting = {i for i, st in enumerate(self._states)
                           if st in (State.FAULT, State.FAULT_REACTION_ACTIVE)}
        self._reset_until = now + RESET_GRACE
        return True, message

    @property
    def drive_states(self) -> tuple[State | None, ...]:
        return tuple(self._states)

    @property
    def brakes(self) -> tuple[bool, ...]:
        return tuple(self._brake)

    @property
    def all_seen(self) -> bool:
        return all(self._seen)
