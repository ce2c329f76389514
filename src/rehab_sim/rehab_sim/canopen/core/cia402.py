"""CiA 402 (drives and motion control) device state machine: both sides of it.

ROS-free and CAN-free: integers in, integers out. The master side
(:func:`master_controlword`) says which controlword moves a drive one transition closer to
its goal; the device side (:class:`DeviceStateMachine`) is what an emulated drive does with
a controlword. Names and numbers follow CiA 402-2 (statusword 0x6041, controlword 0x6040,
modes of operation 0x6060).

State machine (transition numbers of the standard)::

    NOT_READY_TO_SWITCH_ON --1--> SWITCH_ON_DISABLED --2 shutdown--> READY_TO_SWITCH_ON
    READY_TO_SWITCH_ON --3 switch on--> SWITCHED_ON --4 enable operation--> OPERATION_ENABLED
    OPERATION_ENABLED --5 disable operation--> SWITCHED_ON --6 shutdown--> READY_TO_SWITCH_ON
    READY_TO_SWITCH_ON --7 quick stop | disable voltage--> SWITCH_ON_DISABLED
    OPERATION_ENABLED --8 shutdown--> READY_TO_SWITCH_ON, --9 disable voltage--> SWITCH_ON_DISABLED
    SWITCHED_ON --10 quick stop | disable voltage--> SWITCH_ON_DISABLED
    OPERATION_ENABLED --11 quick stop--> QUICK_STOP_ACTIVE
    QUICK_STOP_ACTIVE --12 disable voltage--> SWITCH_ON_DISABLED
    any --13 fault--> FAULT_REACTION_ACTIVE --14--> FAULT --15 fault reset--> SWITCH_ON_DISABLED
    QUICK_STOP_ACTIVE --16 enable operation--> OPERATION_ENABLED (quick stop option codes 5..8)
"""

from __future__ import annotations

import enum

__all__ = [
    'CONTROLWORD',
    'Command',
    'DeviceStateMachine',
    'Goal',
    'Mode',
    'STATUSWORD',
    'State',
    'StatusBit',
    'decode_command',
    'decode_statusword',
    'encode_statusword',
    'master_controlword',
]

CONTROLWORD = 0x6040
STATUSWORD = 0x6041


class State(enum.Enum):
    """Device states of CiA 402."""

    NOT_READY_TO_SWITCH_ON = 'not ready to switch on'
    SWITCH_ON_DISABLED = 'switch on disabled'
    READY_TO_SWITCH_ON = 'ready to switch on'
    SWITCHED_ON = 'switched on'
    OPERATION_ENABLED = 'operation enabled'
    QUICK_STOP_ACTIVE = 'quick stop active'
    FAULT_REACTION_ACTIVE = 'fault reaction active'
    FAULT = 'fault'


class StatusBit(enum.IntFlag):
    """Statusword bits (0x6041)."""

    READY_TO_SWITCH_ON = 1 << 0
    SWITCHED_ON = 1 << 1
    OPERATION_ENABLED = 1 << 2
    FAULT = 1 << 3
    VOLTAGE_ENABLED = 1 << 4
    QUICK_STOP = 1 << 5          # active low: 0 = quick stop active
    SWITCH_ON_DISABLED = 1 << 6
    WARNING = 1 << 7
    REMOTE = 1 << 9
    TARGET_REACHED = 1 << 10
    INTERNAL_LIMIT = 1 << 11
    SETPOINT_ACK = 1 << 12       # profile position: new set-point acknowledged
    FOLLOWING_ERROR = 1 << 13


#: (mask, value) of the statusword per state (CiA 402-2 table "state coding").
_STATE_CODES: tuple[tuple[State, int, int], ...] = (
    (State.NOT_READY_TO_SWITCH_ON, 0x4F, 0x00),
    (State.SWITCH_ON_DISABLED, 0x4F, 0x40),
    (State.READY_TO_SWITCH_ON, 0x6F, 0x21),
    (State.SWITCHED_ON, 0x6F, 0x23),
    (State.OPERATION_ENABLED, 0x6F, 0x27),
    (State.QUICK_STOP_ACTIVE, 0x6F, 0x07),
    (State.FAULT_REACTION_ACTIVE, 0x4F, 0x0F),
    (State.FAULT, 0x4F, 0x08),
)

_STATE_BITS: dict[State, int] = {s: v for s, _, v in _STATE_CODES}


def decode_statusword(statusword: int) -> State | None:
    """The device state a statusword reports; None for a code no state has."""
    for state, mask, value in _STATE_CODES:
        if statusword & mask == value:
            return state
    return None


def encode_statusword(state: State, *, voltage: bool = True, warning: bool = False,
                      target_reached: bool = False, internal_limit: bool = False,
                      setpoint_ack: bool = False) -> int:
    """The statusword of ``state`` with the given extra bits (remote always set)."""
    # The state codes carry bit 5 (quick stop, active low) where the state defines it.
    word = _STATE_BITS[state] | StatusBit.REMOTE
    if voltage and state not in (State.NOT_READY_TO_SWITCH_ON, State.SWITCH_ON_DISABLED):
        word |= StatusBit.VOLTAGE_ENABLED
    if warning:
        word |= StatusBit.WARNING
    if target_reached:
        word |= StatusBit.TARGET_REACHED
    if internal_limit:
        word |= StatusBit.INTERNAL_LIMIT
    if setpoint_ack:
        word |= StatusBit.SETPOINT_ACK
    return int(word)


class Command(enum.Enum):
    """Device control commands of the controlword (bits 0..3 and 7)."""

    SHUTDOWN = 0x06
    SWITCH_ON = 0x07             # also "disable operation" from OPERATION_ENABLED
    ENABLE_OPERATION = 0x0F
    DISABLE_VOLTAGE = 0x00
    QUICK_STOP = 0x02
    FAULT_RESET = 0x80


#: Controlword bit 4 in profile position mode: a new set-point is to be taken.
NEW_SETPOINT = 1 << 4
#: Controlword bit 5 in profile position mode: change the set-point immediately.
CHANGE_IMMEDIATELY = 1 << 5
#: Controlword bit 8: halt.
HALT = 1 << 8


def decode_command(controlword: int, previous: int) -> Command:
    """The command a device reads from ``controlword`` (``previous``: the last one it read).

    Fault reset acts on the rising edge of bit 7; the other commands on bits 0..3.
    """
    if controlword & 0x80 and not previous & 0x80:
        return Command.FAULT_RESET
    if not controlword & 0x02:
        return Command.DISABLE_VOLTAGE
    if controlword & 0x06 == 0x02:
        return Command.QUICK_STOP
    if controlword & 0x0F == 0x0F:
        return Command.ENABLE_OPERATION
    if controlword & 0x07 == 0x07:
        return Command.SWITCH_ON
    return Command.SHUTDOWN


class Mode(enum.IntEnum):
    """Modes of operation (0x6060) used here."""

    PROFILE_POSITION = 1
    HOMING = 6
    CYCLIC_SYNC_POSITION = 8
    CYCLIC_SYNC_TORQUE = 10


class Goal(enum.Enum):
    """Where the master wants a drive to be."""

    ENABLED = 'enabled'          # OPERATION_ENABLED (torque or position control)
    QUICK_STOP = 'quick stop'    # QUICK_STOP_ACTIVE (stop, hold / brake)
    DISABLED = 'disabled'        # SWITCH_ON_DISABLED (power stage off, brake on)


def master_controlword(state: State | None, goal: Goal, previous: int) -> int:
    """The controlword that moves a drive in ``state`` one transition towards ``goal``.

    ``previous`` is the controlword sent last: a fault reset needs a rising edge of bit 7,
    so from FAULT the master alternates 0x00 and 0x80 until the drive leaves FAULT. An
    unknown statusword (None) gets "disable voltage", the safe command in every state.
    """
    if goal is Goal.DISABLED or state is None:
        return Command.DISABLE_VOLTAGE.value
    if state is State.FAULT:
        if goal is Goal.QUICK_STOP:
            return Command.DISABLE_VOLTAGE.value   # stays in FAULT (brake on, no torque)
        return 0x00 if previous & 0x80 else Command.FAULT_RESET.value
    if goal is Goal.QUICK_STOP:
        return Command.QUICK_STOP.value
    if state in (State.NOT_READY_TO_SWITCH_ON, State.FAULT_REACTION_ACTIVE):
        return Command.DISABLE_VOLTAGE.value       # wait for the device
    if state is State.SWITCH_ON_DISABLED:
        return Command.SHUTDOWN.value              # 2
    if state is State.READY_TO_SWITCH_ON:
        return Command.SWITCH_ON.value             # 3
    # SWITCHED_ON (4), OPERATION_ENABLED (stay), QUICK_STOP_ACTIVE (16)
    return Command.ENABLE_OPERATION.value


class DeviceStateMachine:
    """The device side of CiA 402, as an emulated drive runs it.

    Args:
        quick_stop_option: 0x605A. 1..3 (and 0): the quick stop ends in SWITCH_ON_DISABLED;
            5..7: the drive stays in QUICK_STOP_ACTIVE and may be re-enabled (transition 16).
    """

    def __init__(self, quick_stop_option: int = 6) -> None:
        self.quick_stop_option = int(quick_stop_option)
        self.state = State.NOT_READY_TO_SWITCH_ON
        self.fault_code = 0
        self.fault_pending = False       # the cause is still present (reset refused)
        self._last_cw = 0

    def boot(self) -> None:
        """Transition 1: initialisation done."""
        if self.state is State.NOT_READY_TO_SWITCH_ON:
            self.state = State.SWITCH_ON_DISABLED

    def fault(self, code: int) -> bool:
        """Transitions 13-14 (the fault reaction is immediate here); True if it is new."""
        self.fault_pending = True
        if self.state is State.FAULT:
            return False
        self.fault_code = int(code)
        self.state = State.FAULT
        return True

    def clear_cause(self) -> None:
        """The fault's cause is gone; the next fault reset succeeds."""
        self.fault_pending = False

    def on_controlword(self, controlword: int) -> State:
        """Apply one controlword; returns the new state."""
        cmd = decode_command(controlword, self._last_cw)
        self._last_cw = int(controlword)
        s = self.state
        if s is State.FAULT:
            if cmd is Command.FAULT_RESET and not self.fault_pending:
                self.state = State.SWITCH_ON_DISABLED       # 15
                self.fault_code = 0
            return self.state
        if s in (State.NOT_READY_TO_SWITCH_ON, State.FAULT_REACTION_ACTIVE):
            return s
        if cmd is Command.DISABLE_VOLTAGE:
            self.state = State.SWITCH_ON_DISABLED           # 7, 9, 10, 12
        elif cmd is Command.QUICK_STOP:
            if s is State.OPERATION_ENABLED:
                self.state = (State.QUICK_STOP_ACTIVE if self.quick_stop_option >= 5
                              else State.SWITCH_ON_DISABLED)    # 11 (then 12)
            elif s in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON):
                self.state = State.SWITCH_ON_DISABLED       # 7, 10
        elif cmd is Command.SHUTDOWN:
            if s in (State.SWITCH_ON_DISABLED, State.SWITCHED_ON, State.OPERATION_ENABLED):
                self.state = State.READY_TO_SWITCH_ON       # 2, 6, 8
            elif s is State.QUICK_STOP_ACTIVE:
                pass
        elif cmd is Command.SWITCH_ON:
            if s is State.READY_TO_SWITCH_ON:
                self.state = State.SWITCHED_ON              # 3
            elif s is State.OPERATION_ENABLED:
                self.state = State.SWITCHED_ON              # 5
        elif cmd is Command.ENABLE_OPERATION:
            if s is State.READY_TO_SWITCH_ON:
                self.state = State.SWITCHED_ON              # 3 (then 4 on the next word)
            elif s is State.SWITCHED_ON:
                self.state = State.OPERATION_ENABLED        # 4
            elif s is State.QUICK_STOP_ACTIVE and self.quick_stop_option >= 5:
                self.state = State.OPERATION_ENABLED        # 16
        return self.state

    @property
    def torque_enabled(self) -> bool:
        """The power stage applies the set-point (only in OPERATION_ENABLED)."""
        return self.state is State.OPERATION_ENABLED

    @property
    def brake_engaged(self) -> bool:
        """The holding brake is applied whenever the set-point is not (power stage off,
        quick stop, fault); the master may also set it through 0x60FE bit 0."""
        return self.state is not State.OPERATION_ENABLED
