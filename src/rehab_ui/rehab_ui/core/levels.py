"""Assistance levels a controller offers the therapist, and the gains of each.

Seed 004 (sec. 5, Tables 6-7) gives the lower-limb exoskeleton three assistance levels of
the exponential impedance law, each an initial slope S0 and an allowed error e_max at the
joint's torque limit: low (30 N*m/rad, 0.07 rad), medium (100, 0.05), high (300, 0.03).
The gains K1, K2 follow from the seed's own selection procedure
(:func:`rehab_control.core.design.exp_gains`) and are set on the running controller as
``gains.k1`` / ``gains.k2`` (its parameters change at run time with a bumpless transfer).
The other seed controllers adapt their assistance themselves (success rate, RBF
assist-as-needed, internal model) or are set by their protocol; they offer no levels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from rehab_control.core.design import exp_gains

__all__ = ['EXP_LEVELS', 'Level', 'level_parameters', 'levels_for']


@dataclass(frozen=True)
class Level:
    number: int          # 1 = least assistance
    name: str
    slope: float         # S0, N*m/rad
    max_error: float     # e_max, rad


EXP_LEVELS: tuple[Level, ...] = (
    Level(1, 'low', 30.0, 0.07),
    Level(2, 'medium', 100.0, 0.05),
    Level(3, 'high', 300.0, 0.03),
)

_BY_CONTROLLER: dict[str, tuple[Level, ...]] = {'exp_impedance': EXP_LEVELS}


def levels_for(controller: str) -> tuple[Level, ...]:
    """The levels ``controller`` offers (empty: none)."""
    return _BY_CONTROLLER.get(controller, ())


def level_parameters(controller: str, level: int, effort_limit: Sequence[float]
                     ) -> dict[str, list[float]]:
    """Controller parameters (name -> per-joint values) of ``level``; ValueError if the
    controller has no such level."""
    levels = {lv.number: lv for lv in levels_for(controller)}
    if level not in levels:
        offered = sorted(levels) or 'none'
        raise ValueError(f'{controller} offers assistance levels {offered}, not {level}')
    lv = levels[level]
    gains = [exp_gains(lv.slope, lv.max_error, float(t)) for t in effort_limit]
    return {'gains.k1': [g[0] for g in gains], 'gains.k2': [g[1] for g in gains]}
