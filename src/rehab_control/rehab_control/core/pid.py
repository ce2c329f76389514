"""PID position control and transparent (zero-torque) mode.

* ``pid``: ``u = K_P e + K_I int(e) + K_D e'`` with ``e = target - position`` per joint,
  anti-windup by clamping the integral contribution to ``integral_limit``, optional
  Coulomb friction and gravity feed-forward. Defaults are the FINGER fidelity-test gains
  (seed 003 section 2.3.2.2: K_P = 8, K_I = 8, K_D = 2).
* ``transparent``: zero effort plus the optional compensations, so the person moves the
  robot freely (feed-forward Coulomb friction along the velocity above a threshold,
  seed 003 section 2.3.2.4, and a per-joint gravity model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from rehab_control.core.base import (
    ControlInput,
    Controller,
    ControlOutput,
    FloatArray,
    check_ranges,
    joint_parameters,
    param,
    per_joint,
    read_state_array,
    saturate,
)
from rehab_control.core.gravity import GravityModel, SinusoidalGravity, coulomb_compensation

__all__ = ['PidConfig', 'PidController', 'TransparentConfig', 'TransparentController']

INF = math.inf


def _compensation(
    friction: FloatArray, threshold: FloatArray, gravity: GravityModel, inp: ControlInput
) -> FloatArray:
    comp: FloatArray = coulomb_compensation(inp.velocity, friction, threshold) + np.asarray(
        gravity(inp.position), dtype=float)
    return comp


@dataclass(frozen=True)
class PidConfig:
    """PID gains (defaults: FINGER fidelity test, N and m)."""

    kp: tuple[float, ...] = param((8.0,), 'proportional gain K_P', 'N/m | N*m/rad', (0.0, INF))
    ki: tuple[float, ...] = param((8.0,), 'integral gain K_I', 'N/(m*s) | N*m/(rad*s)',
                                  (0.0, INF))
    kd: tuple[float, ...] = param((2.0,), 'derivative gain K_D', 'N*s/m | N*m*s/rad',
                                  (0.0, INF))
    integral_limit: tuple[float, ...] = param((INF,), 'bound on |K_I int(e)|', 'N | N*m',
                                              (0.0, INF))
    friction: tuple[float, ...] = param((0.0,), 'Coulomb friction feed-forward (FINGER '
                                        '0.0137 N)', 'N | N*m', (0.0, INF))
    friction_velocity: tuple[float, ...] = param((0.005,), 'velocity above which friction '
                                                 'is compensated', 'm/s | rad/s', (0.0, INF))
    gravity_moment: tuple[float, ...] = param((0.0,), 'G_j of G_j sin(q_j + offset)',
                                              'N*m', (-INF, INF))
    gravity_offset: tuple[float, ...] = param((0.0,), 'gravity model angle offset', 'rad',
                                              (-INF, INF))
    effort_limit: tuple[float, ...] = param((26.75,), 'effort limit', 'N | N*m', (0.0, INF))

    def __post_init__(self) -> None:
        check_ranges(self)


class PidController(Controller[PidConfig]):
    """Joint-space PID with feed-forward compensation (see module docstring)."""

    name: ClassVar[str] = 'pid'
    config_type: ClassVar[type[Any]] = PidConfig

    def __init__(self, config: PidConfig, n_joints: int, gravity: GravityModel | None = None
                 ) -> None:
        super().__init__(config, n_joints)
        n, c = self.n, config
        self.kp = per_joint(c.kp, n, 'kp')
        self.ki = per_joint(c.ki, n, 'ki')
        self.kd = per_joint(c.kd, n, 'kd')
        self.i_lim = per_joint(c.integral_limit, n, 'integral_limit')
        self.friction = per_joint(c.friction, n, 'friction')
        self.f_vel = per_joint(c.friction_velocity, n, 'friction_velocity')
        self.gravity: GravityModel = gravity if gravity is not None else SinusoidalGravity(
            per_joint(c.gravity_moment, n, 'gravity_moment'),
            per_joint(c.gravity_offset, n, 'gravity_offset'))
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(self.n)

    def step(self, inp: ControlInput, dt: float) -> ControlOutput:
        self._check_input(inp, dt)
        e = inp.target_position - inp.position
        e_dot = inp.target_velocity - inp.velocity
        self.integral = self.integral + dt * e
        with np.errstate(divide='ignore', invalid='ignore'):
            bound = np.where(self.ki > 0.0, self.i_lim / self.ki, 0.0)
        self.integral = np.clip(self.integral, -bound, bound)
        pid = self.kp * e + self.ki * self.integral + self.kd * e_dot
        comp = _compensation(self.friction, self.f_vel, self.gravity, inp)
        effort, saturated = saturate(pid + comp, self.effort_limit)
        return ControlOutput(effort=effort, assistance=np.clip(pid, -self.effort_limit,
                                                               self.effort_limit),
                             reference=inp.target_position.copy(), saturated=saturated,
                             parameters=joint_parameters('integral', self.integral))

    def get_state(self) -> dict[str, Any]:
        return {'integral': self.integral.tolist()}

    def set_state(self, state: dict[str, Any]) -> None:
        self.integral = read_state_array(state, 'integral', (self.n,))


@dataclass(frozen=True)
class TransparentConfig:
    """Zero-torque mode with optional friction and gravity compensation."""

    friction: tuple[float, ...] = param((0.0,), 'Coulomb friction feed-forward', 'N | N*m',
                                        (0.0, INF))
    friction_velocity: tuple[float, ...] = param((0.005,), 'velocity above which friction '
                                                 'is compensated', 'm/s | rad/s', (0.0, INF))
    gravity_moment: tuple[float, ...] = param((0.0,), 'G_j of G_j sin(q_j + offset)',
                                              'N*m', (-INF, INF))
    gravity_offset: tuple[float, ...] = param((0.0,), 'gravity model angle offset', 'rad',
                                              (-INF, INF))
    effort_limit: tuple[float, ...] = param((26.75,), 'effort limit', 'N | N*m', (0.0, INF))

    def __post_init__(self) -> None:
        check_ranges(self)


class TransparentController(Controller[TransparentConfig]):
    """Zero effort plus compensation; never assists (assistance is zero)."""

    name: ClassVar[str] = 'transparent'
    config_type: ClassVar[type[Any]] = TransparentConfig

    def __init__(self, config: TransparentConfig, n_joints: int,
                 gravity: GravityModel | None = None) -> None:
        super().__init__(config, n_joints)
        n, c = self.n, config
        self.friction = per_joint(c.friction, n, 'friction')
        self.f_vel = per_joint(c.friction_velocity, n, 'friction_velocity')
        self.gravity: GravityModel = gravity if gravity is not None else SinusoidalGravity(
            per_joint(c.gravity_moment, n, 'gravity_moment'),
            per_joint(c.gravity_offset, n, 'gravity_offset'))

    def reset(self) -> None:
        """Stateless."""

    def step(self, inp: ControlInput, dt: float) -> ControlOutput:
        self._check_input(inp, dt)
        comp = _compensation(self.friction, self.f_vel, self.gravity, inp)
        effort, saturated = saturate(comp, self.effort_limit)
        return ControlOutput(effort=effort, assistance=np.zeros(self.n),
                             reference=inp.position.copy(), saturated=saturated, parameters={})

    def get_state(self) -> dict[str, Any]:
        return {}

    def set_state(self, state: dict[str, Any]) -> None:
        if state:
            from rehab_control.errors import ConfigError

            raise ConfigError(f'transparent keeps no state; unexpected keys {sorted(state)}')
