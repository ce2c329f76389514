"""Driving a supervisor through one session from a graph test (READY -> start -> DONE)."""

from __future__ import annotations

from rehab_interfaces.msg import SessionState
from rehab_interfaces.srv import StartSession

from . import timeouts
from .ros_harness import RosClient

ENDED = (SessionState.STATE_DONE, SessionState.STATE_ESTOP, SessionState.STATE_FAULT)


def start_when_ready(ros: RosClient, states: list[SessionState], mode: int,
                     session_id: str, subject_id: str = 'p1') -> None:
    """Wait for the supervisor's READY (``states`` collects supervisor/state), then start a
    session of ``mode``; a refused start fails the test with the supervisor's reason."""
    ros.spin_until(lambda: bool(states) and states[-1].state == SessionState.STATE_READY,
                   timeouts.NODE_START, 'supervisor READY')
    res = ros.call(StartSession, 'start_session', StartSession.Request(
        session_id=session_id, protocol='test', subject_id=subject_id, mode=mode, trial=1))
    assert res.success, res.message


def wait_done(ros: RosClient, states: list[SessionState],
              timeout: float = timeouts.SESSION) -> None:
    """Wait for the session to end and require that it ended in DONE."""
    ros.spin_until(lambda: states[-1].state in ENDED, timeout, 'the end of the session')
    assert states[-1].state == SessionState.STATE_DONE, states[-1].reason
