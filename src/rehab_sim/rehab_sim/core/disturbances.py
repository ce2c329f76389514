"""Disturbance efforts injected by the simulator on top of the actuators (sim only).

ROS-free: numpy in, numpy out, time as an argument. Every disturbance is a function of the
sim time t (s since reset) and the joint state, returning an additive joint effort (N*m | N)
for one joint. A :class:`DisturbanceSet` sums them with the held efforts that arrive on the
``disturbance`` topic.

Kinds (``type`` in a spec entry; times in s, efforts in the joint's units):

* ``ramp_hold_ramp`` (seed 004 sec. 4.4, SPEC 2.7): 0 -> ``max`` linearly in ``ramp``,
  held for ``hold``, back to 0 in ``ramp``, starting at ``start``. Paper: ramp 1 s,
  hold 1 s, max 1 / 4 / 7 / 10 N*m at the ankle.
* ``sinusoid`` (SPEC 2.2): ``amplitude * sin(2 pi frequency (t - start) + phase)`` from
  ``start`` to ``end``. Seed 002 puts its 2 Hz disturbance on the *reference input* of the
  position loop, which is a controller-side signal; the simulator offers the additive torque
  form for robustness experiments.
* ``impulse`` (seed 004 sec. 4.5, an impact at the foot): a rectangular pulse of
  ``magnitude`` for ``duration`` from ``start``.
* ``viscous`` (seed 003 sec. 3.3.5, SPEC 2.5): ``-coefficient * q'`` while the joint moves in
  ``direction`` (``flexion``, ``extension`` or ``both``; flexion is the sign of the joint's
  flexion_sign), from ``start`` until ``end`` (the field is switched off at ``end``;
  paper: C = 1 N*s/m, removed at 40 s).
* ``constant``: ``effort`` from ``start`` to ``end``.

Clock. By default the schedule runs on the sim time. :meth:`DisturbanceSet.wait_for_origin`
makes it wait instead: no scheduled effort until :meth:`DisturbanceSet.set_origin` names
the sim time that is schedule time 0 (the simulator node does so when the supervisor first
reports RUNNING, so ``start`` is measured from the start of the exercise, not from the
idle ticks before it). Held efforts do not depend on the clock.

A spec is a list of mappings, e.g. (YAML)::

    - {type: ramp_hold_ramp, joint: ankle, max: 10.0, start: 1.0, ramp: 1.0, hold: 1.0}
    - {type: viscous, joint: index, coefficient: 1.0, direction: flexion, end: 40.0}
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

FloatArray = npt.NDArray[np.float64]

__all__ = [
    'Disturbance',
    'DisturbanceError',
    'DisturbanceSet',
    'parse_disturbances',
]

KINDS = ('ramp_hold_ramp', 'sinusoid', 'impulse', 'viscous', 'constant')
DIRECTIONS = ('flexion', 'extension', 'both')


class DisturbanceError(ValueError):
    """A disturbance spec that cannot be used; names the entry and the field."""


@dataclass(frozen=True)
class Disturbance:
    """One disturbance on one joint (see the module docstring for the kinds).

    Attributes:
        kind: one of KINDS. joint: index of the joint it acts on.
        magnitude: max (ramp_hold_ramp), amplitude (sinusoid), magnitude (impulse),
            coefficient (viscous, N*m*s/rad | N*s/m) or effort (constant).
        start, end: active window, s (end = inf: never switched off).
        ramp, hold: ramp and hold times of ramp_hold_ramp, s; duration of impulse is hold.
        frequency, phase: sinusoid, Hz and rad.
        direction: viscous field direction sign: +1 flexion, -1 extension, 0 both (already
            multiplied by the joint's flexion sign: +1 acts while q' > 0).
    """

    kind: str
    joint: int
    magnitude: float
    start: float = 0.0
    end: float = math.inf
    ramp: float = 1.0
    hold: float = 1.0
    frequency: float = 0.0
    phase: float = 0.0
    direction: float = 0.0

    def effort(self, t: float, velocity: float) -> float:
        """Effort on the joint at sim time t (s) with joint velocity ``velocity``."""
        if t < self.start or t >= self.end:
            return 0.0
        tau = t - self.start
        if self.kind == 'ramp_hold_ramp':
            if tau < self.ramp:
                return self.magnitude * tau / self.ramp
            if tau < self.ramp + self.hold:
                return self.magnitude
            if tau < 2.0 * self.ramp + self.hold:
                return self.magnitude * (2.0 * self.ramp + self.hold - tau) / self.ramp
            return 0.0
        if self.kind == 'sinusoid':
            return self.magnitude * math.sin(2.0 * math.pi * self.frequency * tau + self.phase)
        if self.kind == 'impulse':
            return self.magnitude if tau < self.hold else 0.0
        if self.kind == 'viscous':
            if self.direction == 0.0 or velocity * self.direction > 0.0:
                return -self.magnitude * velocity
            return 0.0
        return self.magnitude  # constant


def _num(entry: Mapping[str, Any], key: str, where: str, default: float | None = None,
         positive: bool = False) -> float:
    if key not in entry:
        if default is None:
            raise DisturbanceError(f'{where}: missing field {key!r}')
        return default
    try:
        value = float(entry[key])
    except (TypeError, ValueError):
        raise DisturbanceError(f'{where}: field {key!r} = {entry[key]!r} is not a number'
                               ) from None
    if math.isnan(value) or (math.isinf(value) and key != 'end'):
        raise DisturbanceError(f'{where}: field {key!r} must be finite, got {value}')
    if positive and not value > 0.0:
        raise DisturbanceError(f'{where}: field {key!r} must be > 0, got {value}')
    return value


_FIELDS = {
    'ramp_hold_ramp': {'max', 'ramp', 'hold'},
    'sinusoid': {'amplitude', 'frequency', 'phase'},
    'impulse': {'magnitude', 'duration'},
    'viscous': {'coefficient', 'direction'},
    'constant': {'effort'},
}


def parse_disturbances(spec: str | Sequence[Mapping[str, Any]] | None,
                       joint_names: Sequence[str],
                       flexion_sign: Sequence[float]) -> tuple[Disturbance, ...]:
    """Parse a spec (YAML/JSON text or a list of mappings) into disturbances.

    Raises:
        DisturbanceError: unknown kind, joint or field, or a bad value; says which entry.
    """
    if spec is None:
        return ()
    if isinstance(spec, str):
        if not spec.strip():
            return ()
        try:
            data = yaml.safe_load(spec)
        except yaml.YAMLError as exc:
            raise DisturbanceError(f'disturbance spec is not valid YAML: {exc}') from None
        if data is None:
            return ()
    else:
        data = spec
    if isinstance(data, Mapping):
        data = [data]
    if not isinstance(data, Sequence):
        raise DisturbanceError(f'disturbance spec must be a list of mappings, got {data!r}')
    names = list(joint_names)
    out: list[Disturbance] = []
    for i, entry in enumerate(data):
        where = f'disturbance[{i}]'
        if not isinstance(entry, Mapping):
            raise DisturbanceError(f'{where}: must be a mapping, got {entry!r}')
        kind = entry.get('type')
        if kind not in KINDS:
            raise DisturbanceError(f'{where}: type {kind!r} unknown; valid: {", ".join(KINDS)}')
        allowed = _FIELDS[kind] | {'type', 'joint', 'start', 'end'}
        extra = set(entry) - allowed
        if extra:
            raise DisturbanceError(f'{where}: unknown field(s) {sorted(extra)} for {kind}; '
                                   f'valid: {sorted(allowed)}')
        joint = entry.get('joint')
        if joint not in names:
            raise DisturbanceError(f'{where}: joint {joint!r} unknown; valid: {", ".join(names)}')
        j = names.index(joint)
        start = _num(entry, 'start', where, 0.0)
        end = _num(entry, 'end', where, math.inf)
        if end <= start:
            raise DisturbanceError(f'{where}: end ({end}) must be after start ({start})')
        if kind == 'ramp_hold_ramp':
            d = Disturbance(kind, j, _num(entry, 'max', where), start, end,
                            ramp=_num(entry, 'ramp', where, 1.0, positive=True),
                            hold=_num(entry, 'hold', where, 1.0))
        elif kind == 'sinusoid':
            d = Disturbance(kind, j, _num(entry, 'amplitude', where), start, end,
                            frequency=_num(entry, 'frequency', where, positive=True),
                            phase=_num(entry, 'phase', where, 0.0))
        elif kind == 'impulse':
            d = Disturbance(kind, j, _num(entry, 'magnitude', where), start, end,
                            hold=_num(entry, 'duration', where, positive=True))
        elif kind == 'viscous':
            direction = entry.get('direction', 'both')
            if direction not in DIRECTIONS:
                raise DisturbanceError(f'{where}: direction {direction!r} unknown; valid: '
                                       f'{", ".join(DIRECTIONS)}')
            sign = {'flexion': 1.0, 'extension': -1.0, 'both': 0.0}[direction]
            coeff = _num(entry, 'coefficient', where)
            if coeff < 0.0:
                raise DisturbanceError(f'{where}: coefficient must be >= 0, got {coeff}')
            d = Disturbance(kind, j, coeff, start, end,
                            direction=sign * float(flexion_sign[j]))
        else:
            d = Disturbance(kind, j, _num(entry, 'effort', where), start, end)
        out.append(d)
    return tuple(out)


class DisturbanceSet:
    """The scheduled disturbances of a run plus a held additive effort (topic input).

    ``held`` is replaced by :meth:`hold` (the ``disturbance`` topic: holds until replaced).
    """

    def __init__(self, n_joints: int, scheduled: Sequence[Disturbance] = ()) -> None:
        self.n_joints = int(n_joints)
        self.scheduled: tuple[Disturbance, ...] = tuple(scheduled)
        for d in self.scheduled:
            if not 0 <= d.joint < self.n_joints:
                raise DisturbanceError(f'disturbance joint index {d.joint} out of range')
        self.held = np.zeros(self.n_joints)
        self.origin: float | None = 0.0
        self.session_clock = False

    def wait_for_origin(self) -> None:
        """Hold the schedule (zero scheduled effort) until :meth:`set_origin`; a
        :meth:`clear` (simulator reset) holds it again."""
        self.session_clock = True
        self.origin = None

    def set_origin(self, t: float) -> None:
        """Sim time ``t`` (s) becomes schedule time 0."""
        if not math.isfinite(t):
            raise DisturbanceError(f'disturbance origin must be finite, got {t}')
        self.origin = float(t)

    def hold(self, effort: FloatArray) -> None:
        """Replace the held additive effort (N*m | N per joint)."""
        e = np.asarray(effort, dtype=np.float64)
        if e.shape != (self.n_joints,) or not np.all(np.isfinite(e)):
            raise DisturbanceError(f'held disturbance must be {self.n_joints} finite values, '
                                   f'got {e.tolist()}')
        self.held = e.copy()

    def clear(self) -> None:
        """Drop the held effort; on the session clock, wait for a new origin."""
        self.held = np.zeros(self.n_joints)
        if self.session_clock:
            self.origin = None

    def effort(self, t: float, velocity: FloatArray) -> FloatArray:
        """Total disturbance effort per joint at sim time t (s), N*m | N."""
        out = self.held.copy()
        if self.origin is None:
            return out
        ts = t - self.origin
        for d in self.scheduled:
            out[d.joint] += d.effort(ts, float(velocity[d.joint]))
        return out
