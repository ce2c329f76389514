"""The node graph of a session, as data (ROS-free).

:func:`trial_graph` returns the node list of one protocol trial, :func:`robot_graph` the
default graph of a robot (what ``launch/<robot>.launch.py`` starts). Each entry names the
package, the executable (``ros2 run <package> <executable>``), the node name and its
parameters; the session runner starts exactly these processes and the launch files are
checked against the same lists by a test.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from rehab_bringup.core.protocol import MODE_NAMES, RobotConfig, TrialPlan

__all__ = ['NODE_ROLES', 'SHAPES', 'NodeSpec', 'default_shape', 'flatten_params',
           'node_parameters', 'robot_graph', 'trial_graph']

#: role -> (package, executable, default node name); the start order of a session.
NODE_ROLES: dict[str, tuple[str, str, str]] = {
    'recorder': ('rehab_metrics', 'recorder_node', 'recorder'),
    'sim': ('rehab_sim', 'sim_node', 'sim'),
    'supervisor': ('rehab_control', 'supervisor_node', 'supervisor'),
    'trajectory': ('rehab_control', 'trajectory_node', 'trajectory'),
    'controller': ('rehab_control', 'controller_node', 'controller'),
    'metrics': ('rehab_metrics', 'metrics_node', 'metrics'),
}

#: The in-process fast path: one process holding the ``sim`` and ``controller`` nodes.
FASTPATH: tuple[str, str, str] = ('rehab_control', 'fastpath_node', 'fastpath')
#: The station process: ``sim``, ``trajectory``, ``controller`` and ``supervisor`` in one
#: process and one loop (docs/realtime.md).
STATION: tuple[str, str, str] = ('rehab_control', 'station_node', 'station')

#: Graph shapes: every node its own process, the fast path, the station process.
SHAPES = ('nodes', 'fastpath', 'station')


#: Drivers a session can run: the MuJoCo simulator, or the CiA-402 CANopen driver with
#: emulated drives behind it (a dry run of the hardware path, docs/hardware.md).
DRIVERS = ('sim', 'canopen-emulated')
#: sim_node parameters that emulated_drives takes as they are.
EMULATOR_KEYS = ('robot', 'mode', 'lockstep_timeout', 'patient', 'patient_seed',
                 'patient_subject', 'population_seed', 'patient_overrides',
                 'patient_noise_clock', 'initial_position', 'force_noise', 'noise_seed')
#: sim_node parameters that canopen_driver_node takes as they are.
DRIVER_KEYS = ('robot', 'mode', 'lockstep_timeout', 'control_rate', 'watchdog_timeout',
               'safe_damping_gain', 'soft_limit_margin', 'aux_rate', 'wait_for_controller',
               'frame_id')


def canopen_specs(sim: NodeSpec, channel: str, hardware: str = '') -> list[NodeSpec]:
    """The two processes that play the ``sim`` role through the CANopen driver: the emulated
    drives (with the MuJoCo plant and the virtual patient behind them) and the driver, on
    the local bus ``channel``; ``hardware`` a hardware YAML ('' = the shipped one)."""
    p = dict(sim.parameters)
    emulator: dict[str, Any] = {k: v for k, v in p.items() if k in EMULATOR_KEYS}
    driver: dict[str, Any] = {k: v for k, v in p.items() if k in DRIVER_KEYS}
    emulator['can_channel'] = driver['can_channel'] = channel
    if hardware:
        emulator['hardware'] = driver['hardware'] = hardware
    return [NodeSpec('sim', 'rehab_sim', 'emulated_drives', 'emulated_drives', emulator),
            NodeSpec('driver', 'rehab_sim', 'canopen_driver_node', 'canopen_driver', driver)]


def default_shape(lockstep: bool) -> str:
    """The shape a session uses unless told otherwise: the station process, in both time
    models (in real time the only shape whose loop holds 1 kHz on two cores; in lock-step
    the fastest and deterministic to the tick, docs/realtime.md). ``lockstep`` is kept so
    that a time model could choose otherwise."""
    return 'station'

#: Wall-time wait (s) of the simulator for each lock-step answer (controller: half of it
#: for the target): generous, so a loaded machine slows a session down instead of changing it.
LOCKSTEP_WAIT = 2.0

#: SCHED_FIFO priority of the driver's loop thread in real time (where the OS allows it;
#: refused -> normal scheduling and a warning). Below the kernel's threaded IRQs (50).
RT_PRIORITY = 40

#: Rate of joint_states and interaction_wrench in a session, Hz: for tools and viewers; every
#: number of them is also in robot_state, which goes out every tick (docs/realtime.md).
AUX_RATE = 100.0

#: Topics a session records (relative names, so they follow the station namespace).
RECORDED_TOPICS = ('robot_state', 'target', 'effort_command', 'supervisor/state',
                   'controller/status', 'metrics', 'notes', 'note_result', 'disturbance',
                   'interaction_wrench', 'joint_states')


@dataclass(frozen=True)
class NodeSpec:
    """One node process of the graph."""

    role: str
    package: str
    executable: str
    name: str
    parameters: Mapping[str, Any] = field(default_factory=dict)
    #: A process holding several nodes (the fast path): node name -> its parameters;
    #: ``parameters`` is then empty and ``name`` only labels the process (no remapping).
    nodes: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        out = {'role': self.role, 'package': self.package, 'executable': self.executable,
               'name': self.name, 'parameters': dict(self.parameters)}
        if self.nodes:
            out['nodes'] = {k: dict(v) for k, v in self.nodes.items()}
        return out


def flatten_params(prefix: str, value: Any, out: dict[str, Any]) -> None:
    """Nested mappings -> dotted ROS parameter names (``gains.kp``).

    Lists of lists (way-point tables) are flattened row-major: ROS parameters hold only flat
    arrays; the node reshapes them by its joint count.
    """
    if isinstance(value, Mapping):
        for k, v in value.items():
            flatten_params(f'{prefix}.{k}' if prefix else str(k), v, out)
        return
    if isinstance(value, (list, tuple)):
        if value and all(isinstance(v, Mapping) for v in value):
            import yaml
            out[prefix] = yaml.safe_dump([dict(v) for v in value], default_flow_style=True,
                                         width=10_000).strip()
            return
        if value and all(isinstance(v, (list, tuple)) for v in value):
            value = [float(x) for row in value for x in row]
        elif value and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           for v in value) and any(isinstance(v, float) for v in value):
            value = [float(v) for v in value]
        elif value and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           for v in value):
            value = [float(v) for v in value]
        out[prefix] = list(value)
        return
    out[prefix] = value


def _spec(role: str, params: Mapping[str, Any]) -> NodeSpec:
    package, executable, name = NODE_ROLES[role]
    return NodeSpec(role, package, executable, name, params)


def _common(lockstep: bool) -> dict[str, Any]:
    return {'use_sim_time': bool(lockstep)}


def trial_graph(trial: TrialPlan, *, lockstep: bool = True, bag_dir: str = '',
                session_id: str = '', protocol_id: str = '',
                robot_config: RobotConfig | None = None,
                shape: str | None = None, driver: str = 'sim',
                can_channel: str = '') -> list[NodeSpec]:
    """Every node of one trial with its parameters, in start order.

    ``bag_dir`` empty leaves the recorder out (dry runs, tests of the graph alone).
    ``shape`` (default :func:`default_shape`): ``nodes`` starts one process per node;
    ``fastpath`` puts the controller inside the simulator's process and loop (one
    ``fastpath_node`` process in place of ``sim_node`` and ``controller_node``);
    ``station`` one ``station_node`` process with sim, trajectory, controller and
    supervisor in one loop, metrics and recorder beside it.
    """
    if driver not in DRIVERS:
        raise ValueError(f'driver {driver!r} unknown; valid: {", ".join(DRIVERS)}')
    if driver != 'sim':
        if shape not in (None, 'nodes'):
            raise ValueError(f'driver {driver!r} runs in its own process: shape nodes, not '
                             f'{shape!r}')
        shape = 'nodes'
    shape = default_shape(lockstep) if shape is None else shape
    if shape not in SHAPES:
        raise ValueError(f'graph shape {shape!r} unknown; valid: {", ".join(SHAPES)}')
    cfg = trial.config
    robot = str(cfg['robot'])
    base = _common(lockstep)
    # The simulator is the clock's source: it never runs on sim time itself.
    sim: dict[str, Any] = {'use_sim_time': False, 'robot': robot,
                           'patient': cfg['patient']['profile'],
                           'patient_seed': int(trial.patient_seed),
                           'mode': 'lockstep' if lockstep else 'realtime',
                           'aux_rate': AUX_RATE}
    if cfg['patient'].get('overrides'):
        # JSON is YAML: the sim parses the mapping with its YAML loader.
        sim['patient_overrides'] = json.dumps(dict(cfg['patient']['overrides']),
                                              sort_keys=True)
    if trial.population_subject >= 0:
        sim['patient_subject'] = int(trial.population_subject)
        sim['population_seed'] = int(trial.population_seed)
    if lockstep:
        # Lock-step must stay deterministic on a loaded machine: wait long (wall time) for
        # each answer rather than stepping on with a held command or target.
        sim['lockstep_timeout'] = LOCKSTEP_WAIT
    else:
        # Real time: the loop thread preempts the rest of the machine (docs/realtime.md).
        sim['rt_priority'] = RT_PRIORITY
    flatten_params('', cfg.get('sim') or {}, sim)
    traj: dict[str, Any] = {**base, 'robot': robot, 'kind': cfg['trajectory']['kind'],
                            'trial': int(trial.index)}
    flatten_params('', cfg['trajectory'].get('params') or {}, traj)
    ctrl: dict[str, Any] = {**base, 'robot': robot, 'controller': cfg['controller']['name']}
    if lockstep:
        ctrl['target_timeout'] = LOCKSTEP_WAIT / 2.0
    flatten_params('gains', cfg['controller'].get('gains') or {}, ctrl)
    flatten_params('modes', cfg['controller'].get('modes') or {}, ctrl)
    flatten_params('', cfg['controller'].get('params') or {}, ctrl)
    sup: dict[str, Any] = {**base, 'robot': robot, 'mode': int(MODE_NAMES[str(cfg['mode'])])}
    if lockstep:
        sup['lockstep_stale_timeout'] = 2.5 * LOCKSTEP_WAIT
    if robot_config is not None:
        sup['position_margin'] = float(robot_config.limits_margin)
    for key in ('rom_lower', 'rom_upper'):
        # The patient's range bounds the exercise (trajectory) and the supervisor's position
        # limit alike, unless the protocol's supervisor section says otherwise.
        if key in (cfg['trajectory'].get('params') or {}):
            flatten_params(key, cfg['trajectory']['params'][key], sup)
    flatten_params('', cfg.get('supervisor') or {}, sup)
    met: dict[str, Any] = {**base, 'robot': robot}
    flatten_params('', cfg.get('metrics') or {}, met)
    nodes: list[NodeSpec] = []
    if bag_dir:
        rec: dict[str, Any] = {
            **base, 'output': bag_dir, 'topics': list(RECORDED_TOPICS), 'robot': robot,
            'protocol': protocol_id, 'mode': str(cfg['mode']), 'subject_id': trial.subject,
            'parameters': json.dumps({
                'session_id': session_id, 'trial': int(trial.index),
                'condition': trial.condition, 'vars': dict(trial.variables),
                'repetition': int(trial.repetition), 'patient': cfg['patient']['profile'],
                'patient_seed': int(trial.patient_seed),
                'patient_subject': int(trial.population_subject),
                'population_seed': int(trial.population_seed),
                'controller': cfg['controller']['name']}, sort_keys=True)}
        flatten_params('', cfg.get('recorder') or {}, rec)
        nodes.append(_spec('recorder', rec))
    if shape == 'station':
        package, executable, name = STATION
        nodes += [NodeSpec('station', package, executable, name, {},
                           {'sim': _drop_empty(sim), 'trajectory': _drop_empty(traj),
                            'controller': _drop_empty(ctrl),
                            'supervisor': _drop_empty(sup)}),
                  _spec('metrics', met)]
    elif shape == 'fastpath':
        package, executable, name = FASTPATH
        nodes += [NodeSpec('fastpath', package, executable, name, {},
                           {'sim': _drop_empty(sim), 'controller': _drop_empty(ctrl)}),
                  _spec('supervisor', sup), _spec('trajectory', traj), _spec('metrics', met)]
    else:
        nodes += [_spec('sim', sim), _spec('supervisor', sup), _spec('trajectory', traj),
                  _spec('controller', ctrl), _spec('metrics', met)]
    if driver == 'canopen-emulated':
        sim_spec = next(n for n in nodes if n.role == 'sim')
        i = nodes.index(sim_spec)
        nodes[i:i + 1] = canopen_specs(
            sim_spec, can_channel or f'{protocol_id or "session"}-{trial.index}')
    return [NodeSpec(n.role, n.package, n.executable, n.name, _drop_empty(n.parameters),
                     n.nodes) for n in nodes]


def node_parameters(specs: Sequence[NodeSpec]) -> dict[str, Mapping[str, Any]]:
    """node name -> its parameters, whatever process holds it (the station process holds
    several nodes; every other process one)."""
    out: dict[str, Mapping[str, Any]] = {}
    for spec in specs:
        if spec.nodes:
            out.update(spec.nodes)
        else:
            out[spec.name] = spec.parameters
    return out


def _drop_empty(params: Mapping[str, Any]) -> dict[str, Any]:
    # An empty list has no ROS type; leaving it out keeps the node's own (empty) default.
    return {k: v for k, v in params.items() if not (isinstance(v, list) and not v)}


def robot_graph(robot: str, robots: Mapping[str, RobotConfig], *, lockstep: bool = True,
                patient: str = 'moderate') -> list[NodeSpec]:
    """Default graph of one robot for ``launch/<robot>.launch.py``: sim (virtual patient),
    supervisor, a holding trajectory, the robot's default controller, metrics, recorder.

    A lab with the real robot replaces ``sim`` by its driver (docs/driver_contract.md).
    """
    rc = robots[robot]
    base = _common(lockstep)
    ctrl: dict[str, Any] = {**base, 'robot': robot, 'controller': rc.default_controller}
    flatten_params('gains', dict(rc.gains), ctrl)
    nodes = [
        _spec('recorder', {**base, 'output': f'bags/{robot}', 'topics': list(RECORDED_TOPICS),
                           'robot': robot}),
        _spec('sim', {'use_sim_time': False, 'robot': robot, 'patient': patient, 'patient_seed': 0,
                      'mode': 'lockstep' if lockstep else 'realtime', 'aux_rate': AUX_RATE}),
        _spec('supervisor', {**base, 'robot': robot, 'position_margin': rc.limits_margin}),
        _spec('trajectory', {**base, 'robot': robot, 'kind': 'hold'}),
        _spec('controller', ctrl),
        _spec('metrics', {**base, 'robot': robot}),
    ]
    return [NodeSpec(n.role, n.package, n.executable, n.name, _drop_empty(n.parameters))
            for n in nodes]
