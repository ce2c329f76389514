"""Disturbance specs and their efforts (ramp-hold-ramp, sinusoid, impulse, viscous field)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rehab_sim.core.disturbances import DisturbanceError, DisturbanceSet, parse_disturbances
from rehab_sim.core.sim import SimConfig, Simulator

NAMES = ('index', 'middle')


def test_ramp_hold_ramp_profile_of_seed_004() -> None:
    (d,) = parse_disturbances('{type: ramp_hold_ramp, joint: middle, max: 7.0, start: 2.0}',
                              NAMES, (1.0, 1.0))
    assert [d.effort(t, 0.0) for t in (1.9, 2.5, 3.0, 3.5, 4.5, 5.0, 6.0)] == pytest.approx(
        [0.0, 3.5, 7.0, 7.0, 3.5, 0.0, 0.0])


def test_sinusoid_and_impulse() -> None:
    sin, imp = parse_disturbances(
        [{'type': 'sinusoid', 'joint': 'index', 'amplitude': 0.75, 'frequency': 2.0},
         {'type': 'impulse', 'joint': 'index', 'magnitude': 20.0, 'start': 1.0,
          'duration': 0.05}], NAMES, (1.0, 1.0))
    assert sin.effort(0.125, 0.0) == pytest.approx(0.75)
    assert imp.effort(1.02, 0.0) == 20.0 and imp.effort(1.06, 0.0) == 0.0


def test_viscous_field_opposes_only_its_direction_and_switches_off() -> None:
    # seed 003 sec. 3.3.5: C = 1 N s/m opposing flexion, removed at 40 s
    (f,) = parse_disturbances('[{type: viscous, joint: index, coefficient: 1.0, '
                              'direction: flexion, end: 40.0}]', NAMES, (1.0, 1.0))
    assert f.effort(1.0, 0.2) == pytest.approx(-0.2)   # flexing: resisted
    assert f.effort(1.0, -0.2) == 0.0                  # extending: free
    assert f.effort(40.0, 0.2) == 0.0                  # switched off
    (g,) = parse_disturbances('{type: viscous, joint: index, coefficient: 2.0, '
                              'direction: flexion}', NAMES, (-1.0, 1.0))
    assert g.effort(0.0, -0.1) == pytest.approx(0.2)   # flexion is negative on this joint


@pytest.mark.parametrize('spec,needle', [
    ('{type: wobble, joint: index}', "type 'wobble' unknown"),
    ('{type: sinusoid, joint: thumb, amplitude: 1, frequency: 1}', "joint 'thumb' unknown"),
    ('{type: sinusoid, joint: index, amplitude: 1}', "missing field 'frequency'"),
    ('{type: impulse, joint: index, magnitude: 1, duration: 0.1, colour: red}',
     'unknown field'),
    ('{type: constant, joint: index, effort: .nan}', 'must be finite'),
    ('[1, 2', 'not valid YAML'),
])
def test_bad_specs_say_what_and_where(spec: str, needle: str) -> None:
    with pytest.raises(DisturbanceError, match=needle):
        parse_disturbances(spec, NAMES, (1.0, 1.0))


def test_held_disturbance_from_the_topic_reaches_the_physics() -> None:
    sim = Simulator('finger', SimConfig(initial_position=(0.05, 0.05)))
    sim.hold_disturbance(['middle'], [2.0])
    for _ in range(20):
        sim.submit_command(sim.tick, sim.robot.joint_names, [0.0, 0.0])
        st = sim.step()
    assert st.disturbance.tolist() == [0.0, 2.0]
    assert st.velocity[1] > 0.0 and abs(st.velocity[0]) < 1e-9
    with pytest.raises(ValueError, match="joint 'thumb' unknown"):
        sim.hold_disturbance(['thumb'], [1.0])
    with pytest.raises(ValueError, match='not finite'):
        sim.hold_disturbance(['index'], [math.inf])
    ds = DisturbanceSet(2)
    with pytest.raises(DisturbanceError):
        ds.hold(np.array([1.0]))


def test_session_clock_holds_the_schedule_until_its_origin() -> None:
    """On the session clock, start is measured from the origin (the exercise start), not
    from the simulator's tick 0; a reset waits for a new origin; held efforts always act."""
    ds = DisturbanceSet(3, parse_disturbances(
        [{'type': 'ramp_hold_ramp', 'joint': 'ankle', 'max': 10.0, 'start': 2.0,
          'ramp': 1.0, 'hold': 4.0}], ['hip', 'knee', 'ankle'], (1.0, 1.0, 1.0)))
    v = np.zeros(3)
    assert ds.effort(4.0, v)[2] == 10.0          # sim clock: from tick 0
    ds.wait_for_origin()
    ds.hold(np.array([0.5, 0.0, 0.0]))
    assert ds.effort(4.0, v).tolist() == [0.5, 0.0, 0.0]   # waiting: only the held effort
    ds.set_origin(1.7)
    assert ds.effort(1.7 + 2.5, v)[2] == pytest.approx(5.0)   # half-way up the ramp
    assert ds.effort(1.7 + 1.9, v)[2] == 0.0
    ds.clear()
    assert ds.origin is None and ds.effort(10.0, v).tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(DisturbanceError, match='finite'):
        ds.set_origin(float('nan'))
