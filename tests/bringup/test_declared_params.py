"""Every parameter a node declares can be set from a protocol (issue 14).

The nodes are built in this process (rclpy, no other process) and asked what they declare;
each parameter, at the node's own default, is written into the protocol section that feeds
that node and the protocol must load and validate. Drift between a node and the protocol
loader (a parameter the loader does not know) fails here, naming the parameter.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from rehab_bringup.core.protocol import load_protocol, protocol_path
from rehab_bringup.validate import validate_node_params

#: Set by the runner from the protocol's own fields, not a node section.
RUNNER_OWN = {'robot', 'controller', 'kind', 'trial', 'mode', 'patient', 'patient_seed',
              'patient_subject', 'population_seed', 'patient_overrides'}
#: rclpy's own parameters of every node.
ROS_OWN = {'use_sim_time', 'start_type_description_service'}


@pytest.fixture(scope='module')
def declared(domain_module: int) -> Iterator[dict[str, dict[str, Any]]]:
    """role -> {parameter: default} of every node of the elbow station."""
    import rclpy
    from rclpy.context import Context

    from rehab_control.nodes.controller_node import ControllerNode
    from rehab_control.nodes.supervisor_node import SupervisorNode
    from rehab_control.nodes.trajectory_node import TrajectoryNode
    from rehab_metrics.nodes.metrics_node import MetricsNode
    from rehab_sim.nodes.sim_node import SimNode

    context = Context()
    rclpy.init(context=context, domain_id=domain_module)
    out: dict[str, dict[str, Any]] = {}
    try:
        for role, cls in (('sim', SimNode), ('trajectory', TrajectoryNode),
                          ('controller', ControllerNode), ('supervisor', SupervisorNode),
                          ('metrics', MetricsNode)):
            node = _build(cls, context)
            try:
                out[role] = {name: p.value for name, p in node._parameters.items()}
            finally:
                node.destroy_node()
        yield out
    finally:
        rclpy.try_shutdown(context=context)


def _build(cls: Any, context: Any) -> Any:
    import rclpy.node

    original = rclpy.node.Node.__init__

    def init(self: Any, name: str, *args: Any, **kwargs: Any) -> None:
        original(self, name, *args, context=context, **kwargs)
    rclpy.node.Node.__init__ = init   # type: ignore[method-assign]
    try:
        return cls()
    finally:
        rclpy.node.Node.__init__ = original   # type: ignore[method-assign]


@pytest.fixture(scope='module')
def domain_module() -> Iterator[int]:
    from rehab_bringup.process import DomainLease

    lease = DomainLease()
    try:
        yield lease.domain_id
    finally:
        lease.release()


def _with(base: dict[str, Any], section: str, key: str, value: Any) -> dict[str, Any]:
    data = copy.deepcopy(base)
    node: dict[str, Any] = data
    for part in section.split('.'):
        node = node.setdefault(part, {})
    node[key] = value
    return data


def _section(role: str, name: str) -> tuple[str, str] | None:
    """Where a protocol sets node parameter ``name`` of ``role`` (None: not a protocol's)."""
    if name in RUNNER_OWN or name in ROS_OWN or name.startswith('qos_overrides'):
        return None
    if role == 'controller':
        if name.startswith('gains.'):
            return None   # the controller's own config: validated by the core loader
        if name.startswith('modes.'):
            return 'controller.modes', name[len('modes.'):]
        return 'controller.params', name
    if role == 'trajectory':
        return 'trajectory.params', name
    return role, name


def test_every_declared_parameter_is_accepted_by_the_protocol_loader(
        declared: dict[str, dict[str, Any]], tmp_path: Path) -> None:
    base = yaml.safe_load(protocol_path('elbow-follow').read_text())
    refused: list[str] = []
    tried = 0
    for role, params in declared.items():
        for name, default in sorted(params.items()):
            where = _section(role, name)
            if where is None or default is None:
                continue
            section, key = where
            value = list(default) if isinstance(default, (list, tuple)) else default
            if value == []:
                continue   # an empty list has no ROS type: the node's default stands
            folder = tmp_path / f'{role}-{name}'
            folder.mkdir()
            path = folder / 'elbow-follow.yaml'   # a protocol's id is its file name
            path.write_text(yaml.safe_dump(_with(base, section, key, value)))
            tried += 1
            try:
                validate_node_params(load_protocol(str(path)))
            except Exception as exc:  # noqa: BLE001 - collect every refusal, report them all
                refused.append(f'{role}: {section}.{key} = {value!r}: {exc}')
    assert tried > 60, tried
    assert not refused, '\n'.join(refused)
