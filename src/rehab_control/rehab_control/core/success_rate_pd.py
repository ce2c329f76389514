"""PD assistance with success-rate gain adaptation for the note game (seed 003 section 2.3.4).

``F = k_p (x_d - x) + k_d (x_d' - x')`` per finger. After every judged, non-blocked note
the gains of the finger(s) of that note change (seed 003 section 2.3.4.1):

    hit  -> k_p -= rho_p,          k_d -= rho_d
    miss -> k_p += alpha rho_p,    k_d += alpha rho_d

clipped to [min, max]. At equilibrium the expected change is zero:
``-rho P + alpha rho (1 - P) = 0`` so the success probability converges to
``P = alpha / (alpha + 1)`` (seed 003 eq. 2.8): alpha = 1, 3, 99 target 50, 75, 99 %.

Blocked notes (about 15 %, seed 003): while ``set_blocked(True)`` the controller uses the
fixed high gains ``blocked_kp``/``blocked_kd`` so the robot holds the finger (the note
trajectory keeps the target at neutral) and the peak force measures effort; a blocked
note's result never adapts the gains, and the previous gains return afterwards.

``assistance`` is the whole PD force (everything this controller outputs assists).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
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

__all__ = ['SuccessRatePdConfig', 'SuccessRatePdController', 'lane_joints']

INF = math.inf


@dataclass(frozen=True)
class SuccessRatePdConfig:
    """Gains and adaptation steps (FINGER, prismatic coordinate in m, force in N)."""

    kp_init: tuple[float, ...] = param((100.0,), 'initial proportional gain', 'N/m',
                                       (0.0, INF))
    kd_init: tuple[float, ...] = param((5.0,), 'initial derivative gain', 'N*s/m', (0.0, INF))
    rho_p: float = param(5.0, 'k_p step rho per note', 'N/m', (0.0, INF))
    rho_d: float = param(0.25, 'k_d step per note', 'N*s/m', (0.0, INF))
    alpha: float = param(3.0, 'miss/hit step ratio; target success alpha/(alpha+1)', '',
                         (0.0, INF))
    kp_min: float = param(0.0, 'lower bound of k_p', 'N/m', (0.0, INF))
    kp_max: float = param(2000.0, 'upper bound of k_p', 'N/m', (0.0, INF))
    kd_min: float = param(0.0, 'lower bound of k_d', 'N*s/m', (0.0, INF))
    kd_max: float = param(100.0, 'upper bound of k_d', 'N*s/m', (0.0, INF))
    blocked_kp: float = param(3000.0, 'fixed k_p while a note is blocked', 'N/m', (0.0, INF))
    blocked_kd: float = param(40.0, 'fixed k_d while a note is blocked', 'N*s/m', (0.0, INF))
    effort_limit: tuple[float, ...] = param((26.75,), 'force limit (FINGER continuous)', 'N',
                                            (0.0, INF))

    def __post_init__(self) -> None:
        check_ranges(self)
        if self.kp_min > self.kp_max:
            raise ConfigError(f'kp_min = {self.kp_min} exceeds kp_max = {self.kp_max}')
        if self.kd_min > self.kd_max:
            raise ConfigError(f'kd_min = {self.kd_min} exceeds kd_max = {self.kd_max}')
        if any(not self.kp_min <= v <= self.kp_max for v in self.kp_init):
            raise ConfigError(f'kp_init = {self.kp_init!r} lies outside [kp_min, kp_max]')
        if any(not self.kd_min <= v <= self.kd_max for v in self.kd_init):
            raise ConfigError(f'kd_init = {self.kd_init!r} lies outside [kd_min, kd_max]')


def lane_joints(lane: int | None, n: int) -> Sequence[int]:
    """Joints a note lane adapts: 0 index, 1 middle, 2 both; None (or n == 1) = all."""
    if lane is None or n == 1 or lane == 2:
        return range(n)
    if lane in (0, 1) and lane < n:
        return (lane,)
    raise ValueError(f'lane {lane} does not exist for {n} joints')


class SuccessRatePdController(Controller[SuccessRatePdConfig]):
    """PD with success-rate adaptation and blocked notes (see module docstring)."""

    name: ClassVar[str] = 'success_rate_pd'
    config_type: ClassVar[type[Any]] = SuccessRatePdConfig

    def __init__(self, config: SuccessRatePdConfig, n_joints: int) -> None:
        super().__init__(config, n_joints)
        self.reset()

    def reset(self) -> None:
        self.kp = per_joint(self.config.kp_init, self.n, 'kp_init')
        self.kd = per_joint(self.config.kd_init, self.n, 'kd_init')
        self.blocked = False
        self.notes_adapted = 0

    def set_blocked(self, blocked: bool) -> None:
        self.blocked = bool(blocked)

    def on_note_result(self, hit: bool, blocked: bool, lane: int | None = None) -> None:
        """Adapt the gains of ``lane``'s finger(s) after a judged note (none if blocked)."""
        if blocked:
            return
        cfg = self.config
        scale = -1.0 if hit else cfg.alpha
        idx = list(lane_joints(lane, self.n))
        self.kp[idx] = np.clip(self.kp[idx] + scale * cfg.rho_p, cfg.kp_min, cfg.kp_max)
        self.kd[idx] = np.clip(self.kd[idx] + scale * cfg.rho_d, cfg.kd_min, cfg.kd_max)
        self.notes_adapted += 1

    def step(self, inp: ControlInput, dt: float) -> ControlOutput:
        self._check_input(inp, dt)
        if self.blocked:
            kp = np.full(self.n, self.config.blocked_kp)
            kd = np.full(self.n, self.config.blocked_kd)
        else:
            kp, kd = self.kp, self.kd
        force = kp * (inp.target_position - inp.position) + kd * (
            inp.target_velocity - inp.velocity)
        effort, saturated = saturate(force, self.effort_limit)
        params: dict[str, float] = {}
        params.update(joint_parameters('kp', kp))
        params.update(joint_parameters('kd', kd))
        params['blocked'] = 1.0 if self.blocked else 0.0
        return ControlOutput(effort=effort, assistance=effort.copy(),
                             reference=inp.target_position.copy(), saturated=saturated,
                             parameters=params)

    def get_state(self) -> dict[str, Any]:
        return {'kp': self.kp.tolist(), 'kd': self.kd.tolist()}

    def set_state(self, state: dict[str, Any]) -> None:
        cfg = self.config
        kp = read_state_array(state, 'kp', (self.n,))
        kd = read_state_array(state, 'kd', (self.n,))
        if np.any(kp < cfg.kp_min) or np.any(kp > cfg.kp_max):
            raise ConfigError(f"state key 'kp': {kp.tolist()} outside [kp_min, kp_max]")
        if np.any(kd < cfg.kd_min) or np.any(kd > cfg.kd_max):
            raise ConfigError(f"state key 'kd': {kd.tolist()} outside [kd_min, kd_max]")
        self.kp, self.kd = kp, kd
