"""Which run-time changes of a controller's gains are safe while a person is in the loop
(ROS-free, issue 15: 'run-time changes of gains and modes are bounded').

Before and after a session any valid configuration may be set: the controller's own
checks (ranges, shapes) apply. While a session runs (the supervisor RUNNING, ASSISTING or
PAUSED) a change may only move each numeric gain within :data:`SESSION_FACTOR` of its
value when the session started, keep its sign and shape, and leave every non-numeric
field alone; lowering an effort limit is always allowed, since it only takes torque away.
The bound is against the session's start, not the last value, so a gain cannot be walked
to 1e6 by many small steps. A therapist who wants more stops the session first.

The review that asked for this (issue 15, item 4) set the elbow's feedback gain to 1e6
while RUNNING: the command then flipped between ±1.2 N·m about 750 times a second.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from rehab_control.core.supervisor import State
from rehab_control.errors import ConfigError

__all__ = ['ACTIVE_STATES', 'SESSION_FACTOR', 'check_session_change']

#: Supervisor states in which a person is in the loop of an exercise.
ACTIVE_STATES = frozenset({State.RUNNING, State.ASSISTING, State.PAUSED})
#: Largest factor by which a gain may move from its value at the session's start.
SESSION_FACTOR = 2.0
#: Fields that only take torque away when lowered.
_CEILINGS = ('effort_limit',)


def _numeric(value: Any) -> np.ndarray | None:
    if isinstance(value, bool) or isinstance(value, str):
        return None
    if isinstance(value, int | float):
        return np.array([float(value)])
    if isinstance(value, tuple) and all(isinstance(v, int | float) and not isinstance(v, bool)
                                        for v in value):
        return np.asarray(value, dtype=float)
    return None


def check_session_change(baseline: Any, candidate: Any, prefix: str = '',
                         factor: float = SESSION_FACTOR) -> None:
    """Raise ConfigError naming the field when ``candidate`` moves a field of the config
    dataclass ``baseline`` (its value at the session's start) further than a running
    session allows."""
    for f in dataclasses.fields(baseline):
        old, new = getattr(baseline, f.name), getattr(candidate, f.name)
        if old == new:
            continue
        name = prefix + f.name
        a, b = _numeric(old), _numeric(new)
        if a is None or b is None:
            raise ConfigError(f'{name} cannot change while a session runs ({old!r} -> '
                              f'{new!r}); stop the session first')
        if a.shape != b.shape:
            raise ConfigError(f'{name}: {len(a)} -> {len(b)} values cannot change while a '
                              f'session runs; stop the session first')
        if f.name in _CEILINGS and np.all(b <= a):
            continue
        with np.errstate(divide='ignore', invalid='ignore'):
            ratio = np.where(a != 0.0, b / a, np.where(b == 0.0, 1.0, np.inf))
        bad = ~((ratio >= 1.0 / factor) & (ratio <= factor))
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            if ratio[j] < 0.0:
                raise ConfigError(f'{name}[{j}]: {a[j]:.4g} -> {b[j]:.4g} changes sign while a '
                                  f'session runs; stop the session first')
            raise ConfigError(
                f'{name}[{j}] = {b[j]:.4g} is {ratio[j]:.3g} x its value {a[j]:.4g} at '
                f'the start of the session: while a session runs a gain stays within '
                f'{1.0 / factor:g}-{factor:g} x (same sign); stop the session to change it '
                f'more')
