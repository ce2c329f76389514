"""CiA 402 state machine: statusword coding, controlword decoding, master path, device."""

from __future__ import annotations

import pytest

from rehab_sim.canopen.core.cia402 import (
    Command,
    DeviceStateMachine,
    Goal,
    State,
    decode_command,
    decode_statusword,
    encode_statusword,
    master_controlword,
)


@pytest.mark.parametrize(('word', 'state'), [
    # CiA 402-2 state coding examples (x = don't care bits set to 1 where allowed)
    (0x0000, State.NOT_READY_TO_SWITCH_ON), (0x0040, State.SWITCH_ON_DISABLED),
    (0x0021, State.READY_TO_SWITCH_ON), (0x0023, State.SWITCHED_ON),
    (0x0027, State.OPERATION_ENABLED), (0x0007, State.QUICK_STOP_ACTIVE),
    (0x000F, State.FAULT_REACTION_ACTIVE), (0x0008, State.FAULT),
    (0x0637, State.OPERATION_ENABLED),      # + voltage, remote, target reached
    (0x0260, State.SWITCH_ON_DISABLED),     # bit 5 is don't care there
    (0x0218, State.FAULT),
])
def test_statusword_decoding(word: int, state: State) -> None:
    assert decode_statusword(word) is state


def test_encode_decode_round_trip_for_every_state() -> None:
    for state in State:
        for extra in ({}, {'warning': True, 'target_reached': True, 'setpoint_ack': True}):
            assert decode_statusword(encode_statusword(state, **extra)) is state


@pytest.mark.parametrize(('word', 'command'), [
    (0x0006, Command.SHUTDOWN), (0x0007, Command.SWITCH_ON), (0x000F, Command.ENABLE_OPERATION),
    (0x0000, Command.DISABLE_VOLTAGE), (0x0004, Command.DISABLE_VOLTAGE),
    (0x0002, Command.QUICK_STOP), (0x000B, Command.QUICK_STOP),
    (0x001F, Command.ENABLE_OPERATION),     # + new set-point bit
])
def test_controlword_decoding(word: int, command: Command) -> None:
    assert decode_command(word, 0x00) is command


def test_fault_reset_needs_a_rising_edge() -> None:
    assert decode_command(0x80, 0x00) is Command.FAULT_RESET
    assert decode_command(0x80, 0x80) is not Command.FAULT_RESET


def _drive_to(goal: Goal, sm: DeviceStateMachine, steps: int = 10) -> list[State]:
    seen = [sm.state]
    cw = 0
    for _ in range(steps):
        cw = master_controlword(sm.state, goal, cw)
        seen.append(sm.on_controlword(cw))
    return seen


def test_master_enables_a_drive_in_the_standard_order() -> None:
    sm = DeviceStateMachine()
    sm.boot()
    seen = _drive_to(Goal.ENABLED, sm, 4)
    assert seen[:4] == [State.SWITCH_ON_DISABLED, State.READY_TO_SWITCH_ON, State.SWITCHED_ON,
                        State.OPERATION_ENABLED]
    assert sm.torque_enabled and not sm.brake_engaged


def test_fault_reset_then_enable_and_refused_while_the_cause_persists() -> None:
    sm = DeviceStateMachine()
    sm.boot()
    _drive_to(Goal.ENABLED, sm, 4)
    assert sm.fault(0x2310)
    assert not sm.fault(0x2310)             # already in fault: not new
    assert sm.state is State.FAULT and sm.brake_engaged
    _drive_to(Goal.ENABLED, sm, 6)
    assert sm.state is State.FAULT          # the cause is still there
    sm.clear_cause()
    seen = _drive_to(Goal.ENABLED, sm, 8)
    assert State.SWITCH_ON_DISABLED in seen and sm.state is State.OPERATION_ENABLED
    assert sm.fault_code == 0


def test_quick_stop_holds_and_can_be_re_enabled_with_option_6() -> None:
    sm = DeviceStateMachine(quick_stop_option=6)
    sm.boot()
    _drive_to(Goal.ENABLED, sm, 4)
    _drive_to(Goal.QUICK_STOP, sm, 2)
    assert sm.state is State.QUICK_STOP_ACTIVE and sm.brake_engaged
    _drive_to(Goal.ENABLED, sm, 1)
    assert sm.state is State.OPERATION_ENABLED       # transition 16


def test_quick_stop_option_2_ends_switch_on_disabled() -> None:
    sm = DeviceStateMachine(quick_stop_option=2)
    sm.boot()
    _drive_to(Goal.ENABLED, sm, 4)
    sm.on_controlword(Command.QUICK_STOP.value)
    assert sm.state is State.SWITCH_ON_DISABLED


def test_disable_goal_and_unknown_state_send_disable_voltage() -> None:
    assert master_controlword(State.OPERATION_ENABLED, Goal.DISABLED, 0x0F) == 0x00
    assert master_controlword(None, Goal.ENABLED, 0x0F) == 0x00
    sm = DeviceStateMachine()
    sm.boot()
    _drive_to(Goal.ENABLED, sm, 4)
    sm.on_controlword(master_controlword(sm.state, Goal.DISABLED, 0x0F))
    assert sm.state is State.SWITCH_ON_DISABLED


def test_device_ignores_commands_before_boot() -> None:
    sm = DeviceStateMachine()
    assert sm.on_controlword(0x06) is State.NOT_READY_TO_SWITCH_ON
