"""The driver's own e-stop latch in ROS terms, shared by sim_node and canopen_driver_node.

A thin shell around :class:`rehab_sim.core.driver_rules.DriverLatch` (docs/driver_contract.md,
"The driver's e-stop latch"):

* ``supervisor/state`` (``contract.supervisor_state_qos``: latched, with a liveliness lease
  of ``contract.LIVELINESS_LEASE_S`` requested, so only a writer that offers one matches,
  and only a reader that requests one is told of a lapse): ESTOP / FAULT latch the
  driver; a supervisor that was seen and loses its lease (killed, hung in DDS) latches it
  too;
* ``driver/estop`` (std_srvs/Trigger) and the topic ``driver/estop_button``
  (std_msgs/Empty, any message): the driver's own e-stop, for a hardware button or the
  console, independent of the supervisor;
* ``driver/reset`` (std_srvs/Trigger): the only release, with the limb at rest; the
  supervisor calls it from its own ``reset``.

The driver applies :attr:`LatchShell.latched` as its e-stop (the stop that holds).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Empty
from std_srvs.srv import Trigger

from rehab_interfaces.msg import SessionState
from rehab_sim import contract
from rehab_sim.core.driver_rules import DriverLatch

_SAFE_STATES = (SessionState.STATE_ESTOP, SessionState.STATE_FAULT)
_SESSION_STATES = (SessionState.STATE_RUNNING, SessionState.STATE_ASSISTING,
                   SessionState.STATE_PAUSED)


class LatchShell:
    """Services, topics and liveliness of the driver's latch; ``apply(latched)`` on change.

    ``velocity()`` gives the joints' newest measured speeds (rad/s | m/s) for the at-rest
    rule. ``subscribe=False``: the supervisor lives in this process (the station) and hands
    its states to :meth:`on_supervisor` itself.

    ``thread=True`` (a real-time driver): the latch's entities live on a node of their own,
    ``<driver>_latch`` in the driver's namespace, spun by its own executor thread, so an
    e-stop is never queued behind the driver loop's backlog of commands (measured on a
    loaded machine: ``driver/estop`` on the loop's executor took 1.0 s median to the safe
    torque). ``apply`` is then called from that thread; it only sets a flag the loop reads
    once per tick. That node takes no global ROS arguments (a ``__node`` remap would rename
    it too): topic remaps of the driver do not apply to it.
    """

    def __init__(self, node: Node, apply: Callable[[bool], None],
                 velocity: Callable[[], Sequence[float]], subscribe: bool = True,
                 rest_speed: float = contract.DRIVER_REST_SPEED, thread: bool = False) -> None:
        self.logger = node.get_logger()
        self.core = DriverLatch(rest_speed=rest_speed)
        self._apply = apply
        self._velocity = velocity
        self._alive: int | None = None
        self._lock = threading.Lock()
        self._executor: Any = None
        self._thread: threading.Thread | None = None
        host = node
        if thread:
            host = Node(f'{node.get_name()}_latch', namespace=node.get_namespace(),
                        context=node.context, use_global_arguments=False,
                        start_parameter_services=False)
        self.node = host
        if subscribe:
            host.create_subscription(
                SessionState, contract.SUPERVISOR_STATE, self.on_supervisor,
                contract.supervisor_state_qos(),
                event_callbacks=SubscriptionEventCallbacks(liveliness=self.on_liveliness))
        host.create_service(Trigger, contract.DRIVER_ESTOP, self._srv_estop)
        host.create_service(Trigger, contract.DRIVER_RESET, self._srv_reset)
        host.create_subscription(Empty, contract.DRIVER_ESTOP_BUTTON, self._on_button,
                                 contract.status_qos())
        if thread:
            self._executor = SingleThreadedExecutor(context=node.context)
            self._executor.add_node(host)
            self._thread = threading.Thread(target=self._spin, name='driver-latch',
                                            daemon=True)
            self._thread.start()

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except (ExternalShutdownException, RuntimeError):
            pass      # the context is shutting down with the process

    def shutdown(self) -> None:
        """Stop the latch's own executor thread and node (``thread=True``; else nothing)."""
        if self._executor is None:
            return
        self._executor.shutdown(timeout_sec=1.0)
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self.node.destroy_node()
        self._executor = None

    @property
    def latched(self) -> bool:
        return self.core.latched

    def _changed(self, what: str) -> None:
        if what:
            self._apply(self.core.latched)
            self.logger.warning(f'driver e-stop {what}')

    def on_supervisor(self, msg: SessionState) -> None:
        with self._lock:
            what = self.core.on_supervisor(msg.state in _SAFE_STATES, time.monotonic(),
                                           self._velocity(), msg.state in _SESSION_STATES)
            self._changed(what)

    def on_liveliness(self, info: Any) -> None:
        """The liveliness event of the ``supervisor/state`` reader."""
        alive = int(info.alive_count)
        with self._lock:
            before, self._alive = self._alive, alive
            if alive == 0 and (before or 0) > 0:
                self._changed(self.core.supervisor_lost())

    def trip(self, reason: str) -> None:
        with self._lock:
            if self.core.trip(reason):
                self._changed(f'latched: {reason}')

    def _on_button(self, msg: Empty) -> None:
        self.trip('e-stop button (driver/estop_button)')

    def _srv_estop(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        already = self.core.latched
        self.trip('e-stop requested (driver/estop)')
        res.success = True
        res.message = 'driver e-stop already latched' if already else 'driver e-stop latched'
        return res

    def _srv_reset(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        with self._lock:
            was = self.core.latched
            res.success, res.message = self.core.request_reset(time.monotonic(),
                                                               self._velocity())
            if was and not self.core.latched:
                self._changed(res.message)
            elif not res.success or self.core.latched:
                self.logger.info(f'driver/reset: {res.message}')
        return res
