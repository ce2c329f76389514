"""RBF adaptive assist-as-needed control with a direction-specific model (seed 003 ch. 3).

Per 1-DOF coordinate x (FINGER flexion, m), with ``x~ = x - x_d``:

* control (eq. 3.1): ``F_r = Y a_hat - K_p x~ - K_D x~'``
* sliding surface (eq. 3.5): ``s = x~' + Lambda x~``; reference velocity
  ``w = x_d' - Lambda x~`` (so ``x' = w + s``), ``w' = x_d'' - Lambda x~'``
* RBFs (eq. 3.3, erratum E7: width sigma in m, ``g_k = exp(-(x - mu_k)^2 / sigma^2)``)
* single-mass model (eqs. 3.6-3.7): ``y = [g_1 w', ..., g_n w', x', x]``,
  ``a = [gamma_1..gamma_n, b_gamma, k_gamma]``
* direction-specific model (eqs. 3.8-3.10):
  ``Y = [(tanh(80 x_d')/2 + 1/2) y, (-tanh(80 x_d')/2 + 1/2) y]``,
  ``a = [alpha_1..alpha_n, b_alpha, k_alpha, beta_1..beta_n, b_beta, k_beta]``
  (first half active in flexion x_d' > 0, second in extension)
* adaptation (eq. 3.4): ``a_hat' = -(1/tau) Y^T (Y Y^T)^-1 Y a_hat - Gamma^-1 Y^T s``;
  the first term is the assist-as-needed force decay (tau = inf disables it).

Paper values are the defaults: K_p = 1.15 N/m, K_D = 0.575 N*s/m, Gamma = 0.02,
Lambda = 0.5 1/s, n = 15 RBFs over 0..0.114 m, sigma = 0.007 m.
``assistance`` is the whole robot force.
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
from rehab_control.core.rbf import RbfGrid
from rehab_control.errors import ConfigError

__all__ = ['RbfAanConfig', 'RbfAanController']

INF = math.inf
MODELS = ('direction', 'single')


@dataclass(frozen=True)
class RbfAanConfig:
    """Seed 003 ch. 3 parameters (paper values as defaults)."""

    kp: tuple[float, ...] = param((1.15,), 'K_p of eq. 3.1', 'N/m', (0.0, INF))
    kd: tuple[float, ...] = param((0.575,), 'K_D of eq. 3.1', 'N*s/m', (0.0, INF))
    gamma: float = param(0.02, 'Gamma of eq. 3.4 (adaptation uses Gamma^-1)', '',
                         (1e-12, INF))
    sliding_gain: tuple[float, ...] = param((0.5,), 'Lambda of eq. 3.5', '1/s', (0.0, INF))
    decay_tau: float = param(INF, 'tau of eq. 3.4 force decay; inf disables it', 's',
                             (1e-6, INF))
    model: str = param('direction', "impairment model: 'direction' (eq. 3.8) or 'single' "
                       '(eq. 3.6)', '')
    n_rbf: int = param(15, 'number of RBFs n', '', (1, 1000))
    rbf_low: float = param(0.0, 'first RBF centre (full extension)', 'm', (-INF, INF))
    rbf_high: float = param(0.114, 'last RBF centre (full flexion)', 'm', (-INF, INF))
    rbf_width: float = param(0.007, 'sigma of eq. 3.3 (width; the formula uses sigma^2)',
                             'm', (1e-9, INF))
    tanh_gain: float = param(80.0, 'direction switch slope of eq. 3.8', 's/m', (0.0, INF))
    effort_limit: tuple[float, ...] = param((26.75,), 'force limit (FINGER continuous)', 'N',
                                            (0.0, INF))

    def __post_init__(self) -> None:
        check_ranges(self)
        if self.model not in MODELS:
            raise ConfigError(f'model = {self.model!r}; valid: {", ".join(MODELS)}')
        if self.rbf_high < self.rbf_low:
            raise ConfigError('rbf_high must be >= rbf_low')


class RbfAanController(Controller[RbfAanConfig]):
    """Seed 003 eq. 3.1-3.10 controller, one independent model per joint."""

    name: ClassVar[str] = 'rbf_aan'
    config_type: ClassVar[type[Any]] = RbfAanConfig

    def __init__(self, config: RbfAanConfig, n_joints: int) -> None:
        super().__init__(config, n_joints)
        c = config
        self.kp = per_joint(c.kp, self.n, 'kp')
        self.kd = per_joint(c.kd, self.n, 'kd')
        self.lam = per_joint(c.sliding_gain, self.n, 'sliding_gain')
        self.rbf = RbfGrid.from_width(
            np.array([c.rbf_low]), np.array([c.rbf_high]), c.n_rbf, c.rbf_width)
        self.block = c.n_rbf + 2
        self.m = self.block * (2 if c.model == 'direction' else 1)
        self.reset()

    def reset(self) -> None:
        self.a_hat = np.zeros((self.n, self.m))

    def regressor(self, x: float, x_dot: float, w_dot: float, xd_dot: float) -> FloatArray:
        """Row regressor Y (m,) of eq. 3.6 or 3.8 for one coordinate."""
        g = self.rbf.value(np.array([x]))
        y = np.concatenate([g * w_dot, [x_dot, x]])
        if self.config.model == 'single':
            return y
        flex = 0.5 * math.tanh(self.config.tanh_gain * xd_dot) + 0.5
        return np.concatenate([flex * y, (1.0 - flex) * y])

    def step(self, inp: ControlInput, dt: float) -> ControlOutput:
        self._check_input(inp, dt)
        c = self.config
        x_t = inp.position - inp.target_position
        x_t_dot = inp.velocity - inp.target_velocity
        s = x_t_dot + self.lam * x_t
        w_dot = inp.target_acceleration - self.lam * x_t_dot
        force = np.empty(self.n)
        for j in range(self.n):
            y = self.regressor(float(inp.position[j]), float(inp.velocity[j]), float(w_dot[j]),
                               float(inp.target_velocity[j]))
            a = self.a_hat[j]
            ya = float(y @ a)
            force[j] = ya - self.kp[j] * x_t[j] - self.kd[j] * x_t_dot[j]
            rate = -(1.0 / c.gamma) * y * s[j]
            if math.isfinite(c.decay_tau):
                yy = float(y @ y)
                if yy > 1e-12:
                    # Y^T (Y Y^T)^-1 Y a for a single row Y: the projection of a onto Y.
                    rate -= (1.0 / c.decay_tau) * y * (ya / yy)
            self.a_hat[j] = a + dt * rate
        effort, saturated = saturate(force, self.effort_limit)
        return ControlOutput(effort=effort, assistance=effort.copy(),
                             reference=inp.target_position.copy(), saturated=saturated,
                             parameters=self.report())

    def report(self) -> dict[str, float]:
        """Damping and stiffness estimates and mean RBF mass per model half."""
        nb = self.config.n_rbf
        out: dict[str, float] = {}
        halves = ('alpha', 'beta') if self.config.model == 'direction' else ('gamma',)
        for h, label in enumerate(halves):
            blk = self.a_hat[:, h * self.block:(h + 1) * self.block]
            out.update(joint_parameters(f'm_{label}', blk[:, :nb].mean(axis=1)))
            out.update(joint_parameters(f'b_{label}', blk[:, nb]))
            out.update(joint_parameters(f'k_{label}', blk[:, nb + 1]))
        return out

    def damping_stiffness(self) -> dict[str, FloatArray]:
        """Adapted damping b and stiffness k per model half, arrays of shape (n,)."""
        nb = self.config.n_rbf
        halves = ('alpha', 'beta') if self.config.model == 'direction' else ('gamma',)
        out: dict[str, FloatArray] = {}
        for h, label in enumerate(halves):
            out[f'b_{label}'] = self.a_hat[:, h * self.block + nb].copy()
            out[f'k_{label}'] = self.a_hat[:, h * self.block + nb + 1].copy()
        return out

    def get_state(self) -> dict[str, Any]:
        return {'model': self.config.model, 'a_hat': self.a_hat.tolist()}

    def set_state(self, state: dict[str, Any]) -> None:
        if state.get('model') != self.config.model:
            raise ConfigError(
                f"state key 'model': {state.get('model')!r} does not match {self.config.model!r}")
        self.a_hat = read_state_array(state, 'a_hat', (self.n, self.m))
