"""Shared pieces of the bench/ suite: the result record, machine facts, JSON output.

Every benchmark script writes, with ``--json PATH``::

    {"script": ..., "quick": bool, "loadavg_start": [...], "loadavg_end": [...],
     "results": [{"name", "value", "unit", "limit", "ratio", "target", "met"}, ...],
     "details": {...free-form raw numbers...}}

``limit`` is the same quantity measured for the bound of the thing benchmarked (raw DDS
ping-pong, raw ``mj_step``, the writer alone, a bare rosbags read) in the same run, so
``ratio = value / limit`` stays meaningful on a loaded machine. ``target`` is the issue's
acceptance bound as text (``'<= 250'``, ``'>= 0.99'``...) and ``met`` whether ``value``
satisfies it (``None`` when there is no target).
"""

from __future__ import annotations

import json
import math
import os
import platform
import socket
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
VENV_BIN = ROOT / '.venv' / 'bin'
RESULTS_DIR = ROOT / 'bench' / 'results'

_OPS = {
    '<': lambda v, t: v < t, '<=': lambda v, t: v <= t,
    '>': lambda v, t: v > t, '>=': lambda v, t: v >= t, '==': lambda v, t: v == t,
}


def _num(x: Any) -> Any:
    if x is None:
        return None
    try:
        f = float(x)
    except (TypeError, ValueError):
        return x
    if math.isnan(f) or math.isinf(f):
        return None
    return round(f, 6) if abs(f) < 1e6 else round(f, 1)


def result(name: str, value: float | None, unit: str, *, limit: float | None = None,
           target: str | None = None) -> dict[str, Any]:
    """One row. ``target`` is ``'<op> <number>'``; ``met`` is evaluated here."""
    v = _num(value)
    lim = _num(limit)
    ratio = None
    if isinstance(v, float) and isinstance(lim, float) and lim != 0.0:
        ratio = _num(v / lim)
    met = None
    if target is not None:
        op, _, number = target.partition(' ')
        met = bool(_OPS[op](v, float(number))) if isinstance(v, float) else False
    return {'name': name, 'value': v, 'unit': unit, 'limit': lim, 'ratio': ratio,
            'target': target, 'met': met}


def sleep_until(deadline: float) -> None:
    """Wait for ``time.monotonic()`` to reach ``deadline`` (s): sleep to within 0.3 ms, then
    spin, so a paced publisher keeps its period better than ``time.sleep`` alone."""
    while True:
        left = deadline - time.monotonic()
        if left <= 0.0:
            return
        if left > 0.0005:
            time.sleep(left - 0.0003)


def percentile(values: Sequence[float], q: float) -> float:
    """Linear-interpolated percentile (numpy's default), nan for an empty sample."""
    if not len(values):
        return float('nan')
    import numpy as np
    return float(np.percentile(np.asarray(values, dtype=float), q))


def longest_run(flags: Iterable[bool]) -> int:
    """Longest run of consecutive True values."""
    best = run = 0
    for f in flags:
        run = run + 1 if f else 0
        best = max(best, run)
    return best


def _version(dist: str) -> str | None:
    from importlib import metadata
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def machine() -> dict[str, Any]:
    """CPU model, cores, load average now, Python and library versions, host name."""
    model = platform.processor() or ''
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    return {
        'host': socket.gethostname(), 'cpu_model': model, 'cores': os.cpu_count(),
        'kernel': platform.release(), 'python': platform.python_version(),
        'rclpy': _version('rclpy') or _version('ros-jazzy-rclpy'),
        'mujoco': _version('mujoco'), 'rosbags': _version('rosbags'),
        'mcap': _version('mcap'), 'rmw': os.environ.get('RMW_IMPLEMENTATION',
                                                        'rmw_fastrtps_cpp (default)'),
        'loadavg': [round(x, 2) for x in os.getloadavg()],
    }


class Output:
    """Collect rows and details of one script; ``write(path)`` dumps the JSON shape above."""

    def __init__(self, script: str, quick: bool) -> None:
        self.script = script
        self.quick = quick
        self.loadavg_start = [round(x, 2) for x in os.getloadavg()]
        self.t0 = time.monotonic()
        self.results: list[dict[str, Any]] = []
        self.details: dict[str, Any] = {}

    def add(self, *args: Any, **kwargs: Any) -> dict[str, Any]:
        row = result(*args, **kwargs)
        self.results.append(row)
        return row

    def as_dict(self) -> dict[str, Any]:
        return {'script': self.script, 'quick': self.quick,
                'loadavg_start': self.loadavg_start,
                'loadavg_end': [round(x, 2) for x in os.getloadavg()],
                'wall_s': round(time.monotonic() - self.t0, 1),
                'results': self.results, 'details': self.details}

    def write(self, path: Path | None) -> None:
        if path is not None:
            path.write_text(json.dumps(self.as_dict(), indent=1, default=str) + '\n')


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """Plain-text table of result rows (also valid Markdown)."""
    def cell(x: Any) -> str:
        if x is None:
            return '-'
        if isinstance(x, bool):
            return 'yes' if x else 'NO'
        if isinstance(x, float):
            return f'{x:.4g}'
        return str(x)
    head = ['benchmark', 'value', 'unit', 'limit', 'ratio', 'target', 'met']
    body = [[cell(r.get(k)) for k in ('name', 'value', 'unit', 'limit', 'ratio', 'target',
                                      'met')] for r in rows]
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h)
              for i, h in enumerate(head)]
    lines = ['| ' + ' | '.join(h.ljust(w) for h, w in zip(head, widths, strict=True)) + ' |',
             '|' + '|'.join('-' * (w + 2) for w in widths) + '|']
    lines += ['| ' + ' | '.join(c.ljust(w) for c, w in zip(b, widths, strict=True)) + ' |'
              for b in body]
    return '\n'.join(lines)
