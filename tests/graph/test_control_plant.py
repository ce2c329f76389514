"""A lock-step plant played by the test process, for graph tests of the control nodes.

It stands in for sim_node where a test needs an exactly known plant and patient: it
publishes RobotState tick k (stamp k * dt), waits for the EffortCommand with tick k, then
integrates ``I q'' = tau_robot + tau_patient - B q'`` per joint (semi-implicit Euler). The
"patient" is a PD on the target the trajectory node publishes for the same tick
(``patient_gain`` 0 = relaxed). The tests in this file check the plant itself.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from rehab_interfaces.msg import EffortCommand, RobotState, Target
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import RosClient


@dataclass
class PlantLog:
    t: list[float] = field(default_factory=list)
    position: list[np.ndarray] = field(default_factory=list)
    target: list[np.ndarray] = field(default_factory=list)
    effort: list[np.ndarray] = field(default_factory=list)
    state: list[int] = field(default_factory=list)
    mode: list[int] = field(default_factory=list)
    active: list[bool] = field(default_factory=list)


class LockstepPlant:
    """Test-side lock-step robot with a PD "patient" (see module docstring)."""

    def __init__(self, ros: RosClient, names: Sequence[str], rate: float,
                 inertia: float = 0.01, damping: float = 0.05, start: Sequence[float] = (),
                 patient_kp: float = 0.0, patient_kd: float = 0.0,
                 robot: str = 'elbow') -> None:
        self.ros = ros
        self.names = list(names)
        self.n = len(self.names)
        self.dt = 1.0 / rate
        self.inertia = inertia
        self.damping = damping
        self.q = np.asarray(start, dtype=float) if len(start) else np.zeros(self.n)
        self.qd = np.zeros(self.n)
        self.patient_kp = patient_kp
        self.patient_kd = patient_kd
        self.robot = robot
        self.tick = 0
        self.commands: dict[int, EffortCommand] = {}
        self.targets: dict[int, Target] = {}
        self.wait_target = False
        self.wait_command = True
        self.answered_once = False
        self.log = PlantLog()
        self.pub = ros.node.create_publisher(RobotState, contract.ROBOT_STATE,
                                             contract.control_qos())
        ros.node.create_subscription(EffortCommand, contract.EFFORT_COMMAND, self._on_cmd,
                                     contract.control_qos())
        ros.node.create_subscription(Target, contract.TARGET, self._on_target,
                                     contract.control_qos())

    def _stamp_tick(self, sec: int, nsec: int) -> int:
        return int(round((sec + 1e-9 * nsec) / self.dt))

    def _on_cmd(self, msg: EffortCommand) -> None:
        # Every command is kept, old ticks too (a stopping controller's last zero command);
        # a late duplicate answer to the handshake is one stale entry, never read.
        self.commands[int(msg.tick)] = msg

    def _on_target(self, msg: Target) -> None:
        self.targets[self._stamp_tick(msg.header.stamp.sec, msg.header.stamp.nanosec)] = msg

    def _handshake(self, msg: RobotState) -> None:
        """Publish the first state until every awaited node has answered it.

        Our side seeing a node's reader does not mean that reader has matched our writer
        yet (discovery is per side), and a volatile reader that matches late never gets
        the sample. Repeating the first tick is harmless: nodes answer a tick once more.
        """
        k = self.tick

        def answered() -> bool:
            return ((not self.wait_command or k in self.commands)
                    and (not self.wait_target or k in self.targets))

        deadline = time.monotonic() + timeouts.MESSAGE
        while not answered():
            self.pub.publish(msg)
            try:
                self.ros.spin_until(answered, timeouts.HANDSHAKE_RESEND, 'first answer')
            except TimeoutError:
                if time.monotonic() > deadline:
                    raise TimeoutError(f'timed out after {timeouts.MESSAGE:.1f} s waiting '
                                       f'for the answers to the first tick {k}') from None
        self.answered_once = True

    def state_message(self, interaction: Sequence[float] | None = None) -> RobotState:
        msg = RobotState()
        t = self.tick * self.dt
        msg.header.stamp.sec = int(t)
        msg.header.stamp.nanosec = int(round((t - int(t)) * 1e9))
        msg.tick = self.tick
        msg.robot = self.robot
        msg.name = self.names
        msg.position = [float(v) for v in self.q]
        msg.velocity = [float(v) for v in self.qd]
        msg.effort = [0.0] * self.n
        msg.interaction = list(interaction) if interaction is not None else [0.0] * self.n
        return msg

    def step(self, msg: RobotState | None = None) -> EffortCommand:
        """Publish tick k, wait for its command (and target), integrate one step."""
        k = self.tick
        state = msg if msg is not None else self.state_message()
        if self.answered_once:
            self.pub.publish(state)
        else:
            self._handshake(state)
        if not self.wait_command:
            self.commands[k] = EffortCommand(tick=k, effort=[0.0] * self.n)
        self.ros.spin_until(lambda: k in self.commands, timeouts.MESSAGE,
                            f'the effort command for tick {k}')
        if self.wait_target:
            self.ros.spin_until(lambda: k in self.targets, timeouts.MESSAGE,
                                f'the target for tick {k}')
        cmd = self.commands.pop(k)
        tgt = self.targets.pop(k, None)
        tau = np.asarray(cmd.effort, dtype=float)
        patient = np.zeros(self.n)
        if tgt is not None and len(tgt.position) == self.n:
            tp = np.asarray(tgt.position)
            tv = np.asarray(tgt.velocity) if len(tgt.velocity) else np.zeros(self.n)
            patient = self.patient_kp * (tp - self.q) + self.patient_kd * (tv - self.qd)
            self.log.target.append(tp)
            self.log.active.append(bool(tgt.active))
        else:
            self.log.target.append(self.q.copy())
            self.log.active.append(False)
        self.log.t.append(k * self.dt)
        self.log.position.append(self.q.copy())
        self.log.effort.append(tau)
        self.log.state.append(int(cmd.state))
        self.log.mode.append(int(cmd.mode))
        qdd = (tau + patient - self.damping * self.qd) / self.inertia
        self.qd = self.qd + self.dt * qdd
        self.q = self.q + self.dt * self.qd
        self.tick += 1
        for old in [t for t in self.targets if t < k - 100]:
            del self.targets[old]
        return cmd

    def run(self, seconds: float) -> None:
        for _ in range(int(round(seconds / self.dt))):
            self.step()


def test_plant_integrates_a_constant_torque(ros: RosClient) -> None:
    """The plant alone (no nodes): a command answered by the test itself is integrated."""
    plant = LockstepPlant(ros, ['j'], 1000.0, inertia=2.0, damping=0.0)
    plant.commands[0] = EffortCommand(tick=0, effort=[1.0])
    plant.step()
    assert plant.qd[0] == 0.5e-3  # qdd = 0.5 rad/s^2 over 1 ms
    assert plant.q[0] == 0.5e-6
