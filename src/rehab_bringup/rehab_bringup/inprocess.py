"""``rehab-session <protocol> --in-process``: every trial through one loop, no DDS.

Each trial's node parameters are those the session runner gives the station graph
(:func:`rehab_bringup.core.graph.trial_graph`, shape ``station``, lock-step); this module
builds the cores those nodes build from them (the simulator with the trial's virtual
patient and disturbances, the trajectory player, the controller runtime with its mode
policy, the supervisor's session monitor, the session analyzer) and runs them in
:class:`rehab_bringup.core.inprocess.TrialLoop`. The session folder holds the same
``metrics.json``, ``verdicts.json``, ``config.yaml`` and ``report.html`` as a graph run;
there is no bag (nothing is published) and no records-store entry.

The parameter schemas are the nodes' own dataclasses; the few plain parameters the node
shells declare by hand have their defaults in :data:`PLAIN_DEFAULTS`, which a test checks
against the values the nodes declare.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rehab_bringup.core.graph import node_parameters, trial_graph
from rehab_bringup.core.inprocess import LoopOutcome, TrialLoop, TrialSpec
from rehab_bringup.core.protocol import MODE_NAMES, Protocol, TrialPlan, load_protocol
from rehab_bringup.core.results import trial_metrics

__all__ = ['PLAIN_DEFAULTS', 'build_loop', 'resolve', 'run_session', 'run_trial']

#: The node shells' hand-declared parameters the loop uses, with the nodes' defaults.
PLAIN_DEFAULTS: dict[str, dict[str, Any]] = {
    'controller': {'status_rate': 50.0, 'blocked_lead': 0.5, 'blocked_lag': 0.5},
    'supervisor': {'position_margin': 0.05, 'velocity_factor': 1.1, 'effort_factor': 1.05,
                   'interaction_limit': [0.0], 'lockstep_stale_timeout': 5.0,
                   'require_controller': True},
}
#: Parameters every node has (rclpy's) or that a node takes for the graph's sake only.
_IGNORED = ('use_sim_time', 'robot')


def _own(params: Mapping[str, Any], *plain: str) -> dict[str, Any]:
    return {k: v for k, v in params.items() if k not in _IGNORED and k not in plain}


def _plain(role: str, params: Mapping[str, Any]) -> dict[str, Any]:
    return {k: params.get(k, v) for k, v in PLAIN_DEFAULTS[role].items()}


def _build_sim(params: Mapping[str, Any]) -> Any:
    """The simulator core as sim_node builds it, with the trial's patient."""
    from rehab_sim.core.patient import load_profile, subject
    from rehab_sim.core.robots import get_robot
    from rehab_sim.core.sim import SimConfig, Simulator
    from rehab_sim.nodes.sim_node import LENGTH_PARAMS, NO_PATIENT, SimNodeConfig
    from rehab_sim.ros_util import build_config

    cfg = build_config(SimNodeConfig, _own(params) | {'robot': params.get('robot', 'elbow')})
    robot = get_robot(cfg.robot)
    if cfg.control_rate > 0.0:
        robot = dataclasses.replace(robot, control_rate=cfg.control_rate)
    lengths = {k: getattr(cfg, k) for k in LENGTH_PARAMS if getattr(cfg, k) > 0.0}
    sim_cfg = SimConfig(
        watchdog_timeout=cfg.watchdog_timeout, safe_damping_gain=cfg.safe_damping_gain,
        soft_limit_margin=cfg.soft_limit_margin, force_noise=cfg.force_noise,
        noise_seed=cfg.noise_seed, lengths=tuple(sorted(lengths.items())),
        initial_position=cfg.initial_position,
        patient_noise_from_start=cfg.patient_noise_clock == 'session')
    sim = Simulator(robot, sim_cfg, None, cfg.disturbance)
    if cfg.disturbance_clock == 'session':
        sim.disturbances.wait_for_origin()
    if cfg.patient and cfg.patient != NO_PATIENT:
        extra = yaml.safe_load(cfg.patient_overrides) if cfg.patient_overrides.strip() else {}
        profile = load_profile(cfg.patient, extra or {})
        if cfg.patient_subject >= 0:
            profile = subject(profile, cfg.patient_subject, cfg.population_seed)
        sim.set_patient(sim.make_patient(profile, cfg.patient_seed))
    return sim, cfg.disturbance_clock == 'session'


def _build_player(params: Mapping[str, Any], spec: Any) -> tuple[Any, Any, tuple[str, ...]]:
    from rehab_control.core.player import (
        TrajectoryConfig,
        TrajectoryPlayer,
        load_taught,
        patient_limits,
    )
    from rehab_sim.ros_util import build_config

    cfg = build_config(TrajectoryConfig, _own(params))
    names = tuple(spec.task_names if cfg.space == 'task' else spec.joint_names)
    limits = patient_limits(cfg, spec)
    taught = (load_taught(Path(cfg.path_file), len(spec.joint_names), limits)
              if cfg.path_file else [])
    return TrajectoryPlayer(cfg, len(names), taught, limits), cfg, names


def _build_runtime(params: Mapping[str, Any], spec: Any) -> tuple[Any, float]:
    from rehab_control.core.modes import ModeConfig, ModePolicy
    from rehab_control.core.registry import CONTROLLERS
    from rehab_control.core.runtime import ControllerRuntime
    from rehab_sim.ros_util import build_config

    name = str(params.get('controller', spec.default_controller))
    cls = CONTROLLERS[name]
    limit = np.asarray(spec.effort_limit, dtype=float)
    fields = {f.name for f in dataclasses.fields(cls.config_type)}
    gains = {k[len('gains.'):]: v for k, v in params.items() if k.startswith('gains.')}
    if 'effort_limit' in fields:
        gains.setdefault('effort_limit', [float(v) for v in limit])
    controller = cls(build_config(cls.config_type, gains), len(limit))
    modes = build_config(ModeConfig, {k[len('modes.'):]: v for k, v in params.items()
                                      if k.startswith('modes.')})
    policy = ModePolicy(modes, limit.tolist(), [j.kind == 'prismatic' for j in spec.joints])
    plain = _plain('controller', params)
    runtime = ControllerRuntime(controller, name, policy, spec.name, limit.tolist(),
                                float(spec.control_rate), time.perf_counter,
                                float(plain['blocked_lead']), float(plain['blocked_lag']))
    return runtime, float(plain['status_rate'])


def _build_monitor(params: Mapping[str, Any], spec: Any) -> Any:
    from rehab_control.core.monitor import SessionMonitor
    from rehab_control.core.supervisor import LimitSpec, Mode, SupervisorConfig
    from rehab_sim.ros_util import build_config

    fields = {f.name for f in dataclasses.fields(SupervisorConfig)}
    cfg = build_config(SupervisorConfig, {k: v for k, v in params.items() if k in fields})
    plain = _plain('supervisor', params)
    inter = [float(v) for v in plain['interaction_limit']]
    limits, robot_limits = LimitSpec.for_session(
        spec, cfg, float(plain['position_margin']), float(plain['velocity_factor']),
        float(plain['effort_factor']), None if all(v == 0.0 for v in inter) else inter)
    return SessionMonitor(cfg, Mode(int(params.get('mode', 1))), limits,
                          float(plain['lockstep_stale_timeout']),
                          bool(plain['require_controller']), robot_limits=robot_limits)


def _build_analyzer(params: Mapping[str, Any]) -> Any:
    from rehab_metrics.core.notes_judge import JudgeConfig
    from rehab_metrics.core.session import AnalyzerConfig, SessionAnalyzer
    from rehab_sim.ros_util import build_config

    own = _own(params, 'period')
    fields = {f.name for f in dataclasses.fields(AnalyzerConfig)}
    judge = {k[len('note_'):]: v for k, v in own.items()
             if k.startswith('note_') and k not in fields}
    analyzer = {k: v for k, v in own.items() if k in fields}
    return SessionAnalyzer(build_config(AnalyzerConfig, analyzer),
                           build_config(JudgeConfig, judge))


def resolve(protocol: Protocol | str | os.PathLike[str], plan: TrialPlan | int, *,
            short: bool = False, patient_seed: int | None = None,
            population_subject: int | None = None) -> tuple[Protocol, TrialPlan]:
    """The protocol and trial :func:`run_trial` runs: ``protocol`` loaded if it is an id or
    a path (``short``: its short variant), ``plan`` taken from it if it is an index, then the
    virtual subject's overrides applied (see :func:`run_trial`)."""
    if not isinstance(protocol, Protocol):
        protocol = load_protocol(protocol, short=short)
    if not isinstance(plan, TrialPlan):
        index = int(plan)
        if not 0 <= index < len(protocol.trials):
            raise ValueError(f'{protocol.id}: no trial {index}; it has '
                             f'{len(protocol.trials)} (0 .. {len(protocol.trials) - 1})')
        plan = protocol.trials[index]
    if patient_seed is not None:
        plan = dataclasses.replace(plan, patient_seed=int(patient_seed))
    if population_subject is not None:
        n = int(population_subject)
        if n < -1:
            raise ValueError(f'population_subject must be >= -1 (-1: the profile itself), '
                             f'got {n}')
        profile = str(plan.config['patient']['profile'])
        plan = dataclasses.replace(plan, population_subject=n, subject_index=max(n, 0),
                                   subject=f'{profile}-s{max(n, 0):02d}')
    return protocol, plan


def build_loop(protocol: Protocol, trial: TrialPlan, session_id: str = '') -> TrialLoop:
    """The loop of one trial, its cores built from the station graph's parameters."""
    from rehab_control.core.monitor import SessionInfo
    from rehab_control.core.supervisor import Mode
    from rehab_sim.core.robots import get_robot

    params = node_parameters(trial_graph(
        trial, lockstep=True, shape='station', robot_config=protocol.robot,
        session_id=session_id, protocol_id=protocol.id))
    sim, session_clock = _build_sim(params['sim'])
    spec = get_robot(str(params['trajectory']['robot']))
    player, traj, names = _build_player(params['trajectory'], spec)
    runtime, status_rate = _build_runtime(params['controller'], get_robot(
        str(params['controller']['robot'])))
    monitor = _build_monitor(params['supervisor'], get_robot(
        str(params['supervisor']['robot'])))
    analyzer = _build_analyzer(params['metrics'])
    settle = float(trial.config['trials']['settle'])
    loop_spec = TrialSpec(
        SessionInfo(session_id, protocol.id, trial.subject, int(trial.index)),
        Mode(int(MODE_NAMES[str(trial.config['mode'])])), trial.duration, settle,
        1 if traj.space == 'task' else 0, names, traj.kind, traj.trial, traj.notes_rate,
        traj.lookahead, status_rate)
    return TrialLoop(sim, player, runtime, monitor, analyzer, loop_spec,
                     session_clock=session_clock,
                     note_result=runtime.controller.on_note_result)


def trial_result(trial: TrialPlan, outcome: LoopOutcome) -> dict[str, Any]:
    """The runner's per-trial record (metrics.json) of an in-process trial."""
    result: dict[str, Any] = {
        'index': trial.index, 'label': trial.label, 'condition': trial.condition,
        'vars': dict(trial.variables), 'subject': trial.subject,
        'patient_seed': trial.patient_seed, 'repetition': trial.repetition,
        'patient_subject': trial.population_subject,
        'subject_traits': trial.subject_traits(), 'bag': None, 'engine': 'in-process',
        'status': outcome.status, 'metrics': {}, 'ticks': outcome.ticks,
        'start_tick': outcome.start_tick,
    }
    if outcome.status != 'done':
        result['error'] = outcome.error
        return result
    metrics = trial_metrics(outcome.summary)
    metrics.setdefault('assistance_count', float(outcome.assistance_count))
    for k, v in outcome.controller_parameters.items():
        metrics[f'controller.{k}'] = v
    metrics['runner.sim_time'] = float(outcome.elapsed)
    metrics['runner.assistance_count'] = float(outcome.assistance_count)
    result.update(summary=outcome.summary, metrics=metrics, end_reason=outcome.end_reason,
                  sim_time=outcome.elapsed, start_sim_time=outcome.start_time)
    return result


def run_trial(protocol: Protocol | str | os.PathLike[str], plan: TrialPlan | int, *,
              short: bool = False, session_id: str = '', patient_seed: int | None = None,
              population_subject: int | None = None, start_tick: int | None = None
              ) -> dict[str, Any]:
    """Run one trial of a protocol in this process (no DDS, no bag); its result record.

    The public entry point of a distributed study: every argument and the result pickle,
    and the same arguments give the same result (``wall_time`` aside).

    Args:
        protocol: a loaded :class:`~rehab_bringup.core.protocol.Protocol`, or a protocol id
            or YAML path (loaded here; ``short`` picks its short variant, as ``--short``).
        plan: a :class:`~rehab_bringup.core.protocol.TrialPlan` (one of
            ``protocol.trials``, possibly ``dataclasses.replace``-d), or its index.
        short: only used when ``protocol`` is an id or a path.
        session_id: the session id the supervisor and analyzer record ('' = none).
        patient_seed: overrides the plan's patient noise seed (``TrialPlan.patient_seed``).
        population_subject: overrides which virtual subject of the protocol's population
            the simulator draws (``TrialPlan.population_subject``; -1 = the profile
            itself); the subject id becomes ``<profile>-s<NN>``.
        start_tick: the first tick of the session (the runner's start_session once the
            ticks before it are answered). None: as soon as the supervisor is READY
            (tick 40 at 1 kHz). A lock-step graph run starts later (its runner's start call
            takes wall time); its analyzer's trial start in ticks replays it exactly.

    Returns:
        The trial's record as ``metrics.json`` of a graph run holds it: ``index``,
        ``label``, ``condition``, ``vars``, ``subject``, ``patient_seed``, ``repetition``,
        ``patient_subject``, ``subject_traits``, ``engine`` ('in-process'), ``status``
        ('done' or 'failed': the supervisor e-stopped or faulted, the start was refused,
        or no end came), ``error`` (why it failed), ``metrics`` (name -> float, what the
        protocol's assertions read; empty unless done), ``summary`` (the session
        analyzer's summary, JSON-ready), ``end_reason``, ``sim_time`` and
        ``start_sim_time`` (s of robot time), ``ticks``, ``start_tick``, ``bag`` (None)
        and ``wall_time`` (s, the one field that varies between runs). A list of such
        records gives the protocol's verdicts through
        :func:`rehab_bringup.session.evaluate_verdicts`.

    Raises:
        ConfigError, ValueError: the protocol, the plan or an override is invalid (nothing
        ran).
    """
    t0 = time.monotonic()
    protocol, trial = resolve(protocol, plan, short=short, patient_seed=patient_seed,
                              population_subject=population_subject)
    loop = build_loop(protocol, trial, session_id)
    result = trial_result(trial, loop.run(start_tick=start_tick))
    result['wall_time'] = time.monotonic() - t0
    return result


def _run_trials(protocol: Protocol, session_id: str, jobs: int, progress: Any
                ) -> list[dict[str, Any]]:
    """Every trial's record, in trial order; ``jobs`` > 1 runs that many at once, each in
    its own process (spawned: a fresh interpreter, no MuJoCo state shared with this one).
    The records equal a one-process run's but for ``wall_time``."""
    def told(trial: TrialPlan, r: dict[str, Any]) -> None:
        progress.message(f'  {trial.label}: {r["status"]} in {r["wall_time"]:.1f} s'
                         + (f' ({r["error"]})' if r.get('error') else ''))

    if jobs <= 1:
        out = []
        for trial in protocol.trials:
            out.append(run_trial(protocol, trial, session_id=session_id))
            told(trial, out[-1])
        return out
    import concurrent.futures
    import multiprocessing

    pool = concurrent.futures.ProcessPoolExecutor(
        max_workers=jobs, mp_context=multiprocessing.get_context('spawn'))
    with pool:
        futures = {pool.submit(run_trial, protocol, trial, session_id=session_id): i
                   for i, trial in enumerate(protocol.trials)}
        records: dict[int, dict[str, Any]] = {}
        for fut in concurrent.futures.as_completed(futures):
            i = futures[fut]
            records[i] = fut.result()
            told(protocol.trials[i], records[i])
    return [records[i] for i in range(len(protocol.trials))]


def run_session(protocol: Protocol, args: argparse.Namespace) -> int:
    """Every trial of ``protocol`` in-process; the session folder as rehab-session's."""
    import sys

    from rehab_bringup import session as runner

    if args.realtime or args.driver != 'sim' or args.shape not in (None, 'station'):
        print('rehab-session: error: --in-process is the lock-step station loop of the '
              'simulator: no --realtime, --driver or --shape', file=sys.stderr)
        return 2
    progress = runner.Progress(enabled=not args.quiet)
    os.umask(0o077)   # a session folder is about a person (issue 15)
    session_dir = Path(args.out).resolve() / f'{runner._utc_stamp()}-{protocol.id}'
    n = 1
    while session_dir.exists():
        session_dir = session_dir.with_name(f'{runner._utc_stamp()}-{protocol.id}-{n}')
        n += 1
    session_dir.mkdir(parents=True)
    graph0 = trial_graph(protocol.trials[0], lockstep=True, shape='station',
                         robot_config=protocol.robot, session_id=session_dir.name,
                         protocol_id=protocol.id)
    runner.write_config(session_dir / 'config.yaml', protocol, args, -1, graph0)
    doc = yaml.safe_load((session_dir / 'config.yaml').read_text())
    doc['options']['in_process'] = True   # no DDS: no domain, no bag
    (session_dir / 'config.yaml').write_text(yaml.safe_dump(doc, sort_keys=False, width=100))
    progress.message(f'rehab-session: {protocol.id}{" (short)" if protocol.short else ""}: '
                     f'{len(protocol.trials)} trial(s) in-process -> {session_dir}')
    t0 = time.monotonic()
    results = _run_trials(protocol, session_dir.name, max(1, min(int(args.jobs or 1),
                                                                len(protocol.trials))),
                          progress)
    verdicts, how = runner.write_outputs(session_dir, protocol, results,
                                         time.monotonic() - t0, False)
    for v in verdicts:
        value = v.value if not isinstance(v.value, float) else f'{v.value:.6g}'
        progress.message(f'  {"PASS" if v.passed else "FAIL"}  {v.assertion}: value {value}, '
                         f'expected {v.expected}')
    progress.message(f'rehab-session: {len(results)} trial(s) in {time.monotonic() - t0:.1f} '
                     f's, {sum(v.passed for v in verdicts)}/{len(verdicts)} verdicts pass; '
                     f'report {session_dir / "report.html"} (by {how})')
    print(session_dir, flush=True)
    return 0 if verdicts and all(v.passed for v in verdicts) else 1

