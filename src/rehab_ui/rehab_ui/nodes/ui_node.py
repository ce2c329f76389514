"""ui_node: the patient's display and the therapist's console of one station.

Subscribes (relative names, so a namespace selects the station) ``robot_state`` and
``target`` (raw bytes, best effort, newest only: the 1 kHz streams cost a byte copy per
message; only the samples sent to the pages are deserialized), ``supervisor/state``,
``notes``, ``note_result``, ``metrics``, ``controller/status`` and ``/diagnostics``. Serves
HTTP and a WebSocket (:mod:`rehab_ui.server`, aiohttp) from an event loop in its own
thread beside the ROS executor; the pages get ``rate`` updates per second.

Console commands become the station's services: the supervisor's ``estop``, ``reset``,
``start_session``, ``stop_session``, ``pause``, ``resume``, ``set_mode``; the trajectory
node's ``<trajectory>/start`` / ``<trajectory>/stop`` (path preview), ``teach_point``,
``save_path``, ``load_path``; the recorder's ``<recorder>/stop``; the simulator's
``set_patient``; the controller's parameters (assistance level); the driver's own e-stop
(``driver_estop``) beside the supervisor's where it exists. Every console action (what,
when, who, outcome) is published on ``ui/audit`` (diagnostic_msgs/DiagnosticArray, one
status per action), which the station's recorder writes to the session bag.

Parameters: :class:`rehab_ui.core.config.UiConfig`.
"""

from __future__ import annotations

import asyncio
import json
import os
import secrets
import sys
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_srvs.srv import Trigger

from rehab_interfaces.msg import (
    ControllerStatus,
    Metrics,
    NoteArray,
    NoteResult,
    RobotState,
    SessionState,
    Target,
)
from rehab_interfaces.srv import PathFile, SetMode, SetPatient, StartSession, TeachPoint
from rehab_sim import contract
from rehab_sim.ros_util import StartupError, declare_config, run_node
from rehab_ui import convert
from rehab_ui.core import frames
from rehab_ui.core.auth import encode_secret, validate_secret
from rehab_ui.core.commands import Command, StationView
from rehab_ui.core.config import UiConfig
from rehab_ui.core.levels import level_parameters, levels_for
from rehab_ui.core.teach import TaughtPath, path_points
from rehab_ui.server import Outcome, UiServer, available_block

AUDIT_TOPIC = 'ui/audit'
#: Trajectory parameters the pages use to draw the exercise (targets, taught points).
EXERCISE_PARAMETERS = ('kind', 'space', 'home', 'radius', 'n_targets', 'speed', 'points',
                       'waypoint_mode', 'amplitude', 'completion_time', 'end', 'duration',
                       'lookahead', 'cycles')
_STATES_IN_SESSION = (3, 4, 5)   # RUNNING, ASSISTING, PAUSED


def _newest_qos() -> QoSProfile:
    """Best effort, newest sample only: the display never slows the loop's writers down."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


def _level(level: Any) -> int:
    """DiagnosticStatus.level (a byte in rclpy) as an int."""
    return int.from_bytes(level, 'little') if isinstance(level, bytes) else int(level)


def _param(name: str, values: list[float]) -> Parameter:
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                                     double_array_value=values))


class UiNode(Node):
    """Thin shell: topics -> :mod:`rehab_ui.core` frames -> :class:`UiServer` -> services."""

    def __init__(self) -> None:
        super().__init__('ui')
        self.cfg = declare_config(self, UiConfig)
        cfg = self.cfg
        self.secret = self._resolve_secret()
        self.lock = threading.Lock()
        self.raw_state: bytes | None = None
        self.raw_target: bytes | None = None
        self.state_wall = 0.0
        self.state_count = 0
        self.sup: dict[str, Any] | None = None
        self.spec: Any = None
        self.view: dict[str, Any] | None = None
        self.controller = ''
        self.exercise: dict[str, Any] = {}
        self.taught: TaughtPath | None = None
        self.last_sample: frames.RobotSample | None = None
        self.last_target: frames.TargetSample | None = None
        self.recording = False
        self.level: int | None = None
        self.hits = 0
        self.judged = 0
        self.trial = 0
        self.diag: dict[str, tuple[int, str]] = {}
        self.recorder: dict[str, Any] | None = None
        self.controller_status: dict[str, Any] | None = None
        self.session_dir = Path(cfg.session_dir).expanduser() if cfg.session_dir else None
        if cfg.path_dir:
            self.path_dir = Path(cfg.path_dir).expanduser()
        elif self.session_dir is not None:
            self.path_dir = self.session_dir / 'paths'
        else:
            self.path_dir = Path('paths').resolve()
        from rehab_sim.core.patient import list_profiles
        self.profiles = list_profiles()

        ns = self.get_namespace().rstrip('/')
        self.recorder_status_name = f'{ns}/{cfg.recorder_node}: recorder'
        self.create_subscription(RobotState, contract.ROBOT_STATE, self._on_state_raw,
                                 _newest_qos(), raw=True)
        self.create_subscription(Target, contract.TARGET, self._on_target_raw, _newest_qos(),
                                 raw=True)
        self.create_subscription(SessionState, contract.SUPERVISOR_STATE, self._on_supervisor,
                                 contract.latched_qos())
        self.create_subscription(NoteArray, contract.NOTES, self._on_notes,
                                 contract.status_qos())
        self.create_subscription(NoteResult, contract.NOTE_RESULT, self._on_note_result,
                                 contract.status_qos(100))
        self.create_subscription(Metrics, contract.METRICS, self._on_metrics,
                                 contract.status_qos(100))
        self.create_subscription(ControllerStatus, contract.CONTROLLER_STATUS,
                                 self._on_controller_status, contract.status_qos())
        self.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, self._on_diagnostics,
                                 contract.status_qos(50))
        self.audit_pub = self.create_publisher(DiagnosticArray, AUDIT_TOPIC,
                                               contract.status_qos(100))
        sup = cfg.supervisor_prefix.strip('/')
        s = (sup + '/') if sup else ''
        traj, ctrl, rec = cfg.trajectory_node, cfg.controller_node, cfg.recorder_node
        # Every client is created here, before the executor spins: the web thread only calls.
        self.srv: dict[str, Any] = {
            'estop': self.create_client(Trigger, s + 'estop'),
            'reset': self.create_client(Trigger, s + 'reset'),
            'pause': self.create_client(Trigger, s + 'pause'),
            'resume': self.create_client(Trigger, s + 'resume'),
            'stop': self.create_client(Trigger, s + 'stop_session'),
            'start': self.create_client(StartSession, s + 'start_session'),
            'set_mode': self.create_client(SetMode, s + 'set_mode'),
            'driver_estop': self.create_client(Trigger, cfg.driver_estop),
            'traj_start': self.create_client(Trigger, f'{traj}/start'),
            'traj_stop': self.create_client(Trigger, f'{traj}/stop'),
            'teach_point': self.create_client(TeachPoint, 'teach_point'),
            'save_path': self.create_client(PathFile, 'save_path'),
            'load_path': self.create_client(PathFile, 'load_path'),
            'record_stop': self.create_client(Trigger, f'{rec}/stop'),
            'set_patient': self.create_client(SetPatient, 'set_patient'),
            'ctrl_set': self.create_client(SetParameters, f'{ctrl}/set_parameters'),
            'ctrl_get': self.create_client(GetParameters, f'{ctrl}/get_parameters'),
            'traj_get': self.create_client(GetParameters, f'{traj}/get_parameters'),
        }
        self._asking: dict[str, float] = {}   # parameter reads under way: key -> since
        if cfg.robot:
            self._set_robot(cfg.robot)
        self.server = UiServer(
            self, secret=self.secret, host=cfg.host, port=cfg.port,
            allowed_hosts=cfg.allowed_hosts, rate=cfg.rate, command_rate=cfg.command_rate,
            command_burst=cfg.command_burst, auth_failure_rate=cfg.auth_failure_rate,
            log=lambda text: self.get_logger().warning(text))
        try:
            self.port = self.server.start()
        except RuntimeError as exc:
            raise StartupError(str(exc)) from None
        if cfg.port_file:
            Path(cfg.port_file).write_text(f'{self.port}\n', encoding='utf-8')
        self.create_timer(0.5, self._on_slow_timer)
        shown = cfg.host if cfg.host not in ('0.0.0.0', '::') else '127.0.0.1'
        base = f'http://{shown}:{self.port}'
        where = f'in {cfg.secret_file}' if cfg.secret_file else 'set'
        self.get_logger().info(f'patient display {base}/patient  console {base}/console  '
                               f'(secret {where}; {cfg.rate:g} updates/s)')

    # -- set-up ------------------------------------------------------------------------------

    def _resolve_secret(self) -> str:
        cfg = self.cfg
        try:
            if cfg.secret:
                return validate_secret(cfg.secret, 'parameter secret')
            if cfg.secret_file:
                path = Path(cfg.secret_file).expanduser()
                if path.is_file():
                    return validate_secret(path.read_text(encoding='utf-8'), str(path))
                secret = encode_secret(secrets.token_bytes(18))
                path.parent.mkdir(parents=True, exist_ok=True)
                fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
                with os.fdopen(fd, 'w', encoding='utf-8') as fh:
                    fh.write(secret + '\n')
                return secret
        except (ValueError, OSError) as exc:
            raise StartupError(f'station secret: {exc}') from None
        secret = encode_secret(secrets.token_bytes(18))
        self.get_logger().info(f'station secret (no secret_file given): {secret}')
        return secret

    def _set_robot(self, name: str) -> None:
        from rehab_sim.core.robots import UnknownRobotError, get_robot
        try:
            spec = get_robot(name)
        except UnknownRobotError as exc:
            raise StartupError(f'robot {name!r}: {exc}') from None
        joints = [frames.JointInfo(j.name, j.kind, float(j.lower), float(j.upper),
                                   float(j.effort_limit), float(j.velocity_limit),
                                   float(j.flexion_sign)) for j in spec.joints]
        lengths = {k: v[0] for k, v in spec.length_params.items()}
        view = frames.robot_view(spec.name, joints, spec.task_names, spec.control_rate,
                                 lengths)
        with self.lock:
            self.spec = spec
            self.view = view
            if self.taught is None:
                self.taught = TaughtPath(tuple(spec.joint_names))

    # -- topics (executor thread) ---------------------------------------------------------------

    def _on_state_raw(self, data: bytes) -> None:
        with self.lock:
            self.raw_state = data
            self.state_wall = time.monotonic()
            self.state_count += 1

    def _on_target_raw(self, data: bytes) -> None:
        with self.lock:
            self.raw_target = data

    def _on_supervisor(self, msg: SessionState) -> None:
        block = convert.supervisor_block(msg)
        with self.lock:
            previous = self.sup
            self.sup = block
        keys = ('state', 'mode', 'reason', 'trial', 'session_id', 'assistance_count')
        if previous is None or any(previous[k] != block[k] for k in keys):
            # At once, not with the next frame: the console shows an e-stop without waiting.
            self.server.push({'type': 'supervisor', **block})
        if block['state'] == 3 and (previous is None or previous['state'] != 3) and (
                previous is None or previous['state'] not in (4, 5)):
            with self.lock:   # a new session: the score starts again
                self.hits = 0
                self.judged = 0

    def _on_notes(self, msg: NoteArray) -> None:
        self.server.push({'type': 'notes', 't': convert.stamp_seconds(msg.header.stamp),
                          'lookahead': float(msg.lookahead),
                          'notes': [convert.note_block(n) for n in msg.notes]})

    def _on_note_result(self, msg: NoteResult) -> None:
        with self.lock:
            self.judged += 1
            self.hits += int(bool(msg.hit))
            hits, judged = self.hits, self.judged
        self.server.push({'type': 'note_result', 'id': int(msg.id), 'lane': int(msg.lane),
                          'hit': bool(msg.hit), 'blocked': bool(msg.blocked),
                          'timing_error': frames.finite_or_none(float(msg.timing_error)),
                          'position_error': frames.finite_or_none(float(msg.position_error)),
                          'success_rate': frames.finite_or_none(float(msg.success_rate)),
                          'count': int(msg.count), 'hits': hits, 'judged': judged})

    def _on_metrics(self, msg: Metrics) -> None:
        self.server.push(frames.metrics_block(list(msg.name), list(msg.value), list(msg.unit),
                                              int(msg.scope), int(msg.index)))

    def _on_controller_status(self, msg: ControllerStatus) -> None:
        block = {'type': 'controller', 'controller': str(msg.controller),
                 'saturated': bool(msg.saturated), 'fault': bool(msg.fault),
                 'fault_reason': str(msg.fault_reason),
                 'parameters': {n: frames.finite_or_none(float(v)) for n, v in
                                zip(msg.parameter_name, msg.parameter_value, strict=False)}}
        with self.lock:
            self.controller_status = block
            if not self.controller and msg.controller:
                self.controller = str(msg.controller)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            if st.name == self.recorder_status_name:
                size: int | None = None
                try:
                    size = Path(values.get('file', '')).stat().st_size if values.get(
                        'file') else None
                except OSError:
                    size = None
                rec = frames.recorder_status(str(st.message), _level(st.level), values, size)
                with self.lock:
                    self.recorder = rec
                    self.recording = bool(rec['recording'])
                continue
            with self.lock:
                self.diag[str(st.name)] = (_level(st.level), str(st.message))

    def _on_slow_timer(self) -> None:
        """2 Hz: the console's slow panels, and what the station's nodes are configured to."""
        with self.lock:
            alarms = frames.alarms((n, lv, m) for n, (lv, m) in self.diag.items())
            recorder = self.recorder
            status = self.controller_status
        self.server.push({'type': 'alarms', 'alarms': alarms})
        if recorder is not None:
            self.server.push({'type': 'recorder', **recorder, 'report': self._report_exists()})
        else:
            self.server.push({'type': 'recorder', 'state': 'no recorder status',
                              'recording': False, 'report': self._report_exists()})
        if status is not None:
            self.server.push({**status, 'level': self.level,
                              'levels': [lv.__dict__ for lv in levels_for(self.controller)]})
        if not self.exercise:
            self._ask_parameters('traj_get', EXERCISE_PARAMETERS, self._on_exercise_params)
        if not self.controller:
            self._ask_parameters('ctrl_get', ('controller',), self._on_controller_params)

    def _report_exists(self) -> bool:
        path = self.report_path()
        return path is not None and path.is_file()

    def _ask_parameters(self, key: str, names: tuple[str, ...], done: Any) -> None:
        """Read ``names`` from a node's parameter service, one request per name (a single
        request for several answers nothing at all when one of them is unset)."""
        client = self.srv[key]
        since = self._asking.get(key)
        if (since is not None and time.monotonic() - since < 5.0) or not client.service_is_ready():
            return
        self._asking[key] = time.monotonic()
        values: dict[str, Any] = {}
        pending = set(names)
        lock = threading.Lock()

        def finished(name: str, f: Any) -> None:
            try:
                res = f.result()
                value = convert.parameter_value(res.values[0]) if res.values else None
            except Exception:  # noqa: BLE001 - asked again on the next timer
                value = None
            with lock:
                values[name] = value
                pending.discard(name)
                last = not pending
            if last:
                self._asking.pop(key, None)
                done(values)

        for name in names:
            future = client.call_async(GetParameters.Request(names=[name]))
            future.add_done_callback(lambda f, n=name: finished(n, f))

    def _on_controller_params(self, values: Mapping[str, Any]) -> None:
        name = values.get('controller')
        if isinstance(name, str) and name:
            with self.lock:
                self.controller = name

    def _on_exercise_params(self, values: Mapping[str, Any]) -> None:
        ex: dict[str, Any] = {k: v for k, v in values.items() if v is not None}
        if not ex.get('kind'):
            return
        if ex['kind'] == 'centre_out':
            ex['targets'] = self._centre_out_targets(ex)
        with self.lock:
            self.exercise = ex
        self.server.push({'type': 'exercise', **ex})

    def _centre_out_targets(self, ex: Mapping[str, Any]) -> list[list[float]]:
        from rehab_control.core.trajectories import center_out
        home = list(ex.get('home') or [])
        if len(home) < 2:
            with self.lock:
                sample, target = self.last_sample, self.last_target
            if target is not None and len(target.position) >= 2 and not target.active:
                home = list(target.position)
            elif sample is not None and len(sample.task_position) >= 2:
                home = list(sample.task_position)
            else:
                return []
        reach = center_out(home, float(ex.get('radius') or 0.15),
                           int(ex.get('n_targets') or 8), return_home=False)
        return [[float(v) for v in p] for p in reach.points[1:]]

    # -- Bridge (web thread) -------------------------------------------------------------------

    def hello(self) -> dict[str, Any]:
        with self.lock:
            return {'robot': self.view, 'station': {
                'namespace': self.get_namespace(), 'node': self.get_fully_qualified_name(),
                'report': self._report_exists(),
                'plot_window': self.cfg.plot_window, 'profiles': self.profiles,
                'levels': [lv.__dict__ for lv in levels_for(self.controller)],
                'controller': self.controller, 'path_dir': str(self.path_dir),
                'subject_id': self.cfg.subject_id},
                'exercise': self.exercise,
                'teach': self.taught.as_json() if self.taught is not None else []}

    def frame(self, seq: int, wall: float) -> dict[str, Any] | None:
        with self.lock:
            raw_state, raw_target, sup = self.raw_state, self.raw_target, self.sup
            state_age = time.monotonic() - self.state_wall
        if raw_state is None and sup is None:
            return None
        sample = target = None
        if raw_state is not None:
            sample = convert.robot_sample(deserialize_message(raw_state, RobotState))
            if self.spec is None and sample.robot:
                self._set_robot(sample.robot)
                self.server.push(self._hello_event())
        if raw_target is not None:
            target = convert.target_sample(deserialize_message(raw_target, Target))
        with self.lock:
            self.last_sample, self.last_target = sample, target
        at_rest = None
        if sample is not None and sample.velocity:
            at_rest = max(abs(v) for v in sample.velocity) <= self.cfg.rest_velocity
        out = frames.frame(seq, wall, sample, target, sup, at_rest)
        out['available'] = available_block(self.station_view())
        out['stale'] = bool(raw_state is not None and state_age > 1.0)
        return out

    def _hello_event(self) -> dict[str, Any]:
        doc = self.hello()
        doc['type'] = 'hello'
        doc['rate'] = self.server.decimator.rate
        return doc

    def station_view(self) -> StationView:
        from rehab_control.core.supervisor import State
        with self.lock:
            sup, sample, target = self.sup, self.last_sample, self.last_target
            fresh = self.raw_state is not None and time.monotonic() - self.state_wall < 1.0
            taught = len(self.taught.points) if self.taught is not None else 0
            levels = len(levels_for(self.controller))
            recording = self.recording
        state = None
        if sup is not None:
            try:
                state = State(int(sup['state']))
            except ValueError:
                state = None
        at_rest = bool(sample is not None and sample.velocity and max(
            abs(v) for v in sample.velocity) <= self.cfg.rest_velocity)
        preview = bool(target is not None and target.active and sup is not None
                       and int(sup['state']) not in _STATES_IN_SESSION)
        return StationView(state, at_rest, fresh, taught, levels, preview, recording)

    def report_path(self) -> Path | None:
        return self.session_dir / 'report.html' if self.session_dir is not None else None

    def saved_paths(self) -> list[str]:
        if not self.path_dir.is_dir():
            return []
        return sorted(p.stem for p in self.path_dir.glob('*.yaml') if not p.name.startswith('.'))

    def audit(self, record: Mapping[str, Any]) -> None:
        level = {'done': DiagnosticStatus.OK, 'refused': DiagnosticStatus.WARN}.get(
            str(record.get('outcome')), DiagnosticStatus.ERROR)
        status = DiagnosticStatus(level=level, name=f'ui: {record.get("action")}',
                                  message=str(record.get('message', ''))[:500],
                                  hardware_id=str(record.get('client', '')))
        status.values = [KeyValue(key=k, value=json.dumps(v) if not isinstance(v, str) else v)
                         for k, v in record.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.audit_pub.publish(msg)
        self.server.push({'type': 'audit', **record})

    async def execute(self, command: Command) -> Outcome:
        handler = getattr(self, f'_cmd_{command.name}')
        try:
            result: Outcome = await handler(dict(command.args))
        except asyncio.TimeoutError:
            return Outcome(False, f'{command.name}: no answer within '
                                  f'{self.cfg.service_timeout:g} s', 504)
        return result

    # -- service calls (web thread) ----------------------------------------------------------

    async def _call(self, key: str, request: Any = None, timeout: float | None = None
                    ) -> Any:
        """The response of service ``key``; None when it is not on the graph."""
        client = self.srv[key]
        if not client.service_is_ready():
            return None
        loop = asyncio.get_running_loop()
        done: asyncio.Future[Any] = loop.create_future()

        def transfer(f: Any) -> None:
            def settle() -> None:
                if done.done():
                    return
                exc = f.exception()
                if exc is not None:
                    done.set_exception(exc)
                else:
                    done.set_result(f.result())
            loop.call_soon_threadsafe(settle)

        future = client.call_async(request if request is not None else client.srv_type.Request())
        future.add_done_callback(transfer)
        return await asyncio.wait_for(done, timeout or self.cfg.service_timeout)

    def _missing(self, key: str) -> Outcome:
        return Outcome(False, f'service {self.srv[key].srv_name} is not available', 503)

    async def _trigger(self, key: str) -> Outcome:
        res = await self._call(key)
        if res is None:
            return self._missing(key)
        return Outcome(bool(res.success), str(res.message), 200 if res.success else 409)

    async def _cmd_estop(self, args: dict[str, Any]) -> Outcome:
        t0 = time.monotonic()
        calls = [self._call('estop')]
        driver = self.srv['driver_estop'].service_is_ready()
        if driver:
            calls.append(self._call('driver_estop'))
        results = await asyncio.gather(*calls, return_exceptions=True)
        parts, ok = [], False
        for label, res in zip(('supervisor', 'driver'), results, strict=False):
            if isinstance(res, BaseException) or res is None:
                parts.append(f'{label}: {"no answer" if res is not None else "not available"}')
                continue
            ok = ok or bool(res.success)
            parts.append(f'{label}: {res.message}')
        return Outcome(ok, '; '.join(parts), 200 if ok else 503,
                       {'service_time': time.monotonic() - t0, 'driver': driver})

    async def _cmd_pause(self, args: dict[str, Any]) -> Outcome:
        return await self._trigger('pause')

    async def _cmd_resume(self, args: dict[str, Any]) -> Outcome:
        return await self._trigger('resume')

    async def _cmd_stop(self, args: dict[str, Any]) -> Outcome:
        return await self._trigger('stop')

    async def _cmd_reset(self, args: dict[str, Any]) -> Outcome:
        return await self._trigger('reset')

    async def _cmd_preview(self, args: dict[str, Any]) -> Outcome:
        return await self._trigger('traj_start')

    async def _cmd_preview_stop(self, args: dict[str, Any]) -> Outcome:
        return await self._trigger('traj_stop')

    async def _cmd_record_stop(self, args: dict[str, Any]) -> Outcome:
        out = await self._trigger('record_stop')
        if out.ok:
            with self.lock:
                self.recording = False
        return out

    async def _cmd_start(self, args: dict[str, Any]) -> Outcome:
        with self.lock:
            sup = dict(self.sup or {})
            self.trial += 1
            trial = self.trial
        stamp = time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())
        # The console's field, else the previous session's subject, else the station's.
        subject = str(args.get('subject_id') or sup.get('subject_id') or self.cfg.subject_id)
        if not subject:
            return Outcome(False, "start: give the subject's pseudonym (the console's subject "
                                  'field; the station has no default subject_id)', 400)
        req = StartSession.Request(
            session_id=str(args.get('session_id') or f'console-{stamp}'),
            protocol=str(self.exercise.get('kind') or 'console'),
            subject_id=subject, mode=int(args.get('mode', sup.get('mode', 1))), trial=trial)
        self.get_logger().info(f'start: session {req.session_id!r} subject {subject!r} '
                               f'mode {req.mode} trial {trial}')
        res = await self._call('start', req)
        if res is None:
            return self._missing('start')
        return Outcome(bool(res.success), str(res.message), 200 if res.success else 409,
                       {'session_id': req.session_id, 'trial': trial})

    async def _cmd_set_mode(self, args: dict[str, Any]) -> Outcome:
        res = await self._call('set_mode', SetMode.Request(mode=int(args['mode'])))
        if res is None:
            return self._missing('set_mode')
        return Outcome(bool(res.success), str(res.message), 200 if res.success else 409)

    async def _cmd_set_level(self, args: dict[str, Any]) -> Outcome:
        level = int(args['level'])
        if self.spec is None:
            return Outcome(False, 'robot not known yet (no robot_state)', 409)
        try:
            params = level_parameters(self.controller, level,
                                      [float(j.effort_limit) for j in self.spec.joints])
        except ValueError as exc:
            return Outcome(False, str(exc), 400)
        req = SetParameters.Request(parameters=[_param(k, v) for k, v in params.items()])
        res = await self._call('ctrl_set', req)
        if res is None:
            return self._missing('ctrl_set')
        refused = [r.reason for r in res.results if not r.successful]
        if refused:
            return Outcome(False, f'controller refused level {level}: {"; ".join(refused)}',
                           409)
        self.level = level
        shown = {k: [round(x, 4) for x in v] for k, v in params.items()}
        label = levels_for(self.controller)[level - 1].name
        return Outcome(True, f'assistance level {level} ({label}): {shown}', 200,
                       {'level': level, 'parameters': params})

    async def _cmd_set_patient(self, args: dict[str, Any]) -> Outcome:
        profile = str(args['profile'])
        if profile not in self.profiles:
            return Outcome(False, f'unknown patient profile {profile!r}; known: '
                                  f'{", ".join(self.profiles)}', 400)
        res = await self._call('set_patient', SetPatient.Request(
            profile=profile, seed=int(args.get('seed', 0)), overrides_yaml=''))
        if res is None:
            return self._missing('set_patient')
        return Outcome(bool(res.success), str(res.message), 200 if res.success else 409)

    def _teach_event(self) -> None:
        with self.lock:
            points = self.taught.as_json() if self.taught is not None else []
        self.server.push({'type': 'teach', 'points': points, 'paths': self.saved_paths()})

    async def _cmd_teach_point(self, args: dict[str, Any]) -> Outcome:
        res = await self._call('teach_point', TeachPoint.Request(label=str(args.get('label',
                                                                                       ''))))
        if res is None:
            return self._missing('teach_point')
        if not res.success:
            return Outcome(False, str(res.message), 409)
        with self.lock:
            if self.taught is not None:
                if len(self.taught.points) != int(res.count) - 1:
                    # Someone else taught points too: our copy restarts from the node's count.
                    self.taught.clear()
                self.taught.add(list(res.position), str(args.get('label', '')))
        self._teach_event()
        return Outcome(True, str(res.message), 200, {'count': int(res.count),
                                                     'position': list(res.position)})

    async def _load_points(self, points: list[list[float]], what: str) -> Outcome:
        """Make the trajectory node's taught list ``points`` (through a path file)."""
        if self.taught is None or self.spec is None:
            return Outcome(False, 'robot not known yet (no robot_state)', 409)
        work = TaughtPath(self.taught.joints)
        work.replace(points)
        self.path_dir.mkdir(parents=True, exist_ok=True)
        path = self.path_dir / '.console-working.yaml'
        import yaml
        path.write_text(yaml.safe_dump(work.document(self.spec.name), sort_keys=False),
                        encoding='utf-8')
        res = await self._call('load_path', PathFile.Request(path=str(path)))
        if res is None:
            return self._missing('load_path')
        if not res.success:
            return Outcome(False, str(res.message), 409)
        with self.lock:
            labels = list(self.taught.labels)
            self.taught.replace(points)
        return Outcome(True, what, 200, {'count': len(points), 'labels': labels})

    async def _cmd_teach_delete(self, args: dict[str, Any]) -> Outcome:
        index = int(args['index'])
        with self.lock:
            if self.taught is None or not 0 <= index < len(self.taught.points):
                n = 0 if self.taught is None else len(self.taught.points)
                return Outcome(False, f'way-point {index} does not exist ({n} taught)', 400)
            kept = [list(p) for i, p in enumerate(self.taught.points) if i != index]
            labels = [lab for i, lab in enumerate(self.taught.labels) if i != index]
        out = await self._load_points(kept, f'way-point {index} deleted, {len(kept)} left')
        if out.ok:
            with self.lock:
                if self.taught is not None:
                    self.taught.labels[:] = labels
            self._teach_event()
        return out

    async def _cmd_teach_clear(self, args: dict[str, Any]) -> Outcome:
        out = await self._load_points([], 'every way-point deleted')
        if out.ok:
            self._teach_event()
        return out

    async def _cmd_save_path(self, args: dict[str, Any]) -> Outcome:
        self.path_dir.mkdir(parents=True, exist_ok=True)
        path = self.path_dir / f'{args["name"]}.yaml'
        res = await self._call('save_path', PathFile.Request(path=str(path)))
        if res is None:
            return self._missing('save_path')
        if res.success:
            self._teach_event()
        return Outcome(bool(res.success), str(res.message), 200 if res.success else 409,
                       {'path': str(path)})

    async def _cmd_load_path(self, args: dict[str, Any]) -> Outcome:
        import yaml
        path = self.path_dir / f'{args["name"]}.yaml'
        if self.spec is None:
            return Outcome(False, 'robot not known yet (no robot_state)', 409)
        try:
            doc = yaml.safe_load(path.read_text(encoding='utf-8'))
            points = path_points(doc if isinstance(doc, dict) else {},
                                 list(self.spec.joint_names))
        except (OSError, yaml.YAMLError, ValueError) as exc:
            return Outcome(False, f'{path.name}: {exc}', 400)
        res = await self._call('load_path', PathFile.Request(path=str(path)))
        if res is None:
            return self._missing('load_path')
        if res.success:
            with self.lock:
                if self.taught is not None:
                    self.taught.replace(points)
            self._teach_event()
        return Outcome(bool(res.success), str(res.message), 200 if res.success else 409,
                       {'count': len(points)})


def _shutdown(node: Node) -> None:
    if isinstance(node, UiNode):
        node.server.stop()


def main(args: list[str] | None = None) -> int:
    return run_node(UiNode, args, on_shutdown=_shutdown)


if __name__ == '__main__':
    sys.exit(main())
