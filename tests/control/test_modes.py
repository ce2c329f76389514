"""Mode policy: effort composition per supervisor state/mode and bumpless transfer."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest

from rehab_control.core.base import ControlInput, ControlOutput
from rehab_control.core.modes import (
    Action,
    ModeConfig,
    ModePolicy,
    action_for,
    default_pd_gains,
    notify_applied,
    prepare_resume,
)
from rehab_control.core.registry import make_controller
from rehab_control.core.supervisor import Mode, State

DT = 0.001
LIMIT = np.array([10.0, 10.0])


def inp(t: float, q: float = 0.0, target: float = 0.1, v: float = 0.0) -> ControlInput:
    n = 2
    return ControlInput(t=t, position=np.full(n, q), velocity=np.full(n, v),
                        interaction=np.zeros(n), target_position=np.full(n, target),
                        target_velocity=np.zeros(n), target_acceleration=np.zeros(n))


class Constant:
    """A fake core controller with a constant output (counts its steps)."""

    def __init__(self, effort: float) -> None:
        self.effort = effort
        self.steps = 0

    def __call__(self) -> ControlOutput:
        self.steps += 1
        e = np.full(2, self.effort)
        return ControlOutput(effort=e, assistance=e, reference=np.zeros(2), saturated=False)


def test_action_table() -> None:
    for s in (State.IDLE, State.INITIALIZING, State.READY, State.DONE):
        assert action_for(s, Mode.PASSIVE) is Action.ZERO
    assert action_for(State.ESTOP, Mode.ACTIVE_ASSIST) is Action.OFF
    assert action_for(State.FAULT, Mode.RESISTIVE) is Action.OFF
    assert action_for(State.PAUSED, Mode.ACTIVE_ASSIST) is Action.HOLD
    assert action_for(State.ASSISTING, Mode.RESISTIVE) is Action.ASSISTING
    assert action_for(State.RUNNING, Mode.PASSIVE) is Action.PASSIVE
    assert action_for(State.RUNNING, Mode.ACTIVE_ASSIST) is Action.ASSIST_AS_NEEDED
    assert action_for(State.RUNNING, Mode.RESISTIVE) is Action.RESIST


def test_default_pd_gains_reach_the_limit_at_assist_error() -> None:
    kp, kd = default_pd_gains(ModeConfig(), np.array([1.2, 26.75]), [False, True])
    assert kp == pytest.approx([1.2 / 0.2, 26.75 / 0.02])
    assert kd == pytest.approx(kp * 0.05)
    kp2, kd2 = default_pd_gains(ModeConfig(pd_kp=(3.0,), pd_kd=(0.5, 0.6)), LIMIT, [False] * 2)
    assert kp2.tolist() == [3.0, 3.0] and kd2.tolist() == [0.5, 0.6]
    with pytest.raises(ValueError, match='pd_kd'):
        default_pd_gains(ModeConfig(pd_kd=(1.0, 2.0, 3.0)), LIMIT, [False] * 2)


def test_zero_states_do_not_step_the_controller() -> None:
    pol = ModePolicy(ModeConfig(), LIMIT)
    ctrl = Constant(5.0)
    for k in range(10):
        out = pol.step(k * DT, State.READY, Mode.ACTIVE_ASSIST, inp(k * DT), ctrl)
        assert not out.stepped and np.all(out.effort == 0.0)
    assert ctrl.steps == 0


def test_active_assist_is_the_controller_and_resistive_adds_damping() -> None:
    cfg = ModeConfig(resistive_damping=(2.0,), blend_time=0.0)
    pol = ModePolicy(cfg, LIMIT)
    out = pol.step(0.0, State.RUNNING, Mode.ACTIVE_ASSIST, inp(0.0, v=0.5), Constant(1.0))
    assert out.effort.tolist() == [1.0, 1.0] and out.pd_weight == 0.0
    out = pol.step(DT, State.RUNNING, Mode.RESISTIVE, inp(DT, v=0.5), Constant(1.0))
    assert out.effort.tolist() == pytest.approx([0.0, 0.0])


def test_passive_adds_the_full_pd_and_saturates() -> None:
    cfg = ModeConfig(pd_kp=(100.0,), pd_kd=(0.0,), blend_time=0.0)
    pol = ModePolicy(cfg, LIMIT)
    out = pol.step(0.0, State.RUNNING, Mode.PASSIVE, inp(0.0, q=0.0, target=0.05), Constant(1.0))
    assert out.effort.tolist() == pytest.approx([6.0, 6.0]) and out.pd_weight == 1.0
    out = pol.step(DT, State.RUNNING, Mode.PASSIVE, inp(DT, q=0.0, target=1.0), Constant(1.0))
    assert out.effort.tolist() == [10.0, 10.0] and out.saturated


def test_assisting_blends_the_pd_in_over_blend_time() -> None:
    cfg = ModeConfig(pd_kp=(100.0,), pd_kd=(0.0,), blend_time=0.5)
    pol = ModePolicy(cfg, LIMIT)
    pol.step(0.0, State.RUNNING, Mode.ACTIVE_ASSIST, inp(0.0), Constant(0.0))
    weights = [pol.step(t, State.ASSISTING, Mode.ACTIVE_ASSIST, inp(t), Constant(0.0)).pd_weight
               for t in (0.1, 0.35, 0.6, 1.0)]
    assert weights == pytest.approx([0.0, 0.5, 1.0, 1.0])
    out = pol.step(1.1, State.RUNNING, Mode.ACTIVE_ASSIST, inp(1.1), Constant(0.0))
    assert out.pd_weight == 1.0  # starts ramping out
    out = pol.step(1.35, State.RUNNING, Mode.ACTIVE_ASSIST, inp(1.35), Constant(0.0))
    assert out.pd_weight == pytest.approx(0.5)


def test_estop_and_fault_cut_the_effort_at_once() -> None:
    pol = ModePolicy(ModeConfig(), LIMIT)
    pol.step(0.0, State.RUNNING, Mode.PASSIVE, inp(0.0, target=1.0), Constant(8.0))
    for state in (State.ESTOP, State.FAULT):
        out = pol.step(DT, state, Mode.PASSIVE, inp(DT, target=1.0), Constant(8.0))
        assert np.all(out.effort == 0.0) and not out.stepped


STATES = [State.IDLE, State.READY, State.RUNNING, State.ASSISTING, State.PAUSED, State.DONE]
MODES = list(Mode)


@pytest.mark.parametrize(('a', 'b'), [
    (sa, sb) for sa, sb in itertools.product(itertools.product(STATES, MODES), repeat=2)
    if action_for(*sa) is not action_for(*sb)])
def test_every_transition_is_bumpless(a: tuple[State, Mode], b: tuple[State, Mode]) -> None:
    """No torque step on any change of composition (ESTOP/FAULT excluded by design).

    The controller output is a large constant, the PD sees an error, the limb moves: the
    effort may change per tick only by what the continuous parts change (the PD ramp and
    the decaying transfer offset), i.e. at most about limit * dt / blend_time.
    """
    blend = 0.2
    cfg = ModeConfig(pd_kp=(40.0,), pd_kd=(1.0,), resistive_damping=(3.0,), blend_time=blend)
    pol = ModePolicy(cfg, LIMIT)
    ctrl = Constant(-7.0)
    t = 0.0
    efforts = []
    for k in range(600):
        state, mode = a if k < 300 else b
        q = 0.2 * math.sin(2.0 * t)
        v = 0.4 * math.cos(2.0 * t)
        efforts.append(pol.step(t, state, mode, inp(t, q=q, target=0.3, v=v), ctrl).effort[0])
        t += DT
    steps = np.abs(np.diff(efforts))
    bound = 2.0 * LIMIT[0] * DT / blend + 0.05
    assert steps.max() < bound, (a, b, steps.argmax(), steps.max())


def test_new_gains_transfer_bumplessly() -> None:
    pol = ModePolicy(ModeConfig(blend_time=0.1), LIMIT)
    out = pol.step(0.0, State.RUNNING, Mode.ACTIVE_ASSIST, inp(0.0), Constant(5.0))
    assert out.effort[0] == 0.0  # the start from READY (zero) is itself bumpless
    out = pol.step(0.2, State.RUNNING, Mode.ACTIVE_ASSIST, inp(0.2), Constant(5.0))
    assert out.effort[0] == 5.0
    pol.mark_discontinuity()
    out = pol.step(0.2 + DT, State.RUNNING, Mode.ACTIVE_ASSIST, inp(0.2), Constant(-5.0))
    assert out.effort[0] == pytest.approx(5.0)
    out = pol.step(0.25 + DT, State.RUNNING, Mode.ACTIVE_ASSIST, inp(0.25), Constant(-5.0))
    assert out.effort[0] == pytest.approx(0.0, abs=1e-9)
    out = pol.step(0.4, State.RUNNING, Mode.ACTIVE_ASSIST, inp(0.4), Constant(-5.0))
    assert out.effort[0] == -5.0


def test_nan_never_reaches_the_effort() -> None:
    pol = ModePolicy(ModeConfig(blend_time=0.0), LIMIT)
    out = pol.step(0.0, State.RUNNING, Mode.ACTIVE_ASSIST, inp(0.0), Constant(math.nan))
    assert np.all(out.effort == 0.0) and out.saturated


def admittance() -> Any:
    return make_controller('admittance_dob', 2, {'effort_limit': [10.0]})


def test_admittance_estimator_is_told_the_applied_effort() -> None:
    ctrl = admittance()
    ctrl.step(inp(0.0), DT)
    notify_applied(ctrl, np.array([3.96, -1.98]))
    assert ctrl.u_prev == pytest.approx([2.0, -1.0])  # effort / K_tr (1.98 N*m/A)
    notify_applied(ctrl, np.array([1e6, 0.0]))
    assert ctrl.u_prev[0] == pytest.approx(10.0 / 1.98)  # within its current limit
    prepare_resume(ctrl)
    assert not ctrl._started and np.all(ctrl.u_prev == 0.0)
    # Other controllers are left alone.
    pid = make_controller('pid', 2)
    notify_applied(pid, np.ones(2))
    prepare_resume(pid)


def test_added_assistance_is_not_cancelled_by_the_disturbance_observer() -> None:
    """With the adapter, the LKF does not learn the PD assistance as a disturbance."""
    def run(adapter: bool) -> tuple[float, float]:
        ctrl = admittance()
        pol = ModePolicy(ModeConfig(pd_kp=(50.0,), pd_kd=(0.0,), blend_time=0.0), LIMIT)
        q, v = 0.0, 0.0
        for k in range(1500):
            t = k * DT
            i = ControlInput(t=t, position=np.full(2, q), velocity=np.full(2, v),
                             interaction=np.zeros(2), target_position=np.full(2, 0.1),
                             target_velocity=np.zeros(2), target_acceleration=np.zeros(2))
            out = pol.step(t, State.ASSISTING, Mode.ACTIVE_ASSIST, i,
                           lambda i=i: ctrl.step(i, DT))
            if adapter:
                notify_applied(ctrl, out.effort)
            a = (out.effort[0] - 0.0139 * v) / 2.0
            v += DT * a
            q += DT * v
        return abs(0.1 - q), float(np.max(np.abs(ctrl.kalman.disturbance)))
    err_with, d_with = run(True)
    err_without, d_without = run(False)
    # There is no disturbance on this plant: told the applied effort, the estimate stays
    # near zero; not told, it learns the PD assistance as a "disturbance" and fights it.
    assert err_with < 1e-3 and err_with < err_without
    assert d_with < 0.25 * d_without


def test_robot_time_going_back_never_scales_the_held_offset_up() -> None:
    """Issue 15 item 3: after a transition the held offset decays as 1 - (t - t0) / blend;
    robot time jumping back (60.2 s -> 0) made that factor 121 and the effort the full limit
    in a state whose effort is zero. The factor is clamped to [0, 1]."""
    pol = ModePolicy(ModeConfig(blend_time=0.5), LIMIT)
    pol.step(0.0, State.RUNNING, Mode.ACTIVE_ASSIST, inp(0.0), Constant(0.0))
    for k in range(1, 200):
        t = 60.0 + k * DT
        out = pol.step(t, State.RUNNING, Mode.ACTIVE_ASSIST, inp(t), Constant(0.2))
    assert out.effort[0] == pytest.approx(0.2)
    out = pol.step(60.2, State.PAUSED, Mode.ACTIVE_ASSIST, inp(60.2), Constant(0.2))
    held = float(out.effort[0])                      # the bumpless start of PAUSED
    assert abs(held) <= 0.2 + 1e-9
    out = pol.step(0.0, State.PAUSED, Mode.ACTIVE_ASSIST, inp(0.0), Constant(0.2))
    assert abs(out.effort[0]) <= abs(held) + 1e-9 < LIMIT[0]
