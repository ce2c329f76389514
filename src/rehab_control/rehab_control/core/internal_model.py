"""Internal-model based adaptive control with an unstructured RBF model (seed 003 ch. 5).

Task-space coordinates x (n = 2 for the planar arm: hand x, y in m). The robot force is
(seed 003 eq. 5.7)::

    f_r = M_hat(x) v' + C_hat(x, x') v + G_hat(x) - K_rp x~ - K_rd x~'  =  Y theta_hat - ...

with ``x~ = x - x_d``, the sliding surface ``s = x~' + Lambda x~`` and the reference
``v = x_d' - Lambda x~``, ``v' = x_d'' - Lambda x~'`` (Slotine-Li; the seed's eq. 5.7 writes
x_d'' and x', which leaves cross terms in the Lyapunov derivative; with v the argument
below closes). The unstructured model (eqs. 5.12-5.17, erratum E7: variance sigma in m^2,
``phi_k = exp(-||x - mu_k||^2 / (2 sigma))``)::

    M_ij(x) = sum_k phi_k(x) m_ij,k   (m_ij = m_ji),   G_i(x) = sum_k phi_k(x) g_i,k
    C_ij    = 1/2 sum_l (dM_ij/dx_l + dM_il/dx_j - dM_lj/dx_i) x'_l     (Christoffel, 5.14)

with analytic RBF derivatives. Adaptation (eq. 5.11 with erratum E6, applied to the
estimate)::

    theta_hat' = -Gamma^-1 Y^T s - (1/lambda) Y^T (Y Y^T)^-1 Y theta_hat

Proof of the sign (E6): for the plant ``M x'' + C x' = f_h + f_r`` with a patient
``f_h = Y theta_h - K_p x~ - K_d x~'`` whose deficiency ``theta_D = theta - theta_h`` the
robot must learn, ``M s' + C s = Y (theta_hat - theta_D) - K_P x~ - K_D x~'`` (summed
gains). Take ``V = 1/2 s^T M s + 1/2 x~^T N x~ + 1/2 theta~^T Gamma theta~`` with
``theta~ = theta_hat - theta_D``, ``N = K_P - K_D Lambda`` (diagonal, >= 0). Using the
skew symmetry of ``M' - 2C`` and ``x~' = s - Lambda x~``::

    V' = -s^T K_D s - x~^T N Lambda x~ + theta~^T (Y^T s + Gamma theta_hat')

so ``theta_hat' = -Gamma^-1 Y^T s`` gives ``V' <= 0`` (decay disabled, lambda = inf).
The paper's gains satisfy N >= 0 with the default Lambda = K_rp / K_rd = 3 1/s.
Adaptation is held on ticks where the force saturates (the proof needs the exact law).

``model = 'non_inertial'`` keeps only the position-dependent force terms G(x) - the
assist-as-needed controller of the seed's reference [62] used as the comparison
(SPEC 2.6). ``assistance`` is the whole robot force.

``effort`` is the hand force f_r in the task coordinates (N), not joint torques: seed 003
eq. 5.1 applies f_r at the hand (an end-effector robot), so on a joint-space actuator the
caller must command ``tau = J(q)^T f_r``. Sent as joint torques unmapped, the adaptation is
no longer passive (the proof above does not hold) and diverges once it learns at all.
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

__all__ = ['InternalModelConfig', 'InternalModelController', 'UnstructuredModel']

INF = math.inf
MODELS = ('inertial', 'non_inertial')


class UnstructuredModel:
    """RBF mass matrix, Christoffel Coriolis and position force model in R^n.

    Parameter vector layout: ``[m_p for p in pairs] + [g_i for i in range(n)]`` where each
    block has R entries (one per RBF) and ``pairs`` are the (a, b), a <= b, entries of the
    symmetric mass matrix. Which blocks are used depends on ``inertial`` / ``gravity``.
    """

    def __init__(self, rbf: RbfGrid, inertial: bool = True, gravity: bool = False) -> None:
        self.rbf = rbf
        self.n = rbf.dim
        self.r = rbf.size
        self.inertial = inertial
        self.gravity = gravity or not inertial
        self.pairs = [(a, b) for a in range(self.n) for b in range(a, self.n)] if inertial else []
        self.n_params = self.r * (len(self.pairs) + (self.n if self.gravity else 0))
        eye = np.eye(self.n)
        self._basis = [
            np.outer(eye[a], eye[b]) + (np.outer(eye[b], eye[a]) if a != b else 0.0)
            for a, b in self.pairs
        ]

    def _mass_blocks(self, theta: FloatArray) -> FloatArray:
        return np.asarray(theta[: self.r * len(self.pairs)]).reshape(len(self.pairs), self.r)

    def mass_matrix(self, theta: FloatArray, x: FloatArray) -> FloatArray:
        """M(x) = sum_k phi_k(x) m_k (eq. 5.12), shape (n, n)."""
        phi = self.rbf.value(x)
        out = np.zeros((self.n, self.n))
        for e_ab, m in zip(self._basis, self._mass_blocks(theta), strict=True):
            out += e_ab * float(phi @ m)
        return out

    def mass_gradient(self, theta: FloatArray, x: FloatArray) -> FloatArray:
        """dM_ij / dx_l, shape (n, n, n) with the derivative index last."""
        _, grad = self.rbf.value_and_gradient(x)
        out = np.zeros((self.n, self.n, self.n))
        for e_ab, m in zip(self._basis, self._mass_blocks(theta), strict=True):
            out += e_ab[:, :, None] * (m @ grad)[None, None, :]
        return out

    def coriolis(self, theta: FloatArray, x: FloatArray, x_dot: FloatArray) -> FloatArray:
        """C(x, x') from the Christoffel symbols of the first kind of M (eq. 5.14)."""
        dm = self.mass_gradient(theta, x)
        xd = np.asarray(x_dot, dtype=float)
        c: FloatArray = 0.5 * (
            np.einsum('ijl,l->ij', dm, xd)
            + np.einsum('ilj,l->ij', dm, xd)
            - np.einsum('lji,l->ij', dm, xd)
        )
        return c

    def force(self, theta: FloatArray, x: FloatArray) -> FloatArray:
        """G(x) = sum_k phi_k g_i,k (eq. 5.17), shape (n,)."""
        if not self.gravity:
            return np.zeros(self.n)
        phi = self.rbf.value(x)
        g = np.asarray(theta[self.r * len(self.pairs):]).reshape(self.n, self.r)
        return np.asarray(g @ phi)

    def regressor(
        self, x: FloatArray, x_dot: FloatArray, v: FloatArray, v_dot: FloatArray
    ) -> FloatArray:
        """Y with ``Y theta = M(x) v' + C(x, x') v + G(x)`` (eq. 5.18), shape (n, n_params)."""
        phi, grad = self.rbf.value_and_gradient(x)
        cols: list[FloatArray] = []
        if self.pairs:
            gx = grad @ x_dot
            gv = grad @ v
            for e_ab in self._basis:
                ev_dot = e_ab @ v_dot
                ev = e_ab @ v
                ex = e_ab @ x_dot
                q = float(ex @ v)
                block = np.outer(ev_dot, phi) + 0.5 * (
                    np.outer(ev, gx) + np.outer(ex, gv) - grad.T * q)
                cols.append(block)
        if self.gravity:
            for i in range(self.n):
                block = np.zeros((self.n, self.r))
                block[i] = phi
                cols.append(block)
        return np.hstack(cols)


@dataclass(frozen=True)
class InternalModelConfig:
    """Seed 003 ch. 5 parameters (task space, planar arm defaults)."""

    kp: tuple[float, ...] = param((18.0,), 'K_rp', 'N/m', (0.0, INF))
    kd: tuple[float, ...] = param((6.0,), 'K_rd', 'N*s/m', (0.0, INF))
    sliding_gain: tuple[float, ...] = param((3.0,), "Lambda of s = x~' + Lambda x~", '1/s',
                                            (0.0, INF))
    gamma: float = param(10.0, 'Gamma = gamma I of eq. 5.11 (adaptation uses Gamma^-1)', 's',
                         (1e-12, INF))
    decay_lambda: float = param(INF, 'lambda of eq. 5.11 force decay; inf disables it', 's',
                                (1e-6, INF))
    model: str = param('inertial', "'inertial' (eq. 5.18) or 'non_inertial' (ref. [62])", '')
    include_gravity: bool = param(False, 'also learn G(x) in the inertial model', '')
    rbf_low: tuple[float, ...] = param((-0.2, 0.15), 'lowest RBF centre per axis', 'm')
    rbf_high: tuple[float, ...] = param((0.2, 0.55), 'highest RBF centre per axis', 'm')
    rbf_per_axis: int = param(5, 'RBF centres per axis', '', (1, 50))
    rbf_variance: float = param(0.0025, 'sigma of eq. 5.13 (a variance)', 'm^2', (1e-12, INF))
    effort_limit: tuple[float, ...] = param((40.0,), 'force limit per axis', 'N', (0.0, INF))

    def __post_init__(self) -> None:
        check_ranges(self)
        if self.model not in MODELS:
            raise ConfigError(f'model = {self.model!r}; valid: {", ".join(MODELS)}')
        if len(self.rbf_low) != len(self.rbf_high) or not self.rbf_low:
            raise ConfigError('rbf_low and rbf_high must have the same (non-zero) length')
        if any(lo > hi for lo, hi in zip(self.rbf_low, self.rbf_high, strict=True)):
            raise ConfigError('rbf_low must be <= rbf_high on every axis')


class InternalModelController(Controller[InternalModelConfig]):
    """Seed 003 ch. 5 controller (see module docstring)."""

    name: ClassVar[str] = 'internal_model'
    config_type: ClassVar[type[Any]] = InternalModelConfig

    def __init__(self, config: InternalModelConfig, n_joints: int) -> None:
        super().__init__(config, n_joints)
        c = config
        if len(c.rbf_low) != self.n:
            raise ConfigError(
                f'rbf_low/rbf_high have {len(c.rbf_low)} axes but the controller has '
                f'{self.n} coordinates')
        self.kp = per_joint(c.kp, self.n, 'kp')
        self.kd = per_joint(c.kd, self.n, 'kd')
        self.lam = per_joint(c.sliding_gain, self.n, 'sliding_gain')
        rbf = RbfGrid.from_variance(np.array(c.rbf_low), np.array(c.rbf_high), c.rbf_per_axis,
                                    c.rbf_variance)
        self.model = UnstructuredModel(rbf, inertial=c.model == 'inertial',
                                       gravity=c.include_gravity)
        self.reset()

    def reset(self) -> None:
        self.theta = np.zeros(self.model.n_params)
        self.last_rate = np.zeros(self.model.n_params)
        self.last_s = np.zeros(self.n)

    def step(self, inp: ControlInput, dt: float) -> ControlOutput:
        self._check_input(inp, dt)
        c = self.config
        x_t = inp.position - inp.target_position
        x_t_dot = inp.velocity - inp.target_velocity
        s = x_t_dot + self.lam * x_t
        v = inp.target_velocity - self.lam * x_t
        v_dot = inp.target_acceleration - self.lam * x_t_dot
        y = self.model.regressor(inp.position, inp.velocity, v, v_dot)
        y_theta = y @ self.theta
        force = y_theta - self.kp * x_t - self.kd * x_t_dot
        rate = -(1.0 / c.gamma) * (y.T @ s)  # erratum E6: V' <= 0 with this sign
        if math.isfinite(c.decay_lambda):
            gram = y @ y.T + 1e-12 * np.eye(self.n)
            rate -= (1.0 / c.decay_lambda) * (y.T @ np.linalg.solve(gram, y_theta))
        effort, saturated = saturate(force, self.effort_limit)
        if saturated:
            # The applied force is not eq. 5.7's, so the Lyapunov argument does not cover
            # this tick: hold the estimates rather than learn from a clipped command.
            rate = np.zeros_like(rate)
        self.last_rate = rate
        self.last_s = s
        self.theta = self.theta + dt * rate
        params: dict[str, float] = {'theta_norm': float(np.linalg.norm(self.theta))}
        params.update(joint_parameters('s', s))
        return ControlOutput(effort=effort, assistance=effort.copy(),
                             reference=inp.target_position.copy(), saturated=saturated,
                             parameters=params)

    def get_state(self) -> dict[str, Any]:
        return {'model': self.config.model, 'theta': self.theta.tolist()}

    def set_state(self, state: dict[str, Any]) -> None:
        if state.get('model') != self.config.model:
            raise ConfigError(
                f"state key 'model': {state.get('model')!r} does not match {self.config.model!r}")
        self.theta = read_state_array(state, 'theta', (self.model.n_params,))
