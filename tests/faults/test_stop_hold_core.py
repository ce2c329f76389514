"""StopHold (rehab_sim.core.driver_rules), the effort of a safe stop, on analytic plants.

Each joint is a rigid inertia under a constant external load, integrated by semi-implicit
Euler at the robot's control period with the stop's effort held over the period (what a
driver computing at its control rate does). The stop must bring it to rest, hold it
against a known and an unknown load, respect the effort and velocity limits, stay
stable when the inertia is smaller than the stop assumes, and restart after a reset.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest

from rehab_sim.core.driver_rules import StopHold
from rehab_sim.core.robots import get_robot

FloatArray = npt.NDArray[np.float64]

ROBOT = get_robot('lowerlimb')          # 500 Hz: h = 2 ms
H = ROBOT.control_dt
LIM = ROBOT.effort_limit               # 50, 20, 10 N*m
VLIM = ROBOT.velocity_limit            # 3, 4, 5 rad/s
INERTIA = np.array([0.3, 0.1, 0.01])
MID = 0.5 * (ROBOT.lower + ROBOT.upper)


def _run(stop: StopHold, q0: FloatArray, qd0: FloatArray, load: FloatArray, seconds: float,
         true_inertia: FloatArray = INERTIA, known: bool = True,
         load_until: float = math.inf) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(q, q', effort) per step; ``load`` acts until ``load_until`` s; ``known``: the stop
    is told the effort that balances it (the driver's gravity model)."""
    q, qd = q0.astype(float).copy(), qd0.astype(float).copy()
    n_steps = round(seconds / H)
    qs, qds, taus = np.zeros((n_steps, 3)), np.zeros((n_steps, 3)), np.zeros((n_steps, 3))
    for k in range(n_steps):
        t = k * H
        f = load if t < load_until else np.zeros(3)
        tau = stop.effort(q, qd, t, -f if known else None)
        qds[k], qs[k], taus[k] = qd, q, tau
        qd = qd + H * (tau + f) / true_inertia
        q = q + H * qd
    return qs, qds, taus


def _new(**kw: float) -> StopHold:
    return StopHold(ROBOT, H, INERTIA, **kw)


def _rest_index(qd: FloatArray, fraction: float = 0.02) -> int:
    slow = np.flatnonzero(np.all(np.abs(qd) < fraction * VLIM, axis=1))
    assert slow.size, 'never at rest'
    return int(slow[0])


def test_gains_follow_the_inertia_and_the_control_period() -> None:
    stop = _new()
    stop.start(MID, np.zeros(3))
    w = stop.bandwidth
    assert w == pytest.approx(2.0 * math.pi * 10.0)          # capped at 10 Hz
    assert stop.stiffness == pytest.approx(INERTIA * w * w)
    assert stop.damping == pytest.approx(2.0 * INERTIA * w)
    slow = StopHold(ROBOT, 0.01, INERTIA)                      # 100 Hz: 0.15 / h
    assert slow.bandwidth == pytest.approx(15.0)
    # the discrete loop's margin: D h / I well below 2 at the control rate
    assert np.all(stop.damping * H / INERTIA < 0.3)


def test_brakes_to_rest_and_holds_a_known_load() -> None:
    load = np.array([-0.6, 0.5, -0.3]) * LIM           # gravity the driver models
    qd0 = np.array([0.8, -0.8, 0.8]) * VLIM
    qs, qds, taus = _run(_new(), MID, qd0, load, 5.0)
    assert np.all(np.isfinite(taus)) and np.all(np.abs(taus) <= LIM + 1e-12)
    assert np.all(np.abs(qds) <= VLIM)
    i = _rest_index(qds)
    assert i * H < 0.2
    rest = qs[i]
    assert np.all(np.abs(qs[i:] - rest) < 0.01)
    # braking: beyond holding the load, the effort opposed the motion
    braking = np.abs(qds[:i]) > 0.02 * VLIM
    assert np.all(((taus[:i] + load) * qds[:i])[braking] <= 1e-12)
    # at the end: still, and the effort is what holds the load
    assert np.all(np.abs(qds[-1]) < 1e-4)
    assert taus[-1] == pytest.approx(-load, abs=1e-3)


def test_holds_an_unknown_constant_load_with_the_integral() -> None:
    """A load the driver has no model of (the person's tone, a bias without a model),
    there from the stop's start: the PD takes it within the band, the integral carries it
    back to the rest point. The load is what the stop's stiffness takes within 0.03 rad
    (the hold's stiffness is capped by the loop's stability, not by the effort limit), at
    most half the limit."""
    stop = _new()
    stop.start(MID, np.zeros(3))
    load = np.array([1.0, -1.0, 1.0]) * np.minimum(0.03 * stop.stiffness, 0.5 * LIM)
    qs, qds, taus = _run(_new(), MID, np.zeros(3), load, 6.0, known=False)
    i = _rest_index(qds)
    assert np.all(np.abs(qs - MID) < 0.05)              # within the band all along
    assert np.all(np.abs(qs[-1] - MID) < 1e-3)          # and back on the rest point
    assert taus[-1] == pytest.approx(-load, rel=1e-3)
    # not sitting at the limit: the load is within it
    assert np.all(np.abs(taus[i + round(1.0 / H):]) < 0.99 * LIM)


def test_a_load_beyond_the_limit_saturates_then_holds_where_it_left_the_limb() -> None:
    """More than the stop can hold, for 30 ms: the effort is at the limit against it, the
    limb gives way, and once the load is gone it is held again where the overload left it
    (the anchor slipped along, like a brake that slips): it springs back by at most the
    stop's own deflection at the limit, L / K, and is not pulled back to the old rest
    point."""
    load = np.array([1.5, -1.5, 1.5]) * LIM
    stop = _new()
    qs, qds, taus = _run(stop, MID, np.zeros(3), load, 2.0, known=False, load_until=0.03)
    k = round(0.03 / H) - 1
    assert taus[k] == pytest.approx(-np.sign(load) * LIM)   # at the limit, against it
    assert np.all(np.abs(taus) <= LIM + 1e-12)
    pushed = qs[k + 1]
    assert np.all(np.abs(pushed - MID) > 0.01)              # it did give way
    deflection = LIM / stop.stiffness
    assert np.all(np.abs(qs[k + 1:] - pushed) <= deflection + 1e-3)
    assert np.all(np.abs(qds[-1]) < 1e-3)
    assert np.all(np.abs(taus[-1]) < 1e-3)                   # no load left, no effort
    assert np.all(np.abs(qs[-1] - MID) > 0.5 * np.abs(pushed - MID) - deflection)


@pytest.mark.parametrize('scale', [1.0, 1.0 / 3.0])
def test_stable_for_a_small_inertia_at_1_khz(scale: float) -> None:
    """The brief's example: 0.01 kg*m^2 at 1 ms, where a damping of 100 N*m*s/rad would
    diverge (D h / I = 10). Sized from the inertia, the stop is stable, also when the
    true inertia is a third of the assumed one."""
    elbow = get_robot('elbow')
    stop = StopHold(elbow, elbow.control_dt, [0.01])
    i_true = np.array([0.01 * scale])
    q, qd = np.array([1.0]), np.array([2.0])
    taus = []
    for k in range(3000):
        tau = stop.effort(q, qd, k * elbow.control_dt, np.array([0.1]))
        taus.append(float(tau[0]))
        qd = qd + elbow.control_dt * (tau - 0.1) / i_true
        q = q + elbow.control_dt * qd
    assert abs(qd[0]) < 1e-6 and np.isfinite(q[0])
    e = np.asarray(taus[500:])
    assert np.count_nonzero(np.diff(np.sign(e))) == 0      # no chatter
    assert e[-1] == pytest.approx(0.1, abs=1e-6)


def test_beyond_the_velocity_limit_at_the_stop_brakes_at_once() -> None:
    stop = _new()
    qd0 = np.array([2.0, -2.0, 1.5]) * VLIM
    tau = stop.effort(MID, qd0, 0.0, np.zeros(3))
    assert np.all(tau * qd0 < 0.0)
    # the reference starts at the limit: the damping takes the whole excess at once
    excess = np.abs(qd0) - VLIM
    assert np.abs(tau) == pytest.approx(np.minimum(stop.damping * excess, LIM))
    qs, qds, taus = _run(_new(), MID, qd0, np.zeros(3), 1.0)
    assert np.all(np.abs(qds[1:]) <= np.abs(qd0) + 1e-9)  # never faster
    i = _rest_index(qds)
    assert np.all(np.abs(qs[i:] - qs[i]) < 0.01)


def test_above_the_velocity_limit_the_hold_never_pushes_along() -> None:
    stop = _new()
    stop.start(MID, np.zeros(3))                          # holding at MID
    q = MID - 0.1                                         # behind the anchor ...
    qd = 1.5 * VLIM                                       # ... and thrown towards it
    tau = stop.effort(q, qd, 0.01, np.zeros(3))
    assert np.all(tau * qd <= 0.0)


def test_outside_the_range_the_hold_returns_gently_and_never_pushes_out() -> None:
    q0 = ROBOT.upper + 0.02
    stop = _new()
    qs, qds, taus = _run(stop, q0, np.zeros(3), np.zeros(3), 1.0)
    assert np.all(qs <= q0 + 1e-12)                       # never further out
    assert np.all(np.diff(qs, axis=0) <= 1e-4)            # straight back ...
    assert np.all(qs >= ROBOT.upper - 0.01)               # ... without overshooting
    assert np.all(np.abs(qds) <= 1.25 * 0.05 * VLIM)      # about the return speed, no yank
    assert qs[-1] == pytest.approx(ROBOT.upper, abs=1e-3)
    assert stop.anchor == pytest.approx(ROBOT.upper)


def test_non_finite_inputs_give_zero_effort_on_those_joints() -> None:
    stop = _new()
    stop.start(MID, np.zeros(3))
    q = MID.copy()
    q[1] = math.nan
    tau = stop.effort(q, np.zeros(3), 0.01, np.array([1.0, 1.0, math.inf]))
    assert np.all(np.isfinite(tau)) and tau[1] == 0.0
    assert tau[0] == pytest.approx(1.0)                   # the finite bias still holds
    assert tau[2] == pytest.approx(0.0)                   # a non-finite bias counts as 0
    tau = stop.effort(MID, np.zeros(3), math.nan, None)   # a bad time: no step taken
    assert np.all(np.isfinite(tau))


def test_reset_starts_a_new_stop_where_the_limb_is() -> None:
    stop = _new()
    stop.effort(MID, np.zeros(3), 0.0)
    assert stop.active and np.all(stop.frozen) and stop.anchor == pytest.approx(MID)
    stop.reset()
    assert not stop.active
    other = MID + 0.1
    stop.effort(other, np.zeros(3), 0.0)
    assert stop.anchor == pytest.approx(other)
    # without an inertia at construction, start needs one
    bare = StopHold(ROBOT, H)
    with pytest.raises(ValueError):
        bare.effort(MID, np.zeros(3), 0.0)
    with pytest.raises(ValueError):
        bare.start(MID, np.zeros(3), [0.1, -1.0, 0.1])
    bare.start(MID, np.zeros(3), INERTIA)
    assert bare.active
