"""Ctrl-C in the middle of a trial: e-stop, a readable bag, no process left behind."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rehab_bringup.process import session_processes
from rehab_sim.ros_util import SHUTDOWN_DEADLINE_S

EXE = str(Path(sys.executable).parent / 'rehab-session')


def _describe(pid: int) -> str:
    """A leftover process as a failure message shows it: its command and what it waits in."""
    proc = Path('/proc') / str(pid)
    try:
        cmd = proc.joinpath('cmdline').read_bytes().replace(b'\0', b' ').decode()[:200]
        wchan = proc.joinpath('wchan').read_text()
        threads = len(list(proc.joinpath('task').iterdir()))
    except OSError as exc:
        return f'{pid}: {exc}'
    return f'{pid}: {cmd} (wchan {wchan}, {threads} threads)'


def _read_bag(bag: Path) -> dict[str, int]:
    """Messages per topic, read by streaming (tolerates a file whose summary is missing)."""
    from mcap.reader import make_reader

    counts: dict[str, int] = {}
    for path in sorted(bag.glob('*.mcap')):
        with open(path, 'rb') as fh:
            reader = make_reader(fh)
            try:
                for _schema, channel, _msg in reader.iter_messages():
                    counts[channel.topic] = counts.get(channel.topic, 0) + 1
            except Exception:  # noqa: BLE001 - a truncated tail: keep what was read
                pass
    return counts


@pytest.mark.graph
def test_ctrl_c_mid_trial_leaves_no_process_and_a_readable_bag(tmp_path: Path,
                                                               domain: int) -> None:
    proc = subprocess.Popen([EXE, 'elbow-follow', '--out', str(tmp_path), '--domain-id',
                             str(domain)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        folder = None
        deadline = time.monotonic() + 180.0
        # Wait until the first trial is well under way (sim time advancing in the bar).
        while time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line:
                break
            if '-> ' in line and folder is None:
                folder = Path(line.rsplit('-> ', 1)[1].strip())
            # Well under way: at least 1 s of sim time (>= 1000 robot_state ticks) recorded.
            sim = re.search(r'sim\s+([0-9.]+)/', line)
            if 'trial 1/2' in line and sim and float(sim.group(1)) >= 1.0:
                break
        assert folder is not None and folder.is_dir()
        assert session_processes(str(folder)), 'no node processes found while running'
        os.killpg(proc.pid, signal.SIGINT)   # what a terminal's Ctrl-C does
        out, err = proc.communicate(timeout=60.0)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert out.strip().splitlines()[-1] == str(folder)
    deadline = time.monotonic() + 5.0
    while session_processes(str(folder)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert session_processes(str(folder)) == []
    metrics = json.loads((folder / 'metrics.json').read_text())
    assert metrics['aborted'] and metrics['trials'][0]['status'] == 'aborted'
    verdicts = json.loads((folder / 'verdicts.json').read_text())
    assert not all(v['passed'] for v in verdicts)
    counts = _read_bag(folder / 'bag' / metrics['trials'][0]['label'])
    assert counts.get('/robot_state', 0) > 100, counts
    assert counts.get('/supervisor/state', 0) >= 1, counts
    assert 'interrupted' in err


@pytest.mark.graph
def test_a_killed_runner_takes_its_nodes_with_it(tmp_path: Path, domain: int) -> None:
    """SIGKILL (e.g. a CI timeout) gives the runner no chance to clean up: the nodes must
    still stop, or a lock-step graph steps on forever and loads the machine. (Once one node
    of 12 outlived the bound in a CI rehearsal, its clean shutdown stuck; since then every
    node's shutdown guard ends it 20 s after the stop: rehab_sim.ros_util.guard_shutdown.)"""
    proc = subprocess.Popen([EXE, 'elbow-follow', '--out', str(tmp_path), '--domain-id',
                             str(domain)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    folder = None
    try:
        deadline = time.monotonic() + 180.0
        while time.monotonic() < deadline and folder is None:
            line = proc.stderr.readline()
            if not line:
                break
            if '-> ' in line:
                folder = Path(line.rsplit('-> ', 1)[1].strip())
        assert folder is not None
        while not session_processes(str(folder)) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert session_processes(str(folder)), 'no node processes found while running'
        proc.kill()
        proc.wait(timeout=10.0)
        # Each node's shutdown guard ends it SHUTDOWN_DEADLINE_S after its runner died.
        deadline = time.monotonic() + SHUTDOWN_DEADLINE_S + 15.0
        while session_processes(str(folder)) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = session_processes(str(folder))
        assert left == [], [_describe(pid) for pid in left]
    finally:
        if folder is not None:
            for pid in session_processes(str(folder)):
                os.kill(pid, signal.SIGKILL)
