"""Impedance trajectory + free-regressor adaptive control (seed 000 section 2.3; SPEC 2.1).

Per joint (the seed's 1-DOF elbow, applied joint by joint):

Impedance trajectory (seed 000 eq. 6) driven by the "as needed" torque tau_d::

    J (th_i'' - th_d'') + O (th_i' - th_d') + Q (th_i - th_d) = tau_d

with ``tau_d = tau_int + W sin(theta)``: the measured interaction torque ``tau_int = 2 l f_e``
with the relaxed arm's weight moment ``-W sin(theta)`` compensated (erratum E2: tau_d
must carry the measured interaction for th_i to react to the patient).

Tracking of th_i (eqs. 8-10 with erratum E3): ``e = th - th_i``,
``v = th_i' - c e`` (so th' = v + s), ``s = e' + c e``, and the control law (eq. 18 with
erratum E3's ``G l sin(th)``)::

    tau_m = I_hat v' + B_hat v + G_hat l sin(th) - tau_int - K s

Adaptation (eqs. 20-22, E3: these are the estimates' time derivatives, with gains)::

    I_hat' = -gamma_I v' s,   B_hat' = -gamma_B v s,   G_hat' = -gamma_G l s sin(th)

For the plant ``I_R th'' + B_R th' + G l sin(th) = tau_m + tau_int`` (eq. 4) the function
``V = 1/2 I_R s^2 + I~^2/(2 gamma_I) + B~^2/(2 gamma_B) + G~^2/(2 gamma_G)`` has
``V' = -(B_R + K) s^2 <= 0`` (eq. 23). Additions a real device needs (SPEC 2.1): the
estimates are projected onto [min, max] boxes (projection only ever removes a component
that would increase |estimate error| outside the box, so V' <= 0 still holds when the
true values lie inside), and the torque saturates at ``effort_limit`` (adaptation is frozen
on saturated ticks, where the applied torque is not the law's).

``assistance`` reports the motor torque minus its gravity-compensation term
``G_hat l sin(th)``.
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
    check_ranges,
    joint_parameters,
    param,
    per_joint,
    read_state_array,
    saturate,
)
from rehab_control.errors import ConfigError

__all__ = ['FreeRegressorConfig', 'FreeRegressorController']

INF = math.inf


@dataclass(frozen=True)
class FreeRegressorConfig:
    """Parameters of the seed 000 controller (paper values as defaults where given)."""

    imp_inertia: tuple[float, ...] = param(
        (1.0,), 'impedance inertia J of eq. 6', 'kg*m^2', (1e-9, INF))
    imp_damping: tuple[float, ...] = param(
        (4.0,), 'impedance damping O of eq. 6', 'N*m*s/rad', (0.0, INF))
    imp_stiffness: tuple[float, ...] = param(
        (1.0,), 'impedance stiffness Q of eq. 6 (1 low, 4 high impedance)', 'N*m/rad',
        (0.0, INF))
    sliding_gain: tuple[float, ...] = param(
        (5.0,), 'c of eqs. 9-10 (not given in the seed)', '1/s', (1e-9, INF))
    feedback_gain: tuple[float, ...] = param(
        (100.0,), 'K of eq. 18', 'N*m*s/rad', (0.0, INF))
    gamma_inertia: float = param(1.0, 'adaptation gain gamma_I of eq. 20', '', (0.0, INF))
    gamma_damping: float = param(1.0, 'adaptation gain gamma_B of eq. 21', '', (0.0, INF))
    gamma_weight: float = param(1.0, 'adaptation gain gamma_G of eq. 22', '', (0.0, INF))
    lever_arm: float = param(0.15, 'l: half the link length 2l (SPEC 1.1)', 'm', (1e-6, 10.0))
    inertia_init: tuple[float, ...] = param(
        (0.05,), 'initial estimate I_hat(0)', 'kg*m^2', (-INF, INF))
    damping_init: tuple[float, ...] = param(
        (0.0,), 'initial estimate B_hat(0)', 'N*m*s/rad', (-INF, INF))
    weight_init: tuple[float, ...] = param(
        (1.5,), 'initial estimate G_hat(0) (arm+robot weight, SPEC 1.1)', 'N', (-INF, INF))
    inertia_bounds: tuple[float, ...] = param(
        (0.0, 2.0), 'projection box [min, max] for I_hat', 'kg*m^2')
    damping_bounds: tuple[float, ...] = param(
        (0.0, 5.0), 'projection box [min, max] for B_hat', 'N*m*s/rad')
    weight_bounds: tuple[float, ...] = param(
        (0.0, 50.0), 'projection box [min, max] for G_hat', 'N')
    arm_weight_moment: tuple[float, ...] = param(
        (0.0,), 'W: weight moment of the relaxed patient arm removed from tau_d (E2)', 'N*m',
        (-INF, INF))
    effort_limit: tuple[float, ...] = param(
        (1.2,), 'motor torque limit (SPEC 1.1: 1.2 N*m)', 'N*m', (0.0, INF))

    def __post_init__(self) -> None:
        check_ranges(self)
        for name in ('inertia_bounds', 'damping_bounds', 'weight_bounds'):
            b = getattr(self, name)
            if len(b) != 2 or b[0] > b[1]:
                raise ConfigError(f'{name} must be [min, max] with min <= max, got {b!r}')
        for name, box in (
            ('inertia_init', self.inertia_bounds),
            ('damping_init', self.damping_bounds),
            ('weight_init', self.weight_bounds),
        ):
            if any(not box[0] <= v <= box[1] for v in getattr(self, name)):
                raise ConfigError(f'{name} = {getattr(self, name)!r} lies outside {box!r}')


class FreeRegressorController(Controller[FreeRegressorConfig]):
    """Seed 000 impedance + free-regressor adaptive controller (see module docstring)."""

    name: ClassVar[str] = 'free_regressor'
    config_type: ClassVar[type[Any]] = FreeRegressorConfig

    def __init__(self, config: FreeRegressorConfig, n_joints: int) -> None:
        super().__init__(config, n_joints)
        n = self.n
        c = config
        self.j = per_joint(c.imp_inertia, n, 'imp_inertia')
        self.o = per_joint(c.imp_damping, n, 'imp_damping')
        self.q = per_joint(c.imp_stiffness, n, 'imp_stiffness')
        self.c = per_joint(c.sliding_gain, n, 'sliding_gain')
        self.k = per_joint(c.feedback_gain, n, 'feedback_gain')
        self.w_arm = per_joint(c.arm_weight_moment, n, 'arm_weight_moment')
        self.l = float(c.lever_arm)
        self.reset()

    def reset(self) -> None:
        n, c = self.n, self.config
        self.i_hat = per_joint(c.inertia_init, n, 'inertia_init')
        self.b_hat = per_joint(c.damping_init, n, 'damping_init')
        self.g_hat = per_joint(c.weight_init, n, 'weight_init')
        # Impedance deflection delta = th_i - th_d and its rate.
        self.delta = np.zeros(n)
        self.delta_dot = np.zeros(n)
        self.last_s = np.zeros(n)

    def impedance_reference(
        self, inp: ControlInput, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance eq. 6 by dt (semi-implicit Euler) and return (th_i, th_i', th_i'')."""
        tau_d = inp.interaction + self.w_arm * np.sin(inp.position)
        delta_dd = (tau_d - self.o * self.delta_dot - self.q * self.delta) / self.j
        self.delta_dot = self.delta_dot + dt * delta_dd
        self.delta = self.delta + dt * self.delta_dot
        return (
            inp.target_position + self.delta,
            inp.target_velocity + self.delta_dot,
            inp.target_acceleration + delta_dd,
        )

    def step(self, inp: ControlInput, dt: float) -> ControlOutput:
        self._check_input(inp, dt)
        cfg = self.config
        th_i, th_i_d, th_i_dd = self.impedance_reference(inp, dt)
        e = inp.position - th_i
        e_dot = inp.velocity - th_i_d
        s = e_dot + self.c * e
        v = th_i_d - self.c * e  # erratum E3
        v_dot = th_i_dd - self.c * e_dot
        sin_th = np.sin(inp.position)
        gravity = self.g_hat * self.l * sin_th  # erratum E3: G l sin(theta)
        tau = self.i_hat * v_dot + self.b_hat * v + gravity - inp.interaction - self.k * s
        effort, saturated = saturate(tau, self.effort_limit)
        # Adaptation (eqs. 20-22 as derivatives, E3) with projection onto the boxes. While
        # the command saturates the applied torque is not eq. 18, so eq. 23 does not hold
        # and a patient pushing against the limit would only inflate the estimates: freeze.
        if not saturated:
            i_lo, i_hi = cfg.inertia_bounds
            b_lo, b_hi = cfg.damping_bounds
            g_lo, g_hi = cfg.weight_bounds
            self.i_hat = np.clip(self.i_hat - dt * cfg.gamma_inertia * v_dot * s, i_lo, i_hi)
            self.b_hat = np.clip(self.b_hat - dt * cfg.gamma_damping * v * s, b_lo, b_hi)
            self.g_hat = np.clip(
                self.g_hat - dt * cfg.gamma_weight * self.l * s * sin_th, g_lo, g_hi)
        self.last_s = s
        params: dict[str, float] = {}
        params.update(joint_parameters('I_hat', self.i_hat))
        params.update(joint_parameters('B_hat', self.b_hat))
        params.update(joint_parameters('G_hat', self.g_hat))
        return ControlOutput(
            effort=effort,
            assistance=effort - gravity,
            reference=th_i,
            saturated=saturated,
            parameters=params,
        )

    def get_state(self) -> dict[str, Any]:
        return {
            'I_hat': self.i_hat.tolist(),
            'B_hat': self.b_hat.tolist(),
            'G_hat': self.g_hat.tolist(),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        cfg = self.config
        i_hat = read_state_array(state, 'I_hat', (self.n,))
        b_hat = read_state_array(state, 'B_hat', (self.n,))
        g_hat = read_state_array(state, 'G_hat', (self.n,))
        for key, arr, box in (
            ('I_hat', i_hat, cfg.inertia_bounds),
            ('B_hat', b_hat, cfg.damping_bounds),
            ('G_hat', g_hat, cfg.weight_bounds),
        ):
            if np.any(arr < box[0]) or np.any(arr > box[1]):
                raise ConfigError(f'state key {key!r}: {arr.tolist()} outside bounds {box!r}')
        self.i_hat, self.b_hat, self.g_hat = i_hat, b_hat, g_hat
