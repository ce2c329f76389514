"""The cyclic master against emulated drives, frame by frame, without a bus.

A double-integrator joint per drive (I q'' = tau + tau_ext) closes the loop: the master's
RPDOs go to :class:`EmulatedDrive`, the drives' TPDO values come back, as on the bus.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rehab_sim.canopen.core.cia402 import State
from rehab_sim.canopen.core.drive_model import EmulatedDrive
from rehab_sim.canopen.core.faults import FaultKind
from rehab_sim.canopen.core.hardware import Hardware
from rehab_sim.canopen.core.master import CyclicMaster
from rehab_sim.canopen.core.pdo import IO_TPDO1, RPDO1, RPDO2
from rehab_sim.canopen.files import load_hardware
from rehab_sim.core.driver_rules import Status
from rehab_sim.core.robots import get_robot


class Rig:
    """Master + drives + plant; ``cycle()`` is one SYNC."""

    def __init__(self, hw: Hardware, inertia: float = 0.01, q0: float = 1.0,
                 stop_time: float = 0.02) -> None:
        self.hw = hw
        self.rate = hw.robot.control_rate
        self.T = 1.0 / self.rate
        self.master = CyclicMaster(hw, self.rate, stop_time=stop_time)
        self.drives = {j.node_id: EmulatedDrive(j, 0.2, 20.0, 0.5) for j in hw.joints}
        for d in self.drives.values():
            d.boot()
        n = hw.robot.n_joints
        self.q = np.full(n, q0)
        self.qd = np.zeros(n)
        self.inertia = inertia
        self.effort = np.zeros(n)
        self.brake = np.ones(n, dtype=bool)
        self.external = np.zeros(n)
        self.k = 0
        self.skip: set[int] = set()
        self.master.start(0.0)

    def heartbeats(self, now: float) -> None:
        for nid in (*self.drives, *self.hw.io_nodes):
            self.master.on_heartbeat(nid, 5, now)

    def cycle(self, command: list[float] | None = None) -> object:
        now = self.k * self.T
        self.heartbeats(now)
        for frame in self.master.prepare(now):
            d = self.drives[frame.cob_id & 0x7F]
            if frame.cob_id - d.joint.node_id == RPDO1.cob_base:
                d.on_rpdo1(*RPDO1.unpack(frame.data), now)
            elif frame.cob_id - d.joint.node_id == RPDO2.cob_base:
                d.on_rpdo2(*RPDO2.unpack(frame.data))
        self.master.begin_cycle()
        # the plant over the last period, with the set-points latched at the last SYNC
        tau = np.where(self.brake, 0.0, self.effort + self.external)
        self.qd = np.where(self.brake, 0.0, self.qd + tau / self.inertia * self.T)
        self.q = self.q + self.qd * self.T
        for i, (nid, d) in enumerate(self.drives.items()):
            out = d.on_sync(float(self.q[i]), float(self.qd[i]), now, self.T)
            self.effort[i] = out.effort
            self.brake[i] = out.brake and d.joint.brake
            if nid in self.skip:
                continue
            for code, reg in out.emcy:
                self.master.on_emcy(nid, code, reg, now)
            self.master.on_tpdo1(nid, (out.statusword, out.position_counts,
                                       out.torque_permille), now)
            self.master.on_tpdo2(nid, (out.velocity_counts, out.error_code, out.mode), now)
        for nid in self.hw.io_nodes:
            self.master.on_io(nid, IO_TPDO1.unpack(bytes(8)), now)
        state = self.master.end_cycle(now)
        if command is not None:
            assert self.master.submit(state.tick, self.hw.robot.joint_names, command) is None
        self.k += 1
        return state


def _elbow() -> Hardware:
    return load_hardware('elbow', get_robot('elbow'))


def test_enable_sequence_then_the_command_is_applied_as_sent() -> None:
    rig = Rig(_elbow())
    states = [rig.cycle() for _ in range(6)]
    assert [s.tick for s in states] == list(range(6))
    assert states[-1].drive_states == (State.OPERATION_ENABLED,)
    assert all(s.status & Status.WATCHDOG for s in states)
    assert rig.brake[0]                      # no command yet: held by the brake
    rig.cycle([0.06])
    s = rig.cycle([0.06])
    assert not s.status & Status.WATCHDOG
    assert list(s.effort) == pytest.approx([0.06])      # 50 per mille of 1.2 N*m
    assert rig.effort[0] == pytest.approx(0.06) and not rig.brake[0]
    assert s.motor_current.size == 0         # the elbow has no torque constant in its table


def test_effort_limit_and_status_limit() -> None:
    rig = Rig(_elbow())
    for _ in range(6):
        rig.cycle()
    rig.cycle([50.0])
    s = rig.cycle([50.0])
    assert s.status & Status.LIMIT
    assert abs(s.effort[0]) <= 1.2 + 1e-12 and rig.effort[0] == pytest.approx(1.2)


def test_estop_damps_then_holds_with_the_brake() -> None:
    rig = Rig(_elbow(), stop_time=0.02)
    for _ in range(6):
        rig.cycle()
    for _ in range(30):
        rig.cycle([0.6])                     # accelerate
    assert rig.qd[0] > 0.5
    rig.master.estop = True
    s = rig.cycle([0.6])
    s = rig.cycle([0.6])
    assert s.status & Status.ESTOP and s.effort[0] < 0.0 < s.velocity[0]   # damping
    for _ in range(25):
        s = rig.cycle([0.6])
    assert s.holding and rig.brake[0] and s.effort[0] == 0.0
    rig.master.estop = False
    rig.cycle([0.06])
    s = rig.cycle([0.06])
    assert not s.holding and not rig.brake[0] and s.effort[0] == pytest.approx(0.06)


def test_emcy_latches_a_fault_torque_off_brake_on_reset_only_at_rest() -> None:
    rig = Rig(_elbow())
    for _ in range(6):
        rig.cycle()
    for _ in range(20):
        rig.cycle([0.3])
    rig.drives[1].inject(1)                  # drive fault with EMCY 0x2310
    s = rig.cycle([0.3])
    s = rig.cycle([0.3])
    assert s.status & Status.FAULT and not s.status & Status.WATCHDOG
    assert rig.master.fault is not None and rig.master.fault.kind is FaultKind.EMCY
    s = rig.cycle()
    assert s.effort[0] == 0.0 and rig.brake[0] and rig.effort[0] == 0.0
    rig.drives[1].inject(0)                  # the cause is gone
    ok, _ = rig.master.reset(rig.k * rig.T)
    assert ok                                # braked: at rest
    for _ in range(8):
        s = rig.cycle()
    assert s.drive_states == (State.OPERATION_ENABLED,) and not s.status & Status.FAULT
    assert s.tick == 7


def test_reset_is_refused_while_the_limb_moves() -> None:
    rig = Rig(_elbow())
    for _ in range(6):
        rig.cycle()
    for _ in range(30):
        rig.cycle([0.6])
    rig.skip = {1}                           # TPDOs stop: late PDO fault after 50 cycles
    for _ in range(60):
        s = rig.cycle()
    assert rig.master.fault is not None and rig.master.fault.kind is FaultKind.LATE_PDO
    assert s.status & Status.FAULT and s.deadline_misses >= 50
    ok, message = rig.master.reset(rig.k * rig.T)
    assert not ok and 'not at rest' in message


def test_a_joint_without_brake_holds_its_posture_in_profile_position() -> None:
    hw = _elbow()
    joint = dataclasses.replace(hw.joints[0], brake=False)
    rig = Rig(dataclasses.replace(hw, joints=(joint,)), q0=1.0)
    rig.external[:] = -0.2                   # gravity-like load, N*m
    for _ in range(400):
        s = rig.cycle()
    assert s.holding and not rig.brake[0]
    assert abs(rig.q[0] - 1.0) < 0.05        # held near where the hold began
    assert abs(s.effort[0] - 0.2) < 0.05     # the drive's own loop carries the load
    assert rig.drives[1].mode == 1


def test_a_faulted_brakeless_drive_is_not_reset_while_the_fault_is_latched() -> None:
    hw = _elbow()
    joint = dataclasses.replace(hw.joints[0], brake=False)
    rig = Rig(dataclasses.replace(hw, joints=(joint,)))
    for _ in range(6):
        rig.cycle()
    rig.drives[1].inject(1)
    rig.drives[1].inject(0)                  # the cause is gone at once
    for _ in range(20):
        s = rig.cycle()
    assert s.status & Status.FAULT and s.drive_states == (State.FAULT,)


def test_rehabroby_six_drives_quick_stop_on_one_drives_fault() -> None:
    hw = load_hardware('rehabroby', get_robot('rehabroby'))
    rig = Rig(hw, inertia=1.0, q0=0.0)
    small = [0.05 * lim for lim in hw.robot.effort_limit]
    for _ in range(6):
        rig.cycle()
    for _ in range(5):
        s = rig.cycle(small)
    assert list(s.effort) == pytest.approx(small)
    assert list(s.motor_current) == pytest.approx(
        [e / j.torque_constant for e, j in zip(small, hw.robot.joints, strict=True)])
    rig.drives[4].inject(1)
    for _ in range(4):
        s = rig.cycle(small)
    assert s.status & Status.FAULT
    states = s.drive_states
    assert states[3] is State.FAULT
    assert all(st is State.QUICK_STOP_ACTIVE for i, st in enumerate(states) if i != 3)
    assert rig.brake.all() and not rig.effort.any()
