"""Discrete linear Kalman filter for the equivalent joint disturbance (seed 002 section 3.4.1).

Each joint is modelled as ``M q'' = K_tr u - B_v q' - d`` (seed 002 eq. 3.7-3.9 with the
equivalent disturbance d) and the state is augmented with d as a random walk, so the
filter estimates ``x = [q, q', d]`` from the position measurement alone.

The class is batched: it runs ``n`` independent 3-state filters at once (one per joint) and
is usable offline on recorded data (feed ``update(u_prev, y)`` sample by sample).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rehab_control.core.base import FloatArray

__all__ = ['DisturbanceKalman', 'joint_disturbance_model']


def joint_disturbance_model(
    inertia: float,
    viscous: float,
    torque_constant: float,
    sample_time: float,
    k_p: float = 0.0,
    k_d: float = 0.0,
) -> tuple[FloatArray, FloatArray]:
    """Discrete (A, B) of the augmented joint model, seed 002 eqs. 3.24-3.25.

    ``A = I + T_s [[0, 1, 0], [-K_tr k_p / M, -B_v/M - K_tr k_d / M, -1/M], [0, 0, 0]]`` and
    ``B = T_s [0, K_tr / M, 0]^T`` (forward Euler). With the state-feedback gains k_p, k_d
    the input is the seed's reference input r (closed-loop form of eq. 3.21); with
    ``k_p = k_d = 0`` it is the open-loop form whose input is the applied current u, which
    stays correct when the current saturates.
    """
    m, b, k, ts = float(inertia), float(viscous), float(torque_constant), float(sample_time)
    a_c = np.array(
        [
            [0.0, 1.0, 0.0],
            [-k * k_p / m, -b / m - k * k_d / m, -1.0 / m],
            [0.0, 0.0, 0.0],
        ]
    )
    a = np.eye(3) + ts * a_c
    bvec = ts * np.array([0.0, k / m, 0.0])
    return a, bvec


class DisturbanceKalman:
    """``n`` independent discrete LKFs on ``[q, q', d]`` (seed 002 eqs. 3.26-3.30).

    Predict:  x^-(k) = A x(k-1) + B u(k-1);   P^-(k) = A P(k-1) A^T + Q      (3.26, 3.27)
    Correct:  G = P^- C^T (C P^- C^T + R)^-1;  x(k) = x^- + G (y(k) - C x^-)   (3.28, 3.29)
              P(k) = (I - G C) P^-                                          (3.30)
    with C = [1 0 0]. Seed values: R = 1e-6, Q = diag(0.1, 0.1, 1e6), x(0) = 0, P(0) = 0.

    Args:
        a: (n, 3, 3) or (3, 3) transition matrices.
        b: (n, 3) or (3,) input vectors.
        q: process covariance diagonal, (3,) or (n, 3).
        r: measurement variance, scalar or (n,).
    """

    def __init__(
        self,
        a: FloatArray,
        b: FloatArray,
        q: Sequence[float] | FloatArray = (0.1, 0.1, 1e6),
        r: float | FloatArray = 1e-6,
    ) -> None:
        a = np.asarray(a, dtype=float)
        if a.ndim == 2:
            a = a[None]
        self.n = int(a.shape[0])
        self.a = a
        self.b = np.broadcast_to(np.asarray(b, dtype=float), (self.n, 3)).copy()
        qd = np.broadcast_to(np.asarray(q, dtype=float), (self.n, 3))
        self.q = np.zeros((self.n, 3, 3))
        self.q[:, [0, 1, 2], [0, 1, 2]] = qd
        self.r = np.broadcast_to(np.asarray(r, dtype=float), (self.n,)).copy()
        self.x = np.zeros((self.n, 3))
        self.p = np.zeros((self.n, 3, 3))
        self._primed = False

    @classmethod
    def for_joints(
        cls,
        inertia: FloatArray,
        viscous: FloatArray,
        torque_constant: FloatArray,
        sample_time: float,
        q: Sequence[float] | FloatArray = (0.1, 0.1, 1e6),
        r: float = 1e-6,
        k_p: FloatArray | None = None,
        k_d: FloatArray | None = None,
    ) -> DisturbanceKalman:
        """Build the filter bank from per-joint model parameters (see joint_disturbance_model)."""
        m = np.atleast_1d(np.asarray(inertia, dtype=float))
        n = m.size
        bv = np.broadcast_to(np.asarray(viscous, dtype=float), (n,))
        kt = np.broadcast_to(np.asarray(torque_constant, dtype=float), (n,))
        kp = np.zeros(n) if k_p is None else np.broadcast_to(np.asarray(k_p, dtype=float), (n,))
        kd = np.zeros(n) if k_d is None else np.broadcast_to(np.asarray(k_d, dtype=float), (n,))
        mats = [
            joint_disturbance_model(m[j], bv[j], kt[j], sample_time, kp[j], kd[j])
            for j in range(n)
        ]
        return cls(np.stack([a for a, _ in mats]), np.stack([b for _, b in mats]), q, r)

    def reset(self, x0: FloatArray | None = None) -> None:
        """Restart with x(0) = x0 (default zeros, as in the seed) and P(0) = 0."""
        self.x = np.zeros((self.n, 3)) if x0 is None else np.array(x0, dtype=float).reshape(
            self.n, 3
        )
        self.p = np.zeros((self.n, 3, 3))
        self._primed = False

    def update(self, u_prev: FloatArray, y: FloatArray) -> FloatArray:
        """One predict/correct cycle; returns the corrected estimates, shape (n, 3).

        ``u_prev`` is the input applied over the last sample (ignored on the first call,
        which only corrects the initial estimate with ``y``).
        """
        y = np.asarray(y, dtype=float).reshape(self.n)
        if self._primed:
            u = np.asarray(u_prev, dtype=float).reshape(self.n)
            x_pred = np.einsum('nij,nj->ni', self.a, self.x) + self.b * u[:, None]
            p_pred = np.einsum('nij,njk,nlk->nil', self.a, self.p, self.a) + self.q
        else:
            x_pred = self.x
            p_pred = self.p
            self._primed = True
        denom = p_pred[:, 0, 0] + self.r
        gain = p_pred[:, :, 0] / denom[:, None]
        innovation = y - x_pred[:, 0]
        self.x = x_pred + gain * innovation[:, None]
        self.p = p_pred - gain[:, :, None] * p_pred[:, None, 0, :]
        return self.x

    @property
    def disturbance(self) -> FloatArray:
        """Current estimate of the equivalent disturbance d (N*m), shape (n,)."""
        return self.x[:, 2].copy()
