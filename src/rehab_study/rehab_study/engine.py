"""Where a study's trials run: this process (``local``) or Dask distributed (``dask``).

Both engines take the trials still to run and hand every finished one to ``on_result`` as
it arrives (the ledger writes it at once), so an interrupted study loses at most the trials
in flight. A trial that raises is retried ``retries`` times (Dask: ``submit(retries=...)``,
and a task whose worker died is rescheduled by the scheduler on another); when it still
fails its record has status ``error`` and the next run of the study runs it again.
"""

from __future__ import annotations

import sys
import time
import traceback
import uuid
from collections.abc import Callable, Sequence
from typing import Any, TextIO

from rehab_study.core.plan import TrialSpec
from rehab_study.errors import StudyError
from rehab_study.trial import run_spec

__all__ = ['CONNECT_TIMEOUT', 'Progress', 'run_dask', 'run_local']

#: Wall-time bound (s) to reach a scheduler, or for a LocalCluster's workers to start.
CONNECT_TIMEOUT = 60.0

OnResult = Callable[[TrialSpec, dict[str, Any]], None]


class Progress:
    """A progress bar on a terminal; a line every 5 % (and at the end) elsewhere."""

    def __init__(self, total: int, done: int = 0, stream: TextIO | None = None,
                 enabled: bool = True) -> None:
        self.total, self.done, self.failed = total, done, 0
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = self.stream.isatty()
        self.t0 = time.monotonic()
        self.start_done = done
        self._last_step = -1

    def update(self, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        if not self.enabled:
            return
        frac = self.done / self.total if self.total else 1.0
        step = int(frac * 20)
        if not self.tty and step == self._last_step and self.done != self.total:
            return
        self._last_step = step
        new = self.done - self.start_done
        elapsed = time.monotonic() - self.t0
        eta = elapsed / new * (self.total - self.done) if new else float('nan')
        bar = '#' * step + '-' * (20 - step)
        text = (f'[{bar}] {self.done}/{self.total} trials'
                + (f', {self.failed} failed' if self.failed else '')
                + f'  {elapsed:.0f} s elapsed, eta {eta:.0f} s')
        self.stream.write(('\r' + text) if self.tty else text + '\n')
        if self.tty and self.done == self.total:
            self.stream.write('\n')
        self.stream.flush()


def _error_record(exc: BaseException) -> dict[str, Any]:
    return {'status': 'error', 'error': f'{type(exc).__name__}: {exc}', 'metrics': {}}


def run_local(specs: Sequence[TrialSpec], on_result: OnResult, retries: int,
              fn: Callable[[TrialSpec], dict[str, Any]] = run_spec) -> None:
    """Every trial in this process, one after the other."""
    for spec in specs:
        attempts = 0
        while True:
            attempts += 1
            try:
                out = fn(spec)
                break
            except Exception as exc:  # noqa: BLE001 - a trial's failure is its record
                out = _error_record(exc)
                out['traceback'] = traceback.format_exc(limit=5)
                if attempts > retries:
                    break
        out['attempts'] = attempts
        on_result(spec, out)


def run_dask(specs: Sequence[TrialSpec], on_result: OnResult, retries: int,
             scheduler: str | None = None, workers: int = 2,
             fn: Callable[[TrialSpec], dict[str, Any]] = run_spec) -> dict[str, Any]:
    """Every trial as one Dask task, on the scheduler at ``scheduler`` or on a LocalCluster
    of ``workers`` single-threaded worker processes. Returns what ran it (for the notes)."""
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:   # pragma: no cover - the lock installs it
        raise StudyError('the dask engine needs dask and distributed (tools/setup_env.sh '
                         'installs them; or use --engine local)') from exc

    cluster = None
    try:
        if scheduler:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=40)
            client = Client(cluster, timeout=CONNECT_TIMEOUT)
    except OSError as exc:
        if cluster is not None:
            cluster.close()
        raise StudyError(f'could not reach the Dask scheduler {scheduler or "(local)"} within '
                         f'{CONNECT_TIMEOUT:.0f} s: {exc}') from exc
    info = {'scheduler': client.scheduler.address,
            'workers': len(client.scheduler_info(n_workers=-1).get('workers', {}))}
    run = uuid.uuid4().hex[:8]
    try:
        futures = [client.submit(fn, s, key=f'rehab-study-{run}-{s.label}', retries=retries,
                                 pure=False) for s in specs]
        by_key = {f.key: s for f, s in zip(futures, specs, strict=True)}
        for fut in as_completed(futures):
            spec = by_key[fut.key]
            if fut.status == 'finished':
                out = fut.result()
            else:
                out = _error_record(fut.exception() or RuntimeError(fut.status))
            on_result(spec, out)
            fut.release()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return info
