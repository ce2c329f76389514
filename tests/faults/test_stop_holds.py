"""The simulator's safe stop holds the limb (issue #15): no collapse after a stop.

The simulator core (no ROS) is driven mid-motion by a test controller (a PD with gravity
compensation along a ramp, the virtual patient following the same target), then stopped
three ways: an e-stop, the watchdog (commands stop coming) and a rejected command (the
controller sends NaN from then on). From the first state the driver reports the stop in,
for 10 s of sim time: every joint comes to rest, stays within 0.05 rad (m for prismatic
joints) of where it came to rest, never exceeds its velocity limit, and the effort stays
within the limits and finite. Seed 002 asks that the robot "will not collapse at any time".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pytest

from rehab_sim.core.patient import load_profile
from rehab_sim.core.sim import Simulator, Status

FloatArray = npt.NDArray[np.float64]

HOLD_TIME = 10.0          # s of sim time after the stop
BAND = 0.05               # rad | m: how far a joint may drift from where it came to rest
REST = 0.02               # at rest: every joint slower than this fraction of its limit
REST_WITHIN = 1.0         # s: the limb is at rest this soon after the stop
STOP_BITS = Status.ESTOP | Status.WATCHDOG | Status.REJECTED_COMMAND

# Per robot: the ramp of the test controller (velocity per joint, joint units / s) and how
# long it runs before the stop (s): every joint is mid-motion, well inside its range.
MOTION = {
    'lowerlimb': ((-0.6, 1.5, 1.2), 0.3),
    'elbow': ((1.0,), 0.4),
    'rehabroby': ((0.8, -0.8, 0.6, -1.0, 0.8, 1.0), 0.3),
}


@dataclass
class StopRun:
    """What the driver did from the first state of the stop on (one row per tick)."""

    robot: str
    dt: float
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray
    status: npt.NDArray[np.int64]
    velocity_limit: FloatArray
    effort_limit: FloatArray

    def rest_index(self) -> int | None:
        slow = np.all(np.abs(self.velocity) < REST * self.velocity_limit, axis=1)
        hits = np.flatnonzero(slow)
        return int(hits[0]) if hits.size else None

    def rest_time(self) -> float:
        i = self.rest_index()
        return np.inf if i is None else i * self.dt

    def drift(self) -> FloatArray:
        """Per joint, the largest distance from the rest posture after coming to rest."""
        i = self.rest_index()
        if i is None:
            return np.full(self.position.shape[1], np.inf)
        return np.asarray(np.max(np.abs(self.position[i:] - self.position[i]), axis=0))

    def peak_effort(self) -> FloatArray:
        """Per joint, the largest |effort| as a fraction of the effort limit."""
        return np.asarray(np.max(np.abs(self.effort), axis=0) / self.effort_limit)

    def at_limit_after_rest(self) -> FloatArray:
        """Per joint, the fraction of the time after coming to rest at the effort limit."""
        i = self.rest_index()
        if i is None:
            return np.ones(self.effort.shape[1])
        return np.asarray(np.mean(np.abs(self.effort[i:]) >= 0.99 * self.effort_limit,
                                  axis=0))

    def flips_per_second(self, threshold: float = 0.0) -> FloatArray:
        """Per joint, sign changes of the effort per second; a sign counts only once
        |effort| exceeds ``threshold`` x the effort limit (0: every change of sign)."""
        out = []
        for j in range(self.effort.shape[1]):
            e = self.effort[:, j]
            big = np.abs(e) > threshold * self.effort_limit[j]
            signs = np.sign(e[big])
            signs = signs[signs != 0.0]
            out.append(float(np.count_nonzero(np.diff(signs))) / (len(e) * self.dt))
        return np.asarray(out)


def stop_run(robot: str, patient: str | None, how: str, hold_time: float = HOLD_TIME,
             seed: int = 0) -> StopRun:
    """Drive ``robot`` mid-motion, stop it ``how`` ('estop' | 'watchdog' | 'rejected') and
    record ``hold_time`` s from the first state that reports the stop."""
    sim = Simulator(robot)
    if patient is not None:
        sim.set_patient(sim.make_patient(load_profile(patient), seed))
    st = sim.reset()
    names = sim.robot.joint_names
    ramp, move_time = MOTION[robot]
    v_ref = np.asarray(ramp, dtype=np.float64)
    q0 = st.position.copy()
    inertia = sim.joint_inertia()
    w = 30.0
    kp, kd = inertia * w * w, 2.0 * inertia * w
    dt = sim.robot.control_dt
    move_ticks = round(move_time / dt)
    rows: list[tuple[FloatArray, FloatArray, FloatArray, int]] = []
    target = q0
    k = 0
    while True:
        moving = k < move_ticks
        if moving:
            target = q0 + v_ref * k * dt
            sim.set_target(target, v_ref)
        elif k == move_ticks:
            sim.set_target(target)             # the trajectory holds its last point
        cmd = sim.stop_bias() + kp * (target - st.position) + kd * (
            (v_ref if moving else 0.0) - st.velocity)
        if how == 'estop' and k == move_ticks:
            sim.set_estop(True)
        if how == 'rejected' and k >= move_ticks:
            sim.submit_command(st.tick, names, [float('nan')] * sim.n)
        elif how != 'watchdog' or k < move_ticks:
            assert sim.submit_command(st.tick, names, cmd.tolist()) is None
        st = sim.step()
        assert not st.status & Status.FAULT, sim.fault_reason
        if rows or st.status & STOP_BITS:
            assert k >= move_ticks, 'stopped before the motion'
            rows.append((st.position, st.velocity, st.effort, st.status))
            if len(rows) * dt >= hold_time:
                break
        k += 1
        assert rows or k * dt < move_time + 1.0, 'the stop never came'
    pos, vel, eff, status = (np.asarray(x) for x in zip(*rows, strict=True))
    return StopRun(robot, dt, pos, vel, eff, status, sim.robot.velocity_limit,
                   sim.robot.effort_limit)


def _check(run: StopRun) -> None:
    assert np.all(np.isfinite(run.position)) and np.all(np.isfinite(run.effort))
    assert np.all(run.status & STOP_BITS), 'the driver left the stop'
    assert np.all(np.abs(run.effort) <= run.effort_limit + 1e-9)
    assert np.all(np.abs(run.velocity) <= run.velocity_limit), \
        np.max(np.abs(run.velocity) / run.velocity_limit, axis=0)
    assert run.rest_time() <= REST_WITHIN, run.rest_time()
    drift = run.drift()
    assert np.all(drift < BAND), drift
    # holding, not pinned at the limit: every load here is within it
    assert np.all(run.at_limit_after_rest() < 0.01), run.at_limit_after_rest()
    # no chatter: the effort's sign changes (beyond 1 % of the limit; a joint without load
    # only mirrors the person's tremor and noise around zero) well under 20 times a second
    assert np.all(run.flips_per_second(0.01) < 5.0), run.flips_per_second(0.01)


#: Stops CI runs (each 10 s of sim time, 2-15 s here): every patient on the lower limb for
#: the e-stop, the watchdog and a rejected command with the moderate one, the e-stop on the
#: elbow and RehabRoby. The other combinations run the same StopHold path; make test-all.
CI_STOPS = {('lowerlimb', 'moderate', 'estop'), ('lowerlimb', 'severe', 'estop'),
            ('lowerlimb', None, 'estop'), ('lowerlimb', 'moderate', 'watchdog'),
            ('lowerlimb', 'moderate', 'rejected'), ('elbow', 'moderate', 'estop'),
            ('rehabroby', 'moderate', 'estop')}


def _cases(rows: list[tuple[str, str | None, str]]) -> list:  # noqa: ANN001
    return [row if row in CI_STOPS else pytest.param(*row, marks=pytest.mark.slow)
            for row in rows]


@pytest.mark.parametrize('robot,patient,how', _cases([
    ('lowerlimb', patient, how) for how in ('estop', 'watchdog', 'rejected')
    for patient in ('moderate', 'severe', None)]))
def test_lowerlimb_stop_holds(robot: str, patient: str | None, how: str) -> None:
    run = stop_run(robot, patient, how)
    _check(run)
    # it was moving when the stop began: the hold is not a limb that never moved
    assert np.max(np.abs(run.velocity[0])) > 0.5


@pytest.mark.parametrize('robot,patient,how', _cases([
    (robot, patient, how) for robot in ('elbow', 'rehabroby')
    for patient, how in (('moderate', 'estop'), (None, 'estop'), ('moderate', 'watchdog'),
                         ('moderate', 'rejected'))]))
def test_elbow_and_rehabroby_stop_holds(robot: str, patient: str | None, how: str) -> None:
    run = stop_run(robot, patient, how)
    _check(run)
    assert np.max(np.abs(run.velocity[0])) > 0.5
