"""Run-time gain changes during a session (rehab_control.core.gain_rules)."""

from __future__ import annotations

import dataclasses

import pytest

from rehab_control.core.free_regressor import FreeRegressorConfig
from rehab_control.core.gain_rules import SESSION_FACTOR, check_session_change
from rehab_control.core.modes import ModeConfig
from rehab_control.errors import ConfigError

START = FreeRegressorConfig(feedback_gain=(100.0,), imp_stiffness=(4.0,))


def _with(**changes: object) -> FreeRegressorConfig:
    return dataclasses.replace(START, **changes)  # type: ignore[arg-type]


@pytest.mark.parametrize('changes', [
    {'feedback_gain': (100.0 * SESSION_FACTOR,)},
    {'feedback_gain': (100.0 / SESSION_FACTOR,)},
    {'imp_stiffness': (1.0 * 4.0 * 1.5,)},
    {'effort_limit': (0.0,)},          # lowering a ceiling only takes torque away
])
def test_changes_within_the_factor_pass(changes: dict[str, object]) -> None:
    check_session_change(START, _with(**changes))


@pytest.mark.parametrize('changes, words', [
    ({'feedback_gain': (1e6,)}, 'feedback_gain[0] = 1e+06 is 1e+04 x its value 100'),
    ({'feedback_gain': (201.0,)}, 'is 2.01 x'),
    ({'feedback_gain': (49.0,)}, 'is 0.49 x'),
    ({'arm_weight_moment': (0.1,)}, 'arm_weight_moment[0] = 0.1 is inf x its value 0'),
    ({'feedback_gain': (100.0, 100.0)}, '1 -> 2 values cannot change'),
    ({'effort_limit': (2.5,)}, 'effort_limit[0] = 2.5 is 2.08 x'),
])
def test_changes_beyond_it_are_refused_with_the_field(changes: dict[str, object],
                                                       words: str) -> None:
    with pytest.raises(ConfigError) as err:
        check_session_change(START, _with(**changes), 'gains.')
    assert words in str(err.value) and 'gains.' in str(err.value)


def test_a_sign_flip_is_refused() -> None:
    base = ModeConfig(resistive_damping=(0.5,))
    with pytest.raises(ConfigError,
                       match=r'modes.resistive_damping\[0\]: 0.5 -> -0.5 changes sign'):
        check_session_change(base, dataclasses.replace(base, resistive_damping=(-0.5,)),
                             'modes.')
