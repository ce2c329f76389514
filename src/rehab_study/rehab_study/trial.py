"""The trial functions a study runs, one task each: the adapter to the in-process loop.

:func:`run_spec` is what a Dask worker executes. It rebuilds the study's protocol (cached
per process), takes trial ``spec.index`` and runs it. :func:`run_plan` is the one place that
calls the in-process loop (``rehab_bringup.inprocess.run_trial``); it returns a flat record:
``status`` (``done`` or how the loop ended), ``metrics`` (name -> number), ``error``,
``sim_time`` and ``wall_time``; :func:`run_spec` adds ``host`` (host:pid) and ``cpu_time``.

``synthetic`` is a stand-in that costs no simulation: metrics drawn from the trial's seeds,
optionally after ``delay`` seconds, optionally raising once per trial (a marker file in
``fail_dir``) to exercise retries. It checks a cluster and the study machinery in seconds.
"""

from __future__ import annotations

import functools
import math
import os
import socket
import time
from pathlib import Path
from typing import Any

import numpy as np

from rehab_bringup.core.protocol import Protocol, TrialPlan
from rehab_study.core.plan import StudyKey, TrialSpec, study_protocol

__all__ = ['TrialFailed', 'run_plan', 'run_spec', 'synthetic_plan']


class TrialFailed(RuntimeError):
    """A synthetic trial's injected failure (the retry path)."""


@functools.lru_cache(maxsize=4)
def _protocol(key: StudyKey) -> Protocol:
    return study_protocol(key)


def run_plan(protocol: Protocol, plan: TrialPlan, session_id: str = '') -> dict[str, Any]:
    """One trial through the in-process loop; the flat record of it."""
    from rehab_bringup.inprocess import run_trial  # noqa: PLC0415 - MuJoCo only on workers

    t0 = time.monotonic()
    r = run_trial(protocol, plan, session_id=session_id)
    return {'status': str(r['status']), 'error': str(r.get('error') or ''),
            'metrics': {str(k): float(v) for k, v in (r.get('metrics') or {}).items()},
            'sim_time': float(r.get('sim_time') or 0.0),
            'wall_time': float(r.get('wall_time', time.monotonic() - t0))}


def synthetic_plan(plan: TrialPlan, delay: float = 0.0, fail_dir: str = '') -> dict[str, Any]:
    """Deterministic stand-in metrics of ``plan`` (seeded by its patient and noise seeds)."""
    t0 = time.monotonic()
    if fail_dir:
        marker = Path(fail_dir) / f'{plan.label}.failed-once'
        if not marker.exists():
            marker.write_text('1')
            raise TrialFailed(f'{plan.label}: injected failure (first attempt)')
    if delay > 0:
        time.sleep(delay)   # stands for the simulation's cost
    rng = np.random.default_rng([plan.population_seed, plan.patient_seed,
                                 max(plan.population_subject, 0)])
    alpha = float(plan.variables.get('alpha', 1.0)) if plan.variables else 1.0
    target = alpha / (alpha + 1.0)
    person = float(rng.normal(0.0, 0.05))
    return {'status': 'done', 'error': '',
            'metrics': {'success_rate': min(1.0, max(0.0, target + person
                                                     + float(rng.normal(0.0, 0.03)))),
                        'effort_rms': float(1.0 + alpha / 50.0 + rng.normal(0.0, 0.1)),
                        'position_error_rms': float(abs(rng.normal(0.01, 0.003))),
                        'condition_index': float(sum(map(ord, plan.condition)) % 97)},
            'sim_time': plan.duration, 'wall_time': time.monotonic() - t0}


def run_spec(spec: TrialSpec) -> dict[str, Any]:
    """The task of one trial: rebuild it from the spec, run it, say where it ran."""
    plan = _protocol(spec.study).trials[spec.index]
    if plan.label != spec.label:
        raise RuntimeError(f'trial {spec.index} is {plan.label!r} here, {spec.label!r} in the '
                           'study: the protocol files differ between machines')
    kind, *args = spec.trial_fn.split(':')
    cpu0 = time.thread_time()
    if kind == 'inprocess':
        out = run_plan(_protocol(spec.study), plan)
    elif kind == 'synthetic':
        delay = float(args[0]) if args and args[0] else 0.0
        out = synthetic_plan(plan, delay, args[1] if len(args) > 1 else '')
    else:
        raise ValueError(f'unknown trial function {spec.trial_fn!r}; valid: inprocess, '
                         'synthetic[:delay[:fail_dir]]')
    out['host'] = f'{socket.gethostname()}:{os.getpid()}'
    out['cpu_time'] = time.thread_time() - cpu0   # s of CPU of this trial: load-independent
    out['metrics'] = {k: v for k, v in out['metrics'].items() if math.isfinite(v)}
    return out
