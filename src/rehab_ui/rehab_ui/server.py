"""The HTTP + WebSocket server of ui_node (aiohttp), ROS-free.

It runs its own asyncio event loop in a thread beside the ROS executor: neither can stall
the other. The ROS side is behind :class:`Bridge` (the node implements it; the tests use
a fake), so the access rules, the rate limits and the wire format are tested without ROS.

Routes: ``/`` (links), ``/patient`` and ``/console`` (pages), ``/static/<file>``,
``/ws?role=patient|console`` (the state stream, read-only), ``GET /api/hello``,
``GET /api/state``, ``GET /api/paths``, ``POST /api/command/<name>`` (JSON body; the
secret as ``Authorization: Bearer <secret>``), ``/report`` (the session's report.html).
"""

from __future__ import annotations

import asyncio
import datetime as dt
import json
import logging
import re
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from aiohttp import WSMsgType, web

from rehab_ui.core.auth import AccessPolicy, SecretCheck, check_secret, parse_bearer
from rehab_ui.core.commands import (
    COMMANDS,
    Access,
    Command,
    StationView,
    availability,
    check_available,
    validate,
)
from rehab_ui.core.decimate import Decimator
from rehab_ui.core.ratelimit import RateLimiter
from rehab_ui.errors import CommandError

__all__ = ['Bridge', 'Outcome', 'UiServer', 'WEB_DIR']

WEB_DIR = Path(__file__).resolve().parent / 'web'
_STATIC = re.compile(r'^[a-z0-9_]+\.(js|css)$')
PAGE_CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
            "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'")
REPORT_CSP = ("default-src 'none'; img-src data:; style-src 'unsafe-inline'; "
              "frame-ancestors 'none'")
#: Events a patient page receives besides frames (the console receives every event).
PATIENT_EVENTS = frozenset({'hello', 'notes', 'note_result', 'metrics', 'exercise'})
#: Event types whose newest value a page gets when it connects.
CACHED_EVENTS = ('exercise', 'notes', 'metrics', 'alarms', 'recorder', 'teach', 'controller')


@dataclass
class Outcome:
    """What a command did: ``ok``, a message for the therapist, extra data for the page."""

    ok: bool
    message: str
    status: int = 200
    data: dict[str, Any] = field(default_factory=dict)


class Bridge(Protocol):
    """The station as the server sees it (implemented by the ROS node)."""

    def hello(self) -> dict[str, Any]: ...

    def frame(self, seq: int, wall: float) -> dict[str, Any] | None: ...

    def station_view(self) -> StationView: ...

    async def execute(self, command: Command) -> Outcome: ...

    def audit(self, record: Mapping[str, Any]) -> None: ...

    def report_path(self) -> Path | None: ...

    def saved_paths(self) -> list[str]: ...


@dataclass(eq=False)
class _Client:
    ws: web.WebSocketResponse
    role: str
    sending: bool = False
    dropped: int = 0


class UiServer:
    """aiohttp application + its event loop thread."""

    def __init__(self, bridge: Bridge, *, secret: str, host: str, port: int,
                 allowed_hosts: tuple[str, ...] = (), rate: float = 30.0,
                 command_rate: float = 5.0, command_burst: float = 10.0,
                 auth_failure_rate: float = 0.2, web_dir: Path = WEB_DIR,
                 clock: Callable[[], float] = time.monotonic,
                 log: Callable[[str], None] = print) -> None:
        self.bridge = bridge
        self.secret = secret
        self.host = host
        self.port = int(port)
        self.allowed_hosts = tuple(allowed_hosts)
        self.policy = AccessPolicy.for_bind(host, self.port, allowed_hosts)
        self.rate = rate
        self.clock = clock
        self.log = log
        self.web_dir = web_dir
        self.commands = RateLimiter(command_rate, command_burst)
        self.auth_failures = RateLimiter(auth_failure_rate, 5.0)
        self.clients: set[_Client] = set()
        self.cache: dict[str, str] = {}
        self.loop: asyncio.AbstractEventLoop | None = None
        self.thread: threading.Thread | None = None
        self._runner: web.AppRunner | None = None
        self._ready = threading.Event()
        self._stop: asyncio.Event | None = None
        self._error: BaseException | None = None
        self._inflight: dict[str, asyncio.Task[Outcome]] = {}
        self.frames_sent = 0
        self.decimator = Decimator(rate)
        _forward_errors(log)

    # -- life cycle -------------------------------------------------------------------------

    def start(self, timeout: float = 10.0) -> int:
        """Start listening in a thread; return the bound port (RuntimeError on failure)."""
        self.thread = threading.Thread(target=self._run, name='rehab-ui-http', daemon=True)
        self.thread.start()
        if not self._ready.wait(timeout):
            raise RuntimeError(f'the web server did not start within {timeout:.0f} s')
        if self._error is not None:
            raise RuntimeError(f'cannot listen on {self.host}:{self.port}: {self._error}')
        return self.port

    def stop(self, timeout: float = 5.0) -> None:
        loop, stop = self.loop, self._stop
        if loop is not None and stop is not None and loop.is_running():
            loop.call_soon_threadsafe(stop.set)
        if self.thread is not None:
            self.thread.join(timeout)

    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self.loop = loop
        asyncio.set_event_loop(loop)
        try:
            loop.run_until_complete(self._main())
        except BaseException as exc:  # noqa: BLE001 - reported to start()
            self._error = exc
            self._ready.set()
        finally:
            loop.close()

    async def _main(self) -> None:
        self._stop = asyncio.Event()
        app = self.app()
        self._runner = web.AppRunner(app, access_log=None, handle_signals=False)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port, reuse_address=True)
        await site.start()
        server = getattr(site, '_server', None)
        sockets = getattr(server, 'sockets', None) or []
        if sockets:
            self.port = int(sockets[0].getsockname()[1])
        self.policy = AccessPolicy.for_bind(self.host, self.port, self.allowed_hosts)
        self._ready.set()
        ticker = asyncio.create_task(self._frames())
        try:
            await self._stop.wait()
        finally:
            ticker.cancel()
            for c in list(self.clients):
                await c.ws.close()
            await self._runner.cleanup()

    def app(self) -> web.Application:
        app = web.Application(client_max_size=64 * 1024)
        app.router.add_get('/', self._index)
        app.router.add_get('/patient', self._page('patient.html'))
        app.router.add_get('/console', self._page('console.html'))
        app.router.add_get('/static/{name}', self._static)
        app.router.add_get('/ws', self._ws)
        app.router.add_get('/api/hello', self._hello)
        app.router.add_get('/api/state', self._state)
        app.router.add_get('/api/paths', self._paths)
        app.router.add_post('/api/command/{name}', self._command)
        app.router.add_get('/report', self._report)
        app.middlewares.append(self._guard)
        return app

    # -- pushing to the pages -----------------------------------------------------------------

    def push(self, event: Mapping[str, Any]) -> None:
        """Send ``event`` (a dict with ``type``) to the pages; callable from any thread."""
        loop = self.loop
        if loop is None or loop.is_closed():
            return
        text = json.dumps(event, separators=(',', ':'), allow_nan=False)
        kind = str(event.get('type', ''))
        try:
            loop.call_soon_threadsafe(self._broadcast, kind, text)
        except RuntimeError:
            pass  # loop closing

    def _broadcast(self, kind: str, text: str) -> None:
        if kind in CACHED_EVENTS:
            self.cache[kind] = text
        for c in list(self.clients):
            if c.role == 'console' or kind in PATIENT_EVENTS:
                asyncio.ensure_future(self._send(c, text, drop_if_busy=False))

    async def _send(self, c: _Client, text: str, drop_if_busy: bool) -> None:
        if c.ws.closed:
            return
        if drop_if_busy and c.sending:
            c.dropped += 1
            return
        c.sending = True
        try:
            await asyncio.wait_for(c.ws.send_str(text), timeout=2.0)
        except (ConnectionError, RuntimeError, asyncio.TimeoutError):
            await c.ws.close()
        finally:
            c.sending = False

    async def _frames(self) -> None:
        seq = 0
        while True:
            now = self.clock()
            if not self.decimator.due(now):
                await asyncio.sleep(self.decimator.wait(now))
                continue
            if not self.clients:
                continue
            try:
                fr = self.bridge.frame(seq, now)
            except Exception as exc:  # noqa: BLE001 - one bad frame must not end the stream
                self.log(f'frame failed: {exc}')
                fr = None
            if fr is None:
                continue
            seq += 1
            text = json.dumps(fr, separators=(',', ':'), allow_nan=False)
            self.frames_sent += 1
            for c in list(self.clients):
                asyncio.ensure_future(self._send(c, text, drop_if_busy=True))

    # -- access -----------------------------------------------------------------------------

    @web.middleware
    async def _guard(self, request: web.Request,
                     handler: Callable[[web.Request], Any]) -> web.StreamResponse:
        host = request.headers.get('Host')
        if not self.policy.host_ok(host):
            return _error(403, f'host {host!r} is not one this station answers to')
        origin = request.headers.get('Origin')
        if not self.policy.origin_ok(origin, host):
            if request.path.startswith('/api/command/'):
                self._audit(request, request.match_info.get('name', '?'), {}, 403,
                            'refused', f'origin {origin!r} is not this station')
            return _error(403, f'origin {origin!r} is not this station ({host})')
        response: web.StreamResponse = await handler(request)
        if response.prepared:   # a WebSocket, finished
            return response
        response.headers.setdefault('X-Content-Type-Options', 'nosniff')
        response.headers.setdefault('Referrer-Policy', 'no-referrer')
        response.headers.setdefault('X-Frame-Options', 'DENY')
        if request.path.startswith('/api/'):
            response.headers.setdefault('Cache-Control', 'no-store')
        return response

    # -- pages ------------------------------------------------------------------------------

    async def _index(self, request: web.Request) -> web.StreamResponse:
        return self._file('index.html', 'text/html')

    def _page(self, name: str) -> Callable[[web.Request], Any]:
        async def page(request: web.Request) -> web.StreamResponse:
            return self._file(name, 'text/html')
        return page

    def _file(self, name: str, content_type: str) -> web.StreamResponse:
        path = self.web_dir / name
        if not path.is_file():
            return _error(404, f'{name} is missing from {self.web_dir}')
        resp = web.Response(body=path.read_bytes(), content_type=content_type,
                            charset='utf-8')
        resp.headers['Content-Security-Policy'] = PAGE_CSP
        resp.headers['Cache-Control'] = 'no-cache'
        return resp

    async def _static(self, request: web.Request) -> web.StreamResponse:
        name = request.match_info['name']
        if not _STATIC.match(name):
            return _error(404, 'not found')
        kind = 'application/javascript' if name.endswith('.js') else 'text/css'
        return self._file(name, kind)

    async def _report(self, request: web.Request) -> web.StreamResponse:
        path = self.bridge.report_path()
        if path is None or not path.is_file():
            return _error(404, 'no report yet: it is written when a session ends')
        resp = web.Response(body=path.read_bytes(), content_type='text/html', charset='utf-8')
        resp.headers['Content-Security-Policy'] = REPORT_CSP
        return resp

    # -- API --------------------------------------------------------------------------------

    async def _hello(self, request: web.Request) -> web.StreamResponse:
        return web.json_response(self._hello_doc())

    def _hello_doc(self) -> dict[str, Any]:
        doc = dict(self.bridge.hello())
        doc['type'] = 'hello'
        doc['rate'] = self.decimator.rate
        doc['commands'] = {n: {'secret': s.access is Access.CONTROL,
                               'description': s.description,
                               'args': [a.name for a in s.args]} for n, s in COMMANDS.items()}
        return doc

    async def _state(self, request: web.Request) -> web.StreamResponse:
        fr = self.bridge.frame(-1, self.clock()) or {}
        fr['available'] = _available(self.bridge.station_view())
        return web.json_response(fr)

    async def _paths(self, request: web.Request) -> web.StreamResponse:
        return web.json_response({'paths': self.bridge.saved_paths()})

    async def _command(self, request: web.Request) -> web.StreamResponse:
        name = request.match_info['name']
        client = request.remote or '?'
        args: dict[str, Any] = {}
        try:
            if request.content_type != 'application/json':
                raise CommandError(415, 'commands are JSON: Content-Type: application/json')
            try:
                body = await request.json() if request.can_read_body else {}
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise CommandError(400, f'the body is not JSON: {exc}') from None
            cmd = validate(name, body)
            args = dict(cmd.args)
            if cmd.spec.access is Access.CONTROL:
                self._check_secret(request, client)
                if not self.commands.allow(client, self.clock()):
                    raise CommandError(429, 'too many commands: wait '
                                            f'{self.commands.retry_after(client):.1f} s')
                check_available(cmd, self.bridge.station_view())
        except CommandError as exc:
            self._audit(request, name, args, exc.status, 'refused', exc.message)
            resp = _error(exc.status, exc.message)
            if exc.status == 401:
                resp.headers['WWW-Authenticate'] = 'Bearer realm="rehab-station"'
            return resp
        outcome = await self._execute(cmd)
        self._audit(request, name, args, outcome.status,
                    'done' if outcome.ok else 'failed', outcome.message)
        return web.json_response({'ok': outcome.ok, 'command': name,
                                  'message': outcome.message, **outcome.data},
                                 status=outcome.status)

    def _check_secret(self, request: web.Request, client: str) -> None:
        given = parse_bearer(request.headers.get('Authorization'))
        result = check_secret(self.secret, given)
        if result is SecretCheck.OK:
            return
        if result is SecretCheck.MISSING:
            raise CommandError(401, 'this command needs the station secret '
                                    '(Authorization: Bearer <secret>)')
        if not self.auth_failures.allow(client, self.clock()):
            raise CommandError(429, 'too many wrong secrets from this address; wait '
                                    f'{self.auth_failures.retry_after(client):.0f} s')
        raise CommandError(403, 'wrong station secret')

    async def _execute(self, cmd: Command) -> Outcome:
        if cmd.spec.access is Access.STOP:
            # A second click while a stop is on its way joins it instead of queueing another.
            task = self._inflight.get(cmd.name)
            if task is None or task.done():
                task = asyncio.ensure_future(self.bridge.execute(cmd))
                self._inflight[cmd.name] = task
            return await asyncio.shield(task)
        return await self.bridge.execute(cmd)

    def _audit(self, request: web.Request, name: str, args: Mapping[str, Any], status: int,
               outcome: str, message: str) -> None:
        record = {'time': dt.datetime.now(dt.timezone.utc).isoformat(timespec='milliseconds'),
                  'action': name, 'args': dict(args), 'client': request.remote or '?',
                  'origin': request.headers.get('Origin', ''), 'status': int(status),
                  'outcome': outcome, 'message': message}
        try:
            self.bridge.audit(record)
        except Exception as exc:  # noqa: BLE001 - auditing must not block a command
            self.log(f'audit failed: {exc}')

    # -- state stream ---------------------------------------------------------------------------

    async def _ws(self, request: web.Request) -> web.StreamResponse:
        role = request.query.get('role', 'patient')
        if role not in ('patient', 'console'):
            return _error(400, f'role must be patient or console, got {role!r}')
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=4096)
        await ws.prepare(request)
        client = _Client(ws, role)
        self.clients.add(client)
        try:
            await ws.send_str(json.dumps(self._hello_doc(), allow_nan=False))
            for kind in CACHED_EVENTS:
                text = self.cache.get(kind)
                if text is not None and (role == 'console' or kind in PATIENT_EVENTS):
                    await ws.send_str(text)
            async for msg in ws:   # read-only stream: anything sent is ignored
                if msg.type == WSMsgType.ERROR:
                    break
        finally:
            self.clients.discard(client)
        return ws


class _LogForward(logging.Handler):
    def __init__(self, log: Callable[[str], None]) -> None:
        super().__init__(logging.WARNING)
        self.forward = log

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        if record.exc_info and record.exc_info[1] is not None:
            text += f': {record.exc_info[1]!r}'
        self.forward(f'web server: {text}')


def _forward_errors(log: Callable[[str], None]) -> None:
    """aiohttp's own error log (a failing handler) goes to the node's log."""
    logger = logging.getLogger('aiohttp')
    if not any(isinstance(h, _LogForward) for h in logger.handlers):
        logger.addHandler(_LogForward(log))


def _available(view: StationView) -> dict[str, dict[str, Any]]:
    return {k: {'ok': ok, 'why': why} for k, (ok, why) in availability(view).items()}


def available_block(view: StationView) -> dict[str, dict[str, Any]]:
    """Availability of every command as the pages receive it in frames."""
    return _available(view)


def _error(status: int, message: str) -> web.Response:
    return web.json_response({'ok': False, 'status': status, 'message': message},
                             status=status)
