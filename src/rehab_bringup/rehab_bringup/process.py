"""Process management of a session: one OS process per node, always reaped.

Each node runs in its own process group (``start_new_session``) with its output in a log
file, so a terminal Ctrl-C reaches only the runner, which then stops the nodes in order:
SIGINT, a bounded wait, then SIGKILL of the whole group. Every child carries
``REHAB_SESSION=<session dir>`` in its environment, which lets a test (or an operator) find
stray processes of a session.

ROS domain ids are leased with a file lock in ``/tmp/rehab-ros-domains`` (the same scheme
the test harness uses), so concurrent sessions and test runs on one machine never share a
domain.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import yaml

from rehab_bringup.core.graph import NodeSpec

__all__ = ['DomainLease', 'NodeProcess', 'ProcessGroup', 'die_with_parent', 'find_executable',
           'node_env']

LOCK_DIR = Path('/tmp/rehab-ros-domains')
DOMAIN_RANGE = range(1, 101)
SESSION_ENV = 'REHAB_SESSION'
STOP_TIMEOUT = 10.0


class DomainLease:
    """An exclusive ``ROS_DOMAIN_ID`` (file-locked) for as long as the object lives; an
    explicitly requested id is used as given, without a lock."""

    def __init__(self, wanted: int | None = None) -> None:
        self._fh: TextIO | None = None
        if wanted is not None:
            # An explicit id is the operator's (or a test's, which holds the lock itself).
            self.domain_id = int(wanted)
            return
        LOCK_DIR.mkdir(parents=True, exist_ok=True)
        ids = [wanted] if wanted is not None else list(DOMAIN_RANGE)
        start = 0 if wanted is not None else (os.getpid() * 7) % len(ids)
        for offset in range(len(ids)):
            candidate = ids[(start + offset) % len(ids)]
            fh = open(LOCK_DIR / f'{candidate}.lock', 'w')  # noqa: SIM115 - held while leased
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                fh.close()
                continue
            self.domain_id = int(candidate)
            self._fh = fh
            return
        if wanted is not None:
            raise RuntimeError(f'ROS domain id {wanted} is in use by another session or test '
                               f'(lock {LOCK_DIR}/{wanted}.lock); choose another --domain-id')
        raise RuntimeError('no free ROS domain id in 1..100')

    def release(self) -> None:
        if self._fh is not None:
            fcntl.flock(self._fh, fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None


def find_executable(package: str, executable: str) -> str:
    """Path of a node executable: beside this interpreter (venv console scripts), on PATH,
    or in a colcon install tree (``<prefix>/lib/<package>/<executable>``)."""
    here = Path(sys.executable).parent / executable
    if here.is_file():
        return str(here)
    found = shutil.which(executable)
    if found:
        return found
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        cand = Path(prefix) / 'lib' / package / executable
        if prefix and cand.is_file():
            return str(cand)
    raise FileNotFoundError(f'node executable {executable!r} of package {package!r} not found '
                            f'(looked beside {sys.executable}, on PATH and in '
                            'AMENT_PREFIX_PATH)')


def node_env(domain_id: int, session: str, extra: Mapping[str, str] | None = None
             ) -> dict[str, str]:
    env = dict(os.environ)
    env.update({
        'ROS_DOMAIN_ID': str(domain_id),
        'PYTHONUNBUFFERED': '1',
        'RCUTILS_LOGGING_BUFFERED_STREAM': '0',
        'RCUTILS_COLORIZED_OUTPUT': '0',
        SESSION_ENV: session,
    })
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.pop('ROS_LOCALHOST_ONLY', None)
    if extra:
        env.update(extra)
    return env


def die_with_parent() -> None:
    """In the child before exec: SIGTERM when the runner dies, even by SIGKILL (Linux).

    A killed runner cannot stop its nodes itself; a lock-step graph left alone would step
    on forever. SIGTERM lets each node shut down cleanly (bag closed, robot left safe).
    """
    if sys.platform.startswith('linux'):
        import ctypes
        parent = os.getppid()
        pr_set_pdeathsig = 1
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != parent:   # the runner died between fork and prctl: no signal comes
            os._exit(1)


@dataclass
class NodeProcess:
    """One running node."""

    spec: NodeSpec
    popen: subprocess.Popen[bytes]
    log_path: Path
    command: list[str]

    @property
    def name(self) -> str:
        return self.spec.name

    def alive(self) -> bool:
        return self.popen.poll() is None

    def signal(self, sig: int) -> None:
        try:
            os.killpg(self.popen.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def tail(self, lines: int = 20) -> str:
        try:
            text = self.log_path.read_text(errors='replace')
        except OSError:
            return ''
        return '\n'.join(text.splitlines()[-lines:])


@dataclass
class ProcessGroup:
    """The node processes of one trial; :meth:`stop` reaps every one of them."""

    domain_id: int
    log_dir: Path
    session: str
    namespace: str = ''
    processes: list[NodeProcess] = field(default_factory=list)

    def start(self, spec: NodeSpec, extra_env: Mapping[str, str] | None = None) -> NodeProcess:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        params_file = self.log_dir / f'{spec.name}.params.yaml'
        if spec.nodes:   # several nodes in one process: parameters addressed per node
            params = {f'/**/{node}': {'ros__parameters': _plain(values)}
                      for node, values in spec.nodes.items()}
        else:
            params = {'/**': {'ros__parameters': _plain(spec.parameters)}}
        params_file.write_text(yaml.safe_dump(params, sort_keys=False))
        cmd = [find_executable(spec.package, spec.executable), '--ros-args']
        if not spec.nodes:
            cmd += ['-r', f'__node:={spec.name}']
        if self.namespace:
            cmd += ['-r', f'__ns:={self.namespace}']
        cmd += ['--params-file', str(params_file)]
        log_path = self.log_dir / f'{spec.name}.log'
        with open(log_path, 'wb') as log:
            log.write(('$ ' + ' '.join(cmd) + '\n').encode())
            log.flush()
            popen = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL,
                                     env=node_env(self.domain_id, self.session, extra_env),
                                     cwd=str(self.log_dir),  # stray files (MUJOCO_LOG.TXT)
                                     start_new_session=True,
                                     preexec_fn=die_with_parent)
        proc = NodeProcess(spec, popen, log_path, cmd)
        self.processes.append(proc)
        return proc

    def dead(self) -> list[NodeProcess]:
        return [p for p in self.processes if not p.alive()]

    def stop(self, timeout: float = STOP_TIMEOUT) -> dict[str, int | None]:
        """SIGINT every node (last started first), wait, then SIGKILL what is left."""
        for p in reversed(self.processes):
            if p.alive():
                p.signal(signal.SIGINT)
        deadline = time.monotonic() + timeout
        for p in reversed(self.processes):
            remaining = max(0.0, deadline - time.monotonic())
            try:
                p.popen.wait(remaining)
            except subprocess.TimeoutExpired:
                p.signal(signal.SIGKILL)
                try:
                    p.popen.wait(5.0)
                except subprocess.TimeoutExpired:
                    pass
            p.signal(signal.SIGKILL)  # anything the node itself started
        return {p.name: p.popen.returncode for p in self.processes}

    def kill(self) -> None:
        for p in self.processes:
            p.signal(signal.SIGKILL)
        for p in self.processes:
            try:
                p.popen.wait(5.0)
            except subprocess.TimeoutExpired:
                pass


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def session_processes(session: str) -> list[int]:
    """PIDs of live processes whose environment carries ``REHAB_SESSION=<session>``."""
    out: list[int] = []
    marker = f'{SESSION_ENV}={session}'.encode()
    for d in Path('/proc').iterdir():
        if not d.name.isdigit():
            continue
        try:
            env = (d / 'environ').read_bytes()
            stat = (d / 'stat').read_text()
        except OSError:
            continue
        if marker in env.split(b'\0') and ') Z' not in stat:
            out.append(int(d.name))
    return out


def format_command(cmd: Sequence[str]) -> str:
    return ' '.join(cmd)
