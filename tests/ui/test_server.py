"""The HTTP + WebSocket server with a fake station behind it (no ROS, no browser): access
rules, validation, rate limits, the audit record of every action, the state stream."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import aiohttp
import pytest
from rehab_ui.core.commands import Command, StationView
from rehab_ui.server import Outcome, UiServer

from rehab_control.core.supervisor import State

SECRET = 'Vq3-test-secret-0123456789'


class FakeStation:
    """Records what the server asked of the station."""

    def __init__(self) -> None:
        self.executed: list[Command] = []
        self.audits: list[dict[str, Any]] = []
        self.state = State.READY
        self.gate: asyncio.Event | None = None

    def hello(self) -> dict[str, Any]:
        return {'robot': {'name': 'elbow'}}

    def frame(self, seq: int, wall: float) -> dict[str, Any] | None:
        return {'type': 'frame', 'seq': seq, 'wall': wall,
                'supervisor': {'state': int(self.state), 'name': self.state.name}}

    def station_view(self) -> StationView:
        return StationView(self.state, at_rest=True, robot_data=True)

    async def execute(self, command: Command) -> Outcome:
        self.executed.append(command)
        if self.gate is not None:
            await self.gate.wait()
        return Outcome(True, f'{command.name} done')

    def audit(self, record: Mapping[str, Any]) -> None:
        self.audits.append(dict(record))

    def report_path(self) -> Path | None:
        return None

    def saved_paths(self) -> list[str]:
        return ['march']


@pytest.fixture
def server() -> Iterator[tuple[UiServer, FakeStation]]:
    station = FakeStation()
    srv = UiServer(station, secret=SECRET, host='127.0.0.1', port=0, command_rate=2.0,
                   command_burst=3.0, auth_failure_rate=0.01)
    srv.start()
    try:
        yield srv, station
    finally:
        srv.stop()


def _post(srv: UiServer, name: str, body: Any = None, *, secret: str | None = None,
          origin: str | None = 'same', host: str | None = None,
          content_type: str = 'application/json') -> tuple[int, dict[str, Any]]:
    async def go() -> tuple[int, dict[str, Any]]:
        headers = {'Content-Type': content_type}
        if secret is not None:
            headers['Authorization'] = f'Bearer {secret}'
        if origin == 'same':
            headers['Origin'] = f'http://127.0.0.1:{srv.port}'
        elif origin is not None:
            headers['Origin'] = origin
        if host is not None:
            headers['Host'] = host
        async with aiohttp.ClientSession() as s, s.post(
                f'http://127.0.0.1:{srv.port}/api/command/{name}', headers=headers,
                data=json.dumps(body if body is not None else {})) as r:
            return r.status, await r.json()
    return asyncio.run(go())


def test_secret_rules_stop_always_works(server: tuple[UiServer, FakeStation]) -> None:
    srv, station = server
    status, body = _post(srv, 'start', {'mode': 1})
    assert status == 401 and 'secret' in body['message']
    assert _post(srv, 'reset', secret='not-the-secret-000000')[0] == 403
    # stopping never needs the secret
    for name in ('estop', 'pause', 'stop'):
        status, body = _post(srv, name)
        assert status == 200 and body['ok'], (name, body)
    assert [c.name for c in station.executed] == ['estop', 'pause', 'stop']
    assert _post(srv, 'start', {'mode': 1}, secret=SECRET)[0] == 200
    assert station.executed[-1] == Command('start', {'mode': 1})
    # every action is audited with its outcome, refusals included
    outcomes = [(a['action'], a['status'], a['outcome']) for a in station.audits]
    assert outcomes == [('start', 401, 'refused'), ('reset', 403, 'refused'),
                        ('estop', 200, 'done'), ('pause', 200, 'done'), ('stop', 200, 'done'),
                        ('start', 200, 'done')]
    assert all(a['client'] == '127.0.0.1' and a['time'].endswith('+00:00')
               for a in station.audits)


def test_origin_and_host_are_checked(server: tuple[UiServer, FakeStation]) -> None:
    srv, station = server
    status, body = _post(srv, 'estop', origin='http://evil.example')
    assert status == 403 and 'origin' in body['message']
    assert _post(srv, 'estop', origin=f'http://localhost:{srv.port}')[0] == 403
    # DNS rebinding: a foreign name for this address
    assert _post(srv, 'estop', origin=None, host=f'evil.example:{srv.port}')[0] == 403
    assert station.executed == []
    assert station.audits[0]['outcome'] == 'refused'
    # a program without an Origin header (not a page) may stop the robot
    assert _post(srv, 'estop', origin=None)[0] == 200


def test_validation_rate_limits_and_state(server: tuple[UiServer, FakeStation]) -> None:
    srv, station = server
    assert _post(srv, 'set_mode', {'mode': 7}, secret=SECRET)[0] == 400
    assert _post(srv, 'launch_missiles', secret=SECRET)[0] == 404
    assert _post(srv, 'estop', content_type='text/plain')[0] == 415
    assert _post(srv, 'resume', secret=SECRET)[0] == 409          # READY, not PAUSED
    station.state = State.PAUSED
    codes = [_post(srv, 'resume', secret=SECRET)[0] for _ in range(4)]
    assert codes[:2] == [200, 200] and codes[-1] == 429           # burst 3 incl. the 409
    # stops are never rate-refused
    assert all(_post(srv, 'pause')[0] == 200 for _ in range(6))
    # wrong secrets: after the first few, 429 (no guessing at speed)
    wrong = [_post(srv, 'reset', secret=f'guess-{k:020d}')[0] for k in range(7)]
    assert wrong[0] == 403 and wrong[-1] == 429


def test_concurrent_estops_join_one_call(server: tuple[UiServer, FakeStation]) -> None:
    srv, station = server

    async def go() -> list[int]:
        station.gate = asyncio.Event()
        headers = {'Content-Type': 'application/json'}
        async with aiohttp.ClientSession() as s:
            async def one() -> int:
                async with s.post(f'http://127.0.0.1:{srv.port}/api/command/estop',
                                  headers=headers, data='{}') as r:
                    return r.status
            tasks = [asyncio.ensure_future(one()) for _ in range(5)]
            while not station.executed:
                await asyncio.sleep(0.01)
            await asyncio.sleep(0.1)
            assert srv.loop is not None
            srv.loop.call_soon_threadsafe(station.gate.set)
            return list(await asyncio.gather(*tasks))
    codes = asyncio.run(go())
    assert codes == [200] * 5 and len(station.executed) == 1


def test_state_stream_origin_and_content(server: tuple[UiServer, FakeStation]) -> None:
    srv, station = server

    async def go() -> tuple[list[dict[str, Any]], int]:
        url = f'http://127.0.0.1:{srv.port}/ws?role=patient'
        async with aiohttp.ClientSession() as s:
            got: list[dict[str, Any]] = []
            async with s.ws_connect(url, headers={'Origin': f'http://127.0.0.1:{srv.port}'}
                                    ) as ws:
                while len(got) < 4:
                    msg = await ws.receive(timeout=5)
                    got.append(json.loads(msg.data))
            try:
                async with s.ws_connect(url, headers={'Origin': 'http://evil.example'}):
                    refused = 0
            except aiohttp.WSServerHandshakeError as exc:
                refused = exc.status
            return got, refused
    got, refused = asyncio.run(go())
    assert got[0]['type'] == 'hello' and got[0]['rate'] == 30.0
    assert got[0]['commands']['estop']['secret'] is False
    assert got[0]['commands']['start']['secret'] is True
    frames = [m for m in got if m['type'] == 'frame']
    assert frames and all(f['supervisor']['name'] == 'READY' for f in frames)
    walls = [f['wall'] for f in frames]
    assert all(b - a > 0.02 for a, b in zip(walls, walls[1:], strict=False))   # <= 30 Hz
    assert refused == 403


def test_pages_are_served_with_a_strict_policy(server: tuple[UiServer, FakeStation]) -> None:
    srv, _ = server

    async def go() -> list[tuple[int, str, str]]:
        out = []
        async with aiohttp.ClientSession() as s:
            for path in ('/patient', '/console', '/static/patient.js', '/static/../server.py',
                         '/report', '/api/paths'):
                async with s.get(f'http://127.0.0.1:{srv.port}{path}') as r:
                    out.append((r.status, r.headers.get('Content-Security-Policy', ''),
                                await r.text()))
        return out
    (p, c, js, escape, report, paths) = asyncio.run(go())
    assert p[0] == 200 and "script-src 'self'" in p[1] and '<canvas id="display"' in p[2]
    assert c[0] == 200 and 'id="estop"' in c[2]
    assert js[0] == 200 and 'drawFinger' in js[2]
    assert escape[0] == 404 and report[0] == 404
    assert json.loads(paths[2]) == {'paths': ['march']}
