"""``rehab-station``: one live station (simulator or driver, controller, supervisor,
trajectory, metrics, recorder) plus its patient display and therapist console.

It starts every node process of :func:`rehab_bringup.core.graph.robot_graph` (or, with
``--protocol``, of :func:`~rehab_bringup.core.graph.trial_graph` for one trial of that
protocol), whatever processes that graph is made of, adds ``rehab_ui ui_node``, prints
the two URLs and the station secret, and then watches the supervisor: every session the
console starts and ends (DONE, or an e-stop during it) is written to the station's folder
as ``rehab-session`` writes a trial: ``metrics.json``, ``verdicts.json``, ``report.html``,
``config.yaml``, ``bag/``, ``logs/``. Ctrl-C (or SIGTERM) e-stops a running session,
closes the bag, writes the folder and stops every node.

The folder also holds ``secret`` (mode 0600, the console's password) and ``station.json``
(URLs, port, ROS domain, namespace) for tools.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import json
import math
import os
import secrets
import signal
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from rehab_bringup.core.graph import NodeSpec, flatten_params, robot_graph, trial_graph
from rehab_bringup.core.protocol import (
    Protocol,
    TrialPlan,
    known_robots,
    load_exercises,
    load_protocol,
    load_robots,
)
from rehab_bringup.errors import ConfigError
from rehab_sim.core.pseudonym import check_pseudonym

__all__ = ['AUDIT_TOPIC', 'build_parser', 'main', 'station_graph', 'with_node_params']

#: The console's audit topic (rehab_ui), recorded beside the session topics.
AUDIT_TOPIC = 'ui/audit'
UI_SPEC = ('rehab_ui', 'ui_node', 'ui')
STARTUP_TIMEOUT = 120.0   # s: the ui node listening (a loaded 2-core machine)
CALL_TIMEOUT = 15.0
CATCH_UP_TIMEOUT = 30.0
STATE_NAMES = {0: 'IDLE', 1: 'INITIALIZING', 2: 'READY', 3: 'RUNNING', 4: 'ASSISTING',
               5: 'PAUSED', 6: 'ESTOP', 7: 'DONE', 8: 'FAULT'}
IN_SESSION = (3, 4, 5)
SESSION_ENDS = (6, 7, 8)


# ------------------------------------------------------------------------------------------
# The graph, consumed generically
# ------------------------------------------------------------------------------------------

def node_names(spec: NodeSpec) -> list[str]:
    """The ROS node names one process spec holds."""
    return list(spec.nodes) if spec.nodes else [spec.name]


def with_node_params(specs: Sequence[NodeSpec], node: str, updates: Mapping[str, Any]
                     ) -> list[NodeSpec]:
    """``specs`` with ``updates`` merged into the parameters of node ``node``, wherever it
    lives (its own process, or one node of a multi-node process). KeyError if no process
    holds it."""
    out: list[NodeSpec] = []
    found = False
    for s in specs:
        if s.nodes and node in s.nodes:
            nodes = {k: dict(v) for k, v in s.nodes.items()}
            nodes[node].update(updates)
            s = dataclasses.replace(s, nodes=nodes)
            found = True
        elif not s.nodes and s.name == node:
            s = dataclasses.replace(s, parameters={**dict(s.parameters), **dict(updates)})
            found = True
        out.append(s)
    if not found:
        raise KeyError(f'no process of the graph holds a node named {node!r} (nodes: '
                       f'{sorted(n for s in specs for n in node_names(s))})')
    return out


def node_params(specs: Sequence[NodeSpec], node: str) -> dict[str, Any]:
    for s in specs:
        if s.nodes and node in s.nodes:
            return dict(s.nodes[node])
        if not s.nodes and s.name == node:
            return dict(s.parameters)
    return {}


def _recorder_node(specs: Sequence[NodeSpec]) -> str | None:
    """The node that records (a ``recorder`` role, or the node with ``output`` + ``topics``)."""
    for s in specs:
        if s.role == 'recorder' and not s.nodes:
            return s.name
    for s in specs:
        for name in node_names(s):
            p = node_params([s], name)
            if 'output' in p and 'topics' in p:
                return name
    return None


def station_graph(specs: Sequence[NodeSpec], *, bag_dir: Path, ui_params: Mapping[str, Any],
                  trajectory: Mapping[str, Any] | None = None) -> list[NodeSpec]:
    """The station: ``specs`` as given, the recorder writing ``bag_dir`` with the audit
    topic, the trajectory overrides, and the ui node last."""
    out = list(specs)
    rec = _recorder_node(out)
    if rec is not None:
        topics = list(node_params(out, rec).get('topics') or [])
        if AUDIT_TOPIC not in topics:
            topics.append(AUDIT_TOPIC)
        out = with_node_params(out, rec, {'output': str(bag_dir), 'topics': topics})
    if trajectory:
        out = with_node_params(out, 'trajectory', trajectory)
    package, executable, name = UI_SPEC
    out.append(NodeSpec('ui', package, executable, name, dict(ui_params)))
    return out


def parse_params(items: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``['trajectory.kind=min_jerk', 'trajectory.end=[0.5]']`` -> node -> parameters."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, text = item.partition('=')
        node, dot, name = key.partition('.')
        if not (sep and dot and node and name):
            raise ConfigError(f'--param {item!r}: expected NODE.NAME=VALUE')
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError(f'--param {item!r}: the value is not YAML: {exc}') from None
        if isinstance(value, list) and value and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            value = [float(v) for v in value]
        out.setdefault(node, {})[name] = value
    return out


def exercise_params(name: str, speed: float | None) -> dict[str, Any]:
    """Trajectory parameters of a named exercise (config/exercises.yaml) or ``taught``
    (way-points taught in the console). ConfigError for an unknown name."""
    if name == 'taught':
        params: dict[str, Any] = {'kind': 'waypoints'}
    else:
        _src, exercises = load_exercises()
        if name not in exercises:
            raise ConfigError(f'exercise {name!r} unknown; valid: taught, '
                              f'{", ".join(sorted(exercises))}')
        entry = exercises[name]
        params = {'kind': entry['kind']}
        flatten_params('', entry.get('params') or {}, params)
    if speed is not None:
        params['speed'] = float(speed)
    return params


# ------------------------------------------------------------------------------------------
# Command line
# ------------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='rehab-station', formatter_class=argparse.RawDescriptionHelpFormatter,
        description='Start one live station of a robot with its patient display and '
                    'therapist console (rehab_ui), and print their URLs and the secret.',
        epilog=('Examples:\n'
                '  rehab-station elbow                         # real time, port 8080\n'
                '  rehab-station lowerlimb --exercise taught --speed 0.2 --lockstep\n'
                '  rehab-station elbow --protocol elbow-follow --short --lockstep --port 0\n'
                'Ctrl-C e-stops a running session, closes the bag and stops every node.'))
    p.add_argument('robot', help=f'robot id: {", ".join(known_robots())}')
    p.add_argument('--patient', metavar='PROFILE', help='virtual patient profile of the '
                   "simulator (default: moderate, or the protocol's)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument('--realtime', action='store_true', help='pace the simulator on the '
                      'wall clock, as a driver is (the default)')
    mode.add_argument('--lockstep', action='store_true', help='lock-step sim time '
                      '(deterministic; runs as fast as the loop answers)')
    p.add_argument('--port', type=int, default=8080, metavar='N', help='HTTP port of the '
                   'pages (default 8080; 0 = any free port)')
    p.add_argument('--host', default='127.0.0.1', help='address to listen on (default '
                   '127.0.0.1; 0.0.0.0 opens the station to the lab network)')
    p.add_argument('--allow-host', action='append', default=[], metavar='NAME',
                   help='a host name the pages may be opened with besides loopback '
                        '(repeat; needed with --host 0.0.0.0)')
    p.add_argument('--protocol', metavar='ID', help='run one trial of this protocol (its '
                   'controller, trajectory, patient and metrics) instead of the robot default')
    p.add_argument('--trial', type=int, default=0, metavar='N', help='which trial of '
                   '--protocol (default 0)')
    p.add_argument('--short', action='store_true', help="the protocol's short variant")
    p.add_argument('--exercise', metavar='NAME', help='trajectory preset of '
                   "config/exercises.yaml, or 'taught' for way-points taught in the console")
    p.add_argument('--speed', type=float, metavar='V', help='way-point speed, rad/s | m/s '
                   '(taught paths)')
    p.add_argument('--param', action='append', default=[], metavar='NODE.NAME=VALUE',
                   help='set one parameter of one node of the graph (VALUE in YAML), e.g. '
                        'trajectory.kind=min_jerk; repeat')
    p.add_argument('--rate', type=float, default=30.0, help='page updates per second (1-60)')
    p.add_argument('--secret-file', metavar='FILE', help='read the station secret from FILE '
                   '(default: a new random secret in <folder>/secret)')
    p.add_argument('--out', default='sessions', metavar='DIR', help='parent folder of the '
                   'station folder (default ./sessions)')
    p.add_argument('--domain-id', type=int, metavar='N', help='ROS_DOMAIN_ID (default: a '
                   'free one, file-locked)')
    p.add_argument('--namespace', default='', metavar='NS', help='ROS namespace of the station')
    p.add_argument('--subject', default='', metavar='ID', help="the subject's pseudonym the "
                   "console starts sessions with (default: the protocol trial's subject, else "
                   '<patient>-s00, the simulated subject)')
    return p


def _stamp() -> str:
    return dt.datetime.now(dt.timezone.utc).strftime('%Y%m%dT%H%M%SZ')


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    robots = known_robots()
    if args.robot not in robots:
        print(f'rehab-station: unknown robot {args.robot!r}; valid: {", ".join(robots)}',
              file=sys.stderr)
        return 2
    if not 0 <= args.port <= 65535:
        print('rehab-station: --port must be in 0..65535', file=sys.stderr)
        return 2
    if args.speed is not None and not (0.0 < args.speed <= 10.0 and math.isfinite(args.speed)):
        print('rehab-station: --speed must be in (0, 10] rad/s | m/s', file=sys.stderr)
        return 2
    os.umask(0o077)   # session folders, bags and logs are about a person: owner-only
    if args.domain_id is not None and not 0 <= args.domain_id <= 101:
        print('rehab-station: --domain-id must be in 0..101', file=sys.stderr)
        return 2
    lockstep = bool(args.lockstep)
    try:
        protocol, trial = _protocol(args)
        parse_params(args.param)
        trajectory = exercise_params(args.exercise, args.speed) if args.exercise else (
            {'speed': float(args.speed)} if args.speed is not None else None)
    except ConfigError as exc:
        print(f'rehab-station: invalid configuration: {exc}', file=sys.stderr)
        return 2
    subject = args.subject or (trial.subject if trial is not None else
                               f'{args.patient or "moderate"}-s00')
    try:
        check_pseudonym(subject)
    except ValueError as exc:
        print(f'rehab-station: --subject: {exc}', file=sys.stderr)
        return 2
    args.subject = subject
    label = trial.label if trial is not None else 'station'
    folder = Path(args.out).resolve() / (
        f'{_stamp()}-station-{args.robot}' + (f'-{protocol.id}' if protocol else ''))
    n = 1
    while folder.exists():
        folder = folder.with_name(f'{folder.name}-{n}')
        n += 1
    (folder / 'bag').mkdir(parents=True)
    return Station(args, folder, label, lockstep, protocol, trial, trajectory).run()


def _protocol(args: argparse.Namespace) -> tuple[Protocol | None, TrialPlan | None]:
    if not args.protocol:
        return None, None
    protocol = load_protocol(args.protocol, short=args.short, patient=args.patient)
    if str(protocol.data['robot']) != args.robot:
        raise ConfigError(f'protocol {protocol.id} runs robot {protocol.data["robot"]}, '
                          f'not {args.robot}')
    if not 0 <= args.trial < len(protocol.trials):
        raise ConfigError(f'protocol {protocol.id} has trials 0..{len(protocol.trials) - 1}, '
                          f'not {args.trial}')
    return protocol, protocol.trials[args.trial]


class Station:
    """One running station: its processes, its folder and the watch of its sessions."""

    def __init__(self, args: argparse.Namespace, folder: Path, label: str, lockstep: bool,
                 protocol: Protocol | None, trial: TrialPlan | None,
                 trajectory: Mapping[str, Any] | None) -> None:
        self.args = args
        self.folder = folder
        self.label = label
        self.lockstep = lockstep
        self.protocol = protocol
        self.trial = trial
        self.trajectory = trajectory
        ns = args.namespace.strip()
        self.namespace = ('/' + ns.lstrip('/')) if ns else ''
        self.results: list[dict[str, Any]] = []
        self.client: Any = None
        self.group: Any = None
        self.session_open: dict[str, Any] | None = None

    # -- set-up -------------------------------------------------------------------------------

    def _secret_file(self) -> Path:
        if self.args.secret_file:
            return Path(self.args.secret_file).expanduser().resolve()
        path = self.folder / 'secret'
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, 'w', encoding='utf-8') as fh:
            fh.write(secrets.token_urlsafe(18) + '\n')
        return path

    def specs(self, secret_file: Path, port_file: Path) -> list[NodeSpec]:
        a = self.args
        bag = self.folder / 'bag' / self.label
        if self.protocol is not None and self.trial is not None:
            base = trial_graph(self.trial, lockstep=self.lockstep, bag_dir=str(bag),
                               session_id=self.folder.name, protocol_id=self.protocol.id,
                               robot_config=self.protocol.robot)
        else:
            base = robot_graph(a.robot, load_robots(), lockstep=self.lockstep,
                               patient=a.patient or 'moderate')
        ui = {'use_sim_time': self.lockstep, 'robot': a.robot, 'host': a.host,
              'port': int(a.port), 'port_file': str(port_file), 'rate': float(a.rate),
              'secret_file': str(secret_file), 'session_dir': str(self.folder),
              'path_dir': str(self.folder / 'paths'), 'subject_id': a.subject}
        if a.allow_host:
            ui['allowed_hosts'] = list(a.allow_host)
        specs = station_graph(base, bag_dir=bag, ui_params=ui, trajectory=self.trajectory)
        for node, values in parse_params(a.param).items():
            specs = with_node_params(specs, node, values)
        return specs

    def run(self) -> int:
        from rehab_bringup.process import DomainLease, ProcessGroup

        try:
            lease = DomainLease(self.args.domain_id)
        except RuntimeError as exc:
            print(f'rehab-station: {exc}', file=sys.stderr)
            return 2
        secret_file = self._secret_file()
        port_file = self.folder / 'ui.port'
        try:
            specs = self.specs(secret_file, port_file)
        except (ConfigError, KeyError) as exc:
            lease.release()
            print(f'rehab-station: {exc}', file=sys.stderr)
            return 2
        self._write_config(specs, lease.domain_id)
        old_term = signal.signal(signal.SIGTERM, _raise_interrupt)
        signal.signal(signal.SIGINT, _raise_interrupt)
        code = 0
        try:
            self.group = ProcessGroup(lease.domain_id, self.folder / 'logs', str(self.folder),
                                      self.namespace)
            for spec in specs:
                self.group.start(spec)
            port = self._wait_port(port_file)
            self._announce(port, lease.domain_id, secret_file)
            from rehab_bringup.client import GraphClient
            self.client = GraphClient(lease.domain_id, self.namespace)
            self._watch()
        except KeyboardInterrupt:
            print('rehab-station: stopping (e-stop if a session runs, closing the bag)',
                  flush=True)
        except RuntimeError as exc:
            print(f'rehab-station: {exc}', file=sys.stderr, flush=True)
            code = 1
        finally:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
            try:
                self._shutdown()
            finally:
                lease.release()
                signal.signal(signal.SIGINT, signal.default_int_handler)
                signal.signal(signal.SIGTERM, old_term)
        print(self.folder, flush=True)
        return code

    def _write_config(self, specs: Sequence[NodeSpec], domain_id: int) -> None:
        a = self.args
        doc = {'station': a.robot, 'protocol': self.protocol.id if self.protocol else None,
               'trial': self.trial.label if self.trial else None,
               'command': ' '.join(sys.argv),
               'options': {'realtime': not self.lockstep, 'domain_id': domain_id,
                           'namespace': self.namespace, 'patient': a.patient,
                           'exercise': a.exercise, 'speed': a.speed, 'port': a.port,
                           'host': a.host},
               'graph': [s.as_dict() for s in specs]}
        if self.protocol is not None:
            doc['configuration'] = json.loads(json.dumps(dict(self.protocol.data),
                                                         default=str))
        (self.folder / 'config.yaml').write_text(yaml.safe_dump(doc, sort_keys=False,
                                                                width=100))

    def _wait_port(self, port_file: Path) -> int:
        deadline = time.monotonic() + STARTUP_TIMEOUT
        while time.monotonic() < deadline:
            self._check_alive()
            try:
                text = port_file.read_text().strip()
                if text:
                    return int(text)
            except (OSError, ValueError):
                pass
            time.sleep(0.1)   # polling a file another process writes; bounded above
        raise RuntimeError(f'the ui node did not start listening within {STARTUP_TIMEOUT:.0f} '
                           f's (log: {self.folder / "logs" / "ui.log"})')

    def _announce(self, port: int, domain_id: int, secret_file: Path) -> None:
        a = self.args
        shown = a.host if a.host not in ('0.0.0.0', '::') else '127.0.0.1'
        base = f'http://{shown}:{port}'
        secret = secret_file.read_text(encoding='utf-8').strip()
        info = {'patient': f'{base}/patient', 'console': f'{base}/console', 'port': port,
                'domain_id': domain_id, 'namespace': self.namespace,
                'secret_file': str(secret_file), 'folder': str(self.folder),
                'mode': 'lock-step' if self.lockstep else 'real-time'}
        (self.folder / 'station.json').write_text(json.dumps(info, indent=2))
        print(f'rehab-station: {a.robot} on ROS domain {domain_id}'
              f'{" namespace " + self.namespace if self.namespace else ""} '
              f'({info["mode"]}) -> {self.folder}', flush=True)
        print(f'  patient display   {info["patient"]}', flush=True)
        print(f'  therapist console {info["console"]}', flush=True)
        print(f'  station secret    {secret}   (in {secret_file})', flush=True)
        print('  Ctrl-C stops the station: e-stop if a session runs, bag closed, nodes '
              'stopped', flush=True)

    def _check_alive(self) -> None:
        dead = self.group.dead() if self.group is not None else []
        if dead:
            p = dead[0]
            raise RuntimeError(f'node {p.name} ({p.spec.package} {p.spec.executable}) exited '
                               f'with code {p.popen.returncode}; log {p.log_path}:\n'
                               f'{p.tail(15)}')

    # -- sessions -----------------------------------------------------------------------------

    def _watch(self) -> None:
        c = self.client
        w = c.watch
        last = -1
        while True:
            self._check_alive()
            c.spin_once(0.1)
            state = w.supervisor_state
            if state == last:
                continue
            if state in IN_SESSION and self.session_open is None:
                self.session_open = {'start_wall': time.monotonic(), 'start_sim': w.sim_time,
                                     'states': []}
            if self.session_open is not None:
                self.session_open['states'].append(STATE_NAMES.get(state, str(state)))
            if state in SESSION_ENDS and self.session_open is not None:
                reason = w.supervisor_reason
                self._finish(('done' if state == 7 else 'failed'), reason)
            last = state

    def _finish(self, status: str, reason: str) -> None:
        """A session ended: the summary once caught up, then the folder's files."""
        session = self.session_open or {}
        self.session_open = None
        end = self.client.watch.sim_time
        summary = self._summary(end)
        self._record(status, reason, summary, session)

    def _summary(self, end: float) -> dict[str, Any] | None:
        c = self.client
        name = c.find_service('metrics', 'summary')
        if not name:
            return None
        deadline = time.monotonic() + CATCH_UP_TIMEOUT
        while True:
            try:
                summary: dict[str, Any] = c.summary(name, timeout=CALL_TIMEOUT)
            except TimeoutError:
                return None
            newest = (summary.get('input') or {}).get('newest') or {}
            reached = [v for v in (newest.get('robot_state'), newest.get('target'))
                       if isinstance(v, (int, float))]
            if math.isnan(end) or (len(reached) == 2 and end - min(reached) <= 1e-9):
                return summary
            if time.monotonic() > deadline:
                summary['_catch_up'] = {'caught_up': False, 'behind': end - min(reached)
                                        if reached else None}
                return summary
            stop = time.monotonic() + 0.2
            while time.monotonic() < stop:
                c.spin_once(0.05)

    def _record(self, status: str, reason: str, summary: dict[str, Any] | None,
                session: Mapping[str, Any]) -> None:
        from rehab_bringup.core.results import trial_metrics

        t = self.trial
        index = len(self.results)
        entry: dict[str, Any] = {
            'index': t.index if t is not None and index == 0 else index,
            'label': self.label if index == 0 else f'{self.label}-{index}',
            'condition': t.condition if t is not None else 'console',
            'vars': dict(t.variables) if t is not None else {},
            'subject': t.subject if t is not None else self.args.subject,
            'patient_seed': t.patient_seed if t is not None else 0,
            'repetition': t.repetition if t is not None else 0,
            'patient_subject': t.population_subject if t is not None else -1,
            'subject_traits': t.subject_traits() if t is not None else {},
            'bag': str(Path('bag') / self.label), 'status': status, 'end_reason': reason,
            'states': list(session.get('states', [])),
            'wall_time': time.monotonic() - float(session.get('start_wall', time.monotonic())),
            'metrics': trial_metrics(summary) if summary else {},
        }
        if summary is not None:
            entry['summary'] = summary
        if status != 'done':
            entry['error'] = reason
        self.results.append(entry)
        self._write_outputs()
        print(f'rehab-station: session {index + 1} {status} ({reason}); '
              f'{self.folder / "report.html"}', flush=True)

    def _write_outputs(self) -> None:
        from rehab_bringup.session import _jsonable, evaluate_verdicts, write_report

        verdicts = evaluate_verdicts(self.protocol, self.results) if self.protocol else []
        doc = {'protocol': self.protocol.id if self.protocol else 'station',
               'title': self.protocol.title if self.protocol else f'{self.args.robot} station',
               'seed': self.protocol.seed if self.protocol else {},
               'short': bool(self.args.short), 'station': True,
               'trials': [_jsonable(dict(r)) for r in self.results]}
        (self.folder / 'metrics.json').write_text(json.dumps(_jsonable(doc), indent=2))
        (self.folder / 'verdicts.json').write_text(
            json.dumps([v.to_json() for v in verdicts], indent=2))
        title = f'{doc["protocol"]}: {doc["title"]} ({self.folder.name})'
        try:
            write_report(self.folder, self.results, verdicts, title)
        except Exception as exc:  # noqa: BLE001 - a report problem must not lose the session
            import html
            (self.folder / 'report.html').write_text(
                f'<!doctype html><meta charset="utf-8"><title>{html.escape(title)}</title>'
                f'<h1>{html.escape(title)}</h1><p>report failed: {html.escape(str(exc))}</p>'
                f'<pre>{html.escape(json.dumps(_jsonable(doc), indent=1))}</pre>')

    # -- stopping -----------------------------------------------------------------------------

    def _shutdown(self) -> None:
        from std_srvs.srv import Trigger

        c = self.client
        if c is not None:
            try:
                if c.watch.supervisor_state in IN_SESSION:
                    name = c.find_service('supervisor', 'estop')
                    if name:
                        c.call(Trigger, name, timeout=3.0)
                    if self.session_open is not None:
                        self._finish('aborted', 'station stopped (Ctrl-C): e-stop')
                rec = c.find_service('recorder', 'stop')
                if rec:
                    res = c.call(Trigger, rec, timeout=CALL_TIMEOUT)
                    print(f'rehab-station: {res.message}', flush=True)
            except Exception as exc:  # noqa: BLE001 - best effort; the nodes are stopped next
                print(f'rehab-station: while stopping: {exc}', file=sys.stderr, flush=True)
            finally:
                c.close()
                self.client = None
        if self.group is not None:
            codes = self.group.stop()
            bad = {k: v for k, v in codes.items() if v not in (0, None)}
            if bad:
                print(f'rehab-station: exit codes {bad}', file=sys.stderr, flush=True)
            self.group = None


if __name__ == '__main__':
    sys.exit(main())
