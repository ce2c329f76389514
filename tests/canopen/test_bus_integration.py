"""Master and emulated drives over the rehab_local bus in one process (threads, no ROS).

SDO configuration (checked with canopen's own PDO reader), NMT start, the SYNC cycle moving
the MuJoCo plant, the emulator's fault injection through SDO, a refused start-up.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import canopen
import pytest

from rehab_sim.canopen.bus import ConfigurationError, MasterBus
from rehab_sim.canopen.core.cia402 import State
from rehab_sim.canopen.core.faults import FaultKind
from rehab_sim.canopen.core.master import CycleState, CyclicMaster
from rehab_sim.canopen.emulator import EmulatedRobot, EmulatorConfig, build
from rehab_sim.canopen.files import eds_dir
from rehab_sim.core.driver_rules import Status

pytestmark = pytest.mark.timeout(120)


class Station:
    def __init__(self, robot: str, channel: str, q0: tuple[float, ...] = ()) -> None:
        hw, sim = build(EmulatorConfig(robot=robot, initial_position=q0))
        self.hw = hw
        self.emulator = EmulatedRobot(hw, sim, channel)
        self.emulator.start()
        self.master = CyclicMaster(hw, hw.robot.control_rate)
        self.bus = MasterBus(hw, self.master, channel)
        # Not about fault timing (test_fault_stops.py is): a loaded CI machine must not
        # fault these cycles through the wall-clock rules.
        self.master.monitor.heartbeat_consumer = 5.0
        self.master.monitor.late_pdo_limit = 10 ** 6
        self.bus.drive_watchdog_ms = 5000
        self.period = self.master.period

    def cycle(self, command: list[float] | None = None) -> CycleState:
        now = time.monotonic()
        with self.bus.lock:
            frames = self.master.prepare(now)
        self.bus.send(frames)
        self.bus.sync()
        self.bus.wait_delivered(now + 0.5)       # generous: a loaded machine, no real time
        with self.bus.lock:
            state = self.master.end_cycle(time.monotonic())
            if command is not None:
                self.master.submit(state.tick, self.hw.robot.joint_names, command)
        return state

    def close(self) -> None:
        self.bus.shutdown()
        self.emulator.stop()


@pytest.fixture
def channel(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    monkeypatch.setenv('REHAB_CAN_DIR', str(tmp_path))
    yield 'integration'


def test_configure_then_torque_moves_the_simulated_elbow(channel: str) -> None:
    st = Station('elbow', channel, (1.0,))
    try:
        st.bus.connect()
        st.bus.configure()
        # canopen's own PDO reader sees the mapping the driver wrote over SDO
        node = st.bus.nodes[1]
        node.tpdo.read()
        node.rpdo.read()
        assert [v.index for v in node.tpdo[1].map] == [0x6041, 0x6064, 0x6077]
        assert [v.index for v in node.rpdo[1].map] == [0x6040, 0x6071, 0x6060]
        assert node.tpdo[1].cob_id == 0x181 and node.tpdo[1].trans_type == 1
        assert node.sdo[0x6072].raw == 1000 and node.sdo[0x1017].raw == 20
        for _ in range(10):
            s = st.cycle()
        assert s.drive_states == (State.OPERATION_ENABLED,)
        assert s.position[0] == pytest.approx(1.0, abs=1e-3)   # braked, at the start pose
        q0 = s.position[0]
        for _ in range(200):
            s = st.cycle([0.6])              # 500 per mille, more than gravity at 1 rad
        assert not s.status & Status.WATCHDOG and s.effort[0] == pytest.approx(0.6)
        # I = 0.2 kg*m^2 with the armature: about 2 rad/s^2 net, 0.4 rad/s after 0.2 s
        assert s.position[0] > q0 + 0.02 and s.velocity[0] > 0.2
        assert st.master.fault is None
        assert st.emulator.syncs >= 210
    finally:
        st.close()


def test_injected_emcy_reaches_the_master_as_a_fault(channel: str) -> None:
    st = Station('elbow', channel, (1.0,))
    try:
        st.bus.connect()
        st.bus.configure()
        for _ in range(10):
            st.cycle([0.0])
        st.bus.nodes[1].sdo[0x2F01].raw = 0x4310
        st.bus.nodes[1].sdo[0x2F00].raw = 1
        for _ in range(5):
            s = st.cycle([0.0])
        assert s.status & Status.FAULT
        fault = st.master.fault
        assert fault is not None and fault.kind is FaultKind.EMCY and fault.code == 0x4310
        assert (1, 0x4310, 0x09) in st.bus.emcys       # generic + temperature bits
        assert s.drive_states == (State.FAULT,)
    finally:
        st.close()


def test_rated_torque_mismatch_is_refused_naming_the_key(channel: str) -> None:
    st = Station('elbow', channel, (1.0,))
    try:
        st.emulator.nodes[1].local.sdo[0x6076].raw = 55
        st.bus.connect()
        with pytest.raises(ConfigurationError, match=r'joints\[0\].rated_torque.*55 mN\*m'):
            st.bus.configure()
    finally:
        st.close()


def test_a_missing_node_is_named(channel: str, tmp_path: Path) -> None:
    hw, _ = build(EmulatorConfig(robot='elbow'))
    master = CyclicMaster(hw, 1000.0)
    bus = MasterBus(hw, master, channel)
    try:
        bus.connect()
        with pytest.raises(ConfigurationError, match='node.s. 1, 32 did not answer'):
            bus.wait_for_nodes(0.5)
    finally:
        bus.shutdown()


def test_rehabroby_six_drives_enable_and_hold(channel: str) -> None:
    st = Station('rehabroby', channel)
    try:
        st.bus.connect()
        st.bus.configure()
        for _ in range(12):
            s = st.cycle()
        assert s.drive_states == (State.OPERATION_ENABLED,) * 6
        assert all(st.master.brakes) and s.status & Status.WATCHDOG
        small = [0.05 * lim for lim in st.hw.robot.effort_limit]
        for _ in range(5):
            s = st.cycle(small)
        assert list(s.effort) == pytest.approx(small)
        assert not any(st.master.brakes)
    finally:
        st.close()


def test_the_eds_files_load_with_canopen() -> None:
    od = canopen.import_od(str(eds_dir() / 'rehab_servo.eds'), 5)
    assert od[0x1800][1].default == 0x185 and od[0x6502].default & (1 << 9)
    io = canopen.import_od(str(eds_dir() / 'rehab_io.eds'), 32)
    assert io[0x1A00][4].default == 0x64010410
