"""Gravity / friction compensation models used as hooks by the controllers (ROS-free).

A gravity model is any callable ``position (n,) -> torque (n,)`` (N*m) returning the torque
the actuators must add to hold the robot (and, if wanted, the passive limb) against gravity.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rehab_control.core.base import FloatArray

GravityModel = Callable[[FloatArray], FloatArray]

__all__ = ['GravityModel', 'SinusoidalGravity', 'coulomb_compensation']


class SinusoidalGravity:
    """Per-joint gravity torque ``G_j sin(q_j + offset_j)`` minus a counterbalance on joint 0.

    This is the single-link model of seed 000 eq. 4 (``G l sin(theta)``) applied per joint.
    For the lower-limb exoskeleton of seed 004 the hip's 12 kg counterbalance produces a
    moment that opposes the robot's own; ``counterbalance`` (N*m) is that moment's amplitude
    and is subtracted from joint 0 with the same angular dependence ("for the hip joint the
    required gravitational torque is reduced by the moment of the counterbalance").

    Args:
        moment: G_j (N*m), the gravity moment amplitude of each joint.
        offset: angle (rad) added to q_j so that the moment is maximal at q + offset = pi/2.
        counterbalance: counterbalance moment amplitude on joint 0 (N*m).
    """

    def __init__(
        self, moment: FloatArray, offset: FloatArray | None = None, counterbalance: float = 0.0
    ) -> None:
        self.moment = np.asarray(moment, dtype=float).copy()
        self.offset = (
            np.zeros_like(self.moment) if offset is None else np.asarray(offset, dtype=float)
        )
        if self.offset.shape != self.moment.shape:
            raise ValueError('gravity offset must have the same shape as moment')
        self.counterbalance = float(counterbalance)

    def __call__(self, position: FloatArray) -> FloatArray:
        angle = np.asarray(position, dtype=float) + self.offset
        tau: FloatArray = np.asarray(self.moment * np.sin(angle), dtype=float)
        if self.counterbalance != 0.0 and tau.size > 0:
            tau[0] -= self.counterbalance * np.sin(angle[0])
        return tau


def coulomb_compensation(
    velocity: FloatArray, friction: FloatArray, threshold: FloatArray
) -> FloatArray:
    """Feed-forward Coulomb friction along the velocity (seed 003 section 2.3.2.4).

    Adds ``friction * sign(v)`` only where ``|v| > threshold`` so the compensator does not
    chatter at rest (FINGER: 0.0137 N static friction).
    """
    v = np.asarray(velocity, dtype=float)
    return np.where(np.abs(v) > threshold, friction * np.sign(v), 0.0)
