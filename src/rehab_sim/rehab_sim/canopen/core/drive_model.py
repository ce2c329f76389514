"""The behaviour of an emulated CiA 402 servo drive, without the bus and without physics.

ROS-free and CAN-free: the emulator shell (``rehab_sim.canopen.emulator``) feeds it the
RPDO payloads it receives and calls :meth:`EmulatedDrive.on_sync` at each SYNC with the
joint's position and velocity; the drive answers with the effort to apply until the next
SYNC, its brake state, the TPDO values and the EMCYs to send. Time is seconds, passed in.

What the drive does at each SYNC (CiA 402 cyclic synchronous modes latch at SYNC):

1. its own set-point watchdog: OPERATION_ENABLED without an RPDO1 for ``rpdo_timeout`` s
   -> fault 0x8250 (RPDO timeout), as a drive whose master died must stop by itself;
2. the last controlword received goes through the device state machine; the last target
   torque, mode and outputs become the set-point of the coming period;
3. the effort of the period: cyclic synchronous torque -> the target torque (per mille of
   the rated torque) clipped at the max torque 0x6072; profile position -> the drive's own
   position loop towards the target (a ramp at the profile velocity and a PD on it); any
   state but OPERATION_ENABLED, or the brake output set -> zero torque, brake engaged (the
   brake is the joint's holding brake, if it has one);
4. the TPDO values: statusword, position (counts), torque actual, velocity, error code, mode.

Injected faults (the emulator's object 0x2F00, see the EDS): a drive fault with an EMCY,
a heartbeat that stops, TPDOs delayed by a given time, or a drive that falls silent.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from .cia402 import (
    NEW_SETPOINT,
    DeviceStateMachine,
    Mode,
    State,
    encode_statusword,
)
from .hardware import JointHardware
from .pdo import BRAKE_OUTPUT_BIT

__all__ = ['EMCY_RPDO_TIMEOUT', 'DriveOutput', 'EmulatedDrive', 'Injection', 'error_register']

EMCY_RPDO_TIMEOUT = 0x8250
EMCY_OVERCURRENT = 0x2310


class Injection(enum.IntEnum):
    """Values of the fault-injection object 0x2F00."""

    NONE = 0             # clear: the cause is gone, heartbeat and TPDOs back to normal
    DRIVE_FAULT = 1      # fault with the EMCY code in 0x2F01
    HEARTBEAT_STOP = 2   # the heartbeat producer stops (PDOs go on)
    TPDO_DELAY = 3       # every TPDO leaves 0x2F02 microseconds after the SYNC
    SILENT = 4           # nothing at all is transmitted (a cut cable)


def error_register(code: int) -> int:
    """0x1001 bits for an error code: generic (0), current (1), voltage (2), temperature
    (3), communication (4)."""
    if code == 0:
        return 0
    reg = 0x01
    group = code & 0xF000
    if group == 0x2000:
        reg |= 0x02
    elif group == 0x3000:
        reg |= 0x04
    elif group == 0x4000:
        reg |= 0x08
    elif group == 0x8000:
        reg |= 0x10
    return reg


@dataclass
class DriveOutput:
    """What the drive does until the next SYNC and what it transmits for this one."""

    effort: float                   # joint effort, N*m | N
    brake: bool                     # holding brake engaged
    statusword: int
    position_counts: int
    torque_permille: int
    velocity_counts: int
    error_code: int
    mode: int
    emcy: list[tuple[int, int]] = field(default_factory=list)   # (code, register)


class EmulatedDrive:
    """One emulated CiA 402 servo drive of a joint (module docstring).

    Args:
        joint: the joint's hardware description (scaling, limits, brake).
        rpdo_timeout: s without RPDO1 in OPERATION_ENABLED before fault 0x8250.
        position_gain: profile position loop stiffness, joint effort per joint unit.
        position_damping: profile position loop damping, joint effort per joint unit/s.
    """

    def __init__(self, joint: JointHardware, rpdo_timeout: float, position_gain: float,
                 position_damping: float) -> None:
        self.joint = joint
        self.rpdo_timeout = float(rpdo_timeout)
        self.kp = float(position_gain)
        self.kd = float(position_damping)
        self.sm = DeviceStateMachine(quick_stop_option=6)
        self.controlword = 0
        self.target_torque = 0
        self.mode = int(Mode.CYCLIC_SYNC_TORQUE)
        self.outputs = 0
        self.target_position = 0
        self.max_torque = joint.max_torque_permille()
        self.profile_velocity = abs(joint.scaling.velocity_counts(joint.hold_velocity))
        self.injection = Injection.NONE
        self.injected_code = EMCY_OVERCURRENT
        self.tpdo_delay_us = 0
        self._last_rpdo: float | None = None
        self._pp_target: float | None = None
        self._pp_ref = 0.0
        self._ack = False
        self._emcy: list[tuple[int, int]] = []
        self._torque = 0

    # -------------------------------------------------------------------------- inputs
    def boot(self) -> None:
        self.sm.boot()

    def on_rpdo1(self, controlword: int, target_torque: int, mode: int, now: float) -> None:
        self.controlword = int(controlword)
        self.target_torque = int(target_torque)
        self.mode = int(mode)
        self._last_rpdo = now

    def on_rpdo2(self, outputs: int, target_position: int) -> None:
        self.outputs = int(outputs)
        self.target_position = int(target_position)

    def inject(self, kind: int) -> None:
        """Write of 0x2F00 (an :class:`Injection` value)."""
        self.injection = Injection(kind)
        if self.injection is Injection.DRIVE_FAULT:
            self._fault(self.injected_code)
        elif self.injection is Injection.NONE:
            self.sm.clear_cause()

    def _fault(self, code: int) -> None:
        if self.sm.fault(code):
            self._emcy.append((code, error_register(code)))

    @property
    def transmitting(self) -> bool:
        return self.injection is not Injection.SILENT

    @property
    def heartbeat_on(self) -> bool:
        return self.injection not in (Injection.HEARTBEAT_STOP, Injection.SILENT)

    @property
    def tpdo_delay(self) -> float:
        """s between the SYNC and this drive's TPDOs."""
        return 1e-6 * self.tpdo_delay_us if self.injection is Injection.TPDO_DELAY else 0.0

    # ---------------------------------------------------------------------------- SYNC
    def check_watchdog(self, now: float) -> bool:
        """The set-point watchdog, run on the drive's own clock (with or without SYNC):
        True if it just faulted the drive (EMCY 0x8250 pending, brake on, torque off)."""
        sm = self.sm
        if (sm.state is State.OPERATION_ENABLED and self._last_rpdo is not None
                and now - self._last_rpdo > self.rpdo_timeout):
            self._fault(EMCY_RPDO_TIMEOUT)
            sm.clear_cause()      # the cause is gone once RPDOs come again
            return True
        return False

    def take_emcy(self) -> list[tuple[int, int]]:
        emcy, self._emcy = self._emcy, []
        return emcy

    @property
    def statusword(self) -> int:
        return encode_statusword(self.sm.state, setpoint_ack=self._ack)

    def on_sync(self, q: float, qd: float, now: float, period: float) -> DriveOutput:
        """Latch the set-point at this SYNC; ``q``, ``qd``: the joint now (joint units)."""
        sm = self.sm
        self.check_watchdog(now)
        was_reset = sm.state is State.FAULT
        sm.on_controlword(self.controlword)
        if was_reset and sm.state is not State.FAULT:
            self._emcy.append((0x0000, 0))     # EMCY "error reset"
        scaling = self.joint.scaling
        brake = sm.brake_engaged or bool(self.outputs & BRAKE_OUTPUT_BIT)
        effort = 0.0
        if sm.torque_enabled and not bool(self.outputs & BRAKE_OUTPUT_BIT):
            if self.mode == Mode.CYCLIC_SYNC_TORQUE:
                p = max(-self.max_torque, min(self.max_torque, self.target_torque))
                effort = scaling.effort(p)
                self._pp_target = None
                self._ack = False
            elif self.mode == Mode.PROFILE_POSITION:
                effort = self._position_loop(q, qd, period)
        elif sm.torque_enabled and self.mode == Mode.PROFILE_POSITION:
            # Brake output set in profile position: the brake holds, the loop waits.
            self._pp_ref = q
        if not sm.torque_enabled:
            self._pp_target = None
            self._ack = False
        if effort != 0.0:
            brake = False
        self._torque = scaling.torque_permille(effort)
        statusword = encode_statusword(sm.state, setpoint_ack=self._ack,
                                       target_reached=self._target_reached(q))
        emcy, self._emcy = self._emcy, []
        return DriveOutput(
            effort=effort, brake=brake, statusword=statusword,
            position_counts=scaling.counts(q), torque_permille=self._torque,
            velocity_counts=scaling.velocity_counts(qd), error_code=sm.fault_code,
            mode=self.mode, emcy=emcy)

    def _position_loop(self, q: float, qd: float, period: float) -> float:
        """Profile position: take a new set-point on bit 4 (acknowledged in statusword bit
        12), ramp the reference towards it at the profile velocity, PD on the reference."""
        scaling = self.joint.scaling
        new = bool(self.controlword & NEW_SETPOINT)
        if new and not self._ack:
            if self._pp_target is None:
                self._pp_ref = q
            self._pp_target = scaling.position(self.target_position)
            self._ack = True
        elif not new:
            self._ack = False
        if self._pp_target is None:
            self._pp_target = q
            self._pp_ref = q
        v_max = scaling.velocity(self.profile_velocity) if self.profile_velocity else 0.0
        step = abs(v_max) * period
        err = self._pp_target - self._pp_ref
        self._pp_ref += max(-step, min(step, err))
        effort = self.kp * (self._pp_ref - q) - self.kd * qd
        limit = scaling.effort(self.max_torque) * scaling.direction
        return float(max(-abs(limit), min(abs(limit), effort)))

    def _target_reached(self, q: float) -> bool:
        if self._pp_target is None:
            return False
        tol = 5.0 / self.joint.scaling.counts_per_unit
        return math.isclose(q, self._pp_target, abs_tol=max(tol, 1e-4))
