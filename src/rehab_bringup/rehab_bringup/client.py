"""The runner's own ROS node: finds the graph's services, drives the supervisor, watches the
end of the exercise. Every wait is bounded and says what it waited for.

rclpy's own SIGINT handler is disabled here: the runner decides what Ctrl-C does (e-stop,
close the bag, reap the nodes), so the ROS context must stay usable after the signal.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

__all__ = ['GraphClient', 'TrialWatch']


@dataclass
class TrialWatch:
    """What the runner has seen of one trial so far."""

    sim_time: float = math.nan
    start_sim_time: float = math.nan
    last_clock_wall: float = 0.0
    supervisor_state: int = -1
    supervisor_reason: str = ''
    assistance_count: int = 0
    states_seen: list[int] = field(default_factory=list)
    controller_parameters: dict[str, float] = field(default_factory=dict)
    end_reason: str = ''

    @property
    def elapsed(self) -> float:
        if math.isnan(self.sim_time) or math.isnan(self.start_sim_time):
            return 0.0
        return self.sim_time - self.start_sim_time


class GraphClient:
    """An rclpy node in the runner process on the session's domain (and namespace)."""

    def __init__(self, domain_id: int, namespace: str = '') -> None:
        """The runner watches the supervisor's state only (10 Hz, stamped with the robot
        time of the newest state): progress, stalls and the end. No 1 kHz topic is taken
        here, in lock-step or real time (it cost the runner up to 40 % of a core in real
        time); every metric, task-space tracking included, comes from the metrics node's
        summary."""
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.namespace = namespace.rstrip('/')
        self.context = Context()
        try:
            rclpy.init(context=self.context, domain_id=domain_id,
                       signal_handler_options=SignalHandlerOptions.NO)
        except TypeError:  # older rclpy without signal_handler_options
            rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(f'rehab_session_{domain_id}',
                                      namespace=self.namespace or '/',
                                      context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.watch = TrialWatch()
        self._subs: list[Any] = []
        self._clients: dict[str, Any] = {}
        self._subscribe()

    # -- names ---------------------------------------------------------------------------
    def resolve(self, name: str) -> str:
        if name.startswith('/'):
            return name
        return f'{self.namespace}/{name}' if self.namespace else f'/{name}'

    # -- subscriptions ---------------------------------------------------------------------
    def _subscribe(self) -> None:
        from rehab_interfaces.msg import ControllerStatus, SessionState
        from rehab_sim import contract

        w = self.watch

        def on_sup(msg: Any) -> None:
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            if stamp > 0.0:
                # The supervisor stamps its state with the robot clock (10 Hz): enough for
                # progress and stall detection without taking a 1 kHz topic here.
                w.sim_time = stamp
                w.last_clock_wall = time.monotonic()
            w.supervisor_state = int(msg.state)
            w.supervisor_reason = str(msg.reason)
            w.assistance_count = int(msg.assistance_count)
            if not w.states_seen or w.states_seen[-1] != msg.state:
                w.states_seen.append(int(msg.state))

        def on_status(msg: Any) -> None:
            # Last adapted parameters / gains of the controller (e.g. b_alpha[0] ->
            # b_alpha.0, a name the assertion language can select on).
            for n, v in zip(msg.parameter_name, msg.parameter_value, strict=False):
                w.controller_parameters[str(n).replace('[', '.').replace(']', '')] = float(v)

        self._subs = [
            self.node.create_subscription(ControllerStatus, contract.CONTROLLER_STATUS,
                                          on_status, contract.status_qos()),
            self.node.create_subscription(SessionState, contract.SUPERVISOR_STATE, on_sup,
                                          contract.latched_qos()),
        ]

    def reset_watch(self) -> None:
        self.watch.__init__()  # type: ignore[misc]

    # -- spinning --------------------------------------------------------------------------
    def spin_once(self, timeout: float = 0.05) -> None:
        self.executor.spin_once(timeout_sec=timeout)

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str,
                   check: Callable[[], None] | None = None) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if check is not None:
                check()
            if time.monotonic() > deadline:
                raise TimeoutError(f'timed out after {timeout:.0f} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.05)

    # -- discovery -------------------------------------------------------------------------
    def node_names(self) -> set[str]:
        return {n for n, _ns in self.node.get_node_names_and_namespaces()}

    def services_of(self, node_name: str) -> dict[str, list[str]]:
        ns = self.namespace or '/'
        try:
            pairs = self.node.get_service_names_and_types_by_node(node_name, ns)
        except Exception:  # noqa: BLE001 - node not discovered yet
            return {}
        return {name: types for name, types in pairs}

    def find_service(self, node_name: str, suffix: str) -> str | None:
        """The service of ``node_name`` whose last name component(s) equal ``suffix``.

        Looked up by node first; then by its private name ``<ns>/<node>/<suffix>`` among all
        the graph's services, since the by-node query answers for the first node of that
        name it knows, which can be a stale entry of a graph that has just gone.
        """
        for name in self.services_of(node_name):
            if name == suffix or name.endswith('/' + suffix):
                return name
        private = self.resolve(f'{node_name}/{suffix}')
        try:
            names = {n for n, _types in self.node.get_service_names_and_types()}
        except Exception:  # noqa: BLE001 - graph not ready
            return None
        return private if private in names else None

    def wait_service(self, node_name: str, suffix: str, timeout: float,
                     check: Callable[[], None] | None = None) -> str:
        found: list[str] = []

        def ready() -> bool:
            name = self.find_service(node_name, suffix)
            if name:
                found.append(name)
                return True
            return False
        self.spin_until(ready, timeout, f'service {suffix!r} of node {node_name!r}', check)
        return found[-1]

    # -- calls -----------------------------------------------------------------------------
    def call_ready(self, srv_type: Any, name: str, timeout: float = 10.0,
                   check: Callable[[], None] | None = None) -> None:
        """Create the client of ``name`` and wait until its server is matched."""
        client = self._clients.get(name)
        if client is None:
            client = self.node.create_client(srv_type, name)
            self._clients[name] = client
        self.spin_until(client.service_is_ready, timeout, f'service {name}', check)

    def call(self, srv_type: Any, name: str, request: Any | None = None,
             timeout: float = 10.0, check: Callable[[], None] | None = None) -> Any:
        client = self._clients.get(name)
        if client is None:
            client = self.node.create_client(srv_type, name)
            self._clients[name] = client
        self.spin_until(client.service_is_ready, timeout, f'service {name}', check)
        future = client.call_async(request if request is not None else srv_type.Request())
        self.spin_until(future.done, timeout, f'an answer from {name}', check)
        return future.result()

    def summary(self, name: str, timeout: float = 20.0) -> dict[str, Any]:
        from rehab_interfaces.srv import Summary

        res = self.call(Summary, name, timeout=timeout)
        data: dict[str, Any] = {}
        if res.json:
            try:
                data = json.loads(res.json)
            except json.JSONDecodeError as exc:
                data = {'_error': f'summary JSON unreadable: {exc}'}
        if not isinstance(data, dict):
            data = {'summary': data}
        m = res.metrics
        for n, v in zip(m.name, m.value, strict=False):
            data.setdefault('metrics_msg', {})[n] = float(v)
        data.setdefault('_service', {'success': bool(res.success), 'message': res.message})
        return data

    def close(self) -> None:
        import rclpy

        try:
            self.executor.shutdown()
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)
