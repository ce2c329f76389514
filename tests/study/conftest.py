"""Fixtures of the study tests: a real Dask scheduler and two workers as separate processes on
localhost, a tiny protocol for the real in-process loop, and the named bounded waits.

The cluster is the ``dask scheduler`` / ``dask worker`` command lines of the venv, on free
loopback ports (``--port 0``; the address is read from the scheduler file), one thread per
worker and no nanny, so killing a worker process is a worker gone for good.
"""

from __future__ import annotations

import json
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from rehab_bringup.core.protocol import config_dir
from tests.study._support import (
    BIN,
    SCHEDULER_START,
    WORKERS_JOIN,
    Cluster,
    stop,
    wait_for,
)


@pytest.fixture
def dask_cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    """A scheduler and two single-threaded workers, each its own process."""
    d = tmp_path_factory.mktemp('dask')
    sched_file = d / 'scheduler.json'
    env = dict(os.environ)

    def start(name: str, args: list[str]) -> subprocess.Popen[bytes]:
        log = (d / f'{name}.log').open('wb')
        return subprocess.Popen([str(BIN / 'dask'), *args], cwd=d, env=env, stdout=log,
                                stderr=subprocess.STDOUT)

    sched = start('scheduler', ['scheduler', '--host', '127.0.0.1', '--port', '0',
                                '--no-dashboard', '--scheduler-file', str(sched_file)])
    cluster = Cluster('', sched, logs=d)
    try:
        def address() -> str:
            try:
                return str(json.loads(sched_file.read_text())['address'])
            except (OSError, ValueError, KeyError):
                return ''
        wait_for('the scheduler file', SCHEDULER_START,
                 lambda: address() or sched.poll() is not None)
        assert sched.poll() is None, (d / 'scheduler.log').read_text()
        cluster.address = address()
        for i in range(2):
            cluster.workers.append(start(f'worker{i}', [
                'worker', '--scheduler-file', str(sched_file), '--nthreads', '1',
                '--nworkers', '1', '--no-nanny', '--no-dashboard', '--host', '127.0.0.1',
                '--name', f'w{i}', '--local-directory', str(d / f'w{i}')]))
        from distributed import Client
        with Client(cluster.address, timeout=SCHEDULER_START) as c:
            c.wait_for_workers(2, timeout=WORKERS_JOIN)
        yield cluster
    finally:
        for w in cluster.workers:
            stop(w)
        stop(sched)


@pytest.fixture
def tiny_protocol(tmp_path: Path) -> Path:
    """finger-game with 2 s trials (its short variant: two conditions): the real loop, fast."""
    text = (config_dir() / 'protocols' / 'finger-game.yaml').read_text()
    text = text.replace('id: finger-game\n', 'id: finger-tiny\n')
    text = text.replace('  trials.duration: 45.0', '  trials.duration: 2.0')
    text = text.replace('  settle: 2.0', '  settle: 0.5')
    assert 'finger-tiny' in text and 'trials.duration: 2.0' in text
    path = tmp_path / 'finger-tiny.yaml'
    path.write_text(text)
    return path
