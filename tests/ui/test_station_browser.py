"""A live elbow station (rehab-station, lock-step) in a real headless Chromium: the patient
display draws robot_state, the console's E-STOP stops the robot, and the access rules hold
in a browser (secret, stop without it, another origin refused).

One station and one browser for the module (starting them is most of the cost).
"""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from rehab_interfaces.msg import RobotState, SessionState
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import DomainLease, RosClient
from tests.ui.browser import chromium, open_page, wait_js
from tests.ui.station import Station, start_station

pytestmark = pytest.mark.graph

ESTOP_CLICKS = 3    # the 50-click latency run is tests/ui/test_slow_browser.py (slow)
#: Click-to-ESTOP bound (s) of this functional test: 5 s on a machine that is not
#: overloaded; with more than 2 runnable processes per core (CI rehearsals ran beside other
#: suites: 12.2 s once at a load of ~4 per core) the whole page, browser and graph are
#: starved and the bound is 30 s. The latency itself is measured by `bench ui` (idle
#: machine: p50 64 ms, p99 934 ms over 50 clicks) and tests/ui/test_slow_browser.py.
_LOAD = os.getloadavg()[0] / (os.cpu_count() or 1)
ESTOP_BOUND_S = 5.0 if _LOAD <= 2.0 else 30.0


class Rig:
    def __init__(self, station: Station, ros: RosClient, ctx: Any) -> None:
        self.station = station
        self.ros = ros
        self.ctx = ctx
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.states: list[RobotState] = ros.collector(RobotState, contract.ROBOT_STATE, qos)
        # The newest robot_state only: the test process takes one message per subscription
        # per executor pass, so behind `states`' backlog (2000 deep) a fresh state can wait
        # longer than a bound on a loaded machine (seen in CI); this one is never behind.
        newest = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                            reliability=ReliabilityPolicy.RELIABLE)
        self.newest: list[RobotState] = ros.collector(RobotState, contract.ROBOT_STATE, newest)
        self.sup: list[SessionState] = ros.collector(SessionState, contract.SUPERVISOR_STATE,
                                                     contract.latched_qos())
        self.console = open_page(ctx, station.base + '/console')
        self.patient = open_page(ctx, station.base + '/patient')

    def spin(self, seconds: float) -> None:
        self.ros.spin_for(seconds)

    def sup_state(self) -> str:
        return self.console.evaluate('() => rehab.supervisor ? rehab.supervisor.name : ""')

    def wait_state(self, *names: str, timeout: float = 60.0) -> str:
        js = f'() => rehab.supervisor && {json.dumps(list(names))}.includes(rehab.supervisor.name)'
        wait_js(self.console, js, f'the console to show {names}', timeout, self.spin)
        return self.sup_state()

    def click(self, selector: str) -> dict[str, Any]:
        """Click a console button and return the server's answer to it."""
        n = self.console.evaluate('() => rehab.results.length')
        self.console.click(selector)
        return wait_js(self.console, f'() => rehab.results.length > {n} && rehab.results[{n}]',
                       f'the answer to {selector}', timeouts.SERVICE_CALL * 2, self.spin)

    def set_secret(self, secret: str) -> None:
        self.console.fill('#secret', secret)
        self.console.dispatch_event('#secret', 'change')


@pytest.fixture(scope='module')
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    lease = DomainLease()
    ros = RosClient(lease.domain_id)
    station = start_station(lease.domain_id, tmp_path_factory.mktemp('station'),
                            ['elbow', '--patient', 'healthy', '--exercise', 'elbow_flexion_14s'])
    failed = True
    try:
        with chromium() as ctx:
            r = Rig(station, ros, ctx)
            r.set_secret(station.secret)
            r.wait_state('READY', timeout=2 * timeouts.NODE_START)
            yield r
            failed = False
    finally:
        code = station.stop()
        if failed:
            print(station.logs())
        ros.close()
        lease.release()
    assert code == 0, station.logs()


def _interp(states: list[RobotState], t: float) -> float | None:
    ts = np.array([s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in states])
    qs = np.array([s.position[0] for s in states])
    if not len(ts) or t < ts[0] or t > ts[-1]:
        return None
    return float(np.interp(t, ts, qs))


def test_patient_display_draws_robot_state_and_moves(rig: Rig) -> None:
    res = rig.click('#btn-start')
    assert res['status'] == 200 and res['ok'], res
    rig.wait_state('RUNNING', 'ASSISTING')
    # The console names no subject: the session is the station's simulated subject's
    # (rehab-station's default pseudonym <patient>-s00), never an empty one.
    rig.ros.spin_until(lambda: any(m.state in (SessionState.STATE_RUNNING,
                                               SessionState.STATE_ASSISTING) for m in rig.sup),
                       timeouts.MESSAGE, 'supervisor/state of the running session')
    mine = [m for m in rig.sup if m.state in (SessionState.STATE_RUNNING,
                                              SessionState.STATE_ASSISTING)]
    assert {m.subject_id for m in mine} == {'healthy-s00'}, [m.subject_id for m in mine]
    rig.states.clear()
    first = rig.patient.locator('#display').screenshot()
    drawn_before = rig.patient.evaluate('() => rehab.history.length')
    # Observe until the arm has moved 0.05 rad along the sinusoid (lock-step: as fast as
    # the loaded machine runs the loop).
    rig.ros.spin_until(lambda: len(rig.states) > 10 and abs(
        rig.states[-1].position[0] - rig.states[0].position[0]) > 0.05, timeouts.SESSION / 4,
        'the elbow to move 0.05 rad')
    second = rig.patient.locator('#display').screenshot()
    history = rig.patient.evaluate(f'() => rehab.history.slice({drawn_before})')
    assert len(rig.states) > 100, 'robot_state did not flow'
    # Every drawn elbow angle lies on robot_state at the robot time drawn (the page
    # interpolates between two updates, both real samples).
    compared = []
    for h in history:
        truth = _interp(rig.states, h['t'])
        if truth is not None:
            compared.append((h['q'][0], truth))
    assert len(compared) > 20, f'{len(compared)} drawn samples inside the ROS window'
    err = max(abs(a - b) for a, b in compared)
    span = max(a for a, _ in compared) - min(a for a, _ in compared)
    print(f'drawn samples {len(compared)}, max |drawn - robot_state| {err:.2e} rad, '
          f'drawn range {span:.3f} rad')
    assert err < 5e-3, err
    assert span > 0.04, 'the drawn arm did not move'
    assert first != second, 'two frames of a moving arm are identical'
    assert not rig.patient.errors, rig.patient.errors


def estop_cycle(rig: Rig) -> float:
    """Start a session if none runs, click E-STOP, check the supervisor and the sim, reset;
    return the click-to-ESTOP latency the page measured (s)."""
    if rig.sup_state() not in ('RUNNING', 'ASSISTING'):
        if rig.sup_state() != 'READY':
            rig.wait_state('READY')
        assert rig.click('#btn-start')['ok']
        rig.wait_state('RUNNING', 'ASSISTING')
    n_sup, n_state = len(rig.sup), len(rig.newest)
    rig.console.click('#estop')
    rig.wait_state('ESTOP', timeout=timeouts.SERVICE_CALL)
    latency = float(rig.console.evaluate('() => rehab.estop.latencies.slice(-1)[0]'))
    # the supervisor published ESTOP, and the simulator is at safe torque
    rig.ros.spin_until(lambda: any(s.state == SessionState.STATE_ESTOP
                                   for s in rig.sup[n_sup:]), timeouts.MESSAGE,
                       'supervisor ESTOP on ROS')
    rig.ros.spin_until(lambda: any(s.status & RobotState.STATUS_ESTOP
                                   for s in rig.newest[n_state:]), timeouts.MESSAGE,
                       'robot_state with STATUS_ESTOP (sim at safe torque)')
    safe = [s for s in rig.newest[n_state:] if s.status & RobotState.STATUS_ESTOP]
    assert all(abs(s.effort[0]) <= 1.2 for s in safe)
    # release: the console enables Reset once the arm is at rest; then READY again
    wait_js(rig.console, '() => !document.getElementById("btn-reset").disabled',
            'Reset to be enabled (arm at rest)', 60.0, rig.spin)
    res = rig.click('#btn-reset')
    assert res['ok'], res
    rig.wait_state('READY', timeout=60.0)
    return latency


def test_console_estop_stops_the_robot(rig: Rig) -> None:
    latencies = [estop_cycle(rig) for _ in range(ESTOP_CLICKS)]
    print('click-to-ESTOP latencies (s):', [round(x, 4) for x in latencies])
    assert all(0 < x < ESTOP_BOUND_S for x in latencies), f'load per core {_LOAD:.1f}'


class _Foreign(BaseHTTPRequestHandler):
    """A page of another origin that tries to command the station."""

    station = ''

    def do_GET(self) -> None:  # noqa: N802 - http.server's name
        body = f"""<!doctype html><script>
window.result = {{}};
fetch('{self.station}/api/command/estop', {{method: 'POST', mode: 'no-cors',
  headers: {{'Content-Type': 'text/plain'}}, body: '{{}}'}})
  .then(() => {{ window.result.fetch = 'sent'; }}, (e) => {{ window.result.fetch = 'error'; }});
const ws = new WebSocket('{self.station.replace('http', 'ws')}/ws?role=console');
ws.onopen = () => {{ window.result.ws = 'open'; }};
ws.onerror = () => {{ window.result.ws = 'refused'; }};
</script>""".encode()
        self.send_response(200)
        self.send_header('Content-Type', 'text/html')
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args: Any) -> None:
        pass


def test_access_rules_in_the_browser(rig: Rig, tmp_path: Path) -> None:
    if rig.sup_state() == 'ESTOP':   # left so by a failed test before: its own verdict
        wait_js(rig.console, '() => !document.getElementById("btn-reset").disabled',
                'Reset to be enabled', 60.0, rig.spin)
        assert rig.click('#btn-reset')['ok']
    if rig.sup_state() != 'READY':
        rig.wait_state('READY')
    rig.set_secret('')
    res = rig.click('#btn-start')
    assert res['status'] == 401 and not res['ok'], res
    rig.set_secret('not-the-station-secret-000')
    assert rig.click('#btn-start')['status'] == 403
    assert rig.sup_state() == 'READY'
    # a stop needs no secret: E-STOP from the console without one
    rig.console.click('#estop')
    assert rig.wait_state('ESTOP', timeout=timeouts.SERVICE_CALL) == 'ESTOP'
    assert rig.console.evaluate('() => rehab.results.slice(-1)[0].status') == 200
    rig.set_secret(rig.station.secret)
    wait_js(rig.console, '() => !document.getElementById("btn-reset").disabled',
            'Reset to be enabled', 60.0, rig.spin)
    assert rig.click('#btn-reset')['ok']
    rig.wait_state('READY', timeout=60.0)
    # a page of another origin can neither command (403) nor read the stream
    _Foreign.station = rig.station.base
    server = ThreadingHTTPServer(('127.0.0.1', 0), _Foreign)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        page = open_page(rig.ctx, f'http://127.0.0.1:{server.server_address[1]}/')
        result = wait_js(page, '() => window.result.fetch && window.result.ws && window.result',
                         'the foreign page to try', timeouts.SERVICE_CALL, rig.spin)
        assert result['ws'] == 'refused', result
        page.close()
    finally:
        server.shutdown()
    rig.spin(0.5)
    assert rig.sup_state() == 'READY', 'a foreign page stopped the robot'
    audits = rig.console.evaluate('() => Array.from(document.querySelectorAll("#audit li"))'
                                  '.map((li) => li.textContent)')
    assert any('estop 403 refused' in a and 'origin' in a for a in audits), audits[:5]
    assert any('start 401 refused' in a for a in audits) and any(
        'start 403 refused' in a for a in audits)
