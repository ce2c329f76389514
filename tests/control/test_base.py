"""Controller interface, registry, config validation, saturation and determinism."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from rehab_control.core import CONTROLLERS, make_controller
from rehab_control.core.base import ControlInput, Controller, ControlOutput, saturate
from rehab_control.errors import ConfigError

NAMES = ['free_regressor', 'admittance_dob', 'success_rate_pd', 'rbf_aan', 'internal_model',
         'exp_impedance', 'pid', 'transparent']


def _inputs(n: int, steps: int, seed: int) -> list[ControlInput]:
    rng = np.random.default_rng(seed)
    base = np.array([0.01, 0.35])[:n] if n <= 2 else np.zeros(n)
    out = []
    for k in range(steps):
        out.append(ControlInput(
            t=k * 1e-3, position=base + 0.01 * rng.normal(size=n),
            velocity=0.1 * rng.normal(size=n), interaction=0.2 * rng.normal(size=n),
            target_position=base + 0.02 * np.sin(k * 1e-3) * np.ones(n),
            target_velocity=0.02 * np.cos(k * 1e-3) * np.ones(n),
            target_acceleration=-0.02 * np.sin(k * 1e-3) * np.ones(n)))
    return out


def test_registry_names_and_config_metadata() -> None:
    assert sorted(CONTROLLERS) == sorted(NAMES)
    for name, cls in CONTROLLERS.items():
        assert cls.name == name and issubclass(cls, Controller)
        cfg_type = cls.config_type
        assert dataclasses.is_dataclass(cfg_type)
        assert cfg_type.__dataclass_params__.frozen  # type: ignore[attr-defined]
        for f in dataclasses.fields(cfg_type):
            assert f.metadata.get('description'), f'{name}.{f.name} lacks a description'
            assert 'unit' in f.metadata
        limits = cfg_type().effort_limit
        assert isinstance(limits, tuple)


@pytest.mark.parametrize('name', NAMES)
def test_every_controller_saturates_reports_and_is_deterministic(name: str) -> None:
    n = 2
    runs = []
    for _ in range(2):
        params: dict[str, object] = {'effort_limit': 0.05}
        if name == 'exp_impedance':
            params['max_torque'] = 10.0  # design T_max defaults to the effort limit
        ctl = make_controller(name, n, params)
        outs = [ctl.step(inp, 1e-3) for inp in _inputs(n, 200, 11)]
        runs.append(outs)
        for out in outs:
            assert isinstance(out, ControlOutput)
            assert out.effort.shape == (n,) and np.all(np.abs(out.effort) <= 0.05)
            assert out.reference.shape == (n,) and out.assistance.shape == (n,)
            assert all(isinstance(v, float) for v in out.parameters.values())
        state = ctl.get_state()
        json.dumps(state)  # JSON-serialisable
        ctl.set_state(json.loads(json.dumps(state)))
        ctl.reset()
    for a, b in zip(runs[0], runs[1], strict=True):
        np.testing.assert_array_equal(a.effort, b.effort)  # same inputs -> identical outputs


def test_make_controller_rejects_unknown_names_keys_and_values() -> None:
    with pytest.raises(ConfigError, match='valid: admittance_dob'):
        make_controller('nope', 1, {})
    with pytest.raises(ConfigError, match="unknown parameter 'gain'.*imp_damping"):
        make_controller('free_regressor', 1, {'gain': 3})
    with pytest.raises(ConfigError, match='imp_stiffness'):
        make_controller('free_regressor', 1, {'imp_stiffness': 'high'})
    with pytest.raises(ConfigError, match='effort_limit'):
        make_controller('pid', 1, {'effort_limit': -1.0})
    with pytest.raises(ConfigError, match='kp'):
        make_controller('pid', 3, {'kp': [1.0, 2.0]})
    with pytest.raises(ConfigError, match='kp_min'):
        make_controller('success_rate_pd', 1, {'kp_min': 10.0, 'kp_max': 1.0})
    with pytest.raises(ConfigError, match='model'):
        make_controller('rbf_aan', 1, {'model': 'triple'})
    with pytest.raises(ConfigError, match="state key 'kp'"):
        make_controller('success_rate_pd', 1, {}).set_state({'kp': ['x'], 'kd': [1.0]})
    ctl = make_controller('exp_impedance', 1, {'slope': 100, 'max_error': 0.05,
                                               'effort_limit': 10})
    assert ctl.config.slope == (100.0,)


def test_saturate_never_passes_non_finite_values() -> None:
    eff, sat = saturate(np.array([np.nan, 3.0, -0.5]), np.array([1.0, 1.0, 1.0]))
    np.testing.assert_array_equal(eff, [0.0, 1.0, -0.5])
    assert sat


@pytest.mark.parametrize('name', NAMES)
def test_non_finite_or_misshaped_input_is_rejected_before_any_state_change(name: str) -> None:
    from rehab_control.errors import ControlInputError

    ctl = make_controller(name, 2, {})
    good = _inputs(2, 1, 3)[0]
    before = json.dumps(ctl.get_state())
    bad = dataclasses.replace(good, velocity=np.array([np.nan, 0.0]))
    with pytest.raises(ControlInputError, match='velocity'):
        ctl.step(bad, 1e-3)
    with pytest.raises(ControlInputError, match='target_position'):
        ctl.step(dataclasses.replace(good, target_position=np.zeros(3)), 1e-3)
    with pytest.raises(ControlInputError, match='dt'):
        ctl.step(good, 0.0)
    assert json.dumps(ctl.get_state()) == before
