"""trajectory_node: answers each robot_state with the Target of that state's stamp.

Its time base is the robot clock: session time = robot_state stamp - start stamp - time spent
paused, so lock-step runs are deterministic. While the exercise runs (supervisor RUNNING or
ASSISTING, or the node's own ``~/start`` / ``~/resume`` services, e.g.
``/trajectory/start``: private, since the session-level ``pause`` / ``resume`` belong to the
supervisor) the target comes from the generator of
``kind``; otherwise it holds the current position (``active = false``), the pause position
while paused, and the generator's end after it finished (``progress = 1``).

Generators (rehab_control.core.trajectories / notes): sinusoid, min_jerk, point_to_point,
random_targets, centre_out, waypoints, notes, hold. Joint-space generators start from the
robot's position at the start (``start_from_current``) so the target never jumps.
Teach-in: ``teach_point`` records the current position; ``save_path`` / ``load_path`` write
and read the taught points as YAML; ``kind:=waypoints`` uses taught points when there are any.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.node import Node
from std_srvs.srv import Trigger

from rehab_control import convert
from rehab_control.core import trajectories as tr
from rehab_control.core.notes import NoteTrajectory, choose_blocked, default_song_path, load_song
from rehab_control.core.supervisor import State
from rehab_control.errors import SongError, TrajectoryError
from rehab_control.nodes.common import declare_value, load_robot
from rehab_interfaces.msg import NoteArray, RobotState, SessionState, Target
from rehab_interfaces.srv import PathFile, TeachPoint
from rehab_sim import contract
from rehab_sim.ros_util import StartupError, declare_config, run_node

INF = math.inf
KINDS = ('sinusoid', 'min_jerk', 'point_to_point', 'random_targets', 'centre_out',
         'waypoints', 'notes', 'hold')


def _p(default: Any, description: str, unit: str = '',
       rng: tuple[float, float] | None = None) -> Any:
    meta: dict[str, Any] = {'description': description, 'unit': unit}
    if rng is not None:
        meta['range'] = rng
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class TrajectoryConfig:
    """Every generator's parameters (only those of ``kind`` are used)."""

    kind: str = _p('sinusoid', 'generator: ' + '|'.join(KINDS))
    space: str = _p('joint', 'joint | task (task coordinates of the robot)')
    start_from_current: bool = _p(True, 'start joint-space generators at the current position')
    lead_in_time: float = _p(2.0, 'waypoints: minimum-jerk approach from the current position '
                             'to the first way-point when they differ by over 1 mrad | mm '
                             '(with start_from_current; segment 0)',
                             's', (1e-3, 1e3))
    trial: int = _p(0, 'trial index reported in Target.trial', '', (0, 1_000_000))
    # sinusoid (seed 000 eq. 5, erratum E1)
    amplitude: tuple[float, ...] = _p((2.09,), 'sinusoid theta_ach per coordinate',
                                      'rad | m', (-100.0, 100.0))
    completion_time: float = _p(20.0, 'sinusoid T_c', 's', (1e-3, 1e5))
    # min_jerk
    end: tuple[float, ...] = _p((0.0,), 'min_jerk end position per coordinate', 'rad | m',
                                (-100.0, 100.0))
    duration: float = _p(10.0, 'min_jerk move time', 's', (1e-3, 1e5))
    # point_to_point / waypoints (flat list, row-major: k points x n coordinates)
    points: tuple[float, ...] = _p((), 'way-points / points, k x n row-major', 'rad | m')
    move_time: float = _p(1.0, 'point_to_point move time per segment', 's', (1e-3, 1e5))
    dwell: float = _p(0.0, 'dwell at each reached point', 's', (0.0, 1e5))
    # random_targets (seed 003 ch. 3)
    low: tuple[float, ...] = _p((0.0,), 'random_targets lower bound', 'rad | m')
    high: tuple[float, ...] = _p((0.1,), 'random_targets upper bound', 'rad | m')
    rate: float = _p(1.5, 'random_targets moves per second', 'Hz', (1e-3, 100.0))
    count: int = _p(20, 'random_targets number of moves', '', (1, 100_000))
    min_distance: float = _p(0.0, 'random_targets minimum move size', 'rad | m', (0.0, 100.0))
    seed: int = _p(0, 'random seed (random_targets, centre_out order, blocked notes; -1 = '
                   'fixed order for centre_out)', '', (-1, 2**31 - 1))
    # centre_out (seed 003 ch. 5)
    home: tuple[float, ...] = _p((), 'centre_out home; empty = current position', 'rad | m')
    radius: float = _p(0.15, 'centre_out target distance', 'm | rad', (1e-6, 100.0))
    n_targets: int = _p(8, 'centre_out number of targets', '', (1, 1000))
    reach_time: float = _p(1.0, 'centre_out time per reach', 's', (1e-3, 1e5))
    return_home: bool = _p(True, 'centre_out returns home after each target')
    # waypoints (seed 004)
    speed: float = _p(0.2, 'waypoints constant speed (joint-space norm)', 'rad/s | m/s',
                      (1e-6, 100.0))
    waypoint_mode: str = _p('back_and_forth', 'waypoints: back_and_forth | cycle')
    end_pause: float = _p(1.0, 'waypoints pause at the ends', 's', (0.0, 1e5))
    cycles: float = _p(8.0, 'waypoints repetitions', '', (1e-3, 1e6))
    smoothing: float = _p(0.0, 'waypoints corner smoothing time', 's', (0.0, 1e5))
    path_file: str = _p('', 'YAML path of taught way-points loaded at start-up')
    # notes (seed 003 ch. 2)
    song: str = _p('', 'song YAML; empty = the shipped 104-note song')
    lookahead: float = _p(3.0, 'notes look-ahead window', 's', (0.0, 100.0))
    neutral: tuple[float, ...] = _p((0.0,), 'finger neutral position', 'm', (0.0, 0.114))
    rise_time: float = _p(0.5, 'notes rise time to the target', 's', (1e-3, 10.0))
    return_time: float = _p(0.5, 'notes return time to neutral', 's', (1e-3, 10.0))
    blocked_fraction: float = _p(0.15, 'fraction of blocked notes', '', (0.0, 1.0))
    notes_rate: float = _p(30.0, 'NoteArray publication rate (robot clock)', 'Hz',
                           (0.1, 1000.0))
    # hold
    position: tuple[float, ...] = _p((), 'hold position; empty = current position', 'rad | m')

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f'kind {self.kind!r} unknown; valid: {", ".join(KINDS)}')
        if self.space not in ('joint', 'task'):
            raise ValueError(f"space must be 'joint' or 'task', got {self.space!r}")
        if self.waypoint_mode not in ('back_and_forth', 'cycle'):
            raise ValueError(f'waypoint_mode {self.waypoint_mode!r}: back_and_forth | cycle')
        if self.kind == 'notes' and self.space != 'joint':
            raise ValueError('kind notes is a joint-space generator (FINGER)')


def _vec(values: tuple[float, ...], n: int, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.size == 1:
        return np.full(n, float(arr[0]))
    if arr.size != n:
        raise TrajectoryError(f'{name}: expected 1 or {n} values, got {arr.size}')
    return arr


def _points(flat: tuple[float, ...], n: int, name: str) -> np.ndarray:
    if len(flat) == 0 or len(flat) % n:
        raise TrajectoryError(f'{name}: {len(flat)} values is not a whole number of '
                              f'{n}-coordinate points')
    return np.asarray(flat, dtype=float).reshape(-1, n)


def build_generator(cfg: TrajectoryConfig, n: int, current: np.ndarray,
                    taught: list[np.ndarray] | None = None) -> Any:
    """The generator of ``cfg.kind`` for ``n`` coordinates starting at ``current``.

    Raises TrajectoryError / SongError / ValueError with the offending parameter.
    """
    start = current if cfg.start_from_current else np.zeros(n)
    k = cfg.kind
    if k == 'sinusoid':
        return tr.Sinusoid(_vec(cfg.amplitude, n, 'amplitude'), cfg.completion_time, start)
    if k == 'min_jerk':
        return tr.MinimumJerk(start, _vec(cfg.end, n, 'end'), cfg.duration)
    if k == 'point_to_point':
        pts = _points(cfg.points, n, 'points')
        if cfg.start_from_current:
            pts = np.vstack([current, pts])
        return tr.PointToPoint(pts, cfg.move_time, cfg.dwell)
    if k == 'random_targets':
        return tr.random_targets(np.random.default_rng(cfg.seed if cfg.seed >= 0 else None),
                                 _vec(cfg.low, n, 'low'), _vec(cfg.high, n, 'high'), cfg.rate,
                                 cfg.count, start=start, min_distance=cfg.min_distance)
    if k == 'centre_out':
        home = _vec(cfg.home, n, 'home') if cfg.home else current
        rng = np.random.default_rng(cfg.seed) if cfg.seed >= 0 else None
        p2p = tr.center_out(home, cfg.radius, cfg.n_targets, cfg.reach_time, rng,
                            cfg.return_home, cfg.dwell)
        # Within 1 mm | 1 mrad of home the exercise starts there (no approach move).
        if cfg.start_from_current and not np.allclose(home, current, rtol=0.0, atol=1e-3):
            pts = np.vstack([current, p2p.points])
            return tr.PointToPoint(pts, cfg.reach_time, cfg.dwell)
        return p2p
    if k == 'waypoints':
        if taught:
            pts = np.asarray(taught, dtype=float)
        else:
            pts = _points(cfg.points, n, 'points')
        if pts.shape[1] != n:
            raise TrajectoryError(f'way-points have {pts.shape[1]} coordinates, robot {n}')
        path = tr.Waypoints(pts, cfg.speed, cfg.waypoint_mode, cfg.end_pause, cfg.cycles,
                            cfg.smoothing)
        if cfg.start_from_current and not np.allclose(current, pts[0], rtol=0.0, atol=1e-3):
            return tr.LeadIn(current, path, cfg.lead_in_time)
        return path
    if k == 'notes':
        if n != 2:
            raise TrajectoryError(f'kind notes drives the two FINGER coordinates, robot has {n}')
        song = load_song(cfg.song or default_song_path())
        blocked = choose_blocked(len(song.notes), np.random.default_rng(max(cfg.seed, 0)),
                                 cfg.blocked_fraction)
        song = song.with_blocked(blocked)
        return NoteTrajectory(song, _vec(cfg.neutral, 2, 'neutral').tolist(), cfg.rise_time,
                              cfg.return_time)
    if k == 'hold':
        return tr.Hold(_vec(cfg.position, n, 'position') if cfg.position else current)
    raise TrajectoryError(f'kind {k!r} unknown')


def segment_of(gen: Any, t: float) -> int:
    if hasattr(gen, 'segment_index'):
        return int(gen.segment_index(t))
    song = getattr(gen, 'song', None)
    if song is not None:
        times = [n.time for n in song.notes]
        return int(np.searchsorted(times, t))
    return 0


def load_taught(path: Path, n: int) -> list[np.ndarray]:
    """Taught points from a YAML path file ``{robot, joints, points: [[...], ...]}``."""
    import yaml

    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as exc:
        raise TrajectoryError(f'{path}: cannot read path file: {exc}') from exc
    if not isinstance(data, dict) or not isinstance(data.get('points'), list):
        raise TrajectoryError(f'{path}: expected a mapping with a list "points"')
    pts: list[np.ndarray] = []
    for i, p in enumerate(data['points']):
        arr = np.asarray(p, dtype=float) if isinstance(p, list) else np.array([])
        if arr.shape != (n,) or not np.all(np.isfinite(arr)):
            raise TrajectoryError(f'{path}: point {i} is not {n} finite numbers: {p!r}')
        pts.append(arr)
    return pts


class TrajectoryNode(Node):
    """Thin shell around the generators: robot_state in, target (and notes) out."""

    IDLE, RUNNING, PAUSED, FINISHED = 'idle', 'running', 'paused', 'finished'

    def __init__(self) -> None:
        super().__init__('trajectory')
        robot_name = str(declare_value(self, 'robot', 'elbow', 'robot model id'))
        self.spec = load_robot(robot_name)
        self.cfg = declare_config(self, TrajectoryConfig)
        if self.cfg.space == 'task':
            self.names = tuple(self.spec.task_names)
            if not self.names:
                raise StartupError(f'robot {robot_name} has no task coordinates')
        else:
            self.names = tuple(self.spec.joint_names)
        self.n = len(self.names)
        self.taught: list[np.ndarray] = []
        if self.cfg.path_file:
            try:
                self.taught = load_taught(Path(self.cfg.path_file), len(self.spec.joint_names))
            except TrajectoryError as exc:
                raise StartupError(str(exc)) from exc
        mid = 0.5 * (np.asarray(self.spec.lower) + np.asarray(self.spec.upper))
        probe = mid if self.cfg.space == 'joint' else np.zeros(self.n)
        try:  # a bad parameter combination fails at start-up, not at the session start
            build_generator(self.cfg, self.n, probe, self.taught)
        except (TrajectoryError, SongError, ValueError) as exc:
            if not (self.cfg.kind == 'waypoints' and not self.cfg.points and not self.taught):
                raise StartupError(f'trajectory {self.cfg.kind}: {exc}') from exc
        self.space = Target.SPACE_TASK if self.cfg.space == 'task' else Target.SPACE_JOINT
        self.phase = self.IDLE
        self.start_requested = False
        self.gen: Any = None
        self.t0 = 0.0
        self.paused_total = 0.0
        self.pause_stamp = 0.0
        self.hold = np.zeros(self.n)
        self.last_sample: convert.RobotSample | None = None
        self.last_notes_t = -INF
        self.rejected = 0
        self.sup_state: State | None = None

        qos = contract.control_qos()
        self.pub = self.create_publisher(Target, contract.TARGET, qos)
        self.notes_pub = self.create_publisher(NoteArray, contract.NOTES, contract.status_qos())
        # Newest state only: never a backlog of states too old to answer.
        self.create_subscription(RobotState, contract.ROBOT_STATE, self._on_state,
                                 contract.latest_state_qos())
        self.create_subscription(SessionState, contract.SUPERVISOR_STATE, self._on_supervisor,
                                 contract.latched_qos())
        for name, cb in (('~/start', self._srv_start), ('~/pause', self._srv_pause),
                         ('~/resume', self._srv_resume), ('~/stop', self._srv_stop)):
            self.create_service(Trigger, name, cb)
        self.create_service(TeachPoint, 'teach_point', self._srv_teach)
        self.create_service(PathFile, 'save_path', self._srv_save)
        self.create_service(PathFile, 'load_path', self._srv_load)
        self.get_logger().info(f'{self.cfg.kind} trajectory for {robot_name} ({self.cfg.space})')

    # -- control of the exercise ----------------------------------------------------------

    def start(self) -> tuple[bool, str]:
        if self.phase in (self.RUNNING, self.PAUSED):
            return False, f'already {self.phase}'
        self.start_requested = True
        return True, 'starts at the next robot_state'

    def pause(self) -> tuple[bool, str]:
        if self.phase != self.RUNNING and not self.start_requested:
            return False, f'cannot pause while {self.phase}'
        if self.start_requested:
            self.start_requested = False
            return True, 'start cancelled'
        self.phase = self.PAUSED
        if self.last_sample is not None:
            self.pause_stamp = self.last_sample.t
            self.hold = self._current(self.last_sample)
        return True, 'paused'

    def resume(self) -> tuple[bool, str]:
        if self.phase != self.PAUSED:
            return False, f'cannot resume while {self.phase}'
        self.phase = self.RUNNING
        if self.last_sample is not None:
            self.paused_total += self.last_sample.t - self.pause_stamp
        return True, 'resumed'

    def stop(self) -> tuple[bool, str]:
        self.start_requested = False
        if self.phase == self.IDLE:
            return True, 'not running'
        self.phase = self.IDLE
        self.gen = None
        return True, 'stopped'

    def _on_supervisor(self, msg: SessionState) -> None:
        try:
            state = State(msg.state)
        except ValueError:
            self.rejected += 1
            return
        previous, self.sup_state = self.sup_state, state
        if state is previous:
            return
        if state is State.RUNNING:
            if self.phase == self.PAUSED:
                self.resume()
            elif previous is not State.ASSISTING and self.phase != self.RUNNING:
                self.stop()
                self.start()
        elif state is State.PAUSED:
            self.pause()
        elif state in (State.ASSISTING,):
            pass
        else:
            self.stop()

    def _reply(self, response: Any, result: tuple[bool, str]) -> Any:
        response.success, response.message = result
        return response

    def _srv_start(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        return self._reply(res, self.start())

    def _srv_pause(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        return self._reply(res, self.pause())

    def _srv_resume(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        return self._reply(res, self.resume())

    def _srv_stop(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        return self._reply(res, self.stop())

    # -- teach-in -------------------------------------------------------------------------

    def _srv_teach(self, req: TeachPoint.Request, res: TeachPoint.Response
                   ) -> TeachPoint.Response:
        if self.last_sample is None:
            res.success, res.message = False, 'no robot_state received yet'
        else:
            p = self.last_sample.position.copy()
            self.taught.append(p)
            res.success = True
            res.message = f'point {len(self.taught)} {req.label!r} recorded'
            res.position = [float(v) for v in p]
        res.count = len(self.taught)
        return res

    def _srv_save(self, req: PathFile.Request, res: PathFile.Response) -> PathFile.Response:
        import yaml

        if not self.taught:
            res.success, res.message = False, 'no taught points to save'
            return res
        path = Path(req.path)
        data = {'robot': self.spec.name, 'joints': list(self.spec.joint_names),
                'points': [[float(v) for v in p] for p in self.taught]}
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(yaml.safe_dump(data, sort_keys=False), encoding='utf-8')
        except OSError as exc:
            res.success, res.message = False, f'{path}: cannot write: {exc.strerror}'
            return res
        res.success, res.message = True, f'{len(self.taught)} points saved to {path}'
        return res

    def _srv_load(self, req: PathFile.Request, res: PathFile.Response) -> PathFile.Response:
        try:
            self.taught = load_taught(Path(req.path), len(self.spec.joint_names))
        except TrajectoryError as exc:
            res.success, res.message = False, str(exc)
            return res
        res.success, res.message = True, f'{len(self.taught)} points loaded from {req.path}'
        return res

    # -- one tick -------------------------------------------------------------------------

    def _current(self, sample: convert.RobotSample) -> np.ndarray:
        if self.space == Target.SPACE_TASK:
            if sample.task_names != self.names:
                raise convert.MessageError(f'robot_state task coordinates '
                                           f'{list(sample.task_names)} != {list(self.names)}')
            return sample.task_position.copy()
        return sample.position.copy()

    def _on_state(self, msg: RobotState) -> None:
        try:
            sample = convert.robot_sample(msg, self.spec.joint_names)
            current = self._current(sample)
        except convert.MessageError as exc:
            self.rejected += 1
            self.get_logger().warning(f'robot_state rejected: {exc}', throttle_duration_sec=1.0)
            return
        self.last_sample = sample
        zero = np.zeros(self.n)
        if self.start_requested:
            self.start_requested = False
            try:
                self.gen = build_generator(self.cfg, self.n, current, self.taught)
            except (TrajectoryError, SongError, ValueError) as exc:
                self.get_logger().error(f'cannot start the {self.cfg.kind} trajectory: {exc}')
                self.gen = None
            if self.gen is not None:
                self.phase = self.RUNNING
                self.t0 = sample.t
                self.paused_total = 0.0
                self.get_logger().info(f'{self.cfg.kind} started at t = {sample.t:.3f} s '
                                       f'(duration {self.gen.duration:.3f} s)')
        progress, segment, active = 0.0, 0, False
        if self.phase == self.RUNNING and self.gen is not None:
            ts = sample.t - self.t0 - self.paused_total
            pos, vel, acc = self.gen.sample(ts)
            duration = float(self.gen.duration)
            progress = ts / duration if math.isfinite(duration) and duration > 0 else 0.0
            segment = segment_of(self.gen, ts)
            active = True
            if ts >= duration:
                self.phase = self.FINISHED
                self.hold = np.asarray(pos, dtype=float).copy()
                active, progress = False, 1.0
            self._publish_notes(msg, ts)
        elif self.phase == self.FINISHED:
            pos, vel, acc, progress = self.hold, zero, zero, 1.0
        elif self.phase == self.PAUSED:
            ts = self.pause_stamp - self.t0 - self.paused_total
            pos, vel, acc = self.hold, zero, zero
            if self.gen is not None and math.isfinite(self.gen.duration):
                progress = ts / float(self.gen.duration)
        else:
            pos, vel, acc = current, zero, zero
        self.pub.publish(convert.target_message(
            msg.header.stamp, self.space, self.names, pos, vel, acc, active, progress,
            segment, self.cfg.trial, self.cfg.kind))

    def _publish_notes(self, msg: RobotState, ts: float) -> None:
        song = getattr(self.gen, 'song', None)
        if song is None or ts - self.last_notes_t < 1.0 / self.cfg.notes_rate - 1e-9:
            return
        self.last_notes_t = ts
        window = song.window(ts, self.cfg.lookahead, behind=2.0)
        self.notes_pub.publish(convert.note_array(msg.header.stamp, self.cfg.lookahead, window,
                                                  self.t0 + self.paused_total))


def main(args: list[str] | None = None) -> int:
    return run_node(TrajectoryNode, args=args)


if __name__ == '__main__':
    sys.exit(main())
