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
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.node import Node
from std_srvs.srv import Trigger

from rehab_control import convert
from rehab_control.core.player import (
    Phase,
    PlayerOutput,
    TrajectoryConfig,
    TrajectoryPlayer,
    build_generator,
    load_taught,
    patient_limits,
)
from rehab_control.core.samples import RobotSample
from rehab_control.core.supervisor import State
from rehab_control.errors import SongError, TrajectoryError
from rehab_control.nodes.common import declare_value, load_robot
from rehab_interfaces.msg import NoteArray, RobotState, SessionState, Target
from rehab_interfaces.srv import PathFile, TeachPoint
from rehab_sim import contract
from rehab_sim.ros_util import StartupError, declare_config, run_node

INF = math.inf
#: Kept for callers that read the schema from here (docs, validation).
__all__ = ['TrajectoryConfig', 'TrajectoryNode', 'main']


class TrajectoryNode(Node):
    """Thin shell around the generators: robot_state in, target (and notes) out."""

    def __init__(self, direct: bool = False) -> None:
        super().__init__('trajectory')
        self.direct = direct
        self._notes_listeners: list[Callable[[NoteArray], None]] = []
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
        try:
            self.limits = patient_limits(self.cfg, self.spec)
            if self.cfg.path_file:
                self.taught = load_taught(Path(self.cfg.path_file), len(self.spec.joint_names),
                                          self.limits)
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
        self.player = TrajectoryPlayer(self.cfg, self.n, self.taught, self.limits)
        self.targets = convert.TargetMessages(self.space, self.names, self.cfg.trial,
                                              self.cfg.kind)
        self.last_sample: RobotSample | None = None
        self.last_notes_t = -INF
        self.rejected = 0

        qos = contract.control_qos()
        self.pub = self.create_publisher(Target, contract.TARGET, qos)
        self.notes_pub = self.create_publisher(NoteArray, contract.NOTES, contract.status_qos())
        if not direct:
            # Newest state only: never a backlog of states too old to answer.
            self.create_subscription(RobotState, contract.ROBOT_STATE, self._on_state,
                                     contract.latest_state_qos())
            # In the station process the hosted supervisor hands its state over directly.
            self.create_subscription(SessionState, contract.SUPERVISOR_STATE,
                                     self.on_supervisor, contract.latched_qos())
        for name, cb in (('~/start', self._srv_start), ('~/pause', self._srv_pause),
                         ('~/resume', self._srv_resume), ('~/stop', self._srv_stop)):
            self.create_service(Trigger, name, cb)
        self.create_service(TeachPoint, 'teach_point', self._srv_teach)
        self.create_service(PathFile, 'save_path', self._srv_save)
        self.create_service(PathFile, 'load_path', self._srv_load)
        self.get_logger().info(f'{self.cfg.kind} trajectory for {robot_name} ({self.cfg.space})')

    # -- control of the exercise (the player's phase machine) ------------------------------

    @property
    def phase(self) -> Phase:
        return self.player.phase

    def start(self) -> tuple[bool, str]:
        return self.player.start()

    def pause(self) -> tuple[bool, str]:
        return self.player.pause()

    def resume(self) -> tuple[bool, str]:
        return self.player.resume()

    def stop(self) -> tuple[bool, str]:
        return self.player.stop()

    def on_supervisor(self, msg: SessionState) -> None:
        try:
            state = State(msg.state)
        except ValueError:
            self.rejected += 1
            return
        self.player.on_supervisor(state)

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
        p = None if self.last_sample is None else self.last_sample.position.copy()
        bad = ('' if p is None or self.limits is None else
               self.limits.check_point(p, f'point {len(self.taught) + 1}'))
        if p is None:
            res.success, res.message = False, 'no robot_state received yet'
        elif bad:
            res.success, res.message = False, f"{bad}: not recorded (the patient's limits)"
        else:
            self.taught.append(p)
            self.player.taught = self.taught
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
            self.taught = load_taught(Path(req.path), len(self.spec.joint_names), self.limits)
            self.player.taught = self.taught
        except TrajectoryError as exc:
            res.success, res.message = False, str(exc)
            return res
        res.success, res.message = True, f'{len(self.taught)} points loaded from {req.path}'
        return res

    # -- one tick -------------------------------------------------------------------------

    def _current(self, sample: RobotSample) -> np.ndarray:
        if self.space == Target.SPACE_TASK:
            if sample.task_names != self.names:
                raise convert.MessageError(f'robot_state task coordinates '
                                           f'{list(sample.task_names)} != {list(self.names)}')
            return sample.task_position
        return sample.position

    def _on_state(self, msg: RobotState) -> None:
        try:
            sample = convert.robot_sample(msg, self.spec.joint_names)
        except convert.MessageError as exc:
            self.rejected += 1
            self.get_logger().warning(f'robot_state rejected: {exc}', throttle_duration_sec=1.0)
            return
        self.answer_sample(sample)

    def answer_sample(self, sample: RobotSample) -> PlayerOutput | None:
        """The target of ``sample`` (stamped like it), published and returned; None if the
        state does not fit this trajectory's space.

        In-process (``direct=True``, the station process) the driver calls this for each
        state instead of the ``robot_state`` subscription."""
        try:
            current = self._current(sample)
        except convert.MessageError as exc:
            self.rejected += 1
            self.get_logger().warning(f'robot_state rejected: {exc}', throttle_duration_sec=1.0)
            return None
        self.last_sample = sample
        out = self.player.step(sample.t, current)
        if out.event:
            if out.failed:
                self.get_logger().error(out.event)
            else:
                self.get_logger().info(out.event)
        if out.session_time is not None:
            self._publish_notes(sample.key, out.session_time)
        self.pub.publish(self.targets.data(sample.key, out.position, out.velocity,
                                           out.acceleration, out.active, out.progress,
                                           out.segment))
        return out

    def _publish_notes(self, key: tuple[int, int], ts: float) -> None:
        song = self.player.song
        if song is None or ts - self.last_notes_t < 1.0 / self.cfg.notes_rate - 1e-9:
            return
        self.last_notes_t = ts
        window = song.window(ts, self.cfg.lookahead, behind=2.0)
        notes = convert.note_array(convert.key_to_stamp(key), self.cfg.lookahead, window,
                                   self.player.t0 + self.player.paused_total)
        self.notes_pub.publish(notes)
        for listener in self._notes_listeners:
            listener(notes)

    def add_notes_listener(self, listener: Callable[[NoteArray], None]) -> None:
        """In-process (the station process): ``listener`` gets every NoteArray as it is
        published, in the tick it is made for."""
        self._notes_listeners.append(listener)


def main(args: list[str] | None = None) -> int:
    return run_node(TrajectoryNode, args=args)


if __name__ == '__main__':
    sys.exit(main())
