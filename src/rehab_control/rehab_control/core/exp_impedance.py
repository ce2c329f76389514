"""Nonlinear exponential impedance control of the lower-limb exoskeleton (seed 004 section 4).

Per joint, with ``e = theta_d - theta`` (seed 004 eq. 1)::

    tau_d = K1 (exp(K2 |e|) - 1) sgn(e) + K_d d/dt(e)

saturated at the joint's torque limit (assistance), plus gravity compensation tau_g
(a hook: any callable ``position -> torque`` or the built-in per-joint
:class:`~rehab_control.core.gravity.SinusoidalGravity` from the config, whose hip term is
reduced by the counterbalance moment). The total is clipped at ``effort_limit``.

K1, K2 come either from the config or, when left empty, from the seed's gain selection
(:func:`rehab_control.core.design.exp_gains`) with the initial slope ``slope``, the
allowed error ``max_error`` and ``max_torque`` (default: the effort limit).

:class:`CascadedTorqueLoop` is the middle (torque PI) and inner (motor-velocity PI) loop
of seed 004 Fig. 3 as a separate class, for a driver that closes torque itself.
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
    saturate,
)
from rehab_control.core.design import exp_gains
from rehab_control.core.gravity import GravityModel, SinusoidalGravity
from rehab_control.errors import ConfigError

__all__ = ['CascadedTorqueLoop', 'ExpImpedanceConfig', 'ExpImpedanceController']

INF = math.inf
_EXP_CAP = 50.0  # K2 |e| above this saturates anyway (exp(50) ~ 5e21 N*m)


@dataclass(frozen=True)
class ExpImpedanceConfig:
    """Seed 004 parameters; defaults are the ankle, controller B (Table 6)."""

    k1: tuple[float, ...] = param((), 'K1 of eq. 1; empty = design from slope/max_error',
                                  'N*m', (0.0, INF))
    k2: tuple[float, ...] = param((), 'K2 of eq. 1; empty = design from slope/max_error',
                                  '1/rad', (0.0, INF))
    kd: tuple[float, ...] = param((2.0,), 'K_d of eq. 1 (Table 6/7)', 'N*m*s/rad', (0.0, INF))
    slope: tuple[float, ...] = param((100.0,), 'initial slope S0 = K1 K2 for the design',
                                     'N*m/rad', (1e-9, INF))
    max_error: tuple[float, ...] = param((0.05,), 'error e_max at max_torque for the design',
                                         'rad', (1e-9, INF))
    max_torque: tuple[float, ...] = param((), 'torque at e_max; empty = effort_limit', 'N*m',
                                          (1e-9, INF))
    gravity_moment: tuple[float, ...] = param((0.0,), 'G_j of tau_g = G_j sin(q_j + offset)',
                                              'N*m', (-INF, INF))
    gravity_offset: tuple[float, ...] = param((0.0,), 'angle offset of the gravity model',
                                              'rad', (-INF, INF))
    counterbalance_moment: float = param(0.0, 'hip counterbalance moment (joint 0)', 'N*m',
                                         (-INF, INF))
    effort_limit: tuple[float, ...] = param((10.0,), 'torque limit (hip 50, knee 20, ankle 10)',
                                            'N*m', (0.0, INF))

    def __post_init__(self) -> None:
        check_ranges(self)
        if bool(self.k1) != bool(self.k2):
            raise ConfigError('k1 and k2 must be given together (or both left empty)')


class ExpImpedanceController(Controller[ExpImpedanceConfig]):
    """Seed 004 eq. 1 with saturation and gravity compensation (see module docstring).

    Args:
        config: the frozen config.
        n_joints: number of joints.
        gravity: optional gravity hook ``position (n,) -> torque (n,)`` replacing the
            config's sinusoidal model.
    """

    name: ClassVar[str] = 'exp_impedance'
    config_type: ClassVar[type[Any]] = ExpImpedanceConfig

    def __init__(
        self, config: ExpImpedanceConfig, n_joints: int, gravity: GravityModel | None = None
    ) -> None:
        super().__init__(config, n_joints)
        n, c = self.n, config
        if c.k1:
            self.k1 = per_joint(c.k1, n, 'k1')
            self.k2 = per_joint(c.k2, n, 'k2')
        else:
            slope = per_joint(c.slope, n, 'slope')
            e_max = per_joint(c.max_error, n, 'max_error')
            t_max = per_joint(c.max_torque, n, 'max_torque') if c.max_torque else self.effort_limit
            gains = [exp_gains(slope[j], e_max[j], t_max[j]) for j in range(n)]
            self.k1 = np.array([g[0] for g in gains])
            self.k2 = np.array([g[1] for g in gains])
        self.kd = per_joint(c.kd, n, 'kd')
        self.gravity: GravityModel = gravity if gravity is not None else SinusoidalGravity(
            per_joint(c.gravity_moment, n, 'gravity_moment'),
            per_joint(c.gravity_offset, n, 'gravity_offset'),
            c.counterbalance_moment,
        )

    def reset(self) -> None:
        """Nothing adapts; the law is static."""

    def impedance_torque(self, error: FloatArray, error_rate: FloatArray) -> FloatArray:
        """Eq. 1 before saturation: K1 (exp(K2|e|) - 1) sgn(e) + K_d e'."""
        mag = self.k1 * np.expm1(np.minimum(self.k2 * np.abs(error), _EXP_CAP))
        return np.asarray(mag * np.sign(error) + self.kd * error_rate)

    def step(self, inp: ControlInput, dt: float) -> ControlOutput:
        self._check_input(inp, dt)
        e = inp.target_position - inp.position
        e_dot = inp.target_velocity - inp.velocity
        assist, sat_a = saturate(self.impedance_torque(e, e_dot), self.effort_limit)
        tau_g = np.asarray(self.gravity(inp.position), dtype=float)
        effort, sat_t = saturate(assist + tau_g, self.effort_limit)
        params: dict[str, float] = {}
        params.update(joint_parameters('K1', self.k1))
        params.update(joint_parameters('K2', self.k2))
        return ControlOutput(effort=effort, assistance=assist,
                             reference=inp.target_position.copy(),
                             saturated=sat_a or sat_t, parameters=params)

    def get_state(self) -> dict[str, Any]:
        return {}

    def set_state(self, state: dict[str, Any]) -> None:
        if state:
            raise ConfigError(f'exp_impedance keeps no state; unexpected keys {sorted(state)}')


class CascadedTorqueLoop:
    """Middle torque PI and inner motor-velocity PI loops of seed 004 Fig. 3, per joint.

    The middle loop turns the torque error into a motor-velocity reference,
    ``w_ref = K_o e_tau + I_o int(e_tau)``; the inner loop turns the velocity error into
    the motor command, ``u = K_i e_w + I_i int(e_w)`` (the structure behind eq. 2's
    denominator ``J s^4 + K_i s^3 + (I_i + ...) s^2 ...``). Both integrators are clamped
    (anti-windup) so the command stays within ``command_limit``.

    Args:
        k_o, i_o: middle-loop gains ((rad/s)/(N*m), (rad/s)/(N*m*s)).
        k_i, i_i: inner-loop gains (command per rad/s, per rad).
        command_limit: bound on the motor command (same unit as u).
        velocity_limit: bound on the motor-velocity reference (rad/s).
    """

    def __init__(
        self,
        k_o: FloatArray | float,
        i_o: FloatArray | float,
        k_i: FloatArray | float,
        i_i: FloatArray | float,
        command_limit: FloatArray | float = INF,
        velocity_limit: FloatArray | float = INF,
    ) -> None:
        self.k_o = np.atleast_1d(np.asarray(k_o, dtype=float))
        self.i_o = np.atleast_1d(np.asarray(i_o, dtype=float))
        self.k_i = np.atleast_1d(np.asarray(k_i, dtype=float))
        self.i_i = np.atleast_1d(np.asarray(i_i, dtype=float))
        self.command_limit = np.atleast_1d(np.asarray(command_limit, dtype=float))
        self.velocity_limit = np.atleast_1d(np.asarray(velocity_limit, dtype=float))
        self.reset()

    def reset(self) -> None:
        """Zero both integrators."""
        self.int_tau = np.zeros_like(self.k_o * self.k_i)
        self.int_w = np.zeros_like(self.int_tau)

    def step(
        self, torque_ref: FloatArray, torque_meas: FloatArray, motor_velocity: FloatArray,
        dt: float,
    ) -> FloatArray:
        """One tick: torque reference and measurement (N*m), motor velocity (rad/s) -> u."""
        e_tau = np.asarray(torque_ref, dtype=float) - np.asarray(torque_meas, dtype=float)
        self.int_tau = self.int_tau + dt * e_tau
        w_ref = self.k_o * e_tau + self.i_o * self.int_tau
        w_cl = np.clip(w_ref, -self.velocity_limit, self.velocity_limit)
        # Anti-windup: undo the integration that pushed the reference further into its limit.
        wound = (w_cl != w_ref) & (np.sign(e_tau) == np.sign(w_ref))
        self.int_tau = np.where(wound, self.int_tau - dt * e_tau, self.int_tau)
        e_w = w_cl - np.asarray(motor_velocity, dtype=float)
        self.int_w = self.int_w + dt * e_w
        u = self.k_i * e_w + self.i_i * self.int_w
        u_cl = np.clip(u, -self.command_limit, self.command_limit)
        wound_u = (u_cl != u) & (np.sign(e_w) == np.sign(u))
        self.int_w = np.where(wound_u, self.int_w - dt * e_w, self.int_w)
        return np.asarray(u_cl)
