"""Registry of the seed controllers and a factory from plain parameter mappings."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rehab_control.core.admittance_dob import AdmittanceDobController
from rehab_control.core.base import Controller, build_config
from rehab_control.core.exp_impedance import ExpImpedanceController
from rehab_control.core.free_regressor import FreeRegressorController
from rehab_control.core.internal_model import InternalModelController
from rehab_control.core.pid import PidController, TransparentController
from rehab_control.core.rbf_aan import RbfAanController
from rehab_control.core.success_rate_pd import SuccessRatePdController
from rehab_control.errors import ConfigError

__all__ = ['CONTROLLERS', 'make_controller']

CONTROLLERS: dict[str, type[Controller[Any]]] = {
    cls.name: cls
    for cls in (
        FreeRegressorController,
        AdmittanceDobController,
        SuccessRatePdController,
        RbfAanController,
        InternalModelController,
        ExpImpedanceController,
        PidController,
        TransparentController,
    )
}


def make_controller(
    name: str, n_joints: int, params: Mapping[str, object] | None = None, **hooks: Any
) -> Controller[Any]:
    """Build controller ``name`` for ``n_joints`` from a plain mapping of its parameters.

    ``hooks`` are passed to the constructor (e.g. ``gravity=callable`` for exp_impedance,
    pid and transparent). Unknown names or keys and bad values raise ConfigError naming
    them and the valid choices.
    """
    if name not in CONTROLLERS:
        raise ConfigError(f'unknown controller {name!r}; valid: {", ".join(sorted(CONTROLLERS))}')
    cls = CONTROLLERS[name]
    config = build_config(cls.config_type, params or {})
    try:
        return cls(config, n_joints, **hooks)
    except TypeError as exc:
        raise ConfigError(f'{name}: unsupported hooks {sorted(hooks)}') from exc
