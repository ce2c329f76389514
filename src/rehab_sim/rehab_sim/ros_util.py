"""Small helpers shared by every node shell of the graph.

- :func:`declare_config` declares one ROS parameter per field of a frozen config dataclass
  (description, unit and range taken from the field's metadata) and builds the dataclass.
- :class:`LiveConfig` validates run-time parameter changes against the same dataclass and
  either swaps the whole snapshot or refuses the change with a reason (old value kept).
- :func:`run_node` is the ``main`` of every executable: init, build the node, spin it on the
  EventsExecutor, and shut down cleanly; a configuration error at start-up exits with code 2
  and a one-line reason.

Field metadata convention (used by the cores' config dataclasses)::

    gain: float = field(default=1.0, metadata={
        'description': 'adaptation gain gamma_I', 'unit': '1', 'range': (0.0, 100.0)})

Tuple fields become array parameters; ``None`` defaults are not allowed (ROS parameters need
a type).
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import sys
import threading
import time
import typing
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter

C = TypeVar('C')


class StartupError(RuntimeError):
    """A node cannot start: bad parameters, unknown robot, missing file. Exit code 2."""


def _field_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _is_tuple(tp: Any) -> bool:
    return typing.get_origin(tp) is tuple


def _describe(f: dataclasses.Field[Any]) -> str:
    meta = f.metadata
    text = str(meta.get('description', f.name))
    unit = meta.get('unit')
    if unit:
        text += f' [{unit}]'
    rng = meta.get('range')
    if rng is not None:
        text += f' (range {rng[0]} .. {rng[1]})'
    return text


def _default(f: dataclasses.Field[Any]) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    raise StartupError(f'config field {f.name!r} has no default; cannot declare it')


def _to_param_value(value: Any) -> Any:
    if isinstance(value, tuple):
        if all(isinstance(v, bool) for v in value):
            return list(value)
        if all(isinstance(v, str) for v in value):
            return list(value)
        return [float(v) for v in value]
    if isinstance(value, float) and math.isinf(value):
        return value
    return value


def _from_param_value(tp: Any, value: Any, name: str) -> Any:
    """Convert a ROS parameter value back to the dataclass field's type."""
    if _is_tuple(tp):
        args = typing.get_args(tp)
        elem = args[0] if args else float
        try:
            return tuple(elem(v) for v in value)
        except (TypeError, ValueError) as exc:
            raise ValueError(f'parameter {name!r}: cannot read {value!r} as a list') from exc
    if tp is float:
        return float(value)
    if tp is int:
        if isinstance(value, float) and not value.is_integer():
            raise ValueError(f'parameter {name!r}: {value!r} is not an integer')
        return int(value)
    if tp is bool:
        return bool(value)
    if tp is str:
        return str(value)
    return value


def _check_range(f: dataclasses.Field[Any], value: Any) -> None:
    rng = f.metadata.get('range')
    if rng is None:
        return
    lo, hi = rng
    values = value if isinstance(value, tuple) else (value,)
    for v in values:
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            if math.isnan(float(v)) or not (lo <= v <= hi):
                unit = f.metadata.get('unit', '')
                raise ValueError(
                    f'parameter {f.name!r} = {value!r} is outside {lo} .. {hi} {unit}'.rstrip())


def build_config(cls: type[C], values: Mapping[str, Any]) -> C:
    """Build ``cls`` from plain values, checking ranges; raise ValueError with the field."""
    types = _field_types(cls)
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        if f.name not in values:
            continue
        value = _from_param_value(types[f.name], values[f.name], f.name)
        _check_range(f, value)
        kwargs[f.name] = value
    unknown = set(values) - {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    if unknown:
        valid = ', '.join(f.name for f in dataclasses.fields(cls))  # type: ignore[arg-type]
        raise ValueError(f'unknown parameter(s) {sorted(unknown)}; valid: {valid}')
    return cls(**kwargs)


def declare_config(node: Node, cls: type[C], prefix: str = '',
                   defaults: Mapping[str, Any] | None = None, live: bool = False) -> C:
    """Declare every field of ``cls`` as ``<prefix><field>`` and build the config.

    ``defaults`` override the dataclass defaults (e.g. per-robot values) but not values the
    user passed with ``--ros-args -p``. Raises :class:`StartupError` on an invalid value.

    ``live``: the node applies run-time changes (a :class:`LiveConfig`); otherwise every
    field is declared read-only, so ``ros2 param set`` is refused with the parameter's name
    instead of being accepted and never applied (issue 15).
    """
    types = _field_types(cls)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        default = (defaults or {}).get(f.name, _default(f))
        descriptor = ParameterDescriptor(description=_describe(f), read_only=not live)
        rng = f.metadata.get('range')
        tp = types[f.name]
        if rng is not None and not all(math.isfinite(float(b)) for b in rng):
            rng = None  # DDS descriptors need finite bounds; build_config still checks
        if rng is not None and tp is float:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(rng[0]), to_value=float(rng[1]), step=0.0)]
        elif rng is not None and tp is int:
            descriptor.integer_range = [IntegerRange(
                from_value=int(rng[0]), to_value=int(rng[1]), step=1)]
        param_value = _to_param_value(default)
        if isinstance(param_value, list) and not param_value:
            ptype = _empty_array_type(tp)
            # An empty list carries no type: declare the typed parameter; it stays
            # uninitialised unless the user set it with -p.
            node.declare_parameter(prefix + f.name, ptype, descriptor)
            try:
                value = node.get_parameter(prefix + f.name).value
            except ParameterUninitializedException:
                value = None
            values[f.name] = tuple(value) if value is not None else ()
            continue
        try:
            param = node.declare_parameter(prefix + f.name, param_value, descriptor)
        except Exception as exc:  # rclpy raises several types for invalid overrides
            raise StartupError(f'parameter {prefix + f.name!r}: {exc}') from exc
        values[f.name] = param.value
    try:
        return build_config(cls, values)
    except (ValueError, TypeError) as exc:
        raise StartupError(f'{node.get_name()}: invalid configuration: {exc}') from exc


def _empty_array_type(tp: Any) -> Parameter.Type:
    args = typing.get_args(tp)
    elem = args[0] if args else float
    if elem is str:
        return Parameter.Type.STRING_ARRAY
    if elem is int:
        return Parameter.Type.INTEGER_ARRAY
    if elem is bool:
        return Parameter.Type.BOOL_ARRAY
    return Parameter.Type.DOUBLE_ARRAY


class LiveConfig:
    """Run-time reconfiguration of a config dataclass with all-or-nothing validation.

    ``apply`` receives the validated new config and may raise ValueError to refuse it (for
    example when a change is unsafe in the current state); the old snapshot is kept then.
    ``frozen`` names fields that cannot change at run time (e.g. the robot).
    """

    def __init__(self, node: Node, cls: type[C], current: C, apply: Callable[[C], None],
                 prefix: str = '', frozen: Sequence[str] = ()) -> None:
        self._node = node
        self._cls = cls
        self.current: Any = current
        self._apply = apply
        self._prefix = prefix
        self._frozen = set(frozen)
        self._names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        changes: dict[str, Any] = {}
        for p in params:
            if not p.name.startswith(self._prefix):
                continue
            name = p.name[len(self._prefix):]
            if name not in self._names:
                continue
            if name in self._frozen:
                return SetParametersResult(
                    successful=False, reason=f'{p.name} cannot change while running')
            changes[name] = p.value
        if not changes:
            return SetParametersResult(successful=True)
        values = {f.name: getattr(self.current, f.name)
                  for f in dataclasses.fields(self._cls)}  # type: ignore[arg-type]
        values.update(changes)
        try:
            candidate = build_config(self._cls, values)
            self._apply(candidate)
        except (ValueError, TypeError) as exc:
            self._node.get_logger().warning(f'parameter change refused: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        self.current = candidate
        self._node.get_logger().info(f'parameters changed: {sorted(changes)}')
        return SetParametersResult(successful=True)


class _StopRequest:
    """Set by SIGINT/SIGTERM; spin loops poll it between slices (signals are per process)."""

    signum: int | None = None


def _request_stop(signum: int, frame: object) -> None:
    _StopRequest.signum = signum


#: s a node may take to stop once asked (a signal) or orphaned (its runner died), before
#: its process is ended without the clean shutdown (a bag closed by then, or left with its
#: chunks readable; the driver's own watchdog has made the robot safe long before).
SHUTDOWN_DEADLINE_S = 20.0


class _ShutdownGuard:
    started = False
    lock = threading.Lock()
    #: The parent as this module was imported, before any signal handler was installed: a
    #: parent that dies before then kills the node with the default SIGTERM action, and one
    #: that dies later changes os.getppid() away from this value (the guard's test).
    parent_at_import = os.getppid()


def _parent_death_signal() -> int:
    """The parent-death signal this process was started with (Linux prctl; 0 = none)."""
    if not sys.platform.startswith('linux'):
        return 0
    import ctypes
    value = ctypes.c_int(0)
    pr_get_pdeathsig = 2
    if ctypes.CDLL(None, use_errno=True).prctl(pr_get_pdeathsig, ctypes.byref(value),
                                                0, 0, 0) != 0:
        return 0
    return int(value.value)


def _guard_loop(parent: int | None, deadline: float, poll: float) -> None:
    since: float | None = None
    while True:
        orphaned = parent is not None and os.getppid() != parent
        asked = _StopRequest.signum is not None or orphaned
        if asked and since is None:
            since = time.monotonic()
            # A kernel backstop for a process whose threads cannot run Python any more (the
            # GIL held in a stuck C call): SIGALRM's default action ends it (no node installs
            # a handler for it).
            signal.alarm(int(math.ceil(deadline)) + 10)
        if since is not None and time.monotonic() - since > deadline:
            why = 'its runner died' if orphaned else f'signal {_StopRequest.signum}'
            os.write(2, f'shutdown guard: still running {deadline:.0f} s after the stop '
                        f'({why}); exiting now\n'.encode())
            os._exit(1)
        time.sleep(poll)


def guard_shutdown(deadline: float = SHUTDOWN_DEADLINE_S, poll: float = 0.5) -> None:
    """Make sure this node process ends: a daemon thread that, once a stop was asked for
    (SIGINT/SIGTERM through :func:`install_stop_handlers`, or :func:`note_stop_request`) or,
    for a node its starter asked to die with it (a parent-death signal, as the session
    runner and the test harness set), the parent process is gone, gives the clean shutdown
    ``deadline`` s and then ends the process. A node stuck in a callback or in DDS teardown
    would otherwise outlive its session (and a lock-step graph step on for ever). A node
    started by hand or by systemd is never ended for its parent's sake. Idempotent."""
    with _ShutdownGuard.lock:
        if _ShutdownGuard.started:
            return
        _ShutdownGuard.started = True
    parent = _ShutdownGuard.parent_at_import if _parent_death_signal() else None
    threading.Thread(target=_guard_loop, args=(parent, float(deadline), float(poll)),
                     name='shutdown-guard', daemon=True).start()


def note_stop_request(signum: int) -> None:
    """Record a stop asked for by a node's own signal handler (for :func:`guard_shutdown`)."""
    _StopRequest.signum = signum


def stop_requested() -> bool:
    """True once SIGINT or SIGTERM arrived; custom node loops poll it."""
    return _StopRequest.signum is not None


def install_stop_handlers() -> None:
    """SIGINT and SIGTERM request a clean stop instead of raising inside a callback."""
    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)
    guard_shutdown()


def spin(executor: Any) -> None:
    """Spin until SIGINT/SIGTERM or the context shuts down.

    ``EventsExecutor.spin()`` in the Jazzy wheels neither returns nor raises on SIGINT (it
    busy-loops after the context shuts down), so we spin in bounded slices and poll the stop
    request between them: a node stops at most 0.1 s after the signal, with its context
    still valid so that its shutdown hook can still publish (e.g. a zero-effort command).
    """
    install_stop_handlers()
    while rclpy.ok(context=executor.context) and not stop_requested():
        try:
            executor.spin_once(timeout_sec=0.1)
        except RuntimeError as exc:
            # The wheels' EventsExecutor occasionally fails to convert one callback's
            # argument (pybind); losing that callback beats losing the node.
            print(f'executor error ignored (one callback lost): {exc}', file=sys.stderr)


def run_node(factory: Callable[[], Node], args: list[str] | None = None,
             on_shutdown: Callable[[Node], None] | None = None) -> int:
    """Run one node on the EventsExecutor until SIGINT/SIGTERM or external shutdown.

    Returns the process exit code: 0 on a clean stop, 2 when the node could not start
    (:class:`StartupError` or ValueError while building it), 1 on an unexpected crash.
    ``on_shutdown`` runs before the node is destroyed (save state, send zero effort...).
    """
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    guard_shutdown()   # from the start: a runner that dies while the node builds counts too
    # rclpy's own handler would shut the context down on SIGINT before on_shutdown runs.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node: Node | None = None
    code = 0
    try:
        try:
            node = factory()
        except (StartupError, ValueError) as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 2
        executor = EventsExecutor()
        executor.add_node(node)
        spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: BLE001 - log, then exit non-zero; the sim's watchdog keeps safety
        import traceback
        traceback.print_exc()
        code = 1
    finally:
        if node is not None:
            if on_shutdown is not None:
                try:
                    on_shutdown(node)
                except Exception as exc:  # noqa: BLE001
                    print(f'error during shutdown: {exc}', file=sys.stderr)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


class ProgressReporter:
    """An observer's side of lock-step flow control (rehab_sim.core.lockstep): call
    :meth:`processed` with the stamp of every robot_state handled; a report goes out on
    ``observer_progress`` every ``contract.OBSERVER_REPORT_S`` of robot time (and at once
    when the clock goes back, after a sim reset)."""

    def __init__(self, node: Node) -> None:
        from rehab_interfaces.msg import ObserverProgress
        from rehab_sim import contract

        self._pub = node.create_publisher(ObserverProgress, contract.OBSERVER_PROGRESS,
                                          contract.progress_qos())
        self._msg = ObserverProgress()
        self._msg.node = node.get_fully_qualified_name()
        self._interval = int(round(contract.OBSERVER_REPORT_S * 1e9))
        self._last: int | None = None
        self.count = 0

    def processed(self, stamp_ns: int) -> None:
        self.count += 1
        last = self._last
        if last is not None and 0 <= stamp_ns - last < self._interval:
            return
        self._last = stamp_ns
        msg = self._msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        msg.processed = self.count
        self._pub.publish(msg)
