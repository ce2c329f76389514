"""Protocol schema: load, validate and expand a protocol file into trials (ROS-free).

A protocol (``config/protocols/<id>.yaml``, documented in docs/protocols.md) names the robot,
controller and gains, trajectory, patient population, trials (conditions x repetitions x
subjects), the seed section it reproduces, a ``short`` variant for CI and its expected
outcome as assertions (:mod:`rehab_bringup.core.assertions`).

Every error is a :class:`~rehab_bringup.errors.ConfigError` that reads
``<file>:<line>: <dotted.key>: <reason>``.
"""

from __future__ import annotations

import copy
import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from rehab_bringup.core import assertions
from rehab_bringup.core.yamlsrc import Source, apply_overrides, get_path, load_yaml
from rehab_bringup.errors import AssertionSyntaxError, ConfigError
from rehab_sim.core.pseudonym import PseudonymError, check_pseudonym
from rehab_sim.core.robots import robot_names

__all__ = [
    'Mode',
    'Protocol',
    'RobotConfig',
    'TrialPlan',
    'config_dir',
    'list_protocols',
    'load_exercises',
    'load_protocol',
    'load_robots',
    'protocol_path',
]


class Mode(enum.IntEnum):
    """Therapy modes; values equal ``SessionState.MODE_*`` (checked by a test)."""

    PASSIVE = 0
    ACTIVE_ASSIST = 1
    RESISTIVE = 2


MODE_NAMES = {m.name.lower(): m for m in Mode}
TRAJECTORY_KINDS = ('sinusoid', 'min_jerk', 'point_to_point', 'random_targets', 'centre_out',
                    'waypoints', 'notes', 'hold')
TOP_KEYS = {
    'id': 'protocol id, equal to the file name',
    'title': 'one-line title',
    'seed': 'the seed document and section reproduced: {document, section, shows, published}',
    'robot': 'robot model id (rehab_sim.core.robots)',
    'mode': 'therapy mode: passive | active_assist | resistive',
    'controller': '{name, gains, design}',
    'trajectory': '{kind, params} or {exercise, params}',
    'patient': '{profile, subjects, seed, overrides}',
    'sim': 'extra sim_node parameters (disturbance spec, ...)',
    'supervisor': 'extra supervisor_node parameters',
    'metrics': 'extra metrics_node parameters',
    'recorder': 'extra recorder_node parameters',
    'trials': '{duration, conditions, repetitions, timeout_factor}',
    'constants': 'named numbers usable in assertions',
    'expect': 'list of assertions (strings or {check, for_each, why})',
    'short': 'dotted-key overrides for the CI variant (--short)',
    'notes': 'free text',
}


def config_dir() -> Path:
    """The packaged configuration directory (``rehab_bringup/config``)."""
    return Path(str(resources.files('rehab_bringup'))) / 'config'


def protocol_path(name_or_path: str | Path) -> Path:
    text = str(name_or_path)
    p = Path(text)
    if p.suffix in ('.yaml', '.yml') or '/' in text:
        return p
    return config_dir() / 'protocols' / f'{text}.yaml'


def list_protocols() -> list[str]:
    return sorted(p.stem for p in (config_dir() / 'protocols').glob('*.yaml'))


# --------------------------------------------------------------------------------------------
# Robots and exercises
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RobotConfig:
    """One robot's session defaults (``config/robots.yaml``); limits come from rehab_sim."""

    name: str
    control_rate: float
    default_controller: str
    gains: Mapping[str, Any]
    limits_margin: float
    description: str = ''
    design: Mapping[str, Any] = field(default_factory=dict)


ROBOT_KEYS = ('control_rate', 'default_controller', 'gains', 'design', 'limits_margin',
              'description')


def known_robots() -> list[str]:
    """The robots the simulator models."""
    return list(robot_names())


def load_robots(path: str | Path | None = None) -> dict[str, RobotConfig]:
    src = load_yaml(path or config_dir() / 'robots.yaml')
    if not isinstance(src.data, dict):
        raise src.error('', 'must be a mapping robot -> settings')
    valid = known_robots()
    out: dict[str, RobotConfig] = {}
    for name, entry in src.data.items():
        key = str(name)
        if key not in valid:
            raise src.error(key, f'unknown robot; rehab_sim knows: {", ".join(valid)}')
        if not isinstance(entry, dict):
            raise src.error(key, 'must be a mapping of settings')
        for k in entry:
            if k not in ROBOT_KEYS:
                raise src.error(f'{key}.{k}', f'unknown key; valid: {", ".join(ROBOT_KEYS)}')
        rate = _number(src, f'{key}.control_rate', entry.get('control_rate'), 1.0, 1e5)
        margin = _number(src, f'{key}.limits_margin', entry.get('limits_margin', 0.0), 0.0, 0.5)
        ctrl = entry.get('default_controller')
        _check_controller_name(src, f'{key}.default_controller', ctrl)
        gains = entry.get('gains') or {}
        if not isinstance(gains, dict):
            raise src.error(f'{key}.gains', 'must be a mapping')
        design = entry.get('design') or {}
        resolved = _resolve_gains(src, f'{key}', str(ctrl), dict(gains), design)
        out[key] = RobotConfig(key, rate, str(ctrl), resolved, margin,
                               str(entry.get('description', '')), design)
    return out


def load_exercises(path: str | Path | None = None) -> tuple[Source, dict[str, Any]]:
    src = load_yaml(path or config_dir() / 'exercises.yaml')
    if not isinstance(src.data, dict):
        raise src.error('', 'must be a mapping exercise -> {kind, params}')
    for name, entry in src.data.items():
        _check_trajectory(src, str(name), entry, allow_exercise=False)
    return src, src.data


# --------------------------------------------------------------------------------------------
# Field checks
# --------------------------------------------------------------------------------------------

def _number(src: Source, key: str, value: Any, lo: float, hi: float,
            integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise src.error(key, f'must be a number, got {value!r}')
    if math.isnan(value) or not lo <= value <= hi:
        raise src.error(key, f'{value!r} is outside {lo} .. {hi}')
    if integer and int(value) != value:
        raise src.error(key, f'must be a whole number, got {value!r}')
    return float(value)


def _check_controller_name(src: Source, key: str, name: Any) -> None:
    from rehab_control.core.registry import CONTROLLERS  # noqa: PLC0415
    if name not in CONTROLLERS:
        raise src.error(key, f'unknown controller {name!r}; valid: '
                        f'{", ".join(sorted(CONTROLLERS))}')


def _resolve_gains(src: Source, key: str, controller: str, gains: dict[str, Any],
                   design: Any) -> dict[str, Any]:
    """Apply the ``design`` procedures (rehab_control.core.design) and validate the gains.

    ``design.pole_placement: {zeta, time_constant}`` fills ``k_p``/``k_d`` from the gains'
    ``inertia``, ``viscous`` and ``torque_constant`` (seed 002 eqs. 3.18-3.20);
    ``design.exp_gains: {slope, max_error, max_torque}`` (per-joint lists) fills ``k1``/``k2``
    (seed 004 eqs. 5-8).
    """
    from rehab_control.core import design as dz  # noqa: PLC0415
    from rehab_control.core.registry import CONTROLLERS  # noqa: PLC0415
    from rehab_control.errors import ConfigError as ControlConfigError  # noqa: PLC0415

    out = dict(gains)
    if design:
        if not isinstance(design, dict):
            raise src.error(f'{key}.design', 'must be a mapping procedure -> inputs')
        for proc, inputs in design.items():
            dkey = f'{key}.design.{proc}'
            if not isinstance(inputs, dict):
                raise src.error(dkey, 'must be a mapping of inputs')
            try:
                if proc == 'pole_placement':
                    m = _listify(out.get('inertia', (2.0,)))
                    b = _listify(out.get('viscous', (0.0139,)))
                    k = _listify(out.get('torque_constant', (1.98,)))
                    n = max(len(m), len(b), len(k))
                    kp, kd = [], []
                    for j in range(n):
                        p, d = dz.pole_placement(_at(m, j), _at(b, j), _at(k, j),
                                                 float(inputs['zeta']),
                                                 float(inputs['time_constant']))
                        kp.append(round(p, 6))
                        kd.append(round(d, 6))
                    out['k_p'], out['k_d'] = kp, kd
                    out.setdefault('zeta', float(inputs['zeta']))
                    out.setdefault('time_constant', float(inputs['time_constant']))
                elif proc == 'exp_gains':
                    s0 = _listify(inputs['slope'])
                    em = _listify(inputs['max_error'])
                    tm = _listify(inputs['max_torque'])
                    n = max(len(s0), len(em), len(tm))
                    k1, k2 = [], []
                    for j in range(n):
                        a, c = dz.exp_gains(_at(s0, j), _at(em, j), _at(tm, j))
                        k1.append(round(a, 6))
                        k2.append(round(c, 6))
                    out['k1'], out['k2'] = k1, k2
                else:
                    raise src.error(dkey, 'unknown design procedure; valid: pole_placement, '
                                    'exp_gains')
            except KeyError as exc:
                raise src.error(dkey, f'missing input {exc.args[0]!r}') from exc
            except (ControlConfigError, TypeError, ValueError) as exc:
                if isinstance(exc, ConfigError):
                    raise
                raise src.error(dkey, str(exc)) from exc
    cls = CONTROLLERS[controller]
    try:
        from rehab_control.core.base import build_config  # noqa: PLC0415
        build_config(cls.config_type, out)
    except ControlConfigError as exc:
        bad = _first_word_key(str(exc), out)
        raise src.error(f'{key}.gains{"." + bad if bad else ""}',
                        f'{controller}: {exc}') from exc
    return out


def _first_word_key(message: str, gains: Mapping[str, Any]) -> str:
    for k in gains:
        if f"'{k}'" in message or message.startswith(f'{k}:') or message.startswith(f'{k} '):
            return str(k)
    return ''


def _listify(v: Any) -> list[float]:
    if isinstance(v, (list, tuple)):
        return [float(x) for x in v]
    return [float(v)]


def _at(v: Sequence[float], j: int) -> float:
    return v[j] if len(v) > 1 else v[0]


def _check_trajectory(src: Source, key: str, entry: Any, allow_exercise: bool = True) -> None:
    if not isinstance(entry, dict):
        raise src.error(key, 'must be a mapping {kind, params}')
    valid = ('kind', 'params', 'exercise', 'description') if allow_exercise else (
        'kind', 'params', 'description')
    for k in entry:
        if k not in valid:
            raise src.error(f'{key}.{k}', f'unknown key; valid: {", ".join(valid)}')
    kind = entry.get('kind')
    if 'exercise' in entry and allow_exercise and 'kind' not in entry:
        pass
    elif kind not in TRAJECTORY_KINDS:
        raise src.error(f'{key}.kind', f'unknown trajectory kind {kind!r}; valid: '
                        f'{", ".join(TRAJECTORY_KINDS)}')
    params = entry.get('params', {})
    if params is not None and not isinstance(params, dict):
        raise src.error(f'{key}.params', 'must be a mapping')


# --------------------------------------------------------------------------------------------
# Protocols
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Condition:
    name: str
    variables: Mapping[str, Any]
    overrides: Mapping[str, Any]


@dataclass(frozen=True)
class Expectation:
    assertion: assertions.Assertion
    for_each: str | None = None
    why: str = ''


@dataclass(frozen=True)
class TrialPlan:
    """One trial to run: who, which condition, and the fully resolved configuration."""

    index: int
    condition: str
    variables: Mapping[str, Any]
    subject: str
    subject_index: int
    patient_seed: int
    repetition: int
    config: Mapping[str, Any]
    #: Which virtual subject of the population the sim draws (-1: a population of one is
    #: the profile itself, exactly as written) and the population's seed.
    population_subject: int = -1
    population_seed: int = 0

    @property
    def label(self) -> str:
        return f'{self.index:03d}-{_slug(self.condition)}-{self.subject}-r{self.repetition}'

    @property
    def duration(self) -> float:
        return float(self.config['trials']['duration'])

    def subject_traits(self) -> dict[str, Any]:
        """How this trial's virtual subject differs from the profile (empty: the profile)."""
        if self.population_subject < 0:
            return {}
        from rehab_sim.core.patient import load_profile, subject, trait_changes  # noqa: PLC0415
        pat = self.config['patient']
        base = load_profile(str(pat['profile']), pat.get('overrides') or None)
        return trait_changes(base, subject(base, self.population_subject, self.population_seed))


def _slug(text: str) -> str:
    return ''.join(c if c.isalnum() or c in '-_' else '_' for c in text) or 'c'


@dataclass(frozen=True)
class Protocol:
    """A validated protocol, ``short`` applied or not."""

    id: str
    path: str
    short: bool
    data: Mapping[str, Any]           # the exact configuration (after short, before conditions)
    robot: RobotConfig
    conditions: tuple[Condition, ...]
    expectations: tuple[Expectation, ...]
    trials: tuple[TrialPlan, ...]

    @property
    def title(self) -> str:
        return str(self.data.get('title', ''))

    @property
    def seed(self) -> Mapping[str, Any]:
        return dict(self.data.get('seed') or {})

    @property
    def constants(self) -> dict[str, float]:
        return {str(k): float(v) for k, v in (self.data.get('constants') or {}).items()}

    def total_sim_time(self) -> float:
        return sum(t.duration for t in self.trials)


def load_protocol(name_or_path: str | Path, *, short: bool = False,
                  subjects: int | None = None, patient: str | None = None,
                  robots: Mapping[str, RobotConfig] | None = None) -> Protocol:
    """Load, validate and expand a protocol (by id or path).

    ``short`` applies the file's ``short`` overrides; ``subjects`` / ``patient`` override the
    population size / profile (the command line's ``--subjects`` / ``--patient``).
    """
    path = protocol_path(name_or_path)
    if not path.is_file():
        raise ConfigError(f'no such protocol; known: {", ".join(list_protocols())}', str(path))
    src = load_yaml(path)
    if not isinstance(src.data, dict):
        raise src.error('', 'a protocol must be a mapping')
    raw: dict[str, Any] = src.data
    for k in raw:
        if k not in TOP_KEYS:
            raise src.error(str(k), f'unknown key; valid: {", ".join(TOP_KEYS)}')
    for req in ('id', 'robot', 'controller', 'trajectory', 'patient', 'trials', 'expect',
                'seed'):
        if req not in raw:
            raise ConfigError(f'missing (required: {TOP_KEYS[req]})', src.path, req, 1)
    if raw['id'] != path.stem:
        raise src.error('id', f'{raw["id"]!r} must equal the file name {path.stem!r}')
    short_over = raw.get('short') or {}
    if not isinstance(short_over, dict):
        raise src.error('short', 'must be a mapping of dotted keys to values')
    data = {k: v for k, v in raw.items() if k != 'short'}
    if short:
        for k in short_over:
            if str(k).split('.')[0] not in TOP_KEYS or str(k).split('.')[0] == 'short':
                raise src.error(f'short.{k}', 'overrides an unknown top-level key')
        data = apply_overrides(data, short_over)
    if subjects is not None:
        data = apply_overrides(data, {'patient.subjects': int(subjects)})
    if patient is not None:
        data = apply_overrides(data, {'patient.profile': patient})
    robots = robots if robots is not None else load_robots()
    data = _normalise(src, data, robots)
    robot = robots[data['robot']]
    conditions = _conditions(src, data)
    expectations = _expectations(src, data, conditions)
    trials = _expand(src, data, conditions, robots)
    return Protocol(str(raw['id']), str(path), short, data, robot, conditions, expectations,
                    tuple(trials))


def _normalise(src: Source, data: dict[str, Any], robots: Mapping[str, RobotConfig]
               ) -> dict[str, Any]:
    """Validate every section and fill defaults; returns the resolved configuration."""
    out = copy.deepcopy(data)
    robot = out['robot']
    if robot not in robots:
        raise src.error('robot', f'unknown robot {robot!r}; config/robots.yaml has: '
                        f'{", ".join(sorted(robots))}')
    seed = out['seed']
    if not isinstance(seed, dict) or 'document' not in seed or 'section' not in seed:
        raise src.error('seed', 'must be a mapping with document (e.g. "000") and section')
    mode = out.get('mode', 'active_assist')
    if mode not in MODE_NAMES:
        raise src.error('mode', f'unknown mode {mode!r}; valid: {", ".join(MODE_NAMES)}')
    out['mode'] = mode
    ctrl = out['controller']
    if not isinstance(ctrl, dict):
        raise src.error('controller', 'must be a mapping {name, gains, design}')
    for k in ctrl:
        if k not in ('name', 'gains', 'design', 'modes', 'params'):
            raise src.error(f'controller.{k}', 'unknown key; valid: name, gains, design, '
                            'modes, params')
    for k in ('modes', 'params'):
        if not isinstance(ctrl.get(k) or {}, dict):
            raise src.error(f'controller.{k}', 'must be a mapping')
    name = ctrl.get('name', robots[robot].default_controller)
    _check_controller_name(src, 'controller.name', name)
    gains = ctrl.get('gains') or {}
    if not isinstance(gains, dict):
        raise src.error('controller.gains', 'must be a mapping')
    if name == robots[robot].default_controller:
        gains = {**robots[robot].gains, **gains}
    out['controller'] = {'name': name,
                         'gains': _resolve_gains(src, 'controller', name, dict(gains),
                                                 ctrl.get('design') or {}),
                         'design': ctrl.get('design') or {},
                         'modes': ctrl.get('modes') or {}, 'params': ctrl.get('params') or {}}
    traj = out['trajectory']
    _check_trajectory(src, 'trajectory', traj)
    if 'exercise' in traj:
        ex_src, exercises = load_exercises()
        ex = traj['exercise']
        if ex not in exercises:
            raise src.error('trajectory.exercise', f'unknown exercise {ex!r}; '
                            f'config/exercises.yaml has: {", ".join(sorted(exercises))}')
        merged = copy.deepcopy(exercises[ex])
        merged['params'] = {**(merged.get('params') or {}), **(traj.get('params') or {})}
        merged['exercise'] = ex
        out['trajectory'] = merged
    out['trajectory'].setdefault('params', {})
    pat = out['patient']
    if not isinstance(pat, dict):
        raise src.error('patient', 'must be a mapping {profile, subjects, seed, overrides}')
    for k in pat:
        if k not in ('profile', 'subjects', 'seed', 'overrides'):
            raise src.error(f'patient.{k}', 'unknown key; valid: profile, subjects, seed, '
                            'overrides')
    profile = pat.get('profile')
    from rehab_sim.core.patient import PatientError, list_profiles, load_profile  # noqa: PLC0415
    if profile not in list_profiles():
        raise src.error('patient.profile', f'unknown patient profile {profile!r}; valid: '
                        f'{", ".join(list_profiles())}')
    try:
        load_profile(str(profile), pat.get('overrides') or None)
    except PatientError as exc:
        key = f'patient.overrides.{exc.field_name}' if exc.field_name else 'patient'
        raise src.error(key, str(exc)) from exc
    pat['subjects'] = int(_number(src, 'patient.subjects', pat.get('subjects', 1), 1, 1000,
                                  integer=True))
    pat['seed'] = int(_number(src, 'patient.seed', pat.get('seed', 0), 0, 2**31, integer=True))
    pat.setdefault('overrides', {})
    for section in ('sim', 'supervisor', 'metrics', 'recorder', 'constants'):
        val = out.get(section, {}) or {}
        if not isinstance(val, dict):
            raise src.error(section, 'must be a mapping')
        out[section] = val
    for k, v in out['constants'].items():
        _number(src, f'constants.{k}', v, -1e12, 1e12)
    tr = out['trials']
    if not isinstance(tr, dict):
        raise src.error('trials', 'must be a mapping {duration, conditions, repetitions}')
    for k in tr:
        if k not in ('duration', 'conditions', 'repetitions', 'timeout_factor', 'settle'):
            raise src.error(f'trials.{k}', 'unknown key; valid: duration, conditions, '
                            'repetitions, timeout_factor, settle')
    tr['duration'] = _number(src, 'trials.duration', tr.get('duration'), 0.01, 1e5)
    tr['repetitions'] = int(_number(src, 'trials.repetitions', tr.get('repetitions', 1), 1,
                                    1000, integer=True))
    tr['timeout_factor'] = _number(src, 'trials.timeout_factor', tr.get('timeout_factor', 20.0),
                                   1.0, 1000.0)
    tr['settle'] = _number(src, 'trials.settle', tr.get('settle', 0.5), 0.0, 60.0)
    tr.setdefault('conditions', [{'name': 'default'}])
    return out


def _conditions(src: Source, data: Mapping[str, Any]) -> tuple[Condition, ...]:
    conds = data['trials']['conditions']
    if not isinstance(conds, list) or not conds:
        raise src.error('trials.conditions', 'must be a non-empty list of conditions')
    out: list[Condition] = []
    names: set[str] = set()
    for i, c in enumerate(conds):
        key = f'trials.conditions[{i}]'
        if not isinstance(c, dict):
            raise src.error(key, 'must be a mapping {name, vars, set}')
        for k in c:
            if k not in ('name', 'vars', 'set'):
                raise src.error(f'{key}.{k}', 'unknown key; valid: name, vars, set')
        name = str(c.get('name', f'c{i}'))
        if name in names:
            raise src.error(f'{key}.name', f'duplicate condition name {name!r}')
        names.add(name)
        variables = c.get('vars') or {}
        over = c.get('set') or {}
        if not isinstance(variables, dict) or not isinstance(over, dict):
            raise src.error(key, 'vars and set must be mappings')
        for k in over:
            top = str(k).split('.')[0]
            per_trial = str(k) in ('trials.duration', 'trials.settle', 'trials.timeout_factor')
            if top not in TOP_KEYS or (top in ('id', 'short', 'expect', 'trials', 'seed')
                                       and not per_trial):
                raise src.error(f'{key}.set.{k}', 'cannot override this key in a condition')
        out.append(Condition(name, dict(variables), dict(over)))
    return tuple(out)


def _expectations(src: Source, data: Mapping[str, Any], conditions: Sequence[Condition]
                  ) -> tuple[Expectation, ...]:
    exp = data['expect']
    if not isinstance(exp, list) or not exp:
        raise src.error('expect', 'must be a non-empty list of assertions')
    var_names = {k for c in conditions for k in c.variables}
    out: list[Expectation] = []
    for i, e in enumerate(exp):
        key = f'expect[{i}]'
        why = ''
        for_each = None
        if isinstance(e, dict):
            for k in e:
                if k not in ('check', 'for_each', 'why'):
                    raise src.error(f'{key}.{k}', 'unknown key; valid: check, for_each, why')
            text = e.get('check')
            for_each = e.get('for_each')
            why = str(e.get('why', ''))
            if for_each is not None and for_each not in (*var_names, 'condition', 'subject'):
                raise src.error(f'{key}.for_each', f'{for_each!r} is not a condition variable '
                                f'(have: {", ".join(sorted(var_names)) or "none"}) nor '
                                'condition / subject')
        else:
            text = e
        try:
            a = assertions.parse(str(text) if text is not None else '')
        except AssertionSyntaxError as exc:
            raise src.error(key, str(exc)) from exc
        for k in a.selector_keys():
            if k not in var_names and k not in assertions.SELECTOR_BUILTINS:
                raise src.error(key, f'selector key {k!r} is not a condition variable (have: '
                                f'{", ".join(sorted(var_names)) or "none"})')
        out.append(Expectation(a, for_each, why))
    return tuple(out)


def _expand(src: Source, data: Mapping[str, Any], conditions: Sequence[Condition],
            robots: Mapping[str, RobotConfig]) -> list[TrialPlan]:
    trials: list[TrialPlan] = []
    pat = data['patient']
    reps = data['trials']['repetitions']
    for ci, cond in enumerate(conditions):
        cfg = apply_overrides(data, cond.overrides) if cond.overrides else copy.deepcopy(
            dict(data))
        if cond.overrides:
            # Re-validate what the condition changed (its keys point at the condition).
            ckey = f'trials.conditions[{ci}].set'
            try:
                cfg = _normalise(src, cfg, robots)
            except ConfigError as exc:
                raise src.error(ckey, f'{exc.key}: {exc.reason}') from exc
        n_subjects = int(get_path(cfg, 'patient.subjects', pat['subjects']))
        base_seed = int(cfg['patient']['seed'])
        for s in range(n_subjects):
            subject = f'{cfg["patient"]["profile"]}-s{s:02d}'
            try:
                check_pseudonym(subject)
            except PseudonymError as exc:
                raise src.error('patient.profile', f'the subject ids are built from the '
                                f'profile name and must be pseudonyms: {exc}') from None
            for r in range(reps):
                # One noise seed per subject and repetition (base + s + n r), shared across
                # conditions: a paired design, the same person with the same noise.
                seed = base_seed + s + n_subjects * r
                trials.append(TrialPlan(len(trials), cond.name, dict(cond.variables), subject,
                                        s, seed, r, cfg, s if n_subjects > 1 else -1,
                                        base_seed))
    return trials
