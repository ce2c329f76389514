"""Plain-numpy plant integration shared by the control tests (no MuJoCo needed here)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rehab_control.core.base import ControlInput

Deriv = Callable[[np.ndarray], np.ndarray]


def rk4(f: Deriv, x: np.ndarray, h: float, substeps: int = 1) -> np.ndarray:
    """Advance x' = f(x) by h with `substeps` classical Runge-Kutta steps (input held)."""
    dt = h / substeps
    for _ in range(substeps):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def control_input(
    t: float,
    q: np.ndarray | float,
    qd: np.ndarray | float,
    target: tuple[np.ndarray, np.ndarray, np.ndarray],
    interaction: np.ndarray | float = 0.0,
) -> ControlInput:
    """Build a ControlInput from scalars or arrays (shape taken from the target)."""
    pos, vel, acc = (np.atleast_1d(np.asarray(a, dtype=float)) for a in target)
    n = pos.size
    return ControlInput(
        t=t,
        position=np.broadcast_to(np.asarray(q, dtype=float), (n,)).copy(),
        velocity=np.broadcast_to(np.asarray(qd, dtype=float), (n,)).copy(),
        interaction=np.broadcast_to(np.asarray(interaction, dtype=float), (n,)).copy(),
        target_position=pos,
        target_velocity=vel,
        target_acceleration=acc,
    )
