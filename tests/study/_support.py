"""Named bounded waits and helpers of the study tests."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent

#: Wall-time bounds of the study tests (s), sized for a loaded 2-core machine.
SCHEDULER_START = 60.0     # the scheduler has written its address
WORKERS_JOIN = 90.0        # both workers are registered with the scheduler
STUDY_RUN = 180.0          # a small synthetic study end to end on the cluster
REAL_STUDY_RUN = 900.0     # a small study of real in-process trials (slow test)
RESULTS_ARRIVE = 120.0     # the first results of a running study are in trials.jsonl
PROCESS_EXIT = 20.0        # a process exits after SIGTERM before it is killed
POLL = 0.05                # how often a bounded wait looks again


def wait_for(what: str, timeout: float, check: Callable[[], object]) -> None:
    """Poll ``check()`` until it is true; fail naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not check():
        if time.monotonic() > deadline:
            pytest.fail(f'timed out after {timeout:.0f} s waiting for {what}')
        time.sleep(POLL)


def stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(PROCESS_EXIT)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(PROCESS_EXIT)


@dataclass
class Cluster:
    address: str
    scheduler: subprocess.Popen[bytes]
    workers: list[subprocess.Popen[bytes]] = field(default_factory=list)
    logs: Path = Path()


def read_trials(out: Path) -> list[dict[str, object]]:
    return [json.loads(line) for line in (out / 'trials.jsonl').read_text().splitlines()
            if line.strip()]


def lines(out: Path) -> int:
    path = out / 'trials.jsonl'
    return path.read_bytes().count(b'\n') if path.exists() else 0


def kill_a_worker_mid_study(cluster: Cluster, out: Path, args: list[str], after: int,
                             total: int, bound: float) -> list[dict[str, object]]:
    """Run the study against the cluster, SIGKILL worker 0 once ``after`` results are in,
    return the trials once the study has exited."""
    log = (out.parent / f'{out.name}.log').open('wb')
    proc = subprocess.Popen([str(BIN / 'rehab-study'), *args, '--scheduler', cluster.address,
                             '--out', str(out), '--retries', '1'], stdout=log,
                            stderr=subprocess.STDOUT)
    try:
        wait_for(f'{after} results of the study', RESULTS_ARRIVE + bound,
                 lambda: lines(out) >= after or proc.poll() is not None)
        at_kill = lines(out)
        victim = cluster.workers[0]
        os.kill(victim.pid, signal.SIGKILL)
        victim.wait(bound)
        assert at_kill < total, 'the study ended before the worker was killed'
        proc.wait(bound)
    except subprocess.TimeoutExpired:
        pytest.fail(f'the study did not end within {bound:.0f} s after the kill')
    finally:
        stop(proc)
        log.close()
    assert proc.returncode in (0, 1), (out.parent / f'{out.name}.log').read_text()
    return read_trials(out)


def by_label(rows: list[dict[str, object]]) -> dict[object, object]:
    return {r['label']: (r['status'], r['metrics']) for r in rows}
