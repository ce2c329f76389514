"""Full ROS 2 message definitions from installed ``.msg`` files, without rclpy.

rosbag2 stores, for each recorded type, one text that holds the type's own ``.msg`` source
followed by the source of every type it uses, each introduced by a separator line of 80 ``=``
and a ``MSG: pkg/Type`` line. Readers (rosbags, mcap_ros2, Foxglove) decode a bag from that
text alone, so a bag carries everything needed to read it.

The ``.msg`` files are found under ``<prefix>/share/<pkg>/msg/`` for each prefix in the
search path: ``AMENT_PREFIX_PATH`` (a sourced ROS install) and the Python environment's own
prefix (where the pip wheels and this workspace install them).
"""

from __future__ import annotations

import json
import os
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

SEPARATOR = '=' * 80

#: Primitive field types of the ROS 2 .msg language (no definition to include for them).
PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
})

_TYPE_RE = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)$')


class MsgDefError(ValueError):
    """A message definition cannot be found or is not understood."""


@dataclass(frozen=True)
class MsgDef:
    """A type's full definition text as rosbag2 stores it, and its RIHS01 hash if known."""

    msgtype: str          # pkg/msg/Type
    encoding: str         # 'ros2msg'
    text: str
    type_hash: str        # 'RIHS01_…' or '' when the install has no type description


def default_search_paths() -> list[Path]:
    """``<prefix>/share`` for every prefix in AMENT_PREFIX_PATH, then the interpreter's."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    seen: list[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / 'share'
        if share not in seen:
            seen.append(share)
    return seen


def split_msgtype(msgtype: str) -> tuple[str, str]:
    """``'pkg/msg/Type'`` or ``'pkg/Type'`` -> ``('pkg', 'Type')``."""
    match = _TYPE_RE.match(msgtype)
    if not match:
        raise MsgDefError(f'message type {msgtype!r} is not of the form pkg/msg/Type')
    return match.group(1), match.group(2)


def normalize_msgtype(msgtype: str) -> str:
    """``'pkg/Type'`` -> ``'pkg/msg/Type'``."""
    pkg, name = split_msgtype(msgtype)
    return f'{pkg}/msg/{name}'


def field_dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` source, as sorted ``pkg/Type`` names.

    Constants (``uint8 X = 1``) are primitive; a type without a package is the package's own.
    """
    deps: set[str] = set()
    for raw in text.splitlines():
        line = raw.split('#', 1)[0].strip()
        if not line:
            continue
        token = line.split()[0]
        base = re.sub(r'\[[^\]]*\]$', '', token)       # arrays: T[], T[3], T[<=3]
        base = re.sub(r'<=\d+$', '', base)              # bounded strings: string<=10
        if base in PRIMITIVES:
            continue
        if '/' not in base:
            base = f'{package}/{base}'
        pkg, name = split_msgtype(base)
        deps.add(f'{pkg}/{name}')
    return sorted(deps)


class MsgDefLibrary:
    """Finds ``.msg`` sources in share directories and builds full definitions (cached)."""

    def __init__(self, search_paths: Sequence[Path] | None = None) -> None:
        self.search_paths = list(search_paths) if search_paths is not None else (
            default_search_paths())
        self._sources: dict[str, str] = {}
        self._defs: dict[str, MsgDef] = {}

    def _find(self, pkg: str, name: str, suffix: str) -> Path | None:
        for share in self.search_paths:
            candidate = share / pkg / 'msg' / f'{name}{suffix}'
            if candidate.is_file():
                return candidate
        return None

    def source(self, msgtype: str) -> str:
        """The ``.msg`` text of one type, verbatim."""
        pkg, name = split_msgtype(msgtype)
        key = f'{pkg}/{name}'
        if key not in self._sources:
            path = self._find(pkg, name, '.msg')
            if path is None:
                where = ', '.join(str(p) for p in self.search_paths)
                raise MsgDefError(f'no definition {pkg}/msg/{name}.msg under {where}')
            self._sources[key] = path.read_text(encoding='utf-8')
        return self._sources[key]

    def type_hash(self, msgtype: str) -> str:
        """The RIHS01 type hash from the install's type description (``.json``), or ''."""
        pkg, name = split_msgtype(msgtype)
        path = self._find(pkg, name, '.json')
        if path is None:
            return ''
        try:
            data = json.loads(path.read_text(encoding='utf-8'))
            for entry in data.get('type_hashes', []):
                if entry.get('type_name') == f'{pkg}/msg/{name}':
                    return str(entry.get('hash_string', ''))
        except (OSError, ValueError, AttributeError):
            return ''
        return ''

    def definition(self, msgtype: str) -> MsgDef:
        """The full concatenated definition of ``msgtype``, laid out as rosbag2 does.

        Dependencies follow depth first in sorted order, each once, each introduced by
        ``\\n`` + 80 ``=`` + ``\\nMSG: pkg/Type\\n``.
        """
        full = normalize_msgtype(msgtype)
        if full in self._defs:
            return self._defs[full]
        seen: set[str] = set()

        def append(name: str, depth: int) -> str:
            if depth > 50:
                raise MsgDefError(f'definition of {full} nests more than 50 levels deep')
            text = self.source(name)
            pkg, _ = split_msgtype(name)
            out = text
            for dep in field_dependencies(text, pkg):
                if dep in seen:
                    continue
                seen.add(dep)
                out += f'\n{SEPARATOR}\nMSG: {dep}\n' + append(dep, depth + 1)
            return out

        result = MsgDef(full, 'ros2msg', append(full, 0), self.type_hash(full))
        self._defs[full] = result
        return result
