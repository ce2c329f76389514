"""ROS-free core: numpy in, numpy out; no rclpy import here.

The common controller interface is in :mod:`rehab_control.core.base`; the registry
(``CONTROLLERS``, ``make_controller``) in :mod:`rehab_control.core.registry`, also
reachable as ``rehab_control.core.CONTROLLERS`` / ``rehab_control.core.make_controller``
(imported lazily so that importing a single core module stays cheap).
"""

from __future__ import annotations

from typing import Any

__all__ = ['CONTROLLERS', 'make_controller']


def __getattr__(name: str) -> Any:
    if name in __all__:
        from rehab_control.core import registry

        return getattr(registry, name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
