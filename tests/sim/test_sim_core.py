"""Simulator core: driver rules (limits, watchdog, e-stop, rejection), determinism, faults."""

from __future__ import annotations

import numpy as np
import pytest

from rehab_sim.core.patient import load_profile
from rehab_sim.core.robots import get_robot, robot_names
from rehab_sim.core.sim import RejectReason, SimConfig, Simulator, Status


def _cmd(sim: Simulator, effort: object) -> RejectReason | None:
    return sim.submit_command(sim.tick, sim.robot.joint_names,
                              np.broadcast_to(np.asarray(effort, float), (sim.n,)).tolist())


@pytest.mark.parametrize('name', robot_names())
def test_effort_limit_never_exceeded_with_huge_commands(name: str) -> None:
    sim = Simulator(name)
    lim = sim.robot.effort_limit
    rng = np.random.default_rng(1)
    for k in range(400):
        sign = rng.choice([-1.0, 1.0], sim.n)
        assert _cmd(sim, sign * 1e6) is None
        st = sim.step()
        assert np.all(np.abs(st.effort) <= lim + 1e-12), (k, st.effort)
        assert st.status & Status.LIMIT
        assert not st.status & Status.FAULT
        # the hard stop holds: never far beyond the range
        span = sim.robot.upper - sim.robot.lower
        assert np.all(st.position >= sim.robot.lower - 0.05 * span)
        assert np.all(st.position <= sim.robot.upper + 0.05 * span)
    ctrl = sim.data.ctrl
    if name != 'parallel4':
        assert np.all(np.abs(ctrl) <= lim + 1e-12)


def test_position_soft_limit_removes_effort_into_the_limit() -> None:
    sim = Simulator('elbow', SimConfig(initial_position=(2.09,)))
    assert _cmd(sim, 1.0) is None  # pushes further into the upper limit
    st = sim.step()
    assert abs(st.effort[0]) < 1e-3 and st.status & Status.LIMIT
    assert _cmd(sim, -0.5) is None  # away from the limit: passes
    st = sim.step()
    assert st.effort[0] == pytest.approx(-0.5)


def test_velocity_limit_damps_the_excess() -> None:
    sim = Simulator('elbow')
    robot = sim.robot
    tau, limited = sim.limit(np.array([1.0]), np.array([1.0]), np.array([5.0]))
    excess = 5.0 - robot.velocity_limit[0]
    b = robot.effort_limit[0] / robot.velocity_limit[0]
    assert limited and tau[0] == pytest.approx(-b * excess)


def test_watchdog_stop_after_timeout_brakes_and_holds() -> None:
    cfg = SimConfig(watchdog_timeout=0.02)
    sim = Simulator('finger', cfg)
    names = sim.robot.joint_names
    sim.submit_command(0, names, [5.0, 5.0])
    st = sim.step()
    assert not st.status & Status.WATCHDOG
    assert st.effort == pytest.approx([5.0, 5.0])
    # no more commands: held for 20 ms (20 ticks at 1 kHz), then the safe stop
    held = 1
    while not sim.state.status & Status.WATCHDOG:
        st = sim.step()
        held += 1
        assert held < 100
    assert held - 1 == pytest.approx(20, abs=1)
    assert st.watchdog_trips == 1
    v_stop = st.velocity.copy()
    assert np.all(v_stop > 0.1)                          # the fingers were moving
    # braking: the stop opposes the motion (the finger has no gravity load) and the
    # speed only falls, to rest
    rest = 0.02 * sim.robot.velocity_limit
    states = [sim.step() for _ in range(300)]
    speed = np.array([np.abs(s.velocity) for s in states])
    braking = [s for s in states if np.all(s.velocity > rest)]
    assert braking and all(np.all(s.effort * s.velocity < 0.0) for s in braking)
    assert np.all(speed <= v_stop + 1e-9)
    at_rest = next(i for i, s in enumerate(states) if np.all(np.abs(s.velocity) < rest))
    assert at_rest < 50                                  # 50 ms
    # then it holds where it came to rest
    q_rest = states[at_rest].position
    assert all(np.all(np.abs(s.position - q_rest) < 1e-3) for s in states[at_rest:])
    assert np.all(np.abs(states[-1].velocity) < 1e-3)
    assert all(s.status & Status.WATCHDOG for s in states)


def test_watchdog_reported_while_a_rejection_holds_safe_damping() -> None:
    """A lagging controller's last (stale, rejected) command, then silence: the state must
    still say WATCHDOG once no command has been accepted for watchdog_timeout."""
    sim = Simulator('elbow', SimConfig(watchdog_timeout=0.01, initial_position=(1.0,)))
    assert _cmd(sim, 0.5) is None
    accepted = sim.tick
    for _ in range(3):
        sim.step()
    late = sim.submit_command(accepted - 1, sim.robot.joint_names, [0.5])
    assert late is RejectReason.STALE
    ticks = 0
    while not sim.state.status & Status.WATCHDOG:
        st = sim.step()
        ticks += 1
        assert ticks < 100
        assert st.status & Status.REJECTED_COMMAND     # safe damping all along
    # last accepted command at `accepted`; stale once more than 10 ticks old
    assert sim.state.tick - accepted == 12
    assert sim.state.status & Status.REJECTED_COMMAND
    assert sim.state.watchdog_trips == 1
    assert _cmd(sim, 0.2) is None                     # a fresh command clears both
    st = sim.step()
    assert not st.status & (Status.WATCHDOG | Status.REJECTED_COMMAND)
    assert st.effort[0] == pytest.approx(0.2)


def test_estop_holds_the_limb_against_gravity() -> None:
    sim = Simulator('elbow', SimConfig(initial_position=(1.0,)))
    gravity = 0.225 * np.sin(1.0)    # seed 000: G l sin(theta), G = 1.5 N at l = 0.15 m
    sim.set_estop(True)
    _cmd(sim, 1.0)
    st = sim.step()
    assert st.status & Status.ESTOP
    # the stop holds the forearm up (not the 1 N m command, not zero: it would fall)
    assert st.effort[0] == pytest.approx(gravity, abs=1e-3)
    for _ in range(1000):            # 1 s
        _cmd(sim, 1.0)
        st = sim.step()
    assert st.status & Status.ESTOP
    assert st.position[0] == pytest.approx(1.0, abs=1e-3)
    assert abs(st.velocity[0]) < 1e-3
    assert st.effort[0] == pytest.approx(gravity, abs=1e-3)
    sim.set_estop(False)
    _cmd(sim, 0.3)
    assert sim.step().effort[0] == pytest.approx(0.3)


def test_the_stop_restarts_where_the_limb_is_after_the_source_left_it() -> None:
    """A stop holds where it came to rest; once commands ran again, the next stop holds
    where that one begins (the hold is reset when the source leaves the safe stop), and an
    e-stop during a watchdog stop continues the same stop."""
    sim = Simulator('elbow', SimConfig(initial_position=(1.0,)))
    sim.set_estop(True)
    for _ in range(200):
        st = sim.step()
    assert st.position[0] == pytest.approx(1.0, abs=1e-3)
    sim.set_estop(False)
    for _ in range(400):             # lift it with a command
        _cmd(sim, 0.6)
        st = sim.step()
    assert st.position[0] > 1.1
    for _ in range(1000):            # the controller dies: the watchdog stop
        st = sim.step()
    assert st.status & Status.WATCHDOG
    held = st.position[0]
    assert abs(st.velocity[0]) < 1e-3 and held > 1.15
    sim.set_estop(True)              # the e-stop joins: the same stop goes on
    for _ in range(500):
        st = sim.step()
    assert st.status & Status.ESTOP
    assert st.position[0] == pytest.approx(held, abs=1e-4)


@pytest.mark.parametrize('name', robot_names())
def test_every_robot_holds_still_in_the_stop(name: str) -> None:
    """From rest, 1 s of e-stop: nothing moves (gravity, the parallel robot's own gravity
    compensation and its actuator-to-pose map included), within the effort limits."""
    sim = Simulator(name)
    q0 = sim.state.position.copy()
    sim.set_estop(True)
    for _ in range(round(1.0 / sim.robot.control_dt)):
        st = sim.step()
        assert np.all(np.abs(st.effort) <= sim.robot.effort_limit + 1e-12)
    assert not st.status & Status.FAULT
    assert np.all(np.abs(st.position - q0) < 1e-3), (st.position, q0)
    assert np.all(np.abs(st.velocity) < 1e-3)


@pytest.mark.parametrize('names,effort,tick_offset,reason', [
    (['wrong'], [0.1], 0, RejectReason.NAMES),
    (['elbow'], [0.1, 0.2], 0, RejectReason.LENGTH),
    (['elbow'], [float('nan')], 0, RejectReason.NON_FINITE),
    (['elbow'], [float('inf')], 0, RejectReason.NON_FINITE),
    (['elbow'], [0.1], 1, RejectReason.FUTURE),
    (['elbow'], [0.1], -1, RejectReason.STALE),
])
def test_bad_commands_rejected_counted_never_reach_physics(
        names: list[str], effort: list[float], tick_offset: int,
        reason: RejectReason) -> None:
    sim = Simulator('elbow', SimConfig(initial_position=(1.0,)))
    for _ in range(3):
        _cmd(sim, 0.7)
        sim.step()
    assert sim.submit_command(sim.tick + tick_offset, names, effort) is reason
    st = sim.step()
    assert st.commands_rejected == 1
    assert st.status & Status.REJECTED_COMMAND
    assert np.all(np.isfinite(sim.data.ctrl))
    # the stop's effort, not the bad (or the old) command: it holds the forearm against
    # gravity and brakes its slow rise (so no more than the gravity load)
    gravity = 0.225 * np.sin(st.position[0])
    assert -0.1 < st.effort[0] <= gravity + 1e-3
    assert sim.data.ctrl[0] != 0.1
    q = st.position[0]
    for _ in range(300):             # no good command follows: the stop holds it there
        st = sim.step()
        assert st.status & Status.REJECTED_COMMAND
    assert st.position[0] == pytest.approx(q, abs=1e-3) and abs(st.velocity[0]) < 1e-3


def test_duplicate_tick_is_stale() -> None:
    sim = Simulator('elbow')
    assert _cmd(sim, 0.1) is None
    assert _cmd(sim, 0.2) is RejectReason.STALE


def _run(name: str, seed: int, n: int = 300) -> list[np.ndarray]:
    sim = Simulator(name, SimConfig(force_noise=0.05, noise_seed=seed),
                    disturbances=[{'type': 'sinusoid', 'joint': get_robot(name).joint_names[0],
                                   'amplitude': 0.1, 'frequency': 2.0}])
    profile = 'arm_impaired' if name == 'planar_arm' else 'moderate'
    sim.set_patient(sim.make_patient(load_profile(profile), seed))
    rng = np.random.default_rng(7)
    out = []
    for _ in range(n):
        sim.submit_command(sim.tick, sim.robot.joint_names,
                           (0.05 * sim.robot.effort_limit * rng.standard_normal(sim.n)).tolist())
        st = sim.step()
        out.append(np.concatenate([st.position, st.velocity, st.effort, st.interaction,
                                   st.sensor_value, st.patient_effort]))
    return out


@pytest.mark.parametrize('name', robot_names())
def test_lockstep_determinism_bit_identical(name: str) -> None:
    a, b = _run(name, 3), _run(name, 3)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    c = _run(name, 4)
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_non_finite_physics_faults_and_turns_torque_off() -> None:
    sim = Simulator('elbow', SimConfig(initial_position=(1.0,)),
                    disturbances=[{'type': 'constant', 'joint': 'elbow', 'effort': 1e300}])
    _cmd(sim, 0.5)
    st = sim.step()
    for _ in range(3):
        _cmd(sim, 0.5)
        st = sim.step()
    assert st.status & Status.FAULT
    assert np.all(st.effort == 0.0)
    assert np.all(np.isfinite(st.position))
    assert sim.fault_reason
    sim.reset()
    assert not sim.state.status & Status.FAULT


def test_interaction_maps_to_the_elbow_load_cell() -> None:
    sim = Simulator('elbow', SimConfig(initial_position=(1.0,)))
    sim.set_patient(sim.make_patient(load_profile('healthy'), 0))
    sim.set_target([1.5])
    for _ in range(200):
        _cmd(sim, 0.0)
        st = sim.step()
    # f_e = tau_h / (2 l) (seed 000), interaction = 2 l f_e = the person's effort
    assert st.sensor_value[0] == pytest.approx(st.interaction[0] / 0.30)
    assert st.interaction[0] == pytest.approx(float(sim.patient.effort[0]))
    assert st.interaction[0] > 0.0  # pushes towards the flexed target


def test_ramp_hold_ramp_disturbance_reaches_the_joint() -> None:
    sim = Simulator('lowerlimb', disturbances=[
        {'type': 'ramp_hold_ramp', 'joint': 'ankle', 'max': 10.0, 'start': 0.0}])
    seen = []
    for _ in range(int(3.2 * 500)):
        _cmd(sim, 0.0)
        seen.append(sim.step().disturbance[2])
    assert max(seen) == pytest.approx(10.0)
    assert seen[int(0.5 * 500)] == pytest.approx(5.0, abs=0.05)
    assert seen[-1] == 0.0


def test_task_state_of_the_planar_arm_is_the_hand_position() -> None:
    sim = Simulator('planar_arm')
    st = sim.state
    assert st.task_position == pytest.approx([0.0, 0.35], abs=1e-9)
    sim.set_target([0.1, 0.4], task_space=True)


def test_motor_current_from_torque_constant() -> None:
    sim = Simulator('rehabroby')
    _cmd(sim, 1.0)
    st = sim.step()
    k_tr = np.array([3.96, 2.77, 16.0664, 1.98, 16.7120, 2.59])
    assert st.motor_current == pytest.approx(st.effort / k_tr)


def test_the_planar_arm_stretched_straight_still_steps_and_senses() -> None:
    """Found by the fuzz suite (tests/faults): at elbow = 0 the hand-force estimate's
    Jacobian is singular; the step must not raise (a sim node that dies leaves the person
    without the driver's stop), and the sensor reads the smallest force consistent with the
    joint torques."""
    sim = Simulator('planar_arm')
    sim.reset([0.3, 0.0])
    sim.set_patient(sim.make_patient(load_profile('arm_healthy'), 0))
    for _ in range(50):
        sim.submit_command(sim.state.tick, list(sim.robot.joint_names), [0.5, -0.2])
        st = sim.step()
    assert np.isfinite(st.sensor_value).all() and np.isfinite(st.interaction).all()
    assert not st.status & 16, sim.fault_reason
