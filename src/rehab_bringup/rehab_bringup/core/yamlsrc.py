"""YAML loading that remembers where every key came from (file and line).

Validation errors then point at ``file:line: dotted.key``. Also: dotted-path get / set on
nested mappings, used for condition overrides and the ``short`` variant.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rehab_bringup.errors import ConfigError

__all__ = ['Source', 'load_yaml', 'get_path', 'set_path', 'apply_overrides']


@dataclass
class Source:
    """A loaded YAML document: its data and the line of each dotted key path."""

    path: str
    data: Any
    lines: dict[str, int] = field(default_factory=dict)

    def line(self, key: str) -> int | None:
        """Line of ``key`` or of its nearest parent that has one (1-based)."""
        k = key
        while k:
            if k in self.lines:
                return self.lines[k]
            k = k.rpartition('.')[0]
        return None

    def error(self, key: str, message: str) -> ConfigError:
        return ConfigError(message, self.path, key, self.line(key))


def _walk(node: yaml.Node, prefix: str, lines: dict[str, int]) -> None:
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            if isinstance(k, yaml.ScalarNode):
                key = f'{prefix}.{k.value}' if prefix else str(k.value)
                lines.setdefault(key, k.start_mark.line + 1)
                _walk(v, key, lines)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            key = f'{prefix}[{i}]'
            lines.setdefault(key, v.start_mark.line + 1)
            _walk(v, key, lines)


def load_yaml(path: str | Path) -> Source:
    """Read a YAML file; raise ConfigError naming the file (and line) when it is unreadable."""
    p = str(path)
    try:
        text = Path(path).read_text(encoding='utf-8')
    except OSError as exc:
        raise ConfigError(f'cannot read: {exc.strerror or exc}', p) from exc
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        line = mark.line + 1 if mark is not None else None
        raise ConfigError(f'not valid YAML: {getattr(exc, "problem", exc)}', p,
                          line=line) from exc
    lines: dict[str, int] = {}
    if node is not None:
        _walk(node, '', lines)
    return Source(p, data, lines)


def _split(key: str) -> list[str]:
    return [k for k in key.split('.') if k]


def get_path(data: Mapping[str, Any], key: str, default: Any = None) -> Any:
    cur: Any = data
    for part in _split(key):
        if not isinstance(cur, Mapping) or part not in cur:
            return default
        cur = cur[part]
    return cur


def set_path(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``a.b.c`` in nested dicts, creating the intermediate mappings."""
    parts = _split(key)
    if not parts:
        raise KeyError('empty key')
    cur = data
    for part in parts[:-1]:
        nxt = cur.get(part)
        if nxt is None:
            nxt = {}
            cur[part] = nxt
        if not isinstance(nxt, dict):
            raise KeyError(f'{key}: {part!r} is not a mapping')
        cur = nxt
    cur[parts[-1]] = copy.deepcopy(value)


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of ``data`` with each dotted ``key: value`` of ``overrides`` applied."""
    out = copy.deepcopy(dict(data))
    for key, value in overrides.items():
        set_path(out, str(key), value)
    return out
