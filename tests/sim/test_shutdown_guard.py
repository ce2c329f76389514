"""The shutdown guard (rehab_sim.ros_util.guard_shutdown): a node process asked to stop
ends within its deadline even when its clean shutdown hangs, and a node nobody asked to stop
is left alone, also when the process that started it by hand exits."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from tests.support import timeouts

#: the guard's deadline in these children (s), short so that the test is quick
DEADLINE = 1.0
#: how long past the deadline a loaded 2-core machine may take to end the child (s)
SLACK = 10.0

# A "node" whose stop hangs: SIGTERM is noted (install_stop_handlers), then it never exits.
_STUCK = textwrap.dedent(f"""
    import time
    from rehab_sim import ros_util
    ros_util.guard_shutdown(deadline={DEADLINE}, poll=0.05)
    ros_util.install_stop_handlers()
    print('ready', flush=True)
    while True:
        time.sleep(0.05)   # a shutdown that never finishes
""")


def _wait_line(proc: subprocess.Popen[str], text: str) -> None:
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert text in line, (line, proc.stderr.read() if proc.stderr else '')


def test_a_node_whose_shutdown_hangs_ends_after_the_deadline() -> None:
    proc = subprocess.Popen([sys.executable, '-c', _STUCK], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        _wait_line(proc, 'ready')
        time.sleep(2 * DEADLINE)
        assert proc.poll() is None, 'the guard ended a node nobody asked to stop'
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=DEADLINE + SLACK)
        took = time.monotonic() - t0
        assert code == 1
        assert took >= DEADLINE * 0.9, f'ended after {took:.2f} s, before its deadline'
        assert proc.stderr is not None
        assert 'shutdown guard' in proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeouts.SHUTDOWN)


def test_a_node_started_by_hand_outlives_the_shell_that_started_it(tmp_path: Path) -> None:
    """No parent-death signal was asked for: the parent exiting is not a stop."""
    pid_file = tmp_path / 'pid'
    launcher = textwrap.dedent(f"""
        import subprocess, sys
        p = subprocess.Popen([sys.executable, '-c', {_STUCK!r}], stdout=subprocess.DEVNULL,
                             start_new_session=True)
        open({str(pid_file)!r}, 'w').write(str(p.pid))
    """)
    subprocess.run([sys.executable, '-c', launcher], check=True, timeout=timeouts.NODE_START)
    pid = int(pid_file.read_text())
    try:
        time.sleep(3 * DEADLINE)
        os.kill(pid, 0)   # still alive (raises ProcessLookupError otherwise)
    finally:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
