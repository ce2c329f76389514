"""Fixed-layout publishing writes exactly the bytes rclpy would serialize."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from rehab_control import convert as cconv
from rehab_interfaces.msg import EffortCommand, RobotState, Target
from rehab_sim import convert
from rehab_sim.core.robots import get_robot, robot_names
from rehab_sim.core.sim import Simulator
from rehab_sim.fixed_cdr import FixedMessage


def same_content(got: bytes, ref: bytes, fixed: FixedMessage) -> bool:
    """Equal bytes except alignment padding (rclpy leaves stale memory there, ours is 0)."""
    a = np.frombuffer(got, dtype=np.uint8)
    b = np.frombuffer(ref, dtype=np.uint8)
    return a.size == b.size and bool(np.all((a == b) | ~fixed.used)) and bool(
        np.all(a[~fixed.used] == 0))


@pytest.mark.parametrize('robot', robot_names())
def test_robot_state_bytes_equal_serialize_message(robot: str) -> None:
    """Every tick of a real simulation: the fixed layout's bytes == serialize_message."""
    spec = get_robot(robot)
    sim = Simulator(spec)
    msgs = convert.StateMessages(spec, frame_id='base')
    rng = np.random.default_rng(3)
    for k in range(40):
        sim.submit_command(sim.tick, spec.joint_names,
                           rng.uniform(-0.2, 0.2, spec.n_joints) * np.asarray(spec.effort_limit))
        state = sim.step()
        stamp_ns = 1_797_000_000_000_000_000 + k * 1_000_317
        data = msgs.state_bytes(state, stamp_ns)
        ref = convert.state_to_msg(state, spec, convert.ns_to_time(stamp_ns), 'base')
        assert msgs._fixed is not None
        assert same_content(data, serialize_message(ref), msgs._fixed), (robot, k)
    back = deserialize_message(data, RobotState)
    assert back.tick == state.tick and list(back.position) == state.position.tolist()


def test_a_changed_length_replans_the_layout() -> None:
    """A state whose array has another length is still published right (re-planned)."""
    spec = get_robot('elbow')
    state = Simulator(spec).step()
    msgs = convert.StateMessages(spec)
    msgs.state_bytes(state, 5)
    longer = type(state)(**{**state.__dict__, 'motor_current': np.array([0.5, 0.25])})
    data = msgs.state_bytes(longer, 7)
    assert msgs._fixed is not None
    assert same_content(data, serialize_message(convert.state_to_msg(
        longer, spec, convert.ns_to_time(7))), msgs._fixed)


def test_command_and_target_writers_equal_serialize_message() -> None:
    names = ('shoulder', 'elbow')
    writer = cconv.CommandMessages(names, 'pid')
    targets = cconv.TargetMessages(Target.SPACE_JOINT, names, 3, 'min_jerk')
    rng = np.random.default_rng(1)
    for frame in ('', 'base', 'base'):
        key = (int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9)))
        effort = rng.normal(size=2)
        state = RobotState()
        state.header.stamp = cconv.key_to_stamp(key)
        state.header.frame_id = frame
        state.tick = 42
        ref = cconv.effort_command(state, names, effort, 'pid', 3, 1)
        got = writer.data(key, frame, 42, effort, 3, 1)
        assert writer._fixed is not None
        assert same_content(got, serialize_message(ref), writer._fixed)
        pos, vel, acc = rng.normal(size=(3, 2))
        for progress in (-0.5, 0.25, 1.5):   # clamped to [0, 1] like target_message
            ref_t = cconv.target_message(cconv.key_to_stamp(key), Target.SPACE_JOINT, names,
                                         pos, vel, acc, True, progress, 7, 3, 'min_jerk')
            got = targets.data(key, pos, vel, acc, True, progress, 7)
            assert same_content(got, serialize_message(ref_t), targets._fixed)
    assert deserialize_message(got, Target).progress == 1.0


def test_a_length_the_layout_lacks_is_refused() -> None:
    msg = EffortCommand()
    msg.name, msg.effort = ['a'], [0.0]
    fixed = FixedMessage(msg)
    with pytest.raises(ValueError, match='layout has 1'):
        fixed.set('effort', [1.0, 2.0])
