#!/usr/bin/env python3
"""Median cost of one ``Controller.step`` for every registered controller (not a test).

Usage: .venv/bin/python bench/control_step.py [--steps N] [--repeats R] [--quick]
       [--json PATH]

Each controller is built with its defaults for the joint count of its seed robot and fed a
slowly varying synthetic input; the script prints the median (and 90th percentile) wall
time per step in microseconds over R repeats of N steps.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import Output  # noqa: E402

from rehab_control.core.base import ControlInput
from rehab_control.core.registry import CONTROLLERS, make_controller

# Joint counts of the robot each controller is meant for (SPEC 1.x).
JOINTS = {
    'free_regressor': 1,  # elbow
    'admittance_dob': 6,  # RehabRoby
    'success_rate_pd': 2,  # FINGER index + middle
    'rbf_aan': 2,
    'internal_model': 2,  # planar arm, task space (x, y)
    'exp_impedance': 3,  # hip, knee, ankle
    'pid': 2,
    'transparent': 2,
}
BASE = {'internal_model': np.array([0.0, 0.35]), 'rbf_aan': np.array([0.05, 0.05]),
        'success_rate_pd': np.array([0.05, 0.05])}


def _inputs(name: str, n: int, steps: int, dt: float) -> list[ControlInput]:
    base = BASE.get(name, np.zeros(n))
    out = []
    for k in range(steps):
        t = k * dt
        ph = 2.0 * math.pi * 0.5 * t
        out.append(ControlInput(
            t=t,
            position=base + 0.011 * math.sin(ph + 0.1),
            velocity=np.full(n, 0.03 * math.cos(ph)),
            interaction=np.full(n, 0.1 * math.sin(0.3 * ph)),
            target_position=base + 0.01 * math.sin(ph),
            target_velocity=np.full(n, 0.0314 * math.cos(ph)),
            target_acceleration=np.full(n, -0.099 * math.sin(ph)),
        ))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=2000, help='steps per repeat')
    parser.add_argument('--repeats', type=int, default=5, help='repeats per controller')
    parser.add_argument('--quick', action='store_true', help='500 steps x 2 repeats')
    parser.add_argument('--json', type=Path, default=None, help='write results (bench/common)')
    args = parser.parse_args()
    if args.quick:
        args.steps, args.repeats = min(args.steps, 500), min(args.repeats, 2)
    out = Output('control_step', args.quick)
    dt = 1e-3
    print(f'{"controller":<16} {"joints":>6} {"median us":>10} {"p90 us":>8}')
    for name in CONTROLLERS:
        n = JOINTS[name]
        inputs = _inputs(name, n, args.steps, dt)
        samples: list[float] = []
        for _ in range(args.repeats):
            ctl = make_controller(name, n, {})
            for inp in inputs:
                t0 = time.perf_counter_ns()
                ctl.step(inp, dt)
                samples.append((time.perf_counter_ns() - t0) / 1000.0)
        samples.sort()
        p90 = samples[int(0.9 * (len(samples) - 1))]
        print(f'{name:<16} {n:>6} {statistics.median(samples):>10.1f} {p90:>8.1f}')
        # Share of a 1 kHz period the median step takes (no limit: pure Python cost).
        out.add(f'control step {name} median', statistics.median(samples), 'us')
    out.write(args.json)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
