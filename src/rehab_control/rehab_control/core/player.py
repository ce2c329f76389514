"""The trajectory player: which target the exercise asks for at each robot time (ROS-free).

:class:`TrajectoryConfig` holds every generator's parameters (the trajectory node's
parameter schema); :func:`build_generator` makes the generator of ``kind`` from the
position at the start; :class:`TrajectoryPlayer` is the phase machine around it (idle ->
running -> paused / finished), driven by the supervisor's state or the node's own start /
pause / resume / stop, with the exercise's own clock: session time = robot time - start
time - time spent paused, so a lock-step run is deterministic. The trajectory node and the
station process call the same player.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rehab_control.core import trajectories as tr
from rehab_control.core.notes import NoteTrajectory, choose_blocked, default_song_path, load_song
from rehab_control.core.patient_limits import PatientLimits
from rehab_control.core.supervisor import State
from rehab_control.errors import SongError, TrajectoryError

__all__ = ['KINDS', 'Phase', 'PlayerOutput', 'TrajectoryConfig', 'TrajectoryPlayer',
           'build_generator', 'load_taught', 'patient_limits', 'segment_of']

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
    # the patient's limits (rehab_control.core.patient_limits; joint space)
    rom_lower: tuple[float, ...] = _p((), "patient's range of motion, lower end per joint; "
                                      "empty = the robot's joint limit", 'rad | m')
    rom_upper: tuple[float, ...] = _p((), "patient's range of motion, upper end per joint; "
                                      "empty = the robot's joint limit", 'rad | m')
    max_speed: tuple[float, ...] = _p((), "patient's speed limit per joint; empty = the "
                                      "robot's velocity limit", 'rad/s | m/s')

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f'kind {self.kind!r} unknown; valid: {", ".join(KINDS)}')
        if self.space not in ('joint', 'task'):
            raise ValueError(f"space must be 'joint' or 'task', got {self.space!r}")
        if self.waypoint_mode not in ('back_and_forth', 'cycle'):
            raise ValueError(f'waypoint_mode {self.waypoint_mode!r}: back_and_forth | cycle')
        if self.kind == 'notes' and self.space != 'joint':
            raise ValueError('kind notes is a joint-space generator (FINGER)')
        if self.space != 'joint' and (self.rom_lower or self.rom_upper or self.max_speed):
            raise ValueError('rom_lower / rom_upper / max_speed are per joint: space joint')


def patient_limits(cfg: TrajectoryConfig, spec: Any) -> PatientLimits | None:
    """The session's limits of ``cfg`` on robot ``spec`` (None in task space).

    Raises TrajectoryError naming the joint when a limit reaches beyond the robot's."""
    if cfg.space != 'joint':
        return None
    return PatientLimits.build(spec.joint_names, spec.lower, spec.upper, spec.velocity_limit,
                               cfg.rom_lower, cfg.rom_upper, cfg.max_speed)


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
                    taught: list[np.ndarray] | None = None, song: Any = None) -> Any:
    """The generator of ``cfg.kind`` for ``n`` coordinates starting at ``current``
    (``song``: the parsed song of a ``notes`` exercise, read from ``cfg.song`` if None).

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
        if song is None:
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


def load_taught(path: Path, n: int, limits: PatientLimits | None = None) -> list[np.ndarray]:
    """Taught points from a YAML path file ``{robot, joints, points: [[...], ...]}``; with
    ``limits`` a point outside the patient's range of motion is refused."""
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
        bad = limits.check_point(arr, f'point {i}') if limits is not None else ''
        if bad:
            raise TrajectoryError(f'{path}: {bad}')
        pts.append(arr)
    return pts


class Phase(enum.Enum):
    """Where the exercise is."""

    IDLE = 'idle'
    RUNNING = 'running'
    PAUSED = 'paused'
    FINISHED = 'finished'


@dataclass(frozen=True)
class PlayerOutput:
    """The target of one robot time. ``session_time`` is the exercise's own time (s) while
    it runs, else None; ``event`` says what started or failed on this tick ('' = nothing),
    ``failed`` whether that was an error."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    active: bool
    progress: float
    segment: int
    session_time: float | None = None
    event: str = ''
    failed: bool = False


class TrajectoryPlayer:
    """The phase machine of one exercise over the generator of ``cfg.kind``.

    ``step(t, current)`` is called once per robot state (``t`` robot time in s, ``current``
    the position in the target's space); a start requested by :meth:`start` (or by the
    supervisor entering RUNNING) takes effect at the next step, from that step's position,
    so the target never jumps. Not running: the target holds the current position
    (``active`` false); paused: the pause position; finished: the generator's end
    (``progress`` 1).

    ``limits`` (the patient's, :func:`patient_limits`): a path that leaves them is refused at
    the start, and every target of the running exercise is clamped into them (``clamped``
    counts those ticks). The holds (idle: where the limb is; paused; finished: the checked
    end) are not moved: they ask for no motion.
    """

    def __init__(self, cfg: TrajectoryConfig, n: int,
                 taught: list[np.ndarray] | None = None,
                 limits: PatientLimits | None = None) -> None:
        self.cfg = cfg
        self.n = n
        self.limits = limits
        self.clamped = 0
        self.taught: list[np.ndarray] = list(taught or [])
        self.phase = Phase.IDLE
        self.start_requested = False
        self.gen: Any = None
        self.t0 = 0.0
        self.paused_total = 0.0
        self.pause_stamp = 0.0
        self.hold = np.zeros(n)
        self.last_t: float | None = None
        self.last_current: np.ndarray | None = None
        self.sup_state: State | None = None
        self._zero = np.zeros(n)
        # Parsed once: the start happens inside a control tick (reading the YAML took 36 ms).
        self._song = (load_song(cfg.song or default_song_path()) if cfg.kind == 'notes'
                      else None)

    # -- control of the exercise ------------------------------------------------------------
    def start(self) -> tuple[bool, str]:
        if self.phase in (Phase.RUNNING, Phase.PAUSED):
            return False, f'already {self.phase.value}'
        self.start_requested = True
        return True, 'starts at the next robot_state'

    def pause(self) -> tuple[bool, str]:
        if self.phase is not Phase.RUNNING and not self.start_requested:
            return False, f'cannot pause while {self.phase.value}'
        if self.start_requested:
            self.start_requested = False
            return True, 'start cancelled'
        self.phase = Phase.PAUSED
        if self.last_t is not None and self.last_current is not None:
            self.pause_stamp = self.last_t
            self.hold = self.last_current.copy()
        return True, 'paused'

    def resume(self) -> tuple[bool, str]:
        if self.phase is not Phase.PAUSED:
            return False, f'cannot resume while {self.phase.value}'
        self.phase = Phase.RUNNING
        if self.last_t is not None:
            self.paused_total += self.last_t - self.pause_stamp
        return True, 'resumed'

    def stop(self) -> tuple[bool, str]:
        self.start_requested = False
        if self.phase is Phase.IDLE:
            return True, 'not running'
        self.phase = Phase.IDLE
        self.gen = None
        return True, 'stopped'

    def on_supervisor(self, state: State) -> None:
        """Follow the supervisor: RUNNING starts (or resumes), PAUSED pauses, ASSISTING
        keeps the exercise going, any other state stops it."""
        previous, self.sup_state = self.sup_state, state
        if state is previous:
            return
        if state is State.RUNNING:
            if self.phase is Phase.PAUSED:
                self.resume()
            elif previous is not State.ASSISTING and self.phase is not Phase.RUNNING:
                self.stop()
                self.start()
        elif state is State.PAUSED:
            self.pause()
        elif state is not State.ASSISTING:
            self.stop()

    # -- one tick ------------------------------------------------------------------------------
    def step(self, t: float, current: np.ndarray) -> PlayerOutput:
        """The target at robot time ``t`` (s) with the robot at ``current``, inside the
        patient's limits."""
        out = self._step(t, current)
        if self.limits is None or not out.active:
            return out     # holding where the limb is (or the checked end) asks nothing
        pos, vel, acc, changed = self.limits.clamp(out.position, out.velocity, out.acceleration)
        if not changed:
            return out
        self.clamped += 1
        event = out.event
        if self.clamped == 1 and not event:
            event = (f"target clamped into the patient's limits at t = {t:.3f} s (counted "
                     f'in clamped)')
        return PlayerOutput(pos, vel, acc, out.active, out.progress, out.segment,
                            out.session_time, event, out.failed)

    def _step(self, t: float, current: np.ndarray) -> PlayerOutput:
        self.last_t, self.last_current = t, current
        event, failed = '', False
        if self.start_requested:
            self.start_requested = False
            try:
                self.gen = build_generator(self.cfg, self.n, current, self.taught,
                                           self._song)
                bad = (self.limits.check_generator(self.gen, self.cfg.kind)
                       if self.limits is not None else '')
                if bad:
                    raise TrajectoryError(f"{bad}: refused by the patient's limits")
            except (TrajectoryError, SongError, ValueError) as exc:
                event, failed = f'cannot start the {self.cfg.kind} trajectory: {exc}', True
                self.gen = None
            if self.gen is not None:
                self.phase = Phase.RUNNING
                self.t0 = t
                self.paused_total = 0.0
                event = (f'{self.cfg.kind} started at t = {t:.3f} s (duration '
                         f'{self.gen.duration:.3f} s)')
        zero = self._zero
        if self.phase is Phase.RUNNING and self.gen is not None:
            ts = t - self.t0 - self.paused_total
            pos, vel, acc = self.gen.sample(ts)
            duration = float(self.gen.duration)
            progress = ts / duration if math.isfinite(duration) and duration > 0 else 0.0
            segment = segment_of(self.gen, ts)
            if ts >= duration:
                self.phase = Phase.FINISHED
                self.hold = np.asarray(pos, dtype=float).copy()
                return PlayerOutput(pos, vel, acc, False, 1.0, segment, ts, event, failed)
            return PlayerOutput(pos, vel, acc, True, progress, segment, ts, event, failed)
        if self.phase is Phase.FINISHED:
            return PlayerOutput(self.hold, zero, zero, False, 1.0, 0, None, event, failed)
        if self.phase is Phase.PAUSED:
            ts = self.pause_stamp - self.t0 - self.paused_total
            progress = 0.0
            if self.gen is not None and math.isfinite(self.gen.duration):
                progress = ts / float(self.gen.duration)
            return PlayerOutput(self.hold, zero, zero, False, progress, 0, None, event, failed)
        return PlayerOutput(current, zero, zero, False, 0.0, 0, None, event, failed)

    @property
    def song(self) -> Any:
        """The note stream of a running ``notes`` exercise (None for other kinds)."""
        return getattr(self.gen, 'song', None)
