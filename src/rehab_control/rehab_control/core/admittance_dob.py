"""Admittance control with an inner robust position loop and LKF disturbance estimator.

Seed 002 section 3.4.1 (SPEC 2.2), per joint:

* Admittance filter (eq. 3.1): ``tau_a = M_d q_a'' + B_d q_a' + K_d q_a``; the applied
  torque tau_a (= J^T F, here ``inp.interaction``) drives the reference offset q_a, and the
  reference tracked by the inner loop is ``q_r = target + q_a`` (with a constant target
  this is the seed's pure admittance reference; ``use_admittance = False`` tracks the
  target alone, the seed's position-control assistance).
* Plant model (eq. 3.7-3.9): ``K_tr i_r = M q'' + B_v q' + d``.
* State feedback (eqs. 3.13-3.16): ``u = -k_p q - k_d q' + r``,
  ``r = k_p q_r + i_d + i_c``, ``i_d = d_hat / K_tr``,
  ``i_c = (M / K_tr) q_r'' + (B_v / K_tr + k_d) q_r'``.
* Gains by pole placement (:func:`rehab_control.core.design.pole_placement`), unless given.
* Disturbance estimate d_hat from :class:`rehab_control.core.kalman.DisturbanceKalman`
  (eqs. 3.24-3.30), propagated with the current actually commanded (after the current
  limit) so a saturated command does not corrupt the estimate.

Resistive mode (seed 002 RAT, :meth:`AdmittanceDobController.set_resistive`): the reference
is the pure admittance response ``q_r = q_anchor + q_a`` - the robot moves only as far as
the subject pushes it against M_d, B_d, K_d; the target is ignored (the supervisor still
checks the deviation from it and switches to position control, the seed's assistance).
Entering, the anchor is chosen so the reference position is continuous; leaving, q_a is
cleared and the reference returns to the target (the caller blends the effort step).

Output torque = K_tr i_r (N*m), clipped at ``effort_limit``; the current i_r (A), d_hat and
the gains are reported in ``parameters``. ``assistance`` is the torque of the feedback
terms ``K_tr (k_p (q_r - q) + k_d (q_r' - q'))``.
Deviation from the seed: the filter starts at the measured state ``[q(0), q'(0), 0]``
instead of zero so a joint that does not start at 0 rad causes no start-up transient.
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
from rehab_control.core.design import pole_placement
from rehab_control.core.kalman import DisturbanceKalman
from rehab_control.errors import ConfigError

__all__ = ['AdmittanceDobConfig', 'AdmittanceDobController']

INF = math.inf


@dataclass(frozen=True)
class AdmittanceDobConfig:
    """RehabRoby low-level controller parameters (defaults: elbow axis theta4, Table 4.1)."""

    inertia: tuple[float, ...] = param((2.0,), 'mean axis inertia M (Table 4.1)', 'kg*m^2',
                                       (1e-9, INF))
    viscous: tuple[float, ...] = param((0.0139,), 'viscous friction B_v (Table 4.1)',
                                       'N*m*s/rad', (0.0, INF))
    torque_constant: tuple[float, ...] = param((1.98,), 'K_tr = k_t * gear ratio', 'N*m/A',
                                               (1e-9, INF))
    zeta: float = param(1.0 / math.sqrt(2.0), 'pole-placement damping ratio xi', '',
                        (1e-6, 100.0))
    time_constant: float = param(0.4, 'pole-placement characteristic time T', 's',
                                 (1e-6, 100.0))
    k_p: tuple[float, ...] = param((), 'state-feedback k_p; empty = pole placement', 'A/rad',
                                   (0.0, INF))
    k_d: tuple[float, ...] = param((), 'state-feedback k_d; empty = pole placement',
                                   'A*s/rad', (0.0, INF))
    adm_inertia: tuple[float, ...] = param((4.0,), 'admittance M_d (elbow 4, shoulder 2)',
                                           'kg*m^2', (1e-9, INF))
    adm_damping: tuple[float, ...] = param((3.0,), 'admittance B_d (elbow 3, shoulder 120)',
                                           'N*m*s/rad', (0.0, INF))
    adm_stiffness: tuple[float, ...] = param((0.0,), 'admittance K_d', 'N*m/rad', (0.0, INF))
    use_admittance: bool = param(True, 'add the admittance offset to the target', '')
    use_estimator: bool = param(True, 'feed the LKF disturbance estimate forward (i_d)', '')
    kalman_r: float = param(1e-6, 'LKF measurement variance R', 'rad^2', (1e-15, INF))
    kalman_q: tuple[float, ...] = param((0.1, 0.1, 1e6), 'LKF process covariance diag Q',
                                        '', (0.0, INF))
    sample_time: float = param(0.002, 'LKF sample time T_s (500 Hz)', 's', (1e-6, 1.0))
    effort_limit: tuple[float, ...] = param((34.9,), 'joint torque limit (SPEC 1.2)', 'N*m',
                                            (0.0, INF))

    def __post_init__(self) -> None:
        check_ranges(self)
        if len(self.kalman_q) != 3:
            raise ConfigError(f'kalman_q must have 3 entries (q, dq, d), got {self.kalman_q!r}')
        if bool(self.k_p) != bool(self.k_d):
            raise ConfigError('k_p and k_d must be given together (or both left empty)')


class AdmittanceDobController(Controller[AdmittanceDobConfig]):
    """Seed 002 admittance + robust position control with LKF (see module docstring)."""

    name: ClassVar[str] = 'admittance_dob'
    config_type: ClassVar[type[Any]] = AdmittanceDobConfig

    def __init__(self, config: AdmittanceDobConfig, n_joints: int) -> None:
        super().__init__(config, n_joints)
        n, c = self.n, config
        self.m = per_joint(c.inertia, n, 'inertia')
        self.bv = per_joint(c.viscous, n, 'viscous')
        self.ktr = per_joint(c.torque_constant, n, 'torque_constant')
        if c.k_p:
            self.kp = per_joint(c.k_p, n, 'k_p')
            self.kd = per_joint(c.k_d, n, 'k_d')
        else:
            gains = [
                pole_placement(self.m[j], self.bv[j], self.ktr[j], c.zeta, c.time_constant)
                for j in range(n)
            ]
            self.kp = np.array([g[0] for g in gains])
            self.kd = np.array([g[1] for g in gains])
        self.md = per_joint(c.adm_inertia, n, 'adm_inertia')
        self.bd = per_joint(c.adm_damping, n, 'adm_damping')
        self.kd_adm = per_joint(c.adm_stiffness, n, 'adm_stiffness')
        self.current_limit = self.effort_limit / self.ktr
        self.kalman = DisturbanceKalman.for_joints(
            self.m, self.bv, self.ktr, c.sample_time, q=c.kalman_q, r=c.kalman_r)
        self.reset()

    def reset(self) -> None:
        n = self.n
        self.q_a = np.zeros(n)
        self.q_a_dot = np.zeros(n)
        self.u_prev = np.zeros(n)
        self.kalman.reset()
        self._started = False
        self.resistive = False
        self._anchor: np.ndarray | None = None
        self._q_r_prev: np.ndarray | None = None

    def set_resistive(self, on: bool) -> None:
        """Track the pure admittance response (True) or target + admittance (False)."""
        if on == self.resistive:
            return
        self.resistive = on
        if on:
            # keep the reference position where it is: q_anchor + q_a = previous q_r
            self._anchor = None if self._q_r_prev is None else self._q_r_prev - self.q_a
        else:
            self._anchor = None
            self.q_a = np.zeros(self.n)
            self.q_a_dot = np.zeros(self.n)

    def step(self, inp: ControlInput, dt: float) -> ControlOutput:
        self._check_input(inp, dt)
        cfg = self.config
        if cfg.use_admittance:
            q_a_dd = (inp.interaction - self.bd * self.q_a_dot - self.kd_adm * self.q_a) / self.md
            self.q_a_dot = self.q_a_dot + dt * q_a_dd
            self.q_a = self.q_a + dt * self.q_a_dot
        else:
            q_a_dd = np.zeros(self.n)
        if self.resistive:
            if self._anchor is None:   # resistive from the first step: start where it is
                self._anchor = np.asarray(inp.position, dtype=float) - self.q_a
            q_r = self._anchor + self.q_a
            q_r_dot = self.q_a_dot.copy()
            q_r_dd = q_a_dd
        else:
            q_r = inp.target_position + self.q_a
            q_r_dot = inp.target_velocity + self.q_a_dot
            q_r_dd = inp.target_acceleration + q_a_dd
        self._q_r_prev = q_r
        if not self._started:
            self.kalman.reset(np.column_stack([inp.position, inp.velocity, np.zeros(self.n)]))
            self._started = True
        est = self.kalman.update(self.u_prev, inp.position)
        d_hat = est[:, 2]
        i_d = d_hat / self.ktr if cfg.use_estimator else np.zeros(self.n)
        i_c = (self.m / self.ktr) * q_r_dd + (self.bv / self.ktr + self.kd) * q_r_dot
        r = self.kp * q_r + i_d + i_c
        u = -self.kp * inp.position - self.kd * inp.velocity + r
        u_sat, _ = saturate(u, self.current_limit)
        self.u_prev = u_sat
        effort, saturated = saturate(self.ktr * u_sat, self.effort_limit)
        saturated = saturated or bool(np.any(u_sat != u))
        feedback = self.ktr * (self.kp * (q_r - inp.position) + self.kd * (q_r_dot - inp.velocity))
        params: dict[str, float] = {}
        params.update(joint_parameters('i_r', u_sat))
        params.update(joint_parameters('d_hat', d_hat))
        params.update(joint_parameters('kp', self.kp))
        params.update(joint_parameters('kd', self.kd))
        return ControlOutput(
            effort=effort,
            assistance=np.clip(feedback, -self.effort_limit, self.effort_limit),
            reference=q_r,
            saturated=saturated,
            parameters=params,
        )

    @property
    def disturbance_estimate(self) -> np.ndarray:
        """Current d_hat per joint (N*m)."""
        return self.kalman.disturbance

    def get_state(self) -> dict[str, Any]:
        # Nothing adapts across sessions; the admittance offset is per-session state.
        return {'q_a': self.q_a.tolist(), 'q_a_dot': self.q_a_dot.tolist()}

    def set_state(self, state: dict[str, Any]) -> None:
        q_a = read_state_array(state, 'q_a', (self.n,))
        q_a_dot = read_state_array(state, 'q_a_dot', (self.n,))
        self.q_a, self.q_a_dot = q_a, q_a_dot
