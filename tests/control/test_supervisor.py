"""The supervisor state machine (seed 002 section 3.4.2) and its safety monitors, ROS-free."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rehab_control.core.supervisor import (
    TRANSITIONS,
    Event,
    LimitSpec,
    Mode,
    Ramp,
    State,
    Supervisor,
    SupervisorConfig,
    Watchdog,
    check_finite,
    check_interaction,
    check_limits,
    deviation,
    robot_at_rest,
)
from rehab_interfaces.msg import SessionState

EPS = math.radians(1.5)

#: A legal path from IDLE to every state (events, applied in order).
PATHS: dict[State, list[Event]] = {
    State.IDLE: [],
    State.INITIALIZING: [Event.INITIALIZE],
    State.READY: [Event.INITIALIZE, Event.INITIALIZED],
    State.RUNNING: [Event.INITIALIZE, Event.INITIALIZED, Event.START],
    State.ASSISTING: [Event.INITIALIZE, Event.INITIALIZED, Event.START, Event.DEVIATION],
    State.PAUSED: [Event.INITIALIZE, Event.INITIALIZED, Event.START, Event.PAUSE],
    State.DONE: [Event.INITIALIZE, Event.INITIALIZED, Event.START, Event.STOP],
    State.ESTOP: [Event.ESTOP],
    State.FAULT: [Event.FAULT],
}


def in_state(state: State, mode: Mode = Mode.ACTIVE_ASSIST) -> Supervisor:
    sup = Supervisor(SupervisorConfig(), mode)
    for i, ev in enumerate(PATHS[state]):
        tr = sup.handle(ev, float(i), mode=mode)
        assert tr.accepted, tr.reason
    assert sup.state is state
    return sup


def test_enum_values_equal_the_message_constants() -> None:
    for s in State:
        assert getattr(SessionState, f'STATE_{s.name}') == s.value
    for m in Mode:
        assert getattr(SessionState, f'MODE_{m.name}') == m.value


@pytest.mark.parametrize('state', list(State))
def test_every_illegal_transition_of_the_table_is_refused(state: State) -> None:
    illegal = [e for e in Event if (state, e) not in TRANSITIONS]
    assert illegal or state is State.IDLE  # every state refuses something
    for event in illegal:
        sup = in_state(state)
        before = (sup.state, sup.mode, sup.assistance_count, sup.reason)
        tr = sup.handle(event, 100.0, mode=Mode.RESISTIVE)
        assert not tr.accepted
        assert tr.source is state and tr.target is state
        assert tr.reason and event.value in tr.reason or 'refused' in tr.reason
        assert (sup.state, sup.mode, sup.assistance_count, sup.reason) == before


@pytest.mark.parametrize(('key', 'target'), list(TRANSITIONS.items()),
                         ids=[f'{s.name}-{e.value}' for s, e in TRANSITIONS])
def test_every_legal_transition_of_the_table_is_taken(key: tuple[State, Event],
                                                      target: State) -> None:
    state, event = key
    sup = in_state(state)
    tr = sup.handle(event, 100.0, reason='because', mode=Mode.RESISTIVE)
    assert tr.accepted and tr.target is target and sup.state is target
    assert tr.reason == 'because' and sup.reason == 'because'
    if target is not state:
        assert sup.previous_state is state


def test_refusals_say_why() -> None:
    sup = in_state(State.ESTOP)
    assert 'latched' in sup.handle(Event.START, 1.0, mode=Mode.PASSIVE).reason
    sup = in_state(State.IDLE)
    assert 'only from READY' in sup.handle(Event.START, 1.0, mode=Mode.PASSIVE).reason
    sup = in_state(State.ASSISTING)
    assert 'wait for the assistance' in sup.handle(Event.SET_MODE, 1.0, mode=Mode.PASSIVE).reason
    sup = in_state(State.READY)
    assert 'needs a mode' in sup.handle(Event.START, 1.0).reason
    assert 'unknown mode 7' in sup.handle(Event.START, 1.0, mode=7).reason  # type: ignore[arg-type]
    assert sup.state is State.READY


def test_estop_is_latched_until_reset_with_the_robot_at_rest() -> None:
    sup = in_state(State.RUNNING)
    assert sup.handle(Event.ESTOP, 5.0, 'limit violation').accepted
    for ev in (Event.START, Event.RESUME, Event.INITIALIZE, Event.ESTOP, Event.STOP):
        assert not sup.handle(ev, 6.0, mode=Mode.PASSIVE).accepted
        assert sup.state is State.ESTOP
    moving = sup.request_reset(7.0, max_speed=0.5)
    assert not moving.accepted and 'not at rest' in moving.reason
    ok = sup.request_reset(8.0, max_speed=0.01)
    assert ok.accepted and sup.state is State.IDLE
    # From DONE a reset needs no rest check (no e-stop to clear).
    sup = in_state(State.DONE)
    assert sup.request_reset(1.0, max_speed=math.inf).accepted


def run_checks(sup: Supervisor, deviations: list[tuple[float, float]]) -> list[str]:
    """Feed (t, deviation) samples; return the transitions' event names."""
    out = []
    for t, dev in deviations:
        tr = sup.update(t, [dev], [0.0])
        if tr is not None:
            out.append(tr.event.value)
    return out


def test_deviation_checked_only_every_period_in_modes_1_and_2() -> None:
    for mode in (Mode.ACTIVE_ASSIST, Mode.RESISTIVE):
        sup = Supervisor(SupervisorConfig(check_period=2.0, epsilon=EPS, min_assist_time=0.0),
                         mode)
        for ev in PATHS[State.RUNNING]:
            sup.handle(ev, 0.0, mode=mode)
        # A large deviation between checks is not acted on; at t = 2 s it is.
        events = run_checks(sup, [(0.5, 0.1), (1.0, 0.1), (1.999, 0.1)])
        assert events == [] and sup.state is State.RUNNING
        assert run_checks(sup, [(2.0, EPS)]) == ['deviation']  # >= epsilon enters
        assert sup.state is State.ASSISTING and sup.assistance_count == 1
        # While assisting, every tick is checked; below epsilon returns.
        assert run_checks(sup, [(2.001, 2 * EPS), (2.3, 0.99 * EPS)]) == ['recovered']
        assert sup.state is State.RUNNING and sup.previous_state is State.ASSISTING
        assert sup.assistance_time == pytest.approx(0.3)
        # The next check is one period after the return.
        assert run_checks(sup, [(4.2, 0.1)]) == []
        assert run_checks(sup, [(4.3, 0.1)]) == ['deviation']
        assert sup.assistance_count == 2


def test_no_deviation_check_in_passive_mode() -> None:
    sup = in_state(State.RUNNING, Mode.PASSIVE)
    assert run_checks(sup, [(t, 1.0) for t in np.arange(0.0, 10.0, 0.5)]) == []
    assert sup.assistance_count == 0


def test_below_epsilon_at_the_check_stays_running() -> None:
    sup = in_state(State.RUNNING)
    start = sup.history[-1].t
    assert run_checks(sup, [(start + 2.0, 0.999 * EPS)]) == []
    assert sup.deviation == pytest.approx(0.999 * EPS)


def test_reasons_give_a_hand_deviation_in_mm() -> None:
    sup = in_state(State.RUNNING)
    start = sup.history[-1].t
    tr = sup.update(start + 2.0, [0.0, 0.35], [0.0, 0.3145], task_space=True)
    assert tr is not None and tr.accepted
    assert tr.reason == 'deviation 35.5 mm >= epsilon 26.2 mm at the periodic check'
    sup = in_state(State.RUNNING)
    tr = sup.update(sup.history[-1].t + 2.0, [0.0], [0.0355])
    assert tr is not None and 'deviation 2.03 deg >= epsilon 1.50 deg' in tr.reason


def test_min_assist_time_holds_the_assistance() -> None:
    sup = Supervisor(SupervisorConfig(min_assist_time=0.5, check_period=1.0))
    for ev in PATHS[State.RUNNING]:
        sup.handle(ev, 0.0, mode=Mode.ACTIVE_ASSIST)
    assert run_checks(sup, [(1.0, 0.1), (1.2, 0.0), (1.49, 0.0)]) == ['deviation']
    assert run_checks(sup, [(1.5, 0.0)]) == ['recovered']


def test_start_resets_the_counts_and_pause_accumulates_assistance() -> None:
    sup = in_state(State.ASSISTING)
    t0 = sup.history[-1].t
    sup.handle(Event.PAUSE, t0 + 1.5)
    assert sup.assistance_time == pytest.approx(1.5)
    assert sup.current_assistance_time(t0 + 10.0) == pytest.approx(1.5)
    sup.handle(Event.STOP, t0 + 2.0)
    sup.request_reset(t0 + 3.0, 0.0)
    for ev in PATHS[State.RUNNING]:
        sup.handle(ev, t0 + 4.0, mode=Mode.RESISTIVE)
    assert sup.assistance_count == 0 and sup.assistance_time == 0.0
    assert sup.mode is Mode.RESISTIVE


def test_blend_ramps_in_and_out_of_assisting() -> None:
    sup = Supervisor(SupervisorConfig(blend_time=0.5, check_period=1.0, min_assist_time=0.0))
    for ev in PATHS[State.RUNNING]:
        sup.handle(ev, 0.0, mode=Mode.ACTIVE_ASSIST)
    run_checks(sup, [(1.0, 1.0)])
    assert sup.blend.value(1.0) == 0.0
    assert sup.blend.value(1.25) == pytest.approx(0.5)
    assert sup.blend.value(1.6) == 1.0
    run_checks(sup, [(2.0, 0.0)])
    assert sup.blend.value(2.25) == pytest.approx(0.5)
    assert sup.blend.value(3.0) == 0.0
    # An e-stop drops it at once.
    run_checks(sup, [(3.0, 1.0)])
    sup.handle(Event.ESTOP, 3.2)
    assert sup.blend.value(3.2) == 0.0


def test_ramp_reverses_part_way_at_the_same_rate() -> None:
    r = Ramp(1.0)
    r.set_goal(1.0, 0.0)
    assert r.value(0.4) == pytest.approx(0.4)
    r.set_goal(0.0, 0.4)
    assert r.value(0.6) == pytest.approx(0.2)
    assert r.value(0.8) == 0.0
    with pytest.raises(ValueError, match='>= 0'):
        Ramp(-1.0)
    z = Ramp(0.0)
    z.set_goal(1.0, 0.0)
    assert z.value(0.0) == 1.0


def test_config_rejects_negative_values() -> None:
    with pytest.raises(ValueError, match='epsilon'):
        SupervisorConfig(epsilon=-1.0)


LIMITS = LimitSpec.from_robot(['a', 'b'], [0.0, -1.0], [2.0, 1.0], [4.0, 2.0], [1.0, 10.0],
                              position_margin=0.05, velocity_factor=1.1, effort_factor=1.05)


def test_limit_monitor_names_the_joint_and_the_limit() -> None:
    assert check_limits(LIMITS, [1.0, 0.0], [0.0, 0.0], [0.5, 5.0]) == []
    assert check_limits(LIMITS, [2.04, -1.04], [4.39, -2.19], [1.04, -10.4]) == []
    out = check_limits(LIMITS, [2.06, 0.0], [0.0, 2.3], [0.0, -10.6])
    assert len(out) == 3
    assert out[0].startswith('a position 2.06') and 'b velocity 2.3' in out[1]
    assert 'b effort -10.6' in out[2]
    assert check_limits(LIMITS, [math.nan, 0.0], [0.0, 0.0]) == ['non-finite position']
    assert check_limits(LIMITS, [0.0, 0.0], [0.0, 0.0], [math.inf, 0.0]) == ['non-finite effort']


def test_interaction_monitor_defaults_to_three_times_the_effort_limit() -> None:
    assert check_interaction(LIMITS, []) == []
    assert check_interaction(LIMITS, [2.9, 29.0]) == []
    assert check_interaction(LIMITS, [3.1, 0.0]) == ['a interaction 3.1 beyond +-3']
    assert check_interaction(LIMITS, [math.nan, 0.0]) == ['non-finite interaction']
    custom = LimitSpec.from_robot(['a'], [0.0], [1.0], [1.0], [1.0], interaction_limit=[0.5])
    assert check_interaction(custom, [0.6])


def test_finite_and_rest_helpers() -> None:
    assert check_finite(x=[1.0], y=[math.nan]) == ['non-finite y']
    assert robot_at_rest([0.01, -0.02], 0.05)
    assert not robot_at_rest([0.01, 0.2], 0.05)
    assert not robot_at_rest([math.nan], 0.05)
    assert deviation([1.0, 2.0], [1.5, 1.0]) == 1.0
    with pytest.raises(ValueError, match='must match'):
        deviation([1.0], [1.0, 2.0])


def test_watchdog_reports_stale_streams_only_after_they_started() -> None:
    wd = Watchdog({'robot_state': 0.1, 'effort_command': 0.1})
    assert wd.stale(100.0) == []
    wd.feed('robot_state', 1.0)
    assert wd.stale(1.09) == []
    stale = wd.stale(1.25)
    assert len(stale) == 1 and stale[0].startswith('robot_state stale for 0.250 s')
    assert wd.age('effort_command', 1.0) == math.inf
    wd.forget('robot_state')
    assert wd.stale(5.0) == []
