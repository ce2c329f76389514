"""emulated_drives: the CiA 402 drives and the I/O node of a robot, with its MuJoCo plant.

A dry run without hardware: every node of a hardware description (``hardware`` parameter,
rehab_sim/canopen/config/*.yaml) becomes a canopen ``LocalNode`` with the object
dictionary of its EDS (SDO server, NMT slave, heartbeat producer, EMCY producer), and the
drives' behaviour is :class:`rehab_sim.canopen.core.drive_model.EmulatedDrive`. Behind
them runs the robot's MuJoCo model (``rehab_sim.core.sim.Simulator``) with the virtual
patient in it, so the torque the driver sends moves a simulated joint and the load cell
reads the person.

The plant is SYNC-driven, as a cyclic synchronous drive is: at each SYNC the model is
stepped one control period with the set-points latched at the previous SYNC, the joints
are sampled, the new set-points are latched, and the TPDOs go out. Without SYNC the world
stands still. PDOs are sent and acted on only in NMT OPERATIONAL, with the mapping the
master wrote to 0x1600.. / 0x1A00.. (any mapping of the objects listed in the EDS as
mappable works).

Parameters: ``robot``, ``hardware`` (a shipped name or a path), ``control_rate``,
``can_channel`` (overrides the description's bus channel, e.g. one per test), the virtual
patient (``patient``,
``patient_seed``, ``patient_subject``, ``population_seed``, ``patient_overrides``,
``patient_noise_clock``), ``initial_position``, ``force_noise``, ``noise_seed``. It
subscribes ``target`` (what the person sees) like sim_node; nothing else of ROS.

Fault injection through the bus itself: write 0x2F00 of a node by SDO (values of
:class:`~rehab_sim.canopen.core.drive_model.Injection`: 1 drive fault with the EMCY code in
0x2F01, 2 heartbeat stops, 3 TPDOs delayed by 0x2F02 microseconds, 4 silent, 0 clear).
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import logging
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import can
import canopen
import numpy as np
import yaml
from rclpy.node import Node

from rehab_interfaces.msg import Target
from rehab_sim import contract, convert
from rehab_sim.core.patient import PatientError, load_profile, subject
from rehab_sim.core.robots import UnknownRobotError, get_robot, robot_names
from rehab_sim.core.sim import SimConfig, SimConfigError, Simulator
from rehab_sim.errors import MessageError
from rehab_sim.ros_util import StartupError, declare_config, run_node

from .core.drive_model import EmulatedDrive, Injection
from .core.hardware import Hardware, HardwareError, SensorChannel
from .core.pdo import MappedObject, PdoError, PdoLayout
from .files import load_hardware
from .localbus import open_bus, send_frame

__all__ = ['EmulatedRobot', 'EmulatorConfig', 'main']

NMT_OPERATIONAL = 5
#: Sizes of CANopen data types (0x0002 INTEGER8 ... 0x0007 UNSIGNED32), bits and sign.
_TYPES = {0x02: (8, True), 0x03: (16, True), 0x04: (32, True), 0x05: (8, False),
          0x06: (16, False), 0x07: (32, False)}
#: Period of the drives' own set-point watchdog check, s.
WATCHDOG_PERIOD = 0.01
#: Holding brake of the emulated joints: dry friction of this many effort limits.
BRAKE_FRICTION = 3.0


@dataclass(frozen=True)
class EmulatorConfig:
    """Parameters of emulated_drives."""

    robot: str = field(default='elbow', metadata={
        'description': f'robot model: {", ".join(robot_names())}'})
    hardware: str = field(default='', metadata={
        'description': "hardware description: a shipped name ('' = the robot's) or a path"})
    can_channel: str = field(default='', metadata={
        'description': "bus channel ('' = the description's)"})
    mode: str = field(default='realtime', metadata={
        'description': "'realtime', or 'lockstep' with a lock-step driver: each SYNC waits "
                       '(lockstep_timeout) for the target of the previous tick while a '
                       'trajectory publishes targets, so the person sees what sim_node shows'})
    lockstep_timeout: float = field(default=0.5, metadata={
        'description': 'lock-step: wall-clock wait for the target at a SYNC', 'unit': 's',
        'range': (0.001, 60.0)})
    control_rate: float = field(default=0.0, metadata={
        'description': "SYNC rate the plant steps at (0: the robot's); 1 / rate must be a "
                       'whole number of physics steps', 'unit': 'Hz', 'range': (0.0, 4000.0)})
    patient: str = field(default='none', metadata={
        'description': 'virtual patient profile (or a YAML path); "none" for no person'})
    patient_seed: int = field(default=0, metadata={
        'description': "seed of the virtual patient's motor noise", 'range': (0, 2 ** 31 - 1)})
    patient_subject: int = field(default=-1, metadata={
        'description': '-1: the profile itself; k >= 0: virtual subject k of the population',
        'range': (-1, 100000)})
    population_seed: int = field(default=0, metadata={
        'description': 'seed of the population', 'range': (0, 2 ** 31 - 1)})
    patient_overrides: str = field(default='', metadata={
        'description': 'YAML mapping of profile fields to override'})
    patient_noise_clock: str = field(default='session', metadata={
        'description': "'session': motor noise from the first active target; 'sim': from "
                       'the first SYNC'})
    initial_position: tuple[float, ...] = field(default=(), metadata={
        'description': 'joint positions at start (empty: the robot home posture)',
        'unit': 'rad | m'})
    force_noise: float = field(default=0.0, metadata={
        'description': 'std of the raw force sensor noise', 'unit': 'N | N*m',
        'range': (0.0, 100.0)})
    noise_seed: int = field(default=0, metadata={
        'description': 'seed of the sensor noise', 'range': (0, 2 ** 31 - 1)})


def _layout(node: canopen.LocalNode, mapping_index: int, comm_index: int, name: str,
            receive: bool) -> PdoLayout | None:
    """The PDO a node is configured for (from its data store / EDS), None if disabled."""
    cob = int(node.sdo[comm_index][1].raw)
    if cob & 0x80000000:
        return None
    count = int(node.sdo[mapping_index][0].raw)
    objects = []
    for k in range(1, count + 1):
        value = int(node.sdo[mapping_index][k].raw)
        index, sub, bits = value >> 16, (value >> 8) & 0xFF, value & 0xFF
        obj = node.object_dictionary[index]
        var = obj if isinstance(obj, canopen.objectdictionary.ODVariable) else obj[sub]
        size, signed = _TYPES[var.data_type]
        if size != bits:
            raise PdoError(f'node {node.id} {name}: 0x{index:04X}:{sub} mapped with {bits} '
                           f'bits, it has {size}')
        objects.append(MappedObject(var.name, index, sub, bits, signed))
    ttype = int(node.sdo[comm_index][2].raw)
    number = (comm_index & 0xFF) + 1
    return PdoLayout(name, (cob & 0x7FF) - node.id, number, receive, ttype, tuple(objects))


class _Node:
    """One emulated node on the bus: a LocalNode and (for a drive) its CiA 402 model."""

    def __init__(self, network: canopen.Network, node_id: int, eds: str,
                 drive: EmulatedDrive | None) -> None:
        self.id = node_id
        self.local = network.create_node(node_id, eds)
        self.drive = drive
        self.injection = Injection.NONE
        self.injected_code = 0x5000
        self.tpdo_delay_us = 0
        self.mapping_version = 0
        self._built = -1
        self.rpdo: dict[int, PdoLayout] = {}
        self.tpdo: list[PdoLayout] = []
        self.heartbeat_ms = 0
        self.live: dict[tuple[int, int], int] = {}
        self.local.add_write_callback(self._on_write)
        self.local.add_read_callback(self._on_read)

    def _on_read(self, index: int, subindex: int, od: Any) -> int | None:
        # Live values (statusword, positions...) for SDO reads during bring-up.
        return self.live.get((index, subindex))

    def _on_write(self, index: int, subindex: int, od: Any, data: bytes) -> None:
        value = od.decode_raw(data)
        if 0x1400 <= index <= 0x1BFF:
            self.mapping_version += 1
        if index == 0x1017:
            self.heartbeat_ms = int(value)
        drive = self.drive
        if index == 0x2F00:
            self.injection = Injection(int(value))
            if drive is not None:
                drive.inject(int(value))
                if not self.silent:
                    # A drive signals its fault at once, not at the next SYNC.
                    for code, register in drive.take_emcy():
                        self.local.emcy.send(code, register)
            self._heartbeat_switch()
        elif index == 0x2F01:
            self.injected_code = int(value)
            if drive is not None:
                drive.injected_code = int(value)
        elif index == 0x2F02:
            self.tpdo_delay_us = int(value)
            if drive is not None:
                drive.tpdo_delay_us = int(value)
        elif drive is None:
            return
        elif index == 0x2F10:
            drive.rpdo_timeout = int(value) / 1000.0
        elif index == 0x6072:
            drive.max_torque = int(value)
        elif index == 0x6081:
            drive.profile_velocity = int(value)
        elif index == 0x605A:
            drive.sm.quick_stop_option = int(value)

    def _heartbeat_switch(self) -> None:
        silent = self.injection in (Injection.HEARTBEAT_STOP, Injection.SILENT)
        if silent:
            self.local.nmt.stop_heartbeat()
        elif self.heartbeat_ms > 0:
            self.local.nmt.start_heartbeat(self.heartbeat_ms)
        if self.drive is None and self.injection is Injection.DRIVE_FAULT:
            self.local.emcy.send(self.injected_code, 0x01)

    @property
    def operational(self) -> bool:
        return self.local.nmt.state == 'OPERATIONAL'

    @property
    def silent(self) -> bool:
        return self.injection is Injection.SILENT

    @property
    def delay(self) -> float:
        return 1e-6 * self.tpdo_delay_us if self.injection is Injection.TPDO_DELAY else 0.0

    def layouts(self) -> None:
        """(Re)build the PDO layouts from the mapping the master wrote."""
        if self._built == self.mapping_version:
            return
        od = self.local.object_dictionary
        rpdo: dict[int, PdoLayout] = {}
        tpdo: list[PdoLayout] = []
        for k in range(4):
            if 0x1400 + k in od and 0x1600 + k in od:
                lay = _layout(self.local, 0x1600 + k, 0x1400 + k, f'RPDO{k + 1}', True)
                if lay is not None:
                    rpdo[lay.cob_id(self.id)] = lay
            if 0x1800 + k in od and 0x1A00 + k in od:
                lay = _layout(self.local, 0x1A00 + k, 0x1800 + k, f'TPDO{k + 1}', False)
                if lay is not None and lay.synchronous:
                    tpdo.append(lay)
        self.rpdo, self.tpdo = rpdo, tpdo
        self._built = self.mapping_version


class EmulatedRobot:
    """The emulated drives, I/O nodes and plant of one robot on one bus (module docstring).

    Thread model: frames are handled in the canopen notifier thread; ROS callbacks (the
    target) in the caller's thread; both touch the simulator under one lock.
    """

    def __init__(self, hw: Hardware, sim: Simulator, channel: str,
                 bus: Any = None) -> None:
        self.hw = hw
        self.sim = sim
        self.robot = hw.robot
        self.period = 1.0 / sim.robot.control_rate
        self.lock = threading.Lock()
        self.network = canopen.Network(bus if bus is not None else open_bus(
            hw.bus.interface, channel, hw.bus.bitrate))
        self.nodes: dict[int, _Node] = {}
        armature = sim.model.dof_armature[sim.plant.dadr]
        for i, j in enumerate(hw.joints):
            # Profile position loop of the emulated drive: full torque at 3 % of the range
            # off target, damping for zeta ~ 0.7 on the joint's reflected inertia.
            kp = j.effort_limit / (0.03 * (j.upper - j.lower))
            kd = 1.4 * float(np.sqrt(kp * max(float(armature[i]), 1e-3)))
            drive = EmulatedDrive(j, hw.drive_rpdo_timeout_ms / 1000.0, kp, kd)
            self.nodes[j.node_id] = _Node(self.network, j.node_id, str(j.eds), drive)
        io: dict[int, SensorChannel] = {}
        for s in hw.sensors:
            if s.source == 'io_node':
                io.setdefault(s.node_id, s)
        for nid, ch in io.items():
            assert ch.eds is not None
            self.nodes[nid] = _Node(self.network, nid, str(ch.eds), None)
        for node in self.nodes.values():
            drive = node.drive
            if drive is not None:
                # The motor's own numbers, as a real drive is commissioned with them.
                node.local.sdo[0x6076].raw = int(round(drive.joint.scaling.rated_torque * 1e3))
        self._friction = sim.model.dof_frictionloss.copy()
        self._brake_torque = BRAKE_FRICTION * hw.robot.effort_limit
        self._brake = np.ones(self.robot.n_joints, dtype=bool)
        self._effort = np.zeros(self.robot.n_joints)
        self.syncs = 0
        self._stopping = threading.Event()
        self._delayed: list[tuple[float, int, int, bytes]] = []
        self._delayed_cond = threading.Condition()
        self._seq = itertools.count()
        self._noise_pending = sim.config.patient_noise_from_start
        # Lock-step: a SYNC waits for a target newer than the one the last SYNC used.
        self.lockstep_wait = 0.0
        self.target_publishers: Any = lambda: 0
        self._target_cond = threading.Condition()
        self._target_seq = 0
        self._used_seq = 0
        self.network.subscribe(0x80, self._on_sync)
        for node in self.nodes.values():
            for k in range(4):
                self.network.subscribe(0x200 + 0x100 * k + node.id, self._on_rpdo)

    # ----------------------------------------------------------------------- lifecycle
    def start(self) -> None:
        """Connect and boot every node (boot-up message, PRE-OPERATIONAL)."""
        self.network.connect()
        threading.Thread(target=self._watchdog, name='drive-watchdog', daemon=True).start()
        threading.Thread(target=self._delayed_sender, name='delayed-tpdo', daemon=True).start()
        for node in self.nodes.values():
            node.local.nmt.send_command(0x81)      # reset: boot-up message
            node.local.nmt.send_command(0x80)      # PRE-OPERATIONAL
            if node.drive is not None:
                node.drive.boot()

    def stop(self) -> None:
        self._stopping.set()
        for node in self.nodes.values():
            node.local.nmt.stop_heartbeat()
        self.network.disconnect()

    def _watchdog(self) -> None:
        """The drives' set-point watchdogs on their own clock: a master that dies sends no
        SYNC either, and the drive must still stop (fault, brake, EMCY)."""
        while not self._stopping.wait(WATCHDOG_PERIOD):
            now = time.monotonic()
            with self.lock:
                for i, j in enumerate(self.hw.joints):
                    node = self.nodes[j.node_id]
                    drive = node.drive
                    assert drive is not None
                    if drive.check_watchdog(now):
                        self._effort[i] = 0.0
                        self._brake[i] = j.brake
                        node.live[(0x6041, 0)] = drive.statusword
                        node.live[(0x603F, 0)] = drive.sm.fault_code
                        for code, register in drive.take_emcy():
                            if not node.silent:
                                try:
                                    node.local.emcy.send(code, register)
                                except (can.CanError, OSError):
                                    pass

    # ------------------------------------------------------------------------- frames
    def _on_rpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        node = self.nodes.get(can_id & 0x7F)
        if node is None or not node.operational or node.drive is None:
            return
        node.layouts()
        lay = node.rpdo.get(can_id)
        if lay is None:
            return
        try:
            values = dict(zip(((o.index, o.subindex) for o in lay.objects), lay.unpack(data),
                              strict=True))
        except PdoError:
            node.local.emcy.send(0x8210, 0x10)
            return
        d = node.drive
        now = time.monotonic()
        if (0x6040, 0) in values:
            d.on_rpdo1(values[(0x6040, 0)], values.get((0x6071, 0), d.target_torque),
                       values.get((0x6060, 0), d.mode), now)
        if (0x60FE, 1) in values or (0x607A, 0) in values:
            d.on_rpdo2(values.get((0x60FE, 1), d.outputs), values.get((0x607A, 0),
                                                                      d.target_position))

    def _wait_target(self) -> None:
        if self.lockstep_wait <= 0.0:
            return
        with self._target_cond:
            if self._target_seq > 0 and self.target_publishers() > 0:
                self._target_cond.wait_for(lambda: self._target_seq > self._used_seq,
                                           self.lockstep_wait)
            self._used_seq = self._target_seq

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        self._wait_target()
        now = time.monotonic()
        with self.lock:
            self.syncs += 1
            state = self._step()
            sensor_counts: dict[int, list[int]] = {}
            for ch, value in zip(self.hw.sensors, state.sensor_value, strict=True):
                if ch.source == 'io_node':
                    sensor_counts.setdefault(ch.node_id, [0] * 4)[ch.channel - 1] = \
                        ch.counts(float(value))
            frames: list[tuple[float, int, bytes]] = []
            for i, j in enumerate(self.hw.joints):
                node = self.nodes[j.node_id]
                assert node.drive is not None
                out = node.drive.on_sync(float(state.position[i]), float(state.velocity[i]),
                                         now, self.period)
                self._effort[i] = out.effort
                self._brake[i] = out.brake and j.brake
                if node.silent:
                    continue
                for code, register in out.emcy:
                    node.local.emcy.send(code, register)
                if not node.operational:
                    continue
                node.layouts()
                live = {(0x6041, 0): out.statusword, (0x6064, 0): out.position_counts,
                        (0x6077, 0): out.torque_permille, (0x606C, 0): out.velocity_counts,
                        (0x603F, 0): out.error_code, (0x6061, 0): out.mode}
                node.live = live
                self._tpdos(node, live, frames)
            for nid, counts in sensor_counts.items():
                node = self.nodes[nid]
                if node.silent or not node.operational:
                    continue
                node.layouts()
                live = {(0x6401, k + 1): c for k, c in enumerate(counts)}
                node.live = live
                self._tpdos(node, live, frames)
        for delay, cob, payload in frames:
            if delay > 0.0:
                with self._delayed_cond:
                    heapq.heappush(self._delayed, (now + delay, next(self._seq), cob, payload))
                    self._delayed_cond.notify()
                continue
            self._send(cob, payload)

    def _send(self, cob: int, payload: bytes) -> None:
        try:
            send_frame(self.network, cob, payload)
        except (can.CanError, OSError):
            pass      # a bus-off drops the frame, as on a wire

    def _delayed_sender(self) -> None:
        """Sends the TPDOs of a drive with an injected delay, without holding up the others."""
        while not self._stopping.is_set():
            with self._delayed_cond:
                if not self._delayed:
                    self._delayed_cond.wait(0.1)
                    continue
                due = self._delayed[0][0]
                wait = due - time.monotonic()
                if wait > 0.0:
                    self._delayed_cond.wait(wait)
                    continue
                _, _, cob, payload = heapq.heappop(self._delayed)
            self._send(cob, payload)

    def _tpdos(self, node: _Node, live: dict[tuple[int, int], int],
               frames: list[tuple[float, int, bytes]]) -> None:
        for lay in node.tpdo:
            if lay.transmission_type != 1 and self.syncs % lay.transmission_type:
                continue
            payload = lay.pack(*(live.get((o.index, o.subindex), 0) for o in lay.objects))
            frames.append((node.delay, lay.cob_id(node.id), payload))

    def _step(self) -> Any:
        sim = self.sim
        friction = self._friction.copy()
        dadr = sim.plant.dadr
        friction[dadr] = np.where(self._brake, np.maximum(friction[dadr], self._brake_torque),
                                  friction[dadr])
        sim.model.dof_frictionloss[:] = friction
        sim.submit_command(sim.tick, self.robot.joint_names, self._effort.tolist())
        return sim.step()

    # ---------------------------------------------------------------------------- ROS
    def on_target(self, msg: Target) -> None:
        try:
            task, pos, vel, acc = convert.target_from_msg(msg, self.sim.robot)
        except MessageError:
            return
        with self.lock:
            if self._noise_pending and msg.active:
                self._noise_pending = False
                self.sim.restart_patient_noise(float(self.sim.state.time))
            try:
                self.sim.set_target(pos, vel, acc, task_space=task)
            except SimConfigError:
                pass
        with self._target_cond:
            self._target_seq += 1
            self._target_cond.notify_all()


def build(cfg: EmulatorConfig) -> tuple[Hardware, Simulator]:
    """The hardware description and the plant of a configuration (StartupError if bad)."""
    try:
        robot = get_robot(cfg.robot)
        if cfg.control_rate > 0.0:
            robot = dataclasses.replace(robot, control_rate=cfg.control_rate)
    except (UnknownRobotError, ValueError) as exc:
        raise StartupError(str(exc)) from None
    try:
        hw = load_hardware(cfg.hardware or robot.name, robot)
    except HardwareError as exc:
        raise StartupError(str(exc)) from None
    try:
        sim = Simulator(robot, SimConfig(
            soft_limit_margin=0.0, watchdog_timeout=10.0, force_noise=cfg.force_noise,
            noise_seed=cfg.noise_seed, initial_position=cfg.initial_position,
            patient_noise_from_start=cfg.patient_noise_clock == 'session'))
        if cfg.patient not in ('none', ''):
            extra = yaml.safe_load(cfg.patient_overrides) if cfg.patient_overrides.strip() \
                else {}
            profile = load_profile(cfg.patient, extra or {})
            if cfg.patient_subject >= 0:
                profile = subject(profile, cfg.patient_subject, cfg.population_seed)
            sim.set_patient(sim.make_patient(profile, cfg.patient_seed))
    except (SimConfigError, PatientError, OSError, yaml.YAMLError) as exc:
        raise StartupError(f'emulated_drives: {exc}') from None
    return hw, sim


class EmulatorNode(Node):
    """The ROS shell: parameters, the ``target`` subscription, start and stop."""

    def __init__(self) -> None:
        super().__init__('emulated_drives')
        cfg = declare_config(self, EmulatorConfig)
        hw, sim = build(cfg)
        channel = cfg.can_channel or hw.bus.channel
        self.robot = EmulatedRobot(hw, sim, channel)
        sub = self.create_subscription(Target, contract.TARGET, self.robot.on_target,
                                       contract.control_qos())
        if cfg.mode == 'lockstep':
            self.robot.lockstep_wait = cfg.lockstep_timeout
            self.robot.target_publishers = sub.get_publisher_count
        elif cfg.mode != 'realtime':
            raise StartupError(f'emulated_drives: mode {cfg.mode!r} unknown; valid: '
                               'realtime, lockstep')
        self.robot.start()
        ids = ', '.join(str(n) for n in self.robot.nodes)
        self.get_logger().info(f'{hw.robot.name}: nodes {ids} on {hw.bus.interface} '
                               f'{channel}, patient {cfg.patient!r}')

    def shutdown(self) -> None:
        self.robot.stop()


def main(args: list[str] | None = None) -> int:
    # canopen reports exceptions of frame callbacks through logging: make them visible.
    logging.basicConfig(level=logging.WARNING, format='[%(levelname)s] %(name)s: %(message)s')
    return run_node(EmulatorNode, args, on_shutdown=lambda n: n.shutdown())  # type: ignore[attr-defined]


if __name__ == '__main__':
    sys.exit(main())
