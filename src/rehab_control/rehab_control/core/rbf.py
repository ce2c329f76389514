"""Gaussian radial basis functions with analytic derivatives (seed 003 eqs. 3.3 and 5.13).

Seed 003 writes two different normalisations (erratum E7), kept as written:

* eq. 3.3 (FINGER assist-as-needed): ``g_k = exp(-||x - mu_k||^2 / sigma^2)`` where sigma is
  a *width* in metres -> use ``RbfGrid.from_width``.
* eq. 5.13 (internal-model control): ``phi_k = exp(-||x - mu_k||^2 / (2 sigma))`` where
  sigma is a *variance* in m^2 -> use ``RbfGrid.from_variance``.

Internally both are ``exp(-||x - mu||^2 * inv_scale)``.
"""

from __future__ import annotations

import itertools

import numpy as np

from rehab_control.core.base import FloatArray

__all__ = ['RbfGrid']


class RbfGrid:
    """A set of isotropic Gaussian RBFs on a regular grid of centres in R^d.

    Args:
        centers: (R, d) array of centres mu_k.
        inv_scale: c in ``exp(-c ||x - mu||^2)`` (1/m^2).
    """

    def __init__(self, centers: FloatArray, inv_scale: float) -> None:
        self.centers = np.atleast_2d(np.asarray(centers, dtype=float))
        if inv_scale <= 0.0:
            raise ValueError('RBF scale must be positive')
        self.inv_scale = float(inv_scale)

    @property
    def size(self) -> int:
        """Number of basis functions R."""
        return int(self.centers.shape[0])

    @property
    def dim(self) -> int:
        """Dimension d of the input space."""
        return int(self.centers.shape[1])

    @staticmethod
    def grid_centers(low: FloatArray, high: FloatArray, per_axis: int) -> FloatArray:
        """Evenly spaced centres, ``per_axis`` per coordinate, endpoints included."""
        low = np.atleast_1d(np.asarray(low, dtype=float))
        high = np.atleast_1d(np.asarray(high, dtype=float))
        axes = [np.linspace(lo, hi, per_axis) for lo, hi in zip(low, high, strict=True)]
        return np.array(list(itertools.product(*axes)), dtype=float)

    @classmethod
    def from_width(cls, low: FloatArray, high: FloatArray, per_axis: int, width: float) -> RbfGrid:
        """Grid with seed 003 eq. 3.3 normalisation, ``exp(-d^2 / width^2)`` (width in m)."""
        return cls(cls.grid_centers(low, high, per_axis), 1.0 / (width * width))

    @classmethod
    def from_variance(
        cls, low: FloatArray, high: FloatArray, per_axis: int, variance: float
    ) -> RbfGrid:
        """Grid with seed 003 eq. 5.13 normalisation, ``exp(-d^2 / (2 variance))`` (m^2)."""
        return cls(cls.grid_centers(low, high, per_axis), 1.0 / (2.0 * variance))

    def value(self, x: FloatArray) -> FloatArray:
        """phi(x), shape (R,)."""
        diff = np.asarray(x, dtype=float)[None, :] - self.centers
        return np.asarray(np.exp(-self.inv_scale * np.einsum('kd,kd->k', diff, diff)))

    def value_and_gradient(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """phi(x) (R,) and its analytic gradient d phi_k / d x_l, shape (R, d).

        d phi_k / d x_l = -2 c (x_l - mu_kl) phi_k  (= -(x_l - mu_kl) phi_k / sigma for eq.
        5.13, which is seed 003 eq. 5.15-5.16's L_i factor).
        """
        diff = np.asarray(x, dtype=float)[None, :] - self.centers
        phi = np.exp(-self.inv_scale * np.einsum('kd,kd->k', diff, diff))
        grad = (-2.0 * self.inv_scale) * diff * phi[:, None]
        return phi, grad
