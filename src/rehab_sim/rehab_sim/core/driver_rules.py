"""The driver's own rules, shared by every driver: the simulator and the hardware drivers.

ROS-free, numpy only, no clock: command ages come in as arguments. Moved out of
``core/sim.py`` unchanged (a pure refactor) so that ``Simulator`` and the CANopen driver
(``rehab_sim.canopen``) apply the same limits, watchdog, rejection and safe-damping rules
(docs/driver_contract.md, "The driver's own limits" and "Watchdog, e-stop, faults"):

* :class:`DriverLimits` - effort clip, velocity limit with damping of the excess, soft
  position zone (:meth:`DriverLimits.limit`) and the safe damping torque ``-b q'``
  (:meth:`DriverLimits.safe_effort`).
* :class:`CommandGate` - command validation (names, length, finite, tick order, stale),
  the held command, the rejection latch and the watchdog, and the choice of the effort
  source of a tick (:meth:`CommandGate.select`): fault -> off, e-stop -> safe, rejection
  latch or stale command -> safe, otherwise the held command.
* :class:`StopHold` - the effort of a safe stop that holds the limb: brake it to rest
  without letting it fall, then hold it where it came to rest (the simulator's stop; the
  CANopen driver damps with :meth:`DriverLimits.safe_effort` and then holds with the brake
  or the drive's position loop).
* :class:`DriverLatch` - the driver's own e-stop latch (issue 15): set by the supervisor's
  ESTOP / FAULT, by the supervisor's disappearance and by the driver's own e-stop; released
  only by an explicit reset with the limb at rest, never by a (restarted) supervisor
  merely publishing a state that is not an e-stop.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from rehab_sim.core.robots import RobotSpec

FloatArray = npt.NDArray[np.float64]

__all__ = ['CommandGate', 'DriverLatch', 'DriverLimits', 'EffortSource', 'RejectReason',
           'Status', 'StopHold']


class Status(enum.IntFlag):
    """RobotState.STATUS_* bits (values equal to the message constants)."""

    OK = 0
    WATCHDOG = 1
    LIMIT = 2
    ESTOP = 4
    REJECTED_COMMAND = 8
    FAULT = 16
    LOCKSTEP_MISS = 32


class RejectReason(enum.Enum):
    """Why a command was rejected (never reaches the actuators)."""

    NAMES = 'joint names do not match the robot'
    LENGTH = 'effort length does not match the joint names'
    NON_FINITE = 'effort is NaN or infinite'
    STALE = 'tick is not newer than the last accepted command or older than the watchdog'
    FUTURE = 'tick is ahead of the last published state'


class EffortSource(enum.Enum):
    """Where the effort of a tick comes from."""

    COMMAND = 'cmd'    # the held, accepted command (then limited)
    SAFE = 'safe'      # the safe stop (simulator: StopHold; CANopen: damping, then hold)
    OFF = 'off'        # torque off (fault)


class DriverLimits:
    """Effort / velocity / soft-position limits and safe damping of one robot.

    Args:
        robot: joints with their limits (``effort_limit``, ``velocity_limit``, range).
        safe_damping_gain: b = gain * effort_limit / velocity_limit of the safe damping.
        velocity_damping_gain: damping of the excess above the velocity limit, same scale.
        soft_limit_margin: soft position zone, fraction of each joint's range.
    """

    def __init__(self, robot: RobotSpec, safe_damping_gain: float,
                 velocity_damping_gain: float, soft_limit_margin: float) -> None:
        self._lim = robot.effort_limit
        self._vlim = robot.velocity_limit
        self._lower, self._upper = robot.lower, robot.upper
        self._margin = soft_limit_margin * (self._upper - self._lower)
        self._inv_margin = np.where(self._margin > 0.0, 1.0 / np.maximum(self._margin, 1e-300),
                                    0.0)
        scale = self._lim / self._vlim
        self.safe_damping = safe_damping_gain * scale
        self._b_vel = velocity_damping_gain * scale

    def safe_effort(self, qd: FloatArray) -> FloatArray:
        """Safe damping torque -b q', clipped at the effort limit (N*m | N)."""
        return np.clip(-self.safe_damping * qd, -self._lim, self._lim)

    def limit(self, tau: FloatArray, q: FloatArray, qd: FloatArray) -> tuple[FloatArray, bool]:
        """Apply the effort / velocity / soft-position limits; (effort, any limit active)."""
        lim = self._lim
        out = np.minimum(np.maximum(tau, -lim), lim)
        limited = bool((out != tau).any())
        over = np.abs(qd) > self._vlim
        if over.any():
            excess = qd - np.minimum(np.maximum(qd, -self._vlim), self._vlim)
            out = np.where(over & (out * qd > 0.0), 0.0, out) - self._b_vel * excess
            limited = True
        room = np.where(out > 0.0, self._upper - q, q - self._lower)
        zone = room < self._margin
        if zone.any():
            scale = np.where(zone, np.minimum(np.maximum(room * self._inv_margin, 0.0), 1.0),
                             1.0)
            scaled = out * scale
            if (scaled != out).any():
                limited = True
            out = scaled
        return np.minimum(np.maximum(out, -lim), lim), limited


class CommandGate:
    """Validation, hold, rejection latch and watchdog of effort commands.

    Time model: the state of tick k is published at ``k * control_dt``; the command that
    answers it carries ``tick = k``. A command is stale if its tick is not newer than the
    last accepted one or older than ``watchdog_timeout``; ahead of the current tick it is
    from the future.
    """

    def __init__(self, joint_names: Sequence[str], control_dt: float,
                 watchdog_timeout: float) -> None:
        self._names = list(joint_names)
        self.n = len(self._names)
        self._dt = float(control_dt)
        self._age_limit = float(watchdog_timeout)
        self.reset()

    def reset(self) -> None:
        """No command, counters cleared, the watchdog state (as before the first command)."""
        self.last_tick = -1
        self.command: FloatArray = np.zeros(self.n)
        self.has_command = False
        self.rejected_latch = False
        self.in_watchdog = True
        self.commands_rejected = 0
        self.watchdog_trips = 0

    def validate(self, tick: int, names: Sequence[str], effort: Sequence[float],
                 current_tick: int) -> RejectReason | None:
        """The reason a command would be rejected at ``current_tick``, or None."""
        if list(names) != self._names:
            return RejectReason.NAMES
        if len(effort) != self.n:
            return RejectReason.LENGTH
        e = np.asarray(effort, dtype=np.float64)
        if not np.all(np.isfinite(e)):
            return RejectReason.NON_FINITE
        if tick > current_tick:
            return RejectReason.FUTURE
        if tick <= self.last_tick or (current_tick - tick) * self._dt > self._age_limit:
            return RejectReason.STALE
        return None

    def submit(self, tick: int, names: Sequence[str], effort: Sequence[float],
               current_tick: int) -> RejectReason | None:
        """Accept (None) or reject (the reason: counted, latched until the next accepted)."""
        reason = self.validate(tick, names, effort, current_tick)
        if reason is not None:
            self.commands_rejected += 1
            self.rejected_latch = True
            return reason
        self.command = np.asarray(effort, dtype=np.float64).copy()
        self.last_tick = int(tick)
        self.has_command = True
        self.rejected_latch = False
        return None

    def select(self, current_tick: int, command_age: float | None = None,
               estop: bool = False, fault: bool = False) -> tuple[EffortSource, int]:
        """The effort source of tick ``current_tick`` and its status bits.

        ``command_age``: s since the last accepted command as measured by the caller (a
        real-time driver measures wall time); None: ``(current_tick - command tick) *
        control_dt``. Counts a watchdog trip on each entry into the watchdog after a
        command had been accepted.
        """
        status = 0
        age = ((current_tick - self.last_tick) * self._dt if command_age is None
               else float(command_age))
        stale = not self.has_command or age > self._age_limit
        if fault:
            source = EffortSource.OFF
            status |= Status.FAULT
        elif estop:
            source = EffortSource.SAFE
            status |= Status.ESTOP
        elif self.rejected_latch or stale:
            # Both give safe damping; both are reported. A rejection latch must not hide
            # the watchdog: once no command has been accepted for watchdog_timeout (e.g. a
            # lagging controller whose last, stale command was rejected, then died), the
            # state says so.
            source = EffortSource.SAFE
            if self.rejected_latch:
                status |= Status.REJECTED_COMMAND
            if stale:
                status |= Status.WATCHDOG
        else:
            source = EffortSource.COMMAND
        watchdog_now = bool(status & Status.WATCHDOG)
        if watchdog_now and not self.in_watchdog and self.has_command:
            self.watchdog_trips += 1
        self.in_watchdog = watchdog_now
        return source, int(status)


class StopHold:
    """The effort of a safe stop: brake the limb to rest without letting it fall, then hold
    it where it came to rest.

    Stateful but pure (no clock, no I/O): time comes in as the seconds since the stop
    began. Per joint, from the stop's start (:meth:`start`, or the first :meth:`effort`
    after :meth:`reset`):

    1. **Braking.** A velocity reference starts at the joint's velocity (clipped at the
       velocity limit) and falls to zero at a constant deceleration ``a = decel_fraction *
       max(L - |bias|, L / 4) / I`` (``L`` the effort limit, ``bias`` the load the driver
       knows at the start, ``I`` the joint's inertia). The effort is ``bias + D (v_ref -
       q')``, where the damping part only ever opposes the motion: a limb that a load slows
       faster than the reference is not pushed on. A joint that cannot be braked that fast
       (a load near the effort limit) is braked at the limit for as long as it takes.
    2. **Hold.** As soon as the joint is at rest (``|q'| <= rest_fraction * velocity
       limit``) or has turned back, its anchor ``p`` is frozen where it is and a PID holds
       it there: ``bias + K (p - q) - D q' + K_i * integral(p - q) dt``. The integral
       (its effort clamped at the effort limit, and not wound up while the output is
       clipped) carries the loads the driver does not know: the person's tone or push, or
       all of the gravity load when the driver has no model of it (``bias`` None).

    Gains per joint, from the inertia ``I`` the joint feels with the others free and the
    period ``h`` of the loop that computes the effort: ``w = min(loop_fraction / h,
    max_bandwidth)`` (by default 2 pi 10 rad/s from 240 Hz up), ``K = I w^2``, ``D = 2 I w``
    (critically damped), ``K_i = integral_fraction * w * K``. With ``w h <= 0.15`` the
    discrete loop is far inside its stability bounds (``D h / I = 2 w h`` must stay below
    2, ``K h^2 / I`` below about 4 - 2 D h / I) even for an inertia several times smaller
    than assumed.

    Always: the effort is clipped at the effort limit, and above the velocity limit no part
    of it pushes the joint further along its motion (as :meth:`DriverLimits.limit` does);
    non-finite inputs give zero effort on those joints.

    Decisions for the edge cases:

    * beyond the velocity limit at the stop: the reference starts at the limit, so the
      excess is braked at once with the full damping;
    * outside its range when it comes to rest: the anchor starts where the joint is and
      moves to the nearest point of the range at ``return_fraction * velocity limit``:
      the hold never pushes further into the end stop and never yanks the limb back;
    * a load beyond what the hold can resist (its spring alone at the effort limit,
      ``|p - q| > L / K``) drags the anchor along with the limb, like a slipping brake:
      once the overload is gone the limb is held again where it was left (springing back
      by at most ``L / K``), not pulled back over the whole distance.

    Args:
        robot: joints with their limits.
        control_dt: period of the loop that computes the effort, s (sizes the gains).
        inertia: nominal joint-space inertia per joint, kg*m^2 | kg, used when
            :meth:`start` is not given one (None: :meth:`start` must be given one).
    """

    def __init__(self, robot: RobotSpec, control_dt: float,
                 inertia: Sequence[float] | FloatArray | None = None, *,
                 loop_fraction: float = 0.15, max_bandwidth: float = 2.0 * math.pi * 10.0,
                 integral_fraction: float = 0.125, decel_fraction: float = 0.75,
                 rest_fraction: float = 0.02, return_fraction: float = 0.05) -> None:
        if not (control_dt > 0.0 and math.isfinite(control_dt)):
            raise ValueError(f'control_dt must be > 0, got {control_dt!r}')
        self.n = robot.n_joints
        self._lim = robot.effort_limit
        self._vlim = robot.velocity_limit
        self._lower, self._upper = robot.lower, robot.upper
        self.bandwidth = min(loop_fraction / float(control_dt), float(max_bandwidth))
        self._ki_ratio = float(integral_fraction) * self.bandwidth
        self._decel_fraction = float(decel_fraction)
        self.rest_velocity = float(rest_fraction) * self._vlim
        self._v_return = float(return_fraction) * self._vlim
        self._nominal = None if inertia is None else self._check_inertia(inertia)
        self.reset()

    def _check_inertia(self, inertia: Sequence[float] | FloatArray) -> FloatArray:
        i = np.asarray(inertia, dtype=np.float64)
        if i.shape != (self.n,) or not np.all(np.isfinite(i)) or np.any(i <= 0.0):
            raise ValueError(f'inertia must be {self.n} finite values > 0, got {list(i)}')
        return i

    def reset(self) -> None:
        """No stop under way: the next :meth:`effort` starts a new one."""
        n = self.n
        self.active = False
        self.frozen = np.zeros(n, dtype=bool)
        self.anchor = np.zeros(n)
        self._all_frozen = False
        self._returning = False
        self._goal = np.zeros(n)
        self._integral = np.zeros(n)
        self._v0 = np.zeros(n)
        self._sign = np.zeros(n)
        self._speed0 = np.zeros(n)
        self._decel = np.ones(n)
        self._last = 0.0
        self.stiffness = np.zeros(n)
        self.damping = np.zeros(n)
        self._ki = np.zeros(n)
        self._cap = np.zeros(n)
        self._slip = np.zeros(n)

    def start(self, q: FloatArray, qd: FloatArray,
              inertia: Sequence[float] | FloatArray | None = None,
              bias: FloatArray | None = None) -> None:
        """Begin a stop at the state (q, q') (elapsed time 0)."""
        if inertia is not None:
            i = self._check_inertia(inertia)
        elif self._nominal is not None:
            i = self._nominal
        else:
            raise ValueError('StopHold.start needs the inertia (none given at construction)')
        self.reset()
        self.active = True
        w = self.bandwidth
        self.stiffness = i * w * w
        self.damping = 2.0 * i * w
        self._ki = self.stiffness * self._ki_ratio
        self._cap = self._lim / self._ki
        self._slip = self._lim / self.stiffness
        load = np.zeros(self.n) if bias is None else np.abs(
            np.nan_to_num(np.asarray(bias, dtype=np.float64), posinf=0.0, neginf=0.0))
        room = np.maximum(self._lim - load, 0.25 * self._lim)
        self._decel = self._decel_fraction * room / i
        q = np.nan_to_num(np.asarray(q, dtype=np.float64))
        qd = np.nan_to_num(np.asarray(qd, dtype=np.float64))
        self._v0 = np.minimum(np.maximum(qd, -self._vlim), self._vlim)
        self._sign = np.sign(self._v0)
        self._speed0 = np.abs(self._v0)
        self._freeze(np.abs(qd) <= self.rest_velocity, q)

    def _freeze(self, mask: npt.NDArray[np.bool_], q: FloatArray) -> None:
        new = mask & ~self.frozen
        if not new.any():
            return
        self.anchor = np.where(new, q, self.anchor)
        self._goal = np.where(new, np.minimum(np.maximum(q, self._lower), self._upper),
                              self._goal)
        self._integral = np.where(new, 0.0, self._integral)
        self.frozen |= new
        self._all_frozen = bool(self.frozen.all())
        self._returning = bool((self.anchor != self._goal).any())

    def effort(self, q: FloatArray, qd: FloatArray, elapsed: float,
               bias: FloatArray | None = None) -> FloatArray:
        """The stop's effort at ``elapsed`` s after it began (N*m | N, within the limits).

        ``bias``: the effort that holds the limb still against the loads the driver knows
        (gravity, Coriolis), joint space; None: none known (the integral carries the load).
        """
        q = np.asarray(q, dtype=np.float64)
        qd = np.asarray(qd, dtype=np.float64)
        finite = math.isfinite(float(q.sum()) + float(qd.sum()))
        ok = np.ones(self.n, dtype=bool)
        if not finite:
            ok = np.isfinite(q) & np.isfinite(qd)
            q, qd = np.where(ok, q, 0.0), np.where(ok, qd, 0.0)
        b: FloatArray | float = 0.0
        if bias is not None:
            b = np.asarray(bias, dtype=np.float64)
            if not math.isfinite(float(b.sum())):
                b = np.nan_to_num(b, nan=0.0, posinf=0.0, neginf=0.0)
        if not self.active:
            self.start(q, qd, None, None if bias is None else np.asarray(b))
        t = max(float(elapsed), self._last) if math.isfinite(elapsed) else self._last
        dt = t - self._last
        self._last = t
        lim = self._lim
        if not self._all_frozen:
            # braking joints that have come to rest or turned back hold from here on
            self._freeze((np.abs(qd) <= self.rest_velocity) | (qd * self._sign <= 0.0), q)
        if self._returning:
            step = self._v_return * dt
            self.anchor = self.anchor + np.minimum(np.maximum(self._goal - self.anchor, -step),
                                                   step)
            self._returning = bool((self.anchor != self._goal).any())
        # hold: PID on the anchor
        err = self.anchor - q
        slipping = np.abs(err) > self._slip
        if not self._all_frozen:
            slipping &= self.frozen
        if slipping.any():
            # overloaded: the anchor slips with the limb (its spring already gives the full
            # effort), so the limb is held again where the overload leaves it
            err = np.where(slipping, np.minimum(np.maximum(err, -self._slip), self._slip), err)
            self.anchor = np.where(slipping, q + err, self.anchor)
            self._goal = np.where(slipping, np.minimum(np.maximum(self.anchor, self._lower),
                                                       self._upper), self._goal)
            self._returning = bool((self.anchor != self._goal).any())
        tau = b + self.stiffness * err - self.damping * qd + self._ki * self._integral
        if dt > 0.0:
            # the integral for the next call; none while this output is clipped (no windup)
            grow = np.where(np.abs(tau) < lim, err * dt, 0.0)
            if not self._all_frozen:
                grow = np.where(self.frozen, grow, 0.0)
            self._integral = np.minimum(np.maximum(self._integral + grow, -self._cap),
                                        self._cap)
        if not self._all_frozen:
            # braking: a falling velocity reference; the damping only opposes the motion
            s = self._sign
            v_ref = s * np.maximum(self._speed0 - self._decel * t, 0.0)
            brake = self.damping * (v_ref - qd)
            brake = np.where(brake * s > 0.0, 0.0, brake)
            tau = np.where(self.frozen, tau, b + brake)
        # above the velocity limit nothing pushes along the motion
        over = np.abs(qd) > self._vlim
        if over.any():
            tau = np.where(over & (tau * qd > 0.0), 0.0, tau)
        if not finite:
            tau = np.where(ok, tau, 0.0)
        return np.asarray(np.minimum(np.maximum(tau, -lim), lim), dtype=np.float64)


class DriverLatch:
    """The driver's e-stop latch: who may set it, and the only way to clear it.

    Set (:meth:`trip`) by a supervisor state ESTOP / FAULT, by the loss of a supervisor whose
    last state was a session under way (RUNNING, ASSISTING, PAUSED) or a safe state (its
    liveliness lease expired: the process died or hangs in DDS), and by the driver's own
    e-stop (a service or a hardware button topic). A supervisor lost before or after a
    session (IDLE, INITIALIZING, READY, DONE) does not latch: no exercise runs, and a
    loaded machine that starves a live supervisor past its lease there (seen in CI while
    the controller started) would otherwise leave a station that cannot become READY.

    Cleared only by :meth:`request_reset` with the limb at rest (every joint slower than
    ``rest_speed``). When the supervisor still reports a safe state at that moment (its
    reset and its new state travel on different DDS entities and may arrive in either
    order), the reset is armed for ``arm_window`` s and the latch clears when the
    supervisor's next state that is not ESTOP / FAULT arrives within that window, the limb
    still at rest. A supervisor that merely publishes IDLE or READY (a restarted one) never
    clears it, and the loss of the supervisor disarms a pending reset.

    Pure: the caller passes the monotonic time ``now`` (s) and the joint speeds.
    """

    def __init__(self, rest_speed: float = 0.05, arm_window: float = 5.0) -> None:
        if not rest_speed > 0.0 or not arm_window > 0.0:
            raise ValueError(f'rest_speed {rest_speed!r} and arm_window {arm_window!r} '
                             'must be > 0')
        self.rest_speed = float(rest_speed)
        self.arm_window = float(arm_window)
        self.latched = False
        self.reason = ''
        self.trips = 0
        self.supervisor_seen = False
        self.supervisor_safe = False
        self.supervisor_in_session = False
        self._armed_until: float | None = None

    def trip(self, reason: str) -> bool:
        """Latch (True when this call latched it); a pending reset is disarmed."""
        self._armed_until = None
        if self.latched:
            return False
        self.latched = True
        self.reason = reason
        self.trips += 1
        return True

    def at_rest(self, velocity: Sequence[float]) -> bool:
        v = np.asarray(velocity, dtype=np.float64)
        return bool(v.size == 0 or (np.isfinite(v).all() and np.max(np.abs(v)) < self.rest_speed))

    def on_supervisor(self, safe: bool, now: float, velocity: Sequence[float],
                      in_session: bool = False) -> str:
        """A supervisor state (``safe``: ESTOP or FAULT; ``in_session``: RUNNING,
        ASSISTING or PAUSED); returns what changed ('' nothing)."""
        self.supervisor_seen = True
        self.supervisor_safe = bool(safe)
        self.supervisor_in_session = bool(in_session)
        if safe:
            return 'latched: supervisor e-stop' if self.trip('supervisor e-stop') else ''
        if self.latched and self._armed_until is not None:
            if now > self._armed_until:
                self._armed_until = None
                return ''
            if self.at_rest(velocity):
                return self._release('reset (armed) and the supervisor out of its e-stop')
        return ''

    def supervisor_lost(self) -> str:
        """The supervisor's liveliness lease expired; returns what changed ('' nothing)."""
        if not self.supervisor_seen:
            return ''
        self._armed_until = None       # a pending reset dies with the supervisor
        if not (self.supervisor_in_session or self.supervisor_safe):
            return ''                  # no session under way: nothing to stop
        self.supervisor_safe = True    # nobody vouches for the session any more
        self.supervisor_in_session = False
        return 'latched: supervisor lost' if self.trip('supervisor lost') else ''

    def request_reset(self, now: float, velocity: Sequence[float]) -> tuple[bool, str]:
        """An explicit reset: (accepted, message). Refused while the limb moves."""
        if not self.latched:
            return True, 'not latched'
        if not self.at_rest(velocity):
            return False, (f'reset refused: the limb is moving (|v| >= {self.rest_speed:g} '
                           'rad/s | m/s)')
        if self.supervisor_seen and self.supervisor_safe:
            self._armed_until = now + self.arm_window
            return True, (f'reset armed: released when the supervisor leaves its e-stop '
                          f'(within {self.arm_window:g} s)')
        return True, self._release('reset')

    def _release(self, why: str) -> str:
        self.latched = False
        self._armed_until = None
        reason, self.reason = self.reason, ''
        return f'released ({why}; latched by {reason})'
