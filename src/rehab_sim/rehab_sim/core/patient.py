"""Virtual patient: the human limb's motor output, computed at physics rate inside the simulator.

ROS-free core (numpy in, numpy out, no clock, no logging). Time, seeds and the limb model come
in as arguments, so the same inputs always give bit-identical effort sequences.

Model (per joint, vectorised with numpy; all efforts in the joint's units, N*m or N)::

    tau_patient = tau_vol + tau_pas + tau_trem + tau_noise

    tau_vol  = C_ind @ ( w(x) * F(t) * S * sat_dir( g_dir * ( f_ff * tau_ff + tau_fb ) ) )
    tau_ff   = M q''_d + V q'_d + g(q) [+ C(q, q') q'_d]   internal model, seed 003 eq. 5.2-5.5
               + K_t (q - q_rest) + B_t q'_d               (the person's own tone is learned)
    tau_fb   = -K_p (q - q_d) - K_d (q' - q'_d)            stabilising PD, seed 003 eq. 5.2
    tau_pas  = -K_t (q - q_rest) - B_t q' + tau_spas      passive tone + spasticity
    tau_spas = sgn * ( B_fl max(-sgn q' - v_th, 0) - B_ex max(sgn q' - v_th, 0) )
    tau_trem = A sin(2 pi f_trem t + phi)                  phi seeded per joint
    tau_noise: n_k = a n_(k-1) + sqrt(1 - a^2) sigma w_k, a = exp(-2 pi f_c dt), w_k ~ N(0, 1)
               band-limited Gaussian motor noise of variance sigma^2 (seed 003 section 5.2.3:
               0.001 N*m^2), present only while the person acts voluntarily
    F(t)     = F_min + (1 - F_min) exp(-(t - t_0) / tau_F)                        fatigue
    S'       = -r_S rho (S - S_min) + (1 - rho) (1 - S) / tau_S                   slacking
    rho      = a / (a + |tau_vol|),  a = max(0, tau_robot * sign(u))  share of the drive the
               robot supplies in the direction the person is pushing

* ``q_d, q'_d, q''_d`` is the target the person *sees*: the commanded target delayed by the
  reaction delay (visuomotor delay; a ring buffer of targets).
* ``w(x)`` is the impairment weight, 0.1..1 over a region of the range of motion or of task
  space (seed 003 section 5.2.3: the unimpaired motor model multiplied by a weight that varies
  from 0.1 to 1 with hand position).
* ``g_dir`` blends a flexion and an extension gain by the direction of the desired motion with
  the ``0.5 (1 +- tanh(q'_d / v_0))`` switch of seed 003 eq. 3.7 (direction-specific impairment:
  stroke survivors are often much weaker in one direction, typically extension, seed 003 ch. 3).
  ``sat_dir`` limits the output to the isometric maximum of the flexors or extensors.
* ``F(t)``: fatigue, a first-order decline over the session (t_0 = first step after reset)
  to a floor; repeated effortful practice after stroke is limited by fatigue.
* ``S``: slacking, effort withdrawn while the robot does the work (seed 003 ch. 2: a robot
  that "takes over" makes the patient "slack"; Fig. 2.14: effort fell as assistance rose),
  recovering with ``slacking_recovery_time`` once the robot stops assisting.
* ``sgn`` is the flexion sign; spasticity resists stretch of the flexors (fast extension,
  the common post-stroke pattern) or of the extensors above a velocity threshold.
* ``C_ind`` leaks a fraction of each finger's force into its neighbour (poor individuation,
  seed 003 ch. 2, blocked notes; the middle finger individuates worse than the index).
* ``relaxed`` (seed 000 section 3.3, the subject asked not to follow) has no voluntary part.

Profile units. A profile is robot independent: joint-space quantities are stated for a
reference revolute joint (an elbow: N*m, rad, rad/s). Each joint converts them with the
``LimbModel``'s ``lever_arm`` r (m; a prismatic coordinate x = r*theta, so force = torque / r)
and ``effort_scale`` s (how strong the joint is relative to an elbow): effort x s/r,
stiffness and damping x s/r^2, velocity x r. Revolute joints use r = 1. Strength limits
(``strength`` x the limb's healthy isometric maximum) and the PD damping (from a damping ratio
on the limb's inertia) are computed in joint units directly.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

FloatArray = npt.NDArray[np.float64]

__all__ = [
    'JOINT_KINDS',
    'LimbModel',
    'PatientError',
    'PatientProfile',
    'VirtualPatient',
    'list_profiles',
    'load_profile',
    'population',
    'profiles_dir',
    'subject',
    'trait_changes',
]

JOINT_KINDS = ('revolute', 'prismatic')
IMPAIRMENT_SPACES = ('rom', 'task')


class PatientError(ValueError):
    """A patient profile or patient input is invalid; says which field and where."""

    def __init__(self, message: str, field_name: str | None = None) -> None:
        super().__init__(message)
        self.field_name = field_name


# --------------------------------------------------------------------------------------------
# Profile schema
# --------------------------------------------------------------------------------------------

def _p(default: Any, unit: str, doc: str, lo: float | None = None, hi: float | None = None,
       *, lo_open: bool = False, kind: str = 'float',
       choices: tuple[str, ...] = ()) -> Any:
    """A profile field with its unit, valid range and description in the metadata."""
    meta = {'unit': unit, 'doc': doc, 'lo': lo, 'hi': hi, 'lo_open': lo_open, 'kind': kind,
            'choices': choices}
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class PatientProfile:
    """One kind of subject, loaded from ``config/patients/<name>.yaml``.

    Defaults describe an unimpaired adult. Joint-space quantities are stated for a reference
    revolute joint (N*m, rad); see the module docstring for the per-joint conversion.
    """

    name: str = _p('unnamed', '-', 'profile name', kind='str')
    description: str = _p('', '-', 'free text shown in reports', kind='str')
    voluntary: bool = _p(True, '-', 'False: no voluntary effort at all (relaxed subject, '
                         'seed 000 section 3.3)', kind='bool')
    # strength -------------------------------------------------------------------------------
    strength: float = _p(1.0, 'fraction', 'isometric strength as a fraction of the healthy '
                         'maximum of the limb', 0.0, 2.0)
    isometric_max: tuple[float, ...] = _p((), 'N*m | N per joint', 'healthy isometric '
                                          'maximum per joint; empty: from the LimbModel',
                                          0.0, 1e4, lo_open=True, kind='floats')
    flexion_gain: float = _p(1.0, 'fraction', 'gain on the motor output while flexing and on '
                             'the flexor strength (direction-specific weakness)', 0.0, 1.5)
    extension_gain: float = _p(1.0, 'fraction', 'gain on the motor output while extending and '
                               'on the extensor strength', 0.0, 1.5)
    direction_blend_velocity: float = _p(0.0125, 'rad/s', 'velocity v_0 of the tanh(v/v_0) '
                                         'direction switch (seed 003 eq. 3.7 uses 1/80)',
                                         0.0, 10.0, lo_open=True)
    # impairment map (seed 003 section 5.2.3) -------------------------------------------------
    impairment_space: str = _p('rom', '-', "'rom': region per joint in fractions of the range "
                               "of motion; 'task': one region in the task space given by the "
                               "simulator's task_map", kind='str', choices=IMPAIRMENT_SPACES)
    impairment_centre: tuple[float, ...] = _p((), 'ROM fraction | m', 'centre of the impaired '
                                              'region (one value for all joints or one per '
                                              'joint / task coordinate); empty: no region',
                                              -10.0, 10.0, kind='floats')
    impairment_radius: float = _p(0.3, 'ROM fraction | m', 'radius where the weight is back '
                                  'to 1', 0.0, 10.0, lo_open=True)
    impairment_min_weight: float = _p(1.0, 'fraction', 'weight of the motor output at the '
                                      'centre of the region', 0.1, 1.0)
    impairment_taper: float = _p(0.5, 'fraction', 'outer fraction of the radius over which '
                                 'the weight rises (raised cosine) from min to 1', 0.0, 1.0)
    # passive tone and spasticity -------------------------------------------------------------
    tone_stiffness: float = _p(0.2, 'N*m/rad', 'passive stiffness about the rest posture',
                               0.0, 50.0)
    tone_damping: float = _p(0.02, 'N*m*s/rad', 'passive viscous damping', 0.0, 10.0)
    spasticity_flexors: float = _p(0.0, 'N*m*s/rad', 'velocity-dependent resistance of the '
                                   'flexors to being stretched (resists fast extension)',
                                   0.0, 50.0)
    spasticity_extensors: float = _p(0.0, 'N*m*s/rad', 'resistance of the extensors to being '
                                     'stretched (resists fast flexion)', 0.0, 50.0)
    spasticity_threshold: float = _p(0.5, 'rad/s', 'stretch velocity above which the '
                                     'spastic resistance starts (velocity threshold)',
                                     0.0, 20.0)
    # tremor and motor noise ------------------------------------------------------------------
    tremor_frequency: float = _p(9.0, 'Hz', 'tremor frequency (physiological 8-12 Hz, '
                                 'pathological 3-8 Hz)', 0.5, 25.0)
    tremor_amplitude: float = _p(0.003, 'N*m', 'tremor effort amplitude', 0.0, 5.0)
    noise_variance: float = _p(1e-5, '(N*m)^2', 'variance of the band-limited Gaussian motor '
                               'noise (seed 003: 0.001 for the impaired arm)', 0.0, 1.0)
    noise_bandwidth: float = _p(10.0, 'Hz', 'first-order cut-off of the motor noise',
                                0.0, 500.0, lo_open=True)
    # fatigue ---------------------------------------------------------------------------------
    fatigue_time_constant: float = _p(5400.0, 's', 'first-order decline of the motor output '
                                      'over the session (.inf: no fatigue)', 0.0, math.inf,
                                      lo_open=True)
    fatigue_floor: float = _p(0.9, 'fraction', 'output fraction left after a long session',
                              0.0, 1.0)
    # slacking --------------------------------------------------------------------------------
    slacking_rate: float = _p(0.0, '1/s', 'rate of effort withdrawal while the robot does all '
                              'the work (0: no slacking)', 0.0, 10.0)
    slacking_recovery_time: float = _p(10.0, 's', 'time constant of effort recovery when the '
                                       'robot stops assisting', 0.0, math.inf, lo_open=True)
    slacking_floor: float = _p(1.0, 'fraction', 'output fraction left when fully slacking',
                               0.0, 1.0)
    # motor control ---------------------------------------------------------------------------
    reaction_delay: float = _p(0.15, 's', 'delay of the target the person sees (visuomotor '
                               'reaction time)', 0.0, 1.0)
    feedback_stiffness: float = _p(10.0, 'N*m/rad', "stiffness K_p of the person's PD "
                                   'position feedback (active elbow stiffness of healthy '
                                   'adults: ~10-50 N*m/rad)', 0.0, 500.0, lo_open=True)
    feedback_damping_ratio: float = _p(0.8, '-', 'damping ratio of the PD loop on the limb '
                                       'inertia: K_d = 2 zeta sqrt(K_p I)', 0.0, 3.0,
                                       lo_open=True)
    kp: tuple[float, ...] = _p((), 'N*m/rad | N/m per joint', 'explicit proportional gains '
                               '(joint units): 1, n or n*n (row-major matrix) values; empty: '
                               'from feedback_stiffness', 0.0, 1e6, kind='floats')
    kd: tuple[float, ...] = _p((), 'N*m*s/rad | N*s/m per joint', 'explicit derivative gains '
                               '(joint units): 1, n or n*n values; empty: from '
                               'feedback_damping_ratio', 0.0, 1e5, kind='floats')
    feedforward_fraction: float = _p(0.95, 'fraction', 'how much of the limb dynamics the '
                                     'internal model predicts (seed 003 theta* vs theta)',
                                     0.0, 1.0)
    # finger individuation (FINGER robot only) ------------------------------------------------
    individuation_coupling: float = _p(0.05, 'fraction', "fraction of the index finger's "
                                       'voluntary force leaking into the middle finger',
                                       0.0, 0.9)
    middle_coupling_factor: float = _p(1.5, '-', 'middle-to-index leak relative to '
                                       'index-to-middle (seed 003 Fig. 2.15: the index '
                                       'individuates better)', 0.0, 3.0)

    def __post_init__(self) -> None:
        _validate(self)

    @classmethod
    def field_docs(cls) -> dict[str, str]:
        """Field name -> 'description [unit] (range)', for parameter descriptors and reports."""
        out: dict[str, str] = {}
        for f in fields(cls):
            m = f.metadata
            rng = '' if m['lo'] is None else f' ({m["lo"]}..{m["hi"]})'
            out[f.name] = f'{m["doc"]} [{m["unit"]}]{rng}'
        return out


_FIELDS = {f.name: f for f in fields(PatientProfile)}


def _validate(p: PatientProfile) -> None:
    """Check every field's type and range; raise PatientError naming the first bad field."""
    for name, f in _FIELDS.items():
        m = f.metadata
        v = getattr(p, name)
        kind = m['kind']
        if kind == 'str':
            if not isinstance(v, str):
                raise PatientError(f'field {name!r} must be a string, got {v!r}', name)
            if m['choices'] and v not in m['choices']:
                raise PatientError(f'field {name!r} = {v!r} is not one of {m["choices"]}', name)
            continue
        if kind == 'bool':
            if not isinstance(v, bool):
                raise PatientError(f'field {name!r} must be true or false, got {v!r}', name)
            continue
        values = v if kind == 'floats' else (v,)
        if kind == 'floats' and not isinstance(v, tuple):
            raise PatientError(f'field {name!r} must be a list of numbers, got {v!r}', name)
        for x in values:
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise PatientError(f'field {name!r} must be a number, got {x!r}', name)
            if math.isnan(x):
                raise PatientError(f'field {name!r} is NaN [{m["unit"]}]', name)
            lo, hi = m['lo'], m['hi']
            below = x <= lo if m['lo_open'] else x < lo
            if below or x > hi or (math.isinf(x) and not math.isinf(hi)):
                if name == 'strength' and x < 0:
                    what = 'negative strength'
                else:
                    what = 'out of range'
                bracket = '(' if m['lo_open'] else '['
                raise PatientError(
                    f'field {name!r} = {x!r}: {what}; valid {bracket}{lo}, {hi}] '
                    f'[{m["unit"]}]', name)


def _coerce(name: str, value: Any, source: str) -> Any:
    """YAML value -> the field's Python type (lists -> tuples, ints -> floats)."""
    kind = _FIELDS[name].metadata['kind']
    if kind == 'floats':
        if value is None:
            return ()
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return (float(value),)
        if not isinstance(value, (list, tuple)):
            raise PatientError(f'{source}: field {name!r} must be a list of numbers, '
                               f'got {value!r}', name)
        return tuple(float(x) if isinstance(x, int) and not isinstance(x, bool) else x
                     for x in value)
    if kind == 'float' and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------

def profiles_dir() -> Path:
    """Directory of the packaged profiles (``rehab_sim/config/patients``)."""
    return Path(__file__).resolve().parent.parent / 'config' / 'patients'


def list_profiles() -> list[str]:
    """Names of the packaged profiles, sorted."""
    return sorted(p.stem for p in profiles_dir().glob('*.yaml'))


def _read_mapping(path: Path, chain: tuple[Path, ...]) -> dict[str, Any]:
    """Read one profile file, resolving ``base:`` inheritance (cycles rejected)."""
    if path in chain:
        names = ' -> '.join(str(p) for p in (*chain, path))
        raise PatientError(f'{path}: profile inheritance cycle: {names}', 'base')
    try:
        with path.open(encoding='utf-8') as fh:
            data = yaml.safe_load(fh)
    except OSError as exc:
        raise PatientError(f'{path}: cannot read patient profile: {exc}') from exc
    except yaml.YAMLError as exc:
        raise PatientError(f'{path}: not valid YAML: {exc}') from exc
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise PatientError(f'{path}: a patient profile must be a mapping of fields')
    values: dict[str, Any] = {}
    base = data.pop('base', None)
    if base is not None:
        values.update(_read_mapping(_resolve_path(str(base), path.parent), (*chain, path)))
    for key, value in data.items():
        if key not in _FIELDS:
            raise PatientError(f'{path}: unknown key {key!r}; valid keys: '
                               f'{", ".join(_FIELDS)}', str(key))
        values[key] = _coerce(key, value, str(path))
        try:   # validate here so an error names the file that holds the bad value
            PatientProfile(**{key: values[key]})
        except PatientError as exc:
            raise PatientError(f'{path}: {exc}', exc.field_name) from exc
    return values


def _resolve_path(name_or_path: str | os.PathLike[str], relative_to: Path | None = None) -> Path:
    text = os.fspath(name_or_path)
    candidate = Path(text)
    if candidate.suffix in ('.yaml', '.yml') or os.sep in text or '/' in text:
        if not candidate.is_absolute() and relative_to is not None:
            candidate = relative_to / candidate
        if not candidate.is_file():
            raise PatientError(f'{candidate}: patient profile file not found')
        return candidate
    packaged = profiles_dir() / f'{text}.yaml'
    if not packaged.is_file():
        raise PatientError(f'unknown patient profile {text!r}; valid profiles: '
                           f'{", ".join(list_profiles())}', 'name')
    return packaged


def load_profile(name_or_path: str | os.PathLike[str],
                 overrides: Mapping[str, Any] | None = None) -> PatientProfile:
    """Load a packaged profile by name or a YAML file by path, then apply ``overrides``.

    A profile file is a mapping of ``PatientProfile`` fields; ``base: <name or path>`` inherits
    another profile first. ``name`` defaults to the file's stem.

    Raises:
        PatientError: unknown profile name (the message lists the valid ones), unknown key,
            NaN, negative strength or any out-of-range field (the message names the field and
            the file; ``err.field_name`` holds the field).
    """
    path = _resolve_path(name_or_path)
    values = _read_mapping(path, ())
    values.setdefault('name', path.stem)
    source = str(path)
    if overrides:
        for key, value in overrides.items():
            if key not in _FIELDS:
                raise PatientError(f'{source} (overrides): unknown key {key!r}; valid keys: '
                                   f'{", ".join(_FIELDS)}', str(key))
            values[key] = _coerce(key, value, f'{source} (overrides)')
        source = f'{source} (with overrides)'
    try:
        return PatientProfile(**values)
    except PatientError as exc:
        raise PatientError(f'{source}: {exc}', exc.field_name) from exc


# --------------------------------------------------------------------------------------------
# Population
# --------------------------------------------------------------------------------------------

# Between-subject coefficient of variation (log-normal) of multiplicative traits. Healthy
# isometric strength varies ~25 % between adults; gains, stiffness and delays less; tone,
# spasticity and tremor vary widely between patients of the same clinical grade.
_LOGNORMAL_SPREAD = {
    'strength': 0.25, 'flexion_gain': 0.08, 'extension_gain': 0.08,
    'tone_stiffness': 0.3, 'tone_damping': 0.3,
    'spasticity_flexors': 0.3, 'spasticity_extensors': 0.3, 'spasticity_threshold': 0.2,
    'tremor_amplitude': 0.3, 'noise_variance': 0.3,
    'fatigue_time_constant': 0.3, 'slacking_rate': 0.3, 'slacking_recovery_time': 0.2,
    'feedback_stiffness': 0.2, 'feedback_damping_ratio': 0.1, 'impairment_radius': 0.15,
}
# Additive spread (standard deviation, in the field's unit) of bounded traits.
_NORMAL_SPREAD = {
    'reaction_delay': 0.025, 'feedforward_fraction': 0.03, 'fatigue_floor': 0.04,
    'slacking_floor': 0.05, 'impairment_min_weight': 0.05, 'tremor_frequency': 0.5,
    'individuation_coupling': 0.03,
}


def population(profile: PatientProfile, n: int, seed: int) -> list[PatientProfile]:
    """``n`` distinct subjects spread around ``profile`` (seeded, deterministic).

    Multiplicative traits get a log-normal factor, bounded traits an additive normal
    deviation; every value is clipped into the field's valid range (and a fraction-valued
    trait that is exactly 1 in the profile, e.g. an impairment weight of 1 meaning "none",
    stays 1). Subject names are ``<profile>_s<index>``; ``voluntary`` is never changed.
    """
    if n < 0:
        raise PatientError(f'population size must be >= 0, got {n}', 'n')
    rng = np.random.default_rng(seed)
    out: list[PatientProfile] = []
    for i in range(n):
        changes: dict[str, Any] = {'name': f'{profile.name}_s{i:02d}'}
        for key, cv in _LOGNORMAL_SPREAD.items():
            base = float(getattr(profile, key))
            factor = float(np.exp(rng.normal(0.0, cv) - 0.5 * cv * cv))
            if base > 0.0 and math.isfinite(base):
                changes[key] = _clip_field(key, base * factor)
        for key, sd in _NORMAL_SPREAD.items():
            base = float(getattr(profile, key))
            dev = float(rng.normal(0.0, sd))
            if (key == 'impairment_min_weight' and base >= 1.0) or \
                    (key == 'reaction_delay' and base <= 0.0):
                continue
            if key == 'individuation_coupling' or key.endswith('floor'):
                dev = dev if base < 1.0 else 0.0
            changes[key] = _clip_field(key, base + dev)
        if profile.kp or profile.kd:   # explicit gain sets scale together (one factor)
            factor = float(np.exp(rng.normal(0.0, 0.15) - 0.5 * 0.15 ** 2))
            changes['kp'] = tuple(min(k * factor, 1e6) for k in profile.kp)
            changes['kd'] = tuple(min(k * math.sqrt(factor), 1e5) for k in profile.kd)
        if profile.impairment_centre and profile.impairment_space == 'rom':
            changes['impairment_centre'] = tuple(
                _clip_field('impairment_centre', c + float(rng.normal(0.0, 0.03)))
                for c in profile.impairment_centre)
        if profile.reaction_delay > 0.0:   # no human reacts faster than ~80 ms
            changes['reaction_delay'] = max(0.08, changes['reaction_delay'])
        out.append(replace(profile, **changes))
    return out


def subject(profile: PatientProfile, index: int, seed: int) -> PatientProfile:
    """Virtual subject ``index`` of the population drawn around ``profile`` with ``seed``.

    The same person as ``population(profile, n, seed)[index]`` for any ``n > index``: the
    draw is sequential, so a subject does not depend on how many others were drawn.
    """
    if index < 0:
        raise PatientError(f'subject index must be >= 0, got {index}', 'index')
    return population(profile, index + 1, seed)[index]


def trait_changes(base: PatientProfile, person: PatientProfile) -> dict[str, Any]:
    """The traits in which ``person`` differs from ``base`` (field -> value), name excluded."""
    out: dict[str, Any] = {}
    for f in fields(PatientProfile):
        if f.name == 'name':
            continue
        a, b = getattr(base, f.name), getattr(person, f.name)
        if a != b:
            out[f.name] = list(b) if isinstance(b, tuple) else b
    return out


def _clip_field(key: str, value: float) -> float:
    m = _FIELDS[key].metadata
    lo, hi = float(m['lo']), float(m['hi'])
    if m['lo_open']:
        lo = max(lo, 1e-6) if lo == 0.0 else math.nextafter(lo, math.inf)
    return min(max(value, lo), hi)


# --------------------------------------------------------------------------------------------
# Limb model
# --------------------------------------------------------------------------------------------

# Defaults of a limb the simulator does not describe: an adult forearm+hand about the elbow
# (inertia ~0.065 kg*m^2, elbow flexion MVC ~45 N*m, seed 000 ROM 0..2.09 rad) and a finger
# on FINGER's curl coordinate (seed 003: 0..0.114 m; finger flexion force ~30 N; effective
# curl radius ~6 cm; finger joints ~1/10 of an elbow's torque capacity).
_KIND_DEFAULTS: dict[str, dict[str, Any]] = {
    'revolute': {'inertia': 0.065, 'viscosity': 0.0, 'gravity': 0.0, 'gravity_phase': 0.0,
                 'isometric_max': 45.0, 'lever_arm': 1.0, 'effort_scale': 1.0,
                 'joint_range': (0.0, 2.09), 'rest_position': 0.0},
    'prismatic': {'inertia': 0.05, 'viscosity': 0.0, 'gravity': 0.0, 'gravity_phase': 0.0,
                  'isometric_max': 30.0, 'lever_arm': 0.06, 'effort_scale': 0.1,
                  'joint_range': (0.0, 0.114), 'rest_position': 0.0},
}


@dataclass(frozen=True)
class LimbModel:
    """The limb (with whatever the person feels attached) as the person's internal model knows it.

    Every per-joint tuple may be empty (use the joint kind's default), hold one value (all
    joints) or one value per joint. Units are the joint's: kg*m^2 | kg, N*m | N, rad | m.
    The internal model's feed-forward (seed 003 eq. 5.5) is
    ``M(q) q''_d + viscosity q'_d + gravity(q) [+ coriolis]`` with ``M = diag(inertia)``
    unless ``mass_matrix_fn`` is given, and ``gravity_i = gravity_i * sin(q_i + phase_i)``
    (the seed 000 elbow: ``G*l*sin(theta)``) unless ``gravity_fn`` is given. It may be
    approximate; the profile's ``feedforward_fraction`` scales it further.

    Attributes:
        inertia: diagonal of the mass matrix, kg*m^2 | kg (> 0); also sets the PD damping.
        viscosity: viscous coefficient the person compensates, N*m*s/rad | N*s/m.
        gravity: amplitude of the gravity load, N*m | N (seed 000 elbow: G*l = 0.225 N*m).
        gravity_phase: phase of the gravity load, rad (0: the load is zero at q = 0).
        isometric_max: healthy isometric maximum, N*m | N (a profile's ``isometric_max``
            overrides it; ``strength`` scales it).
        lever_arm: prismatic joints only, m: x = r * theta converts the profile's reference
            (elbow) units; revolute joints always use 1.
        effort_scale: strength of this joint relative to an elbow (dimensionless), applied to
            the profile's tone, spasticity, tremor, noise and feedback stiffness.
        joint_range: (min, max) per joint, rad | m: the range of motion the 'rom' impairment
            region is expressed in.
        rest_position: rest posture of the passive tone, rad | m.
        mass_matrix_fn: ``q -> M(q)`` (n x n) instead of ``diag(inertia)`` in the feed-forward.
        gravity_fn: ``q -> g(q)`` instead of the sine model.
        coriolis_fn: ``(q, q', v) -> C(q, q') v``; seed 003 eq. 5.3 uses v = q'_d.
    """

    inertia: tuple[float, ...] = ()
    viscosity: tuple[float, ...] = ()
    gravity: tuple[float, ...] = ()
    gravity_phase: tuple[float, ...] = ()
    isometric_max: tuple[float, ...] = ()
    lever_arm: tuple[float, ...] = ()
    effort_scale: tuple[float, ...] = ()
    joint_range: tuple[tuple[float, float], ...] = ()
    rest_position: tuple[float, ...] = ()
    mass_matrix_fn: Callable[[FloatArray], FloatArray] | None = None
    gravity_fn: Callable[[FloatArray], FloatArray] | None = None
    coriolis_fn: Callable[[FloatArray, FloatArray, FloatArray], FloatArray] | None = None


def _per_joint(name: str, value: Sequence[Any], kinds: Sequence[str], n: int) -> list[Any]:
    if len(value) == 0:
        return [_KIND_DEFAULTS[k][name] for k in kinds]
    if len(value) == 1:
        return [value[0]] * n
    if len(value) != n:
        raise PatientError(f'LimbModel.{name} has {len(value)} values for {n} joints', name)
    return list(value)


def _arr(name: str, value: Sequence[float], kinds: Sequence[str], n: int) -> FloatArray:
    a = np.asarray(_per_joint(name, value, kinds, n), dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise PatientError(f'LimbModel.{name} is not finite: {a}', name)
    return a


# --------------------------------------------------------------------------------------------
# The patient
# --------------------------------------------------------------------------------------------

class VirtualPatient:
    """Joint effort a (virtual) person produces, stepped at physics rate.

    Args:
        profile: the subject.
        n_joints: number of joints the person acts on.
        dt: step period, s (the reaction-delay buffer and the noise filter assume a fixed dt).
        seed: seed of the noise generator and tremor phases.
        joint_kind: 'revolute' or 'prismatic' per joint.
        flexion_sign: +1 where positive joint motion is flexion, -1 where it is extension.
        limb_model: what the person's internal model knows of the limb; None: kind defaults.
        task_map: ``q -> x`` for an impairment region in task space (seed 003: hand position).
        neighbour_coupled: apply the finger individuation coupling; None: automatically for
            two prismatic joints (FINGER: index, middle).

    Attributes (updated by ``step``, joint units):
        voluntary_effort: last voluntary part (ground truth of the person's effort).
        passive_effort: last passive part (tone + spasticity).
        involuntary_effort: last tremor + motor noise.
        effort: last total.
    """

    def __init__(self, profile: PatientProfile, n_joints: int, dt: float, seed: int,
                 joint_kind: Sequence[str], flexion_sign: Sequence[float],
                 limb_model: LimbModel | None = None,
                 task_map: Callable[[FloatArray], FloatArray] | None = None,
                 neighbour_coupled: bool | None = None) -> None:
        n = int(n_joints)
        if n < 1:
            raise PatientError(f'n_joints must be >= 1, got {n_joints}', 'n_joints')
        if not (math.isfinite(dt) and dt > 0.0):
            raise PatientError(f'dt must be a positive number of seconds, got {dt}', 'dt')
        kinds = list(joint_kind)
        if len(kinds) != n or any(k not in JOINT_KINDS for k in kinds):
            raise PatientError(f'joint_kind must list {n} of {JOINT_KINDS}, got {kinds}',
                               'joint_kind')
        sign = np.asarray(flexion_sign, dtype=np.float64)
        if sign.shape != (n,) or not np.all(np.abs(sign) == 1.0):
            raise PatientError(f'flexion_sign must be {n} values of +1/-1, got {flexion_sign}',
                               'flexion_sign')
        limb = limb_model if limb_model is not None else LimbModel()
        self.profile = profile
        self.n_joints = n
        self.dt = float(dt)
        self.seed = int(seed)
        self.joint_kind = tuple(kinds)
        self.limb_model = limb
        self._sign = sign
        self._task_map = task_map
        p = profile

        # Unit conversion reference joint -> this joint (see the module docstring).
        r = _arr('lever_arm', limb.lever_arm, kinds, n)
        r = np.where(np.asarray(kinds) == 'revolute', 1.0, r)
        s = _arr('effort_scale', limb.effort_scale, kinds, n)
        if np.any(r <= 0.0) or np.any(s <= 0.0):
            raise PatientError('LimbModel lever_arm and effort_scale must be > 0', 'lever_arm')
        eff = s / r
        stiff = s / (r * r)

        # Limb the internal model knows.
        self._inertia = _arr('inertia', limb.inertia, kinds, n)
        if np.any(self._inertia <= 0.0):
            raise PatientError('LimbModel.inertia must be > 0', 'inertia')
        self._viscosity = _arr('viscosity', limb.viscosity, kinds, n)
        self._gravity = _arr('gravity', limb.gravity, kinds, n)
        self._gravity_phase = _arr('gravity_phase', limb.gravity_phase, kinds, n)
        self._has_gravity = bool(np.any(self._gravity != 0.0)) or limb.gravity_fn is not None
        self._rest = _arr('rest_position', limb.rest_position, kinds, n)
        ranges = _per_joint('joint_range', limb.joint_range, kinds, n)
        lo = np.array([float(a) for a, _ in ranges])
        hi = np.array([float(b) for _, b in ranges])
        if not np.all(hi > lo):
            raise PatientError(f'LimbModel.joint_range must have max > min: {ranges}',
                               'joint_range')
        self._rom_lo, self._rom_span = lo, hi - lo

        # Strength: healthy isometric maximum x strength x direction gain (flexors, extensors).
        healthy = (np.asarray(p.isometric_max, dtype=np.float64) if p.isometric_max
                   else _arr('isometric_max', limb.isometric_max, kinds, n))
        if healthy.shape == (1,):
            healthy = np.full(n, healthy[0])
        if healthy.shape != (n,):
            raise PatientError(f'profile {p.name!r}: isometric_max has {healthy.size} values '
                               f'for {n} joints', 'isometric_max')
        self.healthy_isometric_max = healthy
        self.isometric_max_flexion = p.strength * p.flexion_gain * healthy
        self.isometric_max_extension = p.strength * p.extension_gain * healthy
        self._neg_max_extension = -self.isometric_max_extension
        self._ones = np.ones(n)

        # PD feedback of the person (seed 003 eq. 5.2), joint units.
        # Explicit gains may be a full n x n matrix (seed 003 Table 5.1: [[15, 6], [6, 15]]).
        self._kp = self._gains('kp', p.kp, p.feedback_stiffness * stiff)
        kp_diag = np.diag(self._kp) if self._kp.ndim == 2 else self._kp
        self._kd = self._gains('kd', p.kd, 2.0 * p.feedback_damping_ratio
                               * np.sqrt(kp_diag * self._inertia))
        self._full_gains = self._kp.ndim == 2 or self._kd.ndim == 2
        if self._full_gains:
            self._kp = self._kp if self._kp.ndim == 2 else np.diag(self._kp)
            self._kd = self._kd if self._kd.ndim == 2 else np.diag(self._kd)

        # Direction switch (seed 003 eq. 3.7) on the flexion-signed desired velocity.
        self._inv_v0 = 1.0 / (p.direction_blend_velocity * r)
        self._g_mid = 0.5 * (p.flexion_gain + p.extension_gain)
        self._g_half = 0.5 * (p.flexion_gain - p.extension_gain)

        # Impairment region.
        self._region = len(p.impairment_centre) > 0 and p.impairment_min_weight < 1.0
        if self._region:
            c = np.asarray(p.impairment_centre, dtype=np.float64)
            if p.impairment_space == 'task':
                if task_map is None:
                    raise PatientError(f'profile {p.name!r} has a task-space impairment '
                                       'region; pass task_map', 'impairment_space')
            elif c.size == 1:
                c = np.full(n, c[0])
            elif c.size != n:
                raise PatientError(f'profile {p.name!r}: impairment_centre has {c.size} '
                                   f'values for {n} joints', 'impairment_centre')
            self._centre = c
            self._core = (1.0 - p.impairment_taper) * p.impairment_radius
            self._inv_taper = 1.0 / max(p.impairment_taper * p.impairment_radius, 1e-12)

        # Passive tone and spasticity in joint units.
        self._k_tone = p.tone_stiffness * stiff
        self._b_tone = p.tone_damping * stiff
        self._b_spas_flexors = p.spasticity_flexors * stiff
        self._b_spas_extensors = p.spasticity_extensors * stiff
        self._v_spas = p.spasticity_threshold * r

        # Tremor and band-limited noise (first-order Gauss-Markov, stationary variance exact).
        self._tremor_amp = p.tremor_amplitude * eff
        self._tremor_w = 2.0 * math.pi * p.tremor_frequency
        a = math.exp(-2.0 * math.pi * p.noise_bandwidth * self.dt)
        self._noise_a = a
        self._noise_b = math.sqrt(max(1.0 - a * a, 0.0)) * math.sqrt(p.noise_variance) * eff

        # Finger individuation: column j = where finger j's force goes.
        if neighbour_coupled is None:
            neighbour_coupled = n == 2 and all(k == 'prismatic' for k in kinds)
        self._coupled = bool(neighbour_coupled) and n == 2 and p.individuation_coupling > 0.0
        c_im = p.individuation_coupling
        c_mi = min(p.individuation_coupling * p.middle_coupling_factor, 0.95)
        self.coupling_matrix = np.array([[1.0, c_mi], [c_im, 1.0]]) if self._coupled \
            else np.eye(n)

        # Ring buffer of targets for the reaction delay.
        self._delay_steps = int(round(p.reaction_delay / self.dt))
        self._buf_len = self._delay_steps + 1
        self._buf = np.zeros((3, self._buf_len, n))

        self._inv_recovery = 1.0 / p.slacking_recovery_time
        self._eps = 1e-9 * healthy
        self.reset()

    def _gains(self, name: str, explicit: tuple[float, ...], derived: FloatArray) -> FloatArray:
        if not explicit:
            return derived
        g = np.asarray(explicit, dtype=np.float64)
        n = self.n_joints
        if g.size == 1:
            return np.full(n, g[0])
        if g.size == n:
            return g
        if g.size == n * n and n > 1:
            return g.reshape(n, n)
        raise PatientError(f'profile {self.profile.name!r}: {name} has {g.size} values for '
                           f'{n} joints (give 1, {n} or {n * n} row-major)', name)

    def reset(self) -> None:
        """Start a new session: fresh generator (same seed), no fatigue, no slacking."""
        n = self.n_joints
        self._rng = np.random.default_rng(self.seed)
        self._tremor_phase = self._rng.uniform(0.0, 2.0 * math.pi, n)
        self._noise = np.zeros(n)
        self._noise_on = True
        self._k = 0
        self._t0: float | None = None
        self.slacking = np.ones(n)
        self.fatigue = 1.0
        self.impairment_weight = np.ones(n)
        self.voluntary_effort = np.zeros(n)
        self.passive_effort = np.zeros(n)
        self.involuntary_effort = np.zeros(n)
        self.effort = np.zeros(n)

    def hold_noise(self) -> None:
        """Motor noise off (zero) until :meth:`restart_noise`."""
        self._noise_on = False
        self._noise = np.zeros(self.n_joints)

    def restart_noise(self, elapsed_steps: int = 0) -> None:
        """Restart the motor noise as if it had been reset ``elapsed_steps`` steps ago.

        Lets the conditions of a comparison see the same noise from the exercise start
        (seed 003's inertial vs non-inertial runs), whatever the idle time before it: the
        generator is seeded again and the band-limited noise advanced by the steps that
        have passed since that start (the caller learns of it a few ticks late).
        Tremor, fatigue and slacking are left alone.
        """
        if elapsed_steps < 0:
            raise PatientError(f'elapsed_steps must be >= 0, got {elapsed_steps}',
                               'elapsed_steps')
        self._rng = np.random.default_rng([self.seed, 1])
        self._noise = np.zeros(self.n_joints)
        self._noise_on = True
        if self.profile.voluntary:   # step() draws the noise only for a voluntary person
            for _ in range(elapsed_steps):
                self._noise = self._noise_a * self._noise + self._noise_b * \
                    self._rng.standard_normal(self.n_joints)

    def _weight(self, q: FloatArray) -> FloatArray:
        """Impairment weight w(x) in [min_weight, 1] (seed 003 section 5.2.3)."""
        p = self.profile
        if self._task_map is not None and p.impairment_space == 'task':
            x = np.asarray(self._task_map(q), dtype=np.float64)
            d: FloatArray | float = float(np.linalg.norm(x - self._centre))
        else:
            d = np.abs((q - self._rom_lo) / self._rom_span - self._centre)
        u = np.minimum(np.maximum((d - self._core) * self._inv_taper, 0.0), 1.0)
        w = p.impairment_min_weight + (1.0 - p.impairment_min_weight) * 0.5 * (
            1.0 - np.cos(math.pi * u))
        return w * self._ones

    def step(self, t: float, position: FloatArray, velocity: FloatArray,
             target_position: FloatArray, target_velocity: FloatArray,
             target_acceleration: FloatArray, robot_effort: FloatArray) -> FloatArray:
        """Advance one step and return the joint effort the person produces, N*m | N.

        Args:
            t: session time, s (fatigue counts from the first step after ``reset``).
            position, velocity: joint state, rad | m and rad/s | m/s.
            target_position, target_velocity, target_acceleration: the target shown now; the
                person reacts to it ``reaction_delay`` later.
            robot_effort: effort the robot applies on the joints now (for slacking), N*m | N.

        Raises:
            PatientError: if the result is not finite (NaN or inf in the inputs).
        """
        p = self.profile
        q, qd = position, velocity
        # Reaction delay: write the newest target, read the one from delay_steps ago.
        buf = self._buf
        if self._k == 0:
            buf[0, :], buf[1, :], buf[2, :] = target_position, target_velocity, \
                target_acceleration
            self._t0 = t
        head = self._k % self._buf_len
        buf[0, head], buf[1, head], buf[2, head] = target_position, target_velocity, \
            target_acceleration
        tail = (self._k + 1) % self._buf_len
        q_d, qd_d, qdd_d = buf[0, tail], buf[1, tail], buf[2, tail]
        self._k += 1

        # Passive tone about the rest posture plus direction-aware spasticity.
        sq = self._sign * qd  # > 0 while flexing (stretches the extensors)
        spas = (self._b_spas_flexors * np.maximum(-sq - self._v_spas, 0.0)
                - self._b_spas_extensors * np.maximum(sq - self._v_spas, 0.0))
        passive = -self._k_tone * (q - self._rest) - self._b_tone * qd + self._sign * spas

        tremor = self._tremor_amp * np.sin(self._tremor_w * t + self._tremor_phase)
        if p.voluntary:
            if self._noise_on:
                self._noise = self._noise_a * self._noise + self._noise_b * \
                    self._rng.standard_normal(self.n_joints)
            involuntary = tremor + self._noise
            voluntary = self._voluntary(t, q, qd, q_d, qd_d, qdd_d, robot_effort)
        else:
            involuntary = tremor
            voluntary = np.zeros(self.n_joints)

        total = voluntary + passive + involuntary
        if not math.isfinite(float(total.sum())):  # cheaper than all(isfinite) at 1 kHz
            raise PatientError(f'virtual patient effort is not finite at t = {t} s '
                               '(NaN or inf in the state, target or robot effort)', 'step')
        self.voluntary_effort = voluntary
        self.passive_effort = passive
        self.involuntary_effort = involuntary
        self.effort = total
        return total

    def _voluntary(self, t: float, q: FloatArray, qd: FloatArray, q_d: FloatArray,
                   qd_d: FloatArray, qdd_d: FloatArray, robot_effort: FloatArray) -> FloatArray:
        p = self.profile
        limb = self.limb_model
        # Internal model feed-forward (seed 003 eq. 5.2/5.5), limited by feedforward_fraction.
        if limb.mass_matrix_fn is not None:
            ff = np.asarray(limb.mass_matrix_fn(q), dtype=np.float64) @ qdd_d
        else:
            ff = self._inertia * qdd_d
        ff = ff + self._viscosity * qd_d
        if limb.gravity_fn is not None:
            ff = ff + np.asarray(limb.gravity_fn(q), dtype=np.float64)
        elif self._has_gravity:
            ff = ff + self._gravity * np.sin(q + self._gravity_phase)
        if limb.coriolis_fn is not None:
            ff = ff + np.asarray(limb.coriolis_fn(q, qd, qd_d), dtype=np.float64)
        # The person's own passive tone is part of the limb's force field G(x, x') that the
        # internal model has learned (seed 003 eq. 5.1-5.2); the reflex (spastic) part is not.
        ff = ff + self._k_tone * (q - self._rest) + self._b_tone * qd_d
        # PD feedback on the delayed target, then the direction-specific gain.
        if self._full_gains:
            fb = -(self._kp @ (q - q_d)) - self._kd @ (qd - qd_d)
        else:
            fb = -self._kp * (q - q_d) - self._kd * (qd - qd_d)
        u = p.feedforward_fraction * ff + fb
        u = u * (self._g_mid + self._g_half * np.tanh(self._sign * qd_d * self._inv_v0))
        # Strength limit of the flexors (positive flexion-signed effort) or extensors.
        u = self._sign * np.minimum(np.maximum(self._sign * u, self._neg_max_extension),
                                    self.isometric_max_flexion)

        # Slacking: the share of the drive the robot supplies in the person's direction.
        assist = np.maximum(robot_effort * np.sign(u), 0.0)
        share = assist / (assist + np.abs(self.voluntary_effort) + self._eps)
        # Exact step of the linear ODE over dt (stays within [floor, 1] for any dt).
        drop = p.slacking_rate * share
        rise = (1.0 - share) * self._inv_recovery
        rate = drop + rise
        settle = np.divide(drop * p.slacking_floor + rise, rate, out=self.slacking.copy(),
                           where=rate > 0.0)
        s = settle + (self.slacking - settle) * np.exp(-rate * self.dt)
        self.slacking = s

        # Fatigue: first-order decline from the session start down to the floor.
        t0 = t if self._t0 is None else self._t0
        self.fatigue = p.fatigue_floor + (1.0 - p.fatigue_floor) * math.exp(
            -max(t - t0, 0.0) / p.fatigue_time_constant)

        if self._region:
            self.impairment_weight = self._weight(q)
            u = self.impairment_weight * u
        v = (self.fatigue * s) * u
        if self._coupled:
            v = self.coupling_matrix @ v
        return v

    @property
    def delay_steps(self) -> int:
        """Reaction delay in whole steps of ``dt``."""
        return self._delay_steps

    @property
    def gains(self) -> tuple[FloatArray, FloatArray]:
        """The person's PD gains (K_p, K_d) in joint units (vectors, or n x n matrices)."""
        return self._kp.copy(), self._kd.copy()

