"""The driver contract: topic names, QoS profiles and the rules every driver honours.

A hardware driver replaces ``sim_node`` by publishing and subscribing exactly these topics
with these QoS profiles (see docs/driver_contract.md). Names are relative so that a station
namespace (``--ros-args -r __ns:=/station1``) isolates a whole graph.
"""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

ROBOT_STATE = 'robot_state'
JOINT_STATES = 'joint_states'
INTERACTION_WRENCH = 'interaction_wrench'
EFFORT_COMMAND = 'effort_command'
TARGET = 'target'
NOTES = 'notes'
NOTE_RESULT = 'note_result'
DISTURBANCE = 'disturbance'
SUPERVISOR_STATE = 'supervisor/state'
#: The driver's own latch (rehab_sim.driver_latch): e-stop and reset services, a button topic.
DRIVER_ESTOP = 'driver/estop'
DRIVER_RESET = 'driver/reset'
DRIVER_ESTOP_BUTTON = 'driver/estop_button'
#: The driver releases its latch only with every joint slower than this, rad/s | m/s.
DRIVER_REST_SPEED = 0.05
CONTROLLER_STATUS = 'controller/status'
METRICS = 'metrics'
CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'

#: Liveliness lease of the control topics: a dead publisher is noticed within this time.
LIVELINESS_LEASE_S = 0.2


def control_qos(depth: int = 1000) -> QoSProfile:
    """QoS of the per-tick control topics (robot_state, target, effort_command).

    Reliable so that lock-step never loses a tick on loopback; volatile so that a late
    joiner never acts on an old command; automatic liveliness with a short lease so that a
    crashed driver or controller is detected well inside the 250 ms the supervisor allows.
    The history is deep (1000 samples, 1 s at 1 kHz) because a reliable KEEP_LAST writer
    overwrites samples a slow reader has not acknowledged yet: with depth 10, a recorder or
    metrics node delayed by a loaded machine silently lost ticks.
    """
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
        liveliness=LivelinessPolicy.AUTOMATIC,
        liveliness_lease_duration=Duration(seconds=LIVELINESS_LEASE_S),
    )


#: Reader history of the loop's robot_state subscriptions (controller, trajectory).
LATEST_STATE_DEPTH = 1


def latest_state_qos() -> QoSProfile:
    """QoS of a robot_state reader that must act on the newest state only.

    The controller and the trajectory node answer states; an answer to an old state is
    useless (the driver rejects a command older than its watchdog as stale), and a deep
    reader history lets a starved reader work through a backlog of old states, so its
    latency grows to the depth of the queue (measured: p99 about 1 s with 1000 samples).
    Keep-last 1 drops the states it can no longer answer in time. Otherwise it is
    :func:`control_qos` (reliable: lock-step has a single state outstanding per tick, which
    a reliable keep-last-1 reader never loses; same liveliness lease). Writers and every
    other reader (supervisor, metrics, recorder, commands) keep the deep history.
    """
    return control_qos(depth=LATEST_STATE_DEPTH)


#: Real-time reader history of the supervisor's per-tick subscriptions: 20 ticks (20 ms
#: at 1 kHz) of backlog at most.
MONITOR_DEPTH = 20


def monitor_qos(lockstep: bool) -> QoSProfile:
    """QoS of the supervisor's robot_state / effort_command / target readers.

    Lock-step: :func:`control_qos` - every tick is judged, so the periodic deviation checks
    fall on the same stamps on every run. Real time: a bounded backlog of
    :data:`MONITOR_DEPTH` samples, so a supervisor slowed by a loaded machine judges data
    at most ~20 ms old and a service request (``estop``) queued behind those callbacks
    waits for at most that many of them, instead of working through 1 s of old states
    (the executor runs callbacks in arrival order). The driver enforces the limits of every
    tick itself; the supervisor's job in real time is a fresh, fast decision.
    """
    return control_qos() if lockstep else control_qos(depth=MONITOR_DEPTH)


def latched_qos() -> QoSProfile:
    """QoS of state that late joiners must see at once (supervisor/state, session metadata)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def supervisor_state_qos() -> QoSProfile:
    """QoS of the supervisor's ``supervisor/state`` writer and of the driver's reader:
    :func:`latched_qos` with an automatic liveliness lease of :data:`LIVELINESS_LEASE_S`.

    The driver (rehab_sim.driver_latch) latches its e-stop when the lease of a supervisor it
    has seen expires (the process was killed or its DDS participant hangs). The middleware
    tells a reader of a lapsed lease only if the reader requests a finite one (measured:
    no event at all with an infinite requested lease), and a writer matches such a reader
    only if it offers a lease at least as short: anything that commands the driver through
    this topic must publish with this profile. A writer with :func:`latched_qos` (a replay,
    an old tool) does not reach the driver. Other readers (controller, trajectory, recorder,
    UI) keep :func:`latched_qos`, which matches either writer.
    """
    qos = latched_qos()
    qos.liveliness = LivelinessPolicy.AUTOMATIC
    qos.liveliness_lease_duration = Duration(seconds=LIVELINESS_LEASE_S)
    return qos


def status_qos(depth: int = 10) -> QoSProfile:
    """QoS of decimated status and metrics topics (controller/status, metrics, notes)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def clock_qos() -> QoSProfile:
    """QoS of /clock subscribers, matching what rclpy's time source subscribes with."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1,
        reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
    )


def clock_publisher_qos() -> QoSProfile:
    """QoS of the /clock *publisher*: reliable, so both reliable and best-effort readers match.

    A reliable writer serves best-effort readers (rclpy's time source) and reliable ones
    (a recorder or a test that must not lose a tick); a best-effort writer would match only
    the former.
    """
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=10,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


#: Default command watchdog of the driver contract, s: no fresh command for this long ->
#: safe damping torque (STATUS_WATCHDOG).
WATCHDOG_TIMEOUT_S = 0.05

#: Default lock-step wait for the command answering a tick, s (then STATUS_LOCKSTEP_MISS).
LOCKSTEP_TIMEOUT_S = 0.5

#: Observers of the per-tick stream report how far they got (ObserverProgress); in lock-step
#: the driver waits while it is more than OBSERVER_WINDOW_S of robot time ahead of the
#: slowest one, so no observer's queue (1000 messages deep) ever overflows.
OBSERVER_PROGRESS = 'observer_progress'
#: Robot time between two progress reports of an observer, s.
OBSERVER_REPORT_S = 0.05
#: How far (robot time) a lock-step driver may run ahead of the slowest observer, s.
OBSERVER_WINDOW_S = 0.25
#: Wall time after which a silent observer is no longer waited for, s (it counts again
#: with its next report).
OBSERVER_TIMEOUT_S = 2.0


def progress_qos() -> QoSProfile:
    """QoS of observer_progress: reliable, a short history, volatile."""
    return status_qos(10)
