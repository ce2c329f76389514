"""Check a protocol's per-node parameters against the nodes' own parameter schemas.

The ROS-free core validates what it owns (structure, controller gains, patient, assertions);
this module adds the node shells' parameter dataclasses (trajectory, controller modes,
supervisor, metrics, sim), which live next to rclpy code, so it is kept out of ``core``.
Errors are :class:`~rehab_bringup.errors.ConfigError` naming the protocol file and key.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

from rehab_bringup.core.graph import flatten_params
from rehab_bringup.core.protocol import Protocol
from rehab_bringup.core.yamlsrc import load_yaml
from rehab_bringup.errors import ConfigError

__all__ = ['validate_node_params']

# Plain (non-dataclass) parameters each node declares on its own.
SUPERVISOR_PLAIN = ('mode', 'position_margin', 'velocity_factor', 'effort_factor',
                    'interaction_limit', 'stale_timeout', 'lockstep_stale_timeout',
                    'dead_confirm', 'require_controller', 'state_rate')
METRICS_PLAIN = ('period',)
CONTROLLER_PLAIN = ('state_file', 'status_rate', 'target_timeout', 'blocked_lead',
                    'blocked_lag')


def _schemas() -> dict[str, list[tuple[str, Any]]]:
    """role -> [(prefix, dataclass)] of what can be imported; missing nodes are skipped."""
    out: dict[str, list[tuple[str, Any]]] = {}
    try:
        from rehab_control.core.player import TrajectoryConfig
        out['trajectory'] = [('', TrajectoryConfig)]
    except ImportError:
        pass
    try:
        from rehab_control.core.supervisor import SupervisorConfig
        out['supervisor'] = [('', SupervisorConfig)]
    except ImportError:
        pass
    try:
        from rehab_control.core.modes import ModeConfig
        out['modes'] = [('', ModeConfig)]
    except ImportError:
        pass
    try:
        from rehab_metrics.core.notes_judge import JudgeConfig
        from rehab_metrics.core.session import AnalyzerConfig
        out['metrics'] = [('', AnalyzerConfig), ('note_', JudgeConfig)]
    except ImportError:
        pass
    sim = _sim_schema()
    if sim is not None:
        out['sim'] = [('', sim)]
    return out


def _sim_schema() -> Any | None:
    try:
        from rehab_sim.nodes import sim_node
    except ImportError:
        return None
    for attr in ('SimNodeConfig',):
        cls = getattr(sim_node, attr, None)
        if cls is not None and dataclasses.is_dataclass(cls):
            return cls
    return None


def _check(section: str, values: Mapping[str, Any], schemas: list[tuple[str, Any]],
           plain: tuple[str, ...], fail: Callable[[str, str], ConfigError]) -> None:
    from rehab_sim.ros_util import build_config

    grouped: dict[str, dict[str, Any]] = {p: {} for p, _ in schemas}
    fields_of = {p: {f.name for f in dataclasses.fields(cls)} for p, cls in schemas}
    for key, value in values.items():
        if key in plain:
            continue
        # The schema whose field this is (the metrics analyzer's own note_time_origin is not
        # the note judge's time_origin), else the longest prefix, for the error below.
        known = [p for p, _ in schemas if key.startswith(p) and key[len(p):] in fields_of[p]]
        prefix = max(known or [p for p, _ in schemas if key.startswith(p)], key=len,
                     default=None)
        if prefix is None:
            raise fail(f'{section}.{key}', 'unknown parameter')
        grouped[prefix][key[len(prefix):]] = value
    for prefix, cls in schemas:
        vals = grouped[prefix]
        names = {f.name for f in dataclasses.fields(cls)}
        for k in vals:
            if k not in names:
                valid = ', '.join(sorted([*(prefix + n for n in names), *plain]))
                raise fail(f'{section}.{prefix}{k}', f'unknown parameter; valid: {valid}')
        try:
            build_config(cls, vals)
        except (ValueError, TypeError) as exc:
            bad = next((k for k in vals if f"'{k}'" in str(exc)), '')
            raise fail(f'{section}{"." + prefix + bad if bad else ""}', str(exc)) from exc


def validate_node_params(protocol: Protocol) -> None:
    """Raise ConfigError if a node section of ``protocol`` has an unknown or bad parameter."""
    src = load_yaml(protocol.path)
    schemas = _schemas()

    def fail(key: str, msg: str) -> ConfigError:
        return src.error(key, msg)
    for trial_cfg in {id(t.config): t.config for t in protocol.trials}.values():
        sections: dict[str, tuple[str, dict[str, Any], tuple[str, ...]]] = {}
        traj: dict[str, Any] = {'kind': trial_cfg['trajectory']['kind']}
        flatten_params('', trial_cfg['trajectory'].get('params') or {}, traj)
        sections['trajectory'] = ('trajectory.params', traj, ())
        modes: dict[str, Any] = {}
        flatten_params('', trial_cfg['controller'].get('modes') or {}, modes)
        sections['modes'] = ('controller.modes', modes, ())
        plain_of: dict[str, tuple[str, ...]] = {
            'supervisor': SUPERVISOR_PLAIN, 'metrics': METRICS_PLAIN, 'sim': ()}
        for role, plain in plain_of.items():
            vals: dict[str, Any] = {}
            flatten_params('', trial_cfg.get(role) or {}, vals)
            sections[role] = (role, vals, plain)
        for role, (section, vals, plain) in sections.items():
            if role not in schemas:
                continue
            if role == 'trajectory':
                vals = {k: v for k, v in vals.items() if k != 'kind'} | {'kind': vals['kind']}
            _check(section, vals, schemas[role], plain, fail)
        params = trial_cfg['controller'].get('params') or {}
        for k in params:
            if k not in CONTROLLER_PLAIN:
                raise fail(f'controller.params.{k}', 'unknown parameter; valid: '
                           + ', '.join(CONTROLLER_PLAIN))
