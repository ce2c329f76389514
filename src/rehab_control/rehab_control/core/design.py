"""Controller gain design (ROS-free): pole placement (seed 002) and exponential gains (seed 004).

Both functions raise :class:`~rehab_control.errors.ConfigError` on impossible input, so the
``rehab-gains`` CLI and the node parameter callbacks can report a reason.
"""

from __future__ import annotations

import math

from rehab_control.errors import ConfigError

__all__ = ['exp_gains', 'exp_torque', 'pole_placement']


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ConfigError(f'{name} must be a positive finite number, got {value!r}')
    return v


def pole_placement(
    inertia: float, viscous: float, torque_constant: float, zeta: float, time_constant: float
) -> tuple[float, float]:
    """State-feedback gains (k_p, k_d) of one RehabRoby joint by pole placement.

    Seed 002 eqs. 3.18-3.20: the closed loop ``M s^2 + (B_v + K_tr k_d) s + K_tr k_p`` has
    damping ratio ``xi = (B_v + K_tr k_d) / (2 sqrt(M K_tr k_p))``, natural frequency
    ``w0 = sqrt(K_tr k_p / M)`` and characteristic time ``T = 1 / (xi w0)``. Solving for the
    gains:

        w0  = 1 / (xi T)
        k_p = M w0^2 / K_tr                 [A/rad]
        k_d = (2 xi w0 M - B_v) / K_tr      [A*s/rad]

    Args:
        inertia: mean axis inertia M (kg*m^2).
        viscous: viscous friction B_v (N*m*s/rad), >= 0.
        torque_constant: K_tr = k_t * gear ratio (N*m/A).
        zeta: desired damping ratio xi (> 0; the seed uses 1/sqrt(2)).
        time_constant: desired characteristic time T (s; the seed uses 0.4 s).

    Raises:
        ConfigError: non-positive inputs, or B_v so large that k_d would be negative.
    """
    m = _positive('inertia', inertia)
    k_tr = _positive('torque_constant', torque_constant)
    xi = _positive('zeta', zeta)
    t = _positive('time_constant', time_constant)
    b = float(viscous)
    if not math.isfinite(b) or b < 0.0:
        raise ConfigError(f'viscous must be a finite number >= 0, got {viscous!r}')
    w0 = 1.0 / (xi * t)
    k_p = m * w0 * w0 / k_tr
    k_d = (2.0 * xi * w0 * m - b) / k_tr
    if k_d < 0.0:
        raise ConfigError(
            f'viscous = {b} already damps more than zeta = {xi}, T = {t} s require '
            f'(k_d would be {k_d:.4g} A*s/rad); lower viscous or raise zeta'
        )
    return k_p, k_d


def exp_torque(k1: float, k2: float, error: float) -> float:
    """Magnitude of the exponential impedance torque, seed 004 eq. 3: K1 (exp(K2 e) - 1)."""
    return k1 * math.expm1(k2 * error)


def exp_gains(
    slope: float, max_error: float, max_torque: float, tol: float = 1e-12
) -> tuple[float, float]:
    """Gains (K1, K2) of the exponential impedance law from seed 004's selection procedure.

    Seed 004 eqs. 5-8: with the initial slope ``S0 = K1 K2`` (N*m/rad), the curve
    ``tau(e) = K1 (exp(K2 e) - 1)`` must pass through ``(e_max, tau_max)``:

        tau_max = K1 (exp(S0 e_max / K1) - 1).                                   (eq. 8)

    Substituting ``u = S0 e_max / K1`` gives ``(exp(u) - 1) / u = tau_max / (S0 e_max)``,
    whose left side rises monotonically from 1 (u -> 0) to infinity, so a solution exists
    iff ``tau_max > S0 e_max`` (the exponential must lie above its own tangent line). It is
    found by bisection on ``log((e^u - 1) / u)`` (no scipy), then ``K1 = S0 e_max / u`` and
    ``K2 = S0 / K1`` (eq. 6).

    Args:
        slope: initial rate of change of torque S0 (N*m/rad).
        max_error: maximum allowed angle error e_max (rad).
        max_torque: torque at e_max, tau_max (N*m).
        tol: relative tolerance on u.

    Raises:
        ConfigError: non-positive input, or ``max_torque <= slope * max_error``.
    """
    s0 = _positive('slope', slope)
    e = _positive('max_error', max_error)
    tau = _positive('max_torque', max_torque)
    linear = s0 * e
    ratio = tau / linear
    if ratio <= 1.0 + 1e-12:
        raise ConfigError(
            f'no exponential gains: max_torque = {tau} N*m must exceed slope * max_error = '
            f'{linear:.6g} N*m (the curve K1(exp(K2 e)-1) lies above its tangent S0*e)'
        )
    target = math.log(ratio)

    def g(u: float) -> float:
        # log((e^u - 1)/u) evaluated without overflow for large u.
        if u > 50.0:
            return u + math.log1p(-math.exp(-u)) - math.log(u)
        return math.log(math.expm1(u) / u)

    lo, hi = 1e-12, 1.0
    while g(hi) < target:
        hi *= 2.0
        if hi > 1e6:  # pragma: no cover - ratio would have to be astronomically large
            raise ConfigError(f'max_torque / (slope * max_error) = {ratio:.3g} is too large')
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if g(mid) < target:
            lo = mid
        else:
            hi = mid
        if hi - lo <= tol * hi:
            break
    u = 0.5 * (lo + hi)
    k1 = linear / u
    k2 = s0 / k1
    return k1, k2
