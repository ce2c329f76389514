"""Property-based fuzzing of the inputs the driver and the controllers take (issue 15).

Every input message type goes through the core path the nodes run, with values a broken or
hostile publisher could send (NaN, infinities, huge numbers, wrong names and lengths, old
and future ticks, time going back, any supervisor state and mode):

* ``effort_command`` -> ``convert.command_from_msg`` -> ``Simulator.submit_command`` ->
  ``Simulator.step``;
* ``target`` -> ``convert.target_from_msg`` -> ``Simulator.set_target`` (what the person
  sees);
* ``disturbance`` -> ``convert.disturbance_from_msg`` -> ``Simulator.hold_disturbance``;
* ``robot_state`` + ``target`` + ``supervisor/state`` -> ``ControllerRuntime.step`` (the
  mode policy around each seed controller, the task-space mapping, the saturation), for
  every controller of the protocols.

Properties: no exception escapes but the documented refusals (MessageError, SimConfigError),
no effort beyond the robot's limits, no NaN reaches the plant (the applied effort and the
state stay finite), and a refused command never reaches the actuators.

``REHAB_FUZZ_CASES`` examples per test (300 in ``make test``; ``make test-all`` runs 10 000,
tools/run_tests.py sets it); hypothesis is derandomized, so a run is the same run every time
(no flaky CI), and any failure it finds is printed as the smallest input that shows it.

Found by this suite and fixed: a task-space target on a robot without task coordinates
raised out of the controller runtime (now an ignored target), and a non-finite robot state
with a task-space target gave a NaN joint command or raised a math domain error (now a
controller fault: zero effort until the supervisor's reset).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rehab_bringup.core.protocol import load_protocol
from rehab_bringup.inprocess import build_loop
from rehab_control.core.samples import SPACE_JOINT, SPACE_TASK, RobotSample, TargetSample
from rehab_control.core.supervisor import Mode, State
from rehab_interfaces.msg import Disturbance, EffortCommand, Target
from rehab_sim import convert
from rehab_sim.core.sim import SimConfigError, Simulator
from rehab_sim.errors import MessageError

CASES = int(os.environ.get('REHAB_FUZZ_CASES', '300'))
FUZZ = settings(max_examples=CASES, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

#: Any float a publisher can put in a float64 field, the awkward ones often.
ANY_FLOAT = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                      st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0]),
                      st.floats(-10.0, 10.0))
ROBOTS = ('elbow', 'lowerlimb', 'rehabroby', 'parallel4', 'planar_arm')


def _names(robot_names: list[str]) -> st.SearchStrategy[list[str]]:
    return st.one_of(st.just(list(robot_names)), st.permutations(robot_names),
                     st.lists(st.sampled_from([*robot_names, 'x', '']), max_size=7),
                     st.lists(st.text(max_size=8), max_size=3))


class _Plant:
    """One simulator per robot, reset now and then (a long fuzz run drives it anywhere)."""

    sims: dict[str, Simulator] = {}

    @classmethod
    def get(cls, robot: str) -> Simulator:
        sim = cls.sims.get(robot)
        if sim is None or sim.state.tick > 3000:
            sim = cls.sims[robot] = Simulator(robot)
            sim.reset()
        return sim


def _check_plant(sim: Simulator) -> None:
    st_ = sim.state
    limit = np.array([j.effort_limit for j in sim.robot.joints])
    assert np.isfinite(st_.effort).all(), st_.effort
    assert np.all(np.abs(st_.effort) <= limit * (1 + 1e-9) + 1e-12), (st_.effort, limit)
    assert np.isfinite(st_.position).all() and np.isfinite(st_.velocity).all()


@pytest.mark.parametrize('robot', ROBOTS)
def test_effort_commands_never_push_past_the_limits(robot: str) -> None:
    sim0 = _Plant.get(robot)
    names = list(sim0.robot.joint_names)

    @FUZZ
    @given(names=_names(names), effort=st.lists(ANY_FLOAT, max_size=8),
           tick=st.integers(-5000, 5), data=st.data())
    def case(names: list[str], effort: list[float], tick: int, data: Any) -> None:
        sim = _Plant.get(robot)
        msg = EffortCommand(name=names, effort=effort,
                            tick=max(0, sim.state.tick + tick))
        before = sim.commands_rejected
        reason = sim.submit_command(*convert.command_from_msg(msg))
        valid = (list(names) == list(sim.robot.joint_names) and len(effort) == sim.n
                 and all(math.isfinite(v) for v in effort))
        if not valid:
            assert reason is not None and sim.commands_rejected == before + 1
        sim.step()
        _check_plant(sim)
        if reason is not None:   # refused: the driver is in its safe stop, not obeying it
            assert sim.state.status & 8, sim.state.status

    case()


@pytest.mark.parametrize('robot', ROBOTS)
def test_targets_and_disturbances_are_refused_or_taken_safely(robot: str) -> None:
    sim0 = _Plant.get(robot)
    joints, tasks = list(sim0.robot.joint_names), list(sim0.robot.task_names)

    @FUZZ
    @given(space=st.sampled_from([Target.SPACE_JOINT, Target.SPACE_TASK, 7]),
           names=_names(joints + tasks), values=st.lists(ANY_FLOAT, max_size=8),
           dnames=_names(joints), deffort=st.lists(ANY_FLOAT, max_size=4),
           which=st.booleans())
    def case(space: int, names: list[str], values: list[float], dnames: list[str],
             deffort: list[float], which: bool) -> None:
        sim = _Plant.get(robot)
        n = len(names)
        if which:
            msg = Target(space=space, name=names, position=values[:n],
                         velocity=values[n:2 * n], acceleration=[])
            try:
                task, pos, vel, acc = convert.target_from_msg(msg, sim.robot)
                sim.set_target(pos, vel, acc, task_space=task)
            except (MessageError, SimConfigError):
                pass
        else:
            try:
                sim.hold_disturbance(*convert.disturbance_from_msg(
                    Disturbance(name=dnames, effort=deffort)))
            except (MessageError, SimConfigError):
                pass
        sim.submit_command(sim.state.tick, list(sim.robot.joint_names), [0.0] * sim.n)
        sim.step()
        _check_plant(sim)   # a huge finite push may fault the physics: torque off, finite

    case()


#: One protocol per seed controller: its controller, gains, mode policy and robot.
CONTROLLERS = {'free_regressor': 'elbow-follow', 'admittance_dob': 'rehabroby-dob',
               'success_rate_pd': 'finger-game', 'rbf_aan': 'finger-aan',
               'internal_model': 'arm-reaching', 'exp_impedance': 'lowerlimb-impact'}


@pytest.mark.parametrize('controller', sorted(CONTROLLERS))
def test_every_controller_answers_any_state_within_the_limits(controller: str) -> None:
    protocol = load_protocol(CONTROLLERS[controller], short=True)
    loop = build_loop(protocol, protocol.trials[0])
    rt, robot = loop.runtime, loop.sim.robot
    assert rt.controller.name == controller
    n, joints = len(robot.joint_names), tuple(robot.joint_names)
    tasks = tuple(robot.task_names)
    limit = np.array([j.effort_limit for j in robot.joints])
    vec = st.lists(ANY_FLOAT, min_size=n, max_size=n).map(np.asarray)
    tvec = st.lists(ANY_FLOAT, min_size=len(tasks), max_size=len(tasks)).map(np.asarray)
    clock = {'t': 0.0}

    @FUZZ
    @given(q=vec, qd=vec, tau=vec, x=tvec, xd=tvec, goal=st.data(),
           step=st.one_of(st.just(1e-3), st.floats(-1.0, 1.0, allow_nan=False)),
           state=st.sampled_from(list(State)), mode=st.sampled_from(list(Mode)),
           space=st.sampled_from([SPACE_JOINT, SPACE_TASK]), has_target=st.booleans())
    def case(q: Any, qd: Any, tau: Any, x: Any, xd: Any, goal: Any, step: float,
             state: State, mode: Mode, space: int, has_target: bool) -> None:
        clock['t'] = max(0.0, clock['t'] + step)
        t = clock['t']
        key = (int(t), int(round((t - int(t)) * 1e9)) % 1_000_000_000)
        rt.set_supervisor(state, mode)
        sample = RobotSample(t, key, int(t * 1000), joints, q, qd, tau, np.zeros(n), tasks,
                             x, xd, 0)
        target = None
        if has_target:
            names = tasks if space == SPACE_TASK else joints
            size = len(names)
            arr = goal.draw(st.lists(ANY_FLOAT, min_size=size, max_size=size).map(
                np.asarray))
            target = TargetSample(t, key, space, names, arr, np.zeros(size), np.zeros(size),
                                  True, 0.5, 0, 'fuzz')
        res = rt.step(sample, target)
        assert res.effort.shape == (n,)
        assert np.isfinite(res.effort).all(), (res.effort, res.state, res.new_fault)
        assert np.all(np.abs(res.effort) <= limit), (res.effort, limit)

    case()
