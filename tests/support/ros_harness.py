"""Harness for ROS graph tests with real node processes.

- :class:`DomainLease` gives each test its own ``ROS_DOMAIN_ID``, allocated with a file lock
  so that concurrent test runs on one machine (a developer and CI) never share a domain.
- :class:`Graph` starts node executables as subprocesses with ``--ros-args``, each in its own
  process group with its output in a log file, and always reaps them (SIGINT, then SIGKILL).
- :class:`RosClient` is an rclpy node inside the test process, on the test's domain, with
  bounded waits: topics discovered, messages collected, services called.

Discovery is restricted to localhost. No sleeps as synchronisation: every wait polls a
condition and ends with a named timeout from :mod:`tests.support.timeouts`.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rehab_bringup.process import DomainLease, die_with_parent

from . import timeouts

__all__ = ['DomainLease', 'Graph', 'NodeProcess', 'RosClient', 'format_params', 'ros_env']

VENV_BIN = Path(__file__).resolve().parents[2] / '.venv' / 'bin'


def ros_env(domain_id: int, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for a node process on ``domain_id``, discovery on localhost only."""
    env = dict(os.environ)
    env.update({
        'ROS_DOMAIN_ID': str(domain_id),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'PYTHONUNBUFFERED': '1',
        'RCUTILS_LOGGING_BUFFERED_STREAM': '0',
        'RCUTILS_COLORIZED_OUTPUT': '0',
    })
    env.pop('ROS_LOCALHOST_ONLY', None)
    if extra:
        env.update(extra)
    return env


def format_params(params: Mapping[str, Any]) -> list[str]:
    """``{'robot': 'elbow', 'k': [1, 2]}`` -> ``['-p', 'robot:=elbow', '-p', 'k:=[1, 2]']``."""
    out: list[str] = []
    for key, value in params.items():
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, (list, tuple)):
            text = '[' + ', '.join(_scalar(v) for v in value) + ']'
        else:
            text = _scalar(value)
        out += ['-p', f'{key}:={text}']
    return out


def _scalar(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        # rcl parses -p values as YAML: quote strings so that JSON or 'true' stay strings.
        if value[:1] in ('"', "'"):
            return value
        return "'" + value.replace("'", "''") + "'"
    return str(value)


@dataclass
class NodeProcess:
    """One node executable running as a subprocess."""

    name: str
    popen: subprocess.Popen[bytes]
    log_path: Path

    def alive(self) -> bool:
        return self.popen.poll() is None

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors='replace')
        except FileNotFoundError:
            return ''

    def signal(self, sig: int) -> None:
        if self.alive():
            os.killpg(self.popen.pid, sig)

    def stop(self, timeout: float = timeouts.SHUTDOWN) -> int:
        """SIGINT, wait up to ``timeout``, then SIGKILL the whole process group."""
        if self.alive():
            self.signal(signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.signal(signal.SIGKILL)
                self.popen.wait(timeouts.SHUTDOWN)
        try:  # children the node itself started
            os.killpg(self.popen.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        return self.popen.returncode

    def kill(self) -> None:
        """SIGKILL, as a crash would end it."""
        self.signal(signal.SIGKILL)
        self.popen.wait(timeouts.SHUTDOWN)


@dataclass
class Graph:
    """The node processes of one test; :meth:`stop_all` reaps every one of them."""

    domain_id: int
    log_dir: Path
    processes: list[NodeProcess] = field(default_factory=list)

    def start(self, executable: str, *, name: str | None = None,
              params: Mapping[str, Any] | None = None, namespace: str | None = None,
              ros_args: Iterable[str] = (), args: Iterable[str] = (),
              env: Mapping[str, str] | None = None) -> NodeProcess:
        """Start ``executable`` (a console script in .venv/bin or a path) as a node."""
        if executable.endswith('.py'):
            cmd = [str(VENV_BIN / 'python'), executable]
        else:
            cmd = [executable if os.sep in executable else str(VENV_BIN / executable)]
        cmd += [*args, '--ros-args']
        if name:
            cmd += ['-r', f'__node:={name}']
        if namespace:
            cmd += ['-r', f'__ns:={namespace}']
        cmd += format_params(params or {})
        cmd += list(ros_args)
        label = name or Path(executable).name
        log_path = self.log_dir / f'{label}-{len(self.processes)}.log'
        log_file = open(log_path, 'wb')
        # SIGTERM when the test process dies, however (a killed pytest left nodes behind).
        popen = subprocess.Popen(cmd, stdout=log_file, stderr=subprocess.STDOUT,
                                 env=ros_env(self.domain_id, env), start_new_session=True,
                                 preexec_fn=die_with_parent)
        log_file.close()
        proc = NodeProcess(label, popen, log_path)
        self.processes.append(proc)
        return proc

    def stop_all(self) -> dict[str, int]:
        return {p.name: p.stop() for p in reversed(self.processes)}

    def logs(self) -> str:
        return '\n'.join(f'----- {p.name} (rc={p.popen.returncode}) -----\n{p.log()}'
                         for p in self.processes)


class RosClient:
    """An rclpy node in the test process, on the test's own domain."""

    def __init__(self, domain_id: int, name: str = 'test_client') -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin until ``predicate()`` holds; raise TimeoutError naming ``what`` otherwise."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise TimeoutError(f'timed out after {timeout:.1f} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.02)

    def spin_for(self, duration: float) -> None:
        """Process callbacks for ``duration`` seconds (observation window, not a sync)."""
        end = time.monotonic() + duration
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.02, max(0.0, end - time.monotonic())))

    def wait_for_publisher(self, topic: str, timeout: float = timeouts.NODE_START) -> None:
        self.spin_until(lambda: self.node.count_publishers(topic) > 0, timeout,
                        f'a publisher on {topic}')

    def wait_for_subscriber(self, topic: str, timeout: float = timeouts.NODE_START) -> None:
        self.spin_until(lambda: self.node.count_subscribers(topic) > 0, timeout,
                        f'a subscriber on {topic}')

    def collector(self, msg_type: Any, topic: str, qos: Any = 10) -> list[Any]:
        """Subscribe and return the list that received messages are appended to."""
        received: list[Any] = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def collect(self, msg_type: Any, topic: str, count: int, timeout: float = timeouts.MESSAGE,
                qos: Any = 10) -> list[Any]:
        received = self.collector(msg_type, topic, qos)
        self.spin_until(lambda: len(received) >= count, timeout,
                        f'{count} message(s) on {topic} (got {len(received)})')
        return received

    def call(self, srv_type: Any, name: str, request: Any | None = None,
             timeout: float = timeouts.SERVICE_CALL, resend_every: float | None = None) -> Any:
        """Call a service, waiting (bounded) for it to appear and to answer.

        ``resend_every`` (s, idempotent requests only, e.g. parameter services): send the
        request again while no answer came. A server whose reply writer has not matched
        this client's reader yet drops the answer ("failed to send response (timeout)",
        seen in CI on a loaded machine), although the client already sees the server.
        """
        client = self.node.create_client(srv_type, name)
        try:
            self.spin_until(client.service_is_ready, timeouts.NODE_START, f'service {name}')
            req = request if request is not None else srv_type.Request()
            futures = [client.call_async(req)]
            deadline = time.monotonic() + timeout
            while not any(f.done() for f in futures):
                now = time.monotonic()
                if now > deadline:
                    raise TimeoutError(f'timed out after {timeout:.1f} s waiting for an '
                                       f'answer from {name}')
                step = deadline - now if resend_every is None else min(resend_every,
                                                                       deadline - now)
                end = now + step
                while time.monotonic() < end and not any(f.done() for f in futures):
                    self.executor.spin_once(timeout_sec=0.02)
                if resend_every is not None and not any(f.done() for f in futures):
                    futures.append(client.call_async(req))
            return next(f for f in futures if f.done()).result()
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
