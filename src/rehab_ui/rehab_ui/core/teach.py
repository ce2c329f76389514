"""The taught way-point list behind the console's teach-in panel (seed 004 sec. 5.1).

The trajectory node records points (``teach_point``) and replaces its list from a file
(``load_path``); it has no delete. The console keeps the same list here: a deletion writes
the remaining points as a path document (:meth:`TaughtPath.document`) that the node loads,
so both lists stay equal.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ['TaughtPath', 'path_points']


@dataclass
class TaughtPath:
    """Joint-space way-points (rad | m) with an optional label each."""

    joints: tuple[str, ...]
    points: list[tuple[float, ...]] = field(default_factory=list)
    labels: list[str] = field(default_factory=list)

    def add(self, position: Sequence[float], label: str = '') -> int:
        p = tuple(float(v) for v in position)
        if len(p) != len(self.joints) or not all(math.isfinite(v) for v in p):
            raise ValueError(f'a way-point needs {len(self.joints)} finite values, got {p}')
        self.points.append(p)
        self.labels.append(label)
        return len(self.points)

    def delete(self, index: int) -> tuple[float, ...]:
        if not 0 <= index < len(self.points):
            raise IndexError(f'way-point {index} does not exist ({len(self.points)} taught)')
        self.labels.pop(index)
        return self.points.pop(index)

    def clear(self) -> None:
        self.points.clear()
        self.labels.clear()

    def replace(self, points: Sequence[Sequence[float]]) -> None:
        self.clear()
        for p in points:
            self.add(p)

    def document(self, robot: str) -> dict[str, Any]:
        """The path file the trajectory node reads (``{robot, joints, points}``)."""
        return {'robot': robot, 'joints': list(self.joints),
                'points': [list(p) for p in self.points]}

    def as_json(self) -> list[dict[str, Any]]:
        return [{'index': i, 'label': lab, 'position': list(p)}
                for i, (p, lab) in enumerate(zip(self.points, self.labels, strict=True))]


def path_points(document: Mapping[str, Any], joints: Sequence[str]) -> list[list[float]]:
    """The points of a path document, checked against the robot's joints (ValueError)."""
    pts = document.get('points')
    if not isinstance(pts, list):
        raise ValueError('a path file needs a list "points"')
    named = document.get('joints')
    if named is not None and list(named) != list(joints):
        raise ValueError(f'path joints {named} are not the robot joints {list(joints)}')
    out = []
    for i, p in enumerate(pts):
        if (not isinstance(p, list) or len(p) != len(joints)
                or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in p)):
            raise ValueError(f'point {i} is not {len(joints)} finite numbers: {p!r}')
        out.append([float(v) for v in p])
    return out
