"""Common controller interface, configuration helpers and saturation (ROS-free).

Every controller is a pure object: ``step(inp, dt)`` maps one sensor/target snapshot to one
effort command. Time comes in as ``inp.t`` and ``dt``; nothing here reads a clock, logs or
holds module-level state, so replaying recorded inputs gives bit-identical outputs.

Configuration convention (STYLE.md "Parameters"): one frozen dataclass per controller whose
fields are declared with :func:`param` (description, unit, optional inclusive range).
Per-joint values are ``tuple[float, ...]``; a one-element tuple applies to every joint.
:func:`build_config` turns a plain mapping (ROS parameters, YAML) into the dataclass and
raises :class:`~rehab_control.errors.ConfigError` naming any unknown key or bad value.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

from rehab_control.errors import ConfigError, ControlInputError

FloatArray = NDArray[np.float64]

__all__ = [
    'ControlInput',
    'ControlOutput',
    'Controller',
    'FloatArray',
    'build_config',
    'check_ranges',
    'joint_parameters',
    'param',
    'per_joint',
    'read_state_array',
    'saturate',
]


@dataclass(frozen=True)
class ControlInput:
    """One control-tick snapshot, all arrays of shape (n,).

    Units are SI: rad, rad/s, rad/s^2 and N*m for revolute joints; m, m/s, m/s^2 and N for
    prismatic joints or task-space coordinates. ``interaction`` is the measured effort the
    person applies to the robot, mapped to the joints (positive = pushes in the joint's
    positive direction), e.g. ``2*l*f_e`` for the elbow of seed 000.
    """

    t: float
    position: FloatArray
    velocity: FloatArray
    interaction: FloatArray
    target_position: FloatArray
    target_velocity: FloatArray
    target_acceleration: FloatArray


@dataclass
class ControlOutput:
    """Result of one ``step``.

    ``effort`` is the command already clipped at the controller's ``effort_limit``;
    ``assistance`` is the part of it that helps the person towards the target (each
    controller's docstring says which terms it counts); ``reference`` is the internal
    reference the inner loop tracked (impedance trajectory, admittance reference, or the
    target itself); ``parameters`` holds adapted parameters and gains to report, named as
    described in :func:`joint_parameters`.
    """

    effort: FloatArray
    assistance: FloatArray
    reference: FloatArray
    saturated: bool
    parameters: dict[str, float] = field(default_factory=dict)


def param(
    default: Any,
    description: str,
    unit: str = '',
    range: tuple[float, float] | None = None,  # noqa: A002 - the metadata key is 'range'
) -> Any:
    """Declare a config field with its description, unit and optional inclusive range."""
    metadata: dict[str, Any] = {'description': description, 'unit': unit}
    if range is not None:
        metadata['range'] = range
    return field(default=default, metadata=metadata)


def check_ranges(config: Any) -> None:
    """Check every numeric field of a config dataclass against its ``range`` metadata.

    Raises ConfigError naming the field, the value and the allowed range. Also rejects
    empty tuples unless the field's default is empty too (an empty default means "derive
    this value", e.g. gains from a design rule).
    """
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if isinstance(value, tuple) and not value and f.default != ():
            raise ConfigError(f'{f.name}: needs at least one value')
        rng = f.metadata.get('range')
        values: Sequence[Any]
        if isinstance(value, tuple):
            values = value
        elif isinstance(value, bool) or not isinstance(value, int | float):
            continue
        else:
            values = (value,)
        for v in values:
            if not isinstance(v, int | float) or isinstance(v, bool):
                raise ConfigError(f'{f.name}: expected numbers, got {value!r}')
            if math.isnan(float(v)):
                raise ConfigError(f'{f.name}: NaN is not allowed')
            if rng is not None and not (rng[0] <= float(v) <= rng[1]):
                raise ConfigError(
                    f'{f.name} = {value!r} is outside its range [{rng[0]}, {rng[1]}]'
                    f' ({f.metadata.get("unit", "")})'
                )


def _coerce(name: str, default: Any, value: Any) -> Any:
    """Convert a plain (YAML/ROS) value to the type of the field's default."""
    try:
        if isinstance(default, bool):
            if isinstance(value, bool):
                return value
            if isinstance(value, str) and value.lower() in ('true', 'false'):
                return value.lower() == 'true'
            raise TypeError
        if isinstance(default, tuple):
            if isinstance(value, str):
                raise TypeError
            if isinstance(value, int | float) and not isinstance(value, bool):
                return (float(value),)
            if isinstance(value, np.ndarray):
                value = value.tolist()
            items = tuple(value)
            if any(isinstance(v, bool) for v in items):
                raise TypeError
            return tuple(float(v) for v in items)
        if isinstance(default, int) and not isinstance(default, bool):
            if isinstance(value, bool) or float(value) != int(value):
                raise TypeError
            return int(value)
        if isinstance(default, float):
            if isinstance(value, bool):
                raise TypeError
            if isinstance(value, str) and value.strip().lower() in ('inf', '+inf', 'infinity'):
                return math.inf
            return float(value)
        if isinstance(default, str):
            if not isinstance(value, str):
                raise TypeError
            return value
    except (TypeError, ValueError) as exc:
        kind = type(default).__name__ if not isinstance(default, tuple) else 'list of numbers'
        raise ConfigError(f'{name}: expected {kind}, got {value!r}') from exc
    raise ConfigError(f'{name}: unsupported parameter type {type(default).__name__}')


C = TypeVar('C')


def build_config(cls: type[C], params: Mapping[str, object]) -> C:
    """Build the frozen config dataclass ``cls`` from a plain mapping.

    Unknown keys and values of the wrong type raise ConfigError naming the key and the
    valid keys; cross-field checks run in the dataclass's ``__post_init__``.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f'{cls!r} is not a dataclass')
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in params.items():
        if key not in fields:
            raise ConfigError(
                f'unknown parameter {key!r} for {cls.__name__}; valid: {", ".join(sorted(fields))}'
            )
        f = fields[key]
        default = f.default
        if default is dataclasses.MISSING:
            raise ConfigError(f'{key}: field without default cannot be set from a mapping')
        kwargs[key] = _coerce(key, default, value)
    return cls(**kwargs)


def per_joint(value: tuple[float, ...] | float, n: int, name: str) -> FloatArray:
    """Broadcast a per-joint config value to shape (n,); one element applies to all joints."""
    arr = np.atleast_1d(np.asarray(value, dtype=float)).copy()
    if arr.ndim != 1 or arr.size == 0:
        raise ConfigError(f'{name}: expected one value or {n} values, got {value!r}')
    if arr.size == 1:
        return np.full(n, float(arr[0]))
    if arr.size != n:
        raise ConfigError(f'{name}: expected 1 or {n} values (one per joint), got {arr.size}')
    return arr


def saturate(effort: FloatArray, limit: FloatArray) -> tuple[FloatArray, bool]:
    """Clip ``effort`` element-wise to ``[-limit, limit]``; return it and whether it clipped.

    A non-finite effort is replaced by zero and reported as saturated, so a numerical fault
    can never command torque.
    """
    finite = np.isfinite(effort)
    safe = np.where(finite, effort, 0.0)
    clipped = np.clip(safe, -limit, limit)
    return clipped, bool(np.any(clipped != safe) or not np.all(finite))


def joint_parameters(name: str, values: FloatArray | Sequence[float]) -> dict[str, float]:
    """Name per-joint parameters for ``ControlOutput.parameters``.

    One joint gives ``{name: v}``; several give ``{f'{name}[{j}]': v_j}``.
    """
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if arr.size == 1:
        return {name: float(arr[0])}
    return {f'{name}[{j}]': float(v) for j, v in enumerate(arr)}


def read_state_array(
    state: Mapping[str, object], key: str, shape: tuple[int, ...]
) -> FloatArray:
    """Read a finite float array of ``shape`` from a saved-state mapping or raise ConfigError."""
    if key not in state:
        raise ConfigError(f'state is missing key {key!r}')
    try:
        arr = np.asarray(state[key], dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f'state key {key!r}: not numeric') from exc
    if arr.shape != shape:
        raise ConfigError(f'state key {key!r}: expected shape {shape}, got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f'state key {key!r}: contains non-finite values')
    return arr


CfgT = TypeVar('CfgT')


class Controller(abc.ABC, Generic[CfgT]):
    """Interface every seed controller implements (numpy in, numpy out).

    Subclasses set ``name`` (the registry key) and ``config_type`` (their frozen config
    dataclass). ``step`` must be called with a strictly positive ``dt`` in seconds.
    """

    name: ClassVar[str]
    config_type: ClassVar[type[Any]]

    def __init__(self, config: CfgT, n_joints: int) -> None:
        if n_joints < 1:
            raise ConfigError(f'n_joints must be >= 1, got {n_joints}')
        self.config = config
        self.n = int(n_joints)
        limit: tuple[float, ...] = getattr(config, 'effort_limit')  # noqa: B009 - generic CfgT
        self.effort_limit = per_joint(limit, self.n, 'effort_limit')

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget the internal dynamic state and adaptation (back to the config values)."""

    @abc.abstractmethod
    def step(self, inp: ControlInput, dt: float) -> ControlOutput:
        """Compute the effort for one tick of length ``dt`` (s)."""

    @abc.abstractmethod
    def get_state(self) -> dict[str, Any]:
        """JSON-serialisable adaptation state, to carry across sessions."""

    @abc.abstractmethod
    def set_state(self, state: dict[str, Any]) -> None:
        """Restore ``get_state`` output; raises ConfigError naming a bad key."""

    def on_note_result(self, hit: bool, blocked: bool, lane: int | None = None) -> None:  # noqa: B027
        """Hook for the note game (seed 003): the default ignores note outcomes."""

    def set_blocked(self, blocked: bool) -> None:  # noqa: B027
        """Hook for blocked notes (seed 003): the default ignores it."""

    def _check_input(self, inp: ControlInput, dt: float) -> None:
        """Reject a bad tick before any state changes (raises ControlInputError)."""
        if not dt > 0.0 or not math.isfinite(dt):
            raise ControlInputError(f'{self.name}: dt must be a positive finite number, got {dt}')
        arrays = (inp.position, inp.velocity, inp.interaction, inp.target_position,
                  inp.target_velocity, inp.target_acceleration)
        for label, arr in zip(_INPUT_FIELDS, arrays, strict=True):
            if np.shape(arr) != (self.n,):
                raise ControlInputError(
                    f'{self.name}: {label} has shape {np.shape(arr)}, expected ({self.n},)')
        if not (np.isfinite(np.concatenate(arrays)).all() and math.isfinite(inp.t)):
            bad = [lb for lb, a in zip(_INPUT_FIELDS, arrays, strict=True)
                   if not np.isfinite(a).all()]
            raise ControlInputError(f'{self.name}: non-finite input in {bad or ["t"]}')


_INPUT_FIELDS = ('position', 'velocity', 'interaction', 'target_position', 'target_velocity',
                 'target_acceleration')


def __getattr__(name: str) -> Any:
    """``CONTROLLERS`` / ``make_controller`` are also reachable from this module.

    They live in :mod:`rehab_control.core.registry` (which imports every controller, and
    every controller imports this module), so they are resolved lazily here.
    """
    if name in ('CONTROLLERS', 'make_controller'):
        from rehab_control.core import registry

        return getattr(registry, name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
