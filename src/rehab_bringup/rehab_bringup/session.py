"""``rehab-session``: run a therapy protocol on the multi-process ROS graph.

For every trial (condition x subject x repetition) it starts the graph (one process per
node, on its own ROS domain, lock-step by default), drives the supervisor through the
session, waits (bounded) for the end of the exercise, collects the metrics summary and
stops every node. The session folder ``<out>/<UTC timestamp>-<protocol>/`` then holds
``bag/<trial>/`` (one rosbag2 MCAP directory per trial), ``metrics.json``, ``report.html``,
``config.yaml`` (the exact configuration used), ``verdicts.json`` and ``logs/``; its path is
the last line printed. Exit status: 0 all verdicts pass, 1 a verdict failed or a trial did
not run, 2 bad configuration or arguments, 130 interrupted (Ctrl-C / SIGTERM).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

import yaml

from rehab_bringup.core import assertions
from rehab_bringup.core.graph import DRIVERS, SHAPES, NodeSpec, default_shape, trial_graph
from rehab_bringup.core.protocol import (
    MODE_NAMES,
    Protocol,
    TrialPlan,
    list_protocols,
    load_protocol,
)
from rehab_bringup.core.results import trial_metrics
from rehab_bringup.errors import ConfigError, SessionAborted, SessionError

STATE_NAMES = {0: 'IDLE', 1: 'INITIALIZING', 2: 'READY', 3: 'RUNNING', 4: 'ASSISTING',
               5: 'PAUSED', 6: 'ESTOP', 7: 'DONE', 8: 'FAULT'}
STATE_READY, STATE_RUNNING, STATE_ASSISTING, STATE_ESTOP, STATE_DONE, STATE_FAULT = (
    2, 3, 4, 6, 7, 8)

STARTUP_TIMEOUT = 180.0     # s: every node up, discovered and its services listed (loaded CI)
READY_TIMEOUT = 60.0        # s: supervisor READY once the robot state flows
CALL_TIMEOUT = 15.0         # s: one service answer
CLOCK_STALL_TIMEOUT = 30.0  # s of wall time without the sim clock advancing
CATCH_UP_TIMEOUT = 30.0    # s: the metrics node's input reaching the end of the trial
DEFAULT_JOBS = 2 if (os.cpu_count() or 1) >= 2 else 1


# ------------------------------------------------------------------------------------------
# Progress
# ------------------------------------------------------------------------------------------

class Progress:
    """A one-line text progress bar on stderr (one line per 10 % when not a terminal)."""

    def __init__(self, stream: TextIO = sys.stderr, enabled: bool = True) -> None:
        self.stream = stream
        self.enabled = enabled
        self.tty = stream.isatty()
        self._last_step = -1
        self._last_len = 0

    def update(self, trial: int, total: int, label: str, frac: float, sim: float,
               duration: float, wall: float) -> None:
        if not self.enabled:
            return
        frac = min(max(frac, 0.0), 1.0)
        overall = (trial + frac) / max(total, 1)
        width = 24
        filled = int(round(overall * width))
        bar = '#' * filled + '-' * (width - filled)
        text = (f'[{bar}] {overall * 100:5.1f}%  trial {trial + 1}/{total} {label}  '
                f'sim {sim:6.1f}/{duration:.1f} s  wall {wall:5.1f} s')
        if self.tty:
            pad = max(0, self._last_len - len(text))
            self.stream.write('\r' + text + ' ' * pad)
            self._last_len = len(text)
            self.stream.flush()
        else:
            step = int(overall * 10)
            if step != self._last_step:
                self._last_step = step
                self.stream.write(text + '\n')
                self.stream.flush()

    def message(self, text: str) -> None:
        if self.tty and self._last_len:
            self.stream.write('\r' + ' ' * self._last_len + '\r')
            self._last_len = 0
        self.stream.write(text + '\n')
        self.stream.flush()

    def done(self) -> None:
        if self.tty and self._last_len:
            self.stream.write('\n')
            self._last_len = 0
            self.stream.flush()


# ------------------------------------------------------------------------------------------
# Helpers
# ------------------------------------------------------------------------------------------

def _jsonable(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def _utc_stamp() -> str:
    return dt.datetime.now(dt.timezone.utc).strftime('%Y%m%dT%H%M%SZ')


# ------------------------------------------------------------------------------------------
# One trial
# ------------------------------------------------------------------------------------------

class _RestartTrial(Exception):
    """The graph failed before the exercise started: start it again."""


MAX_STARTS = 3


class Runner:
    """Runs the trials of one protocol in one session folder."""

    records: str | None = None   # records store URL (rehab_records, issue 19); None: off
    carry = False   # start each controller from the subject's stored adaptation state

    def __init__(self, protocol: Protocol, session_dir: Path, *, domain_id: int,
                 namespace: str, lockstep: bool, progress: Progress,
                 abort: threading.Event | None = None,
                 results: list[dict[str, Any]] | None = None,
                 shape: str | None = None, driver: str = 'sim') -> None:
        self.protocol = protocol
        self.dir = session_dir
        self.domain_id = domain_id
        self.namespace = namespace
        self.lockstep = lockstep
        self.driver = driver
        self.shape = ('nodes' if driver != 'sim' else
                      default_shape(lockstep) if shape is None else shape)
        self.progress = progress
        self.session_id = session_dir.name
        self.client: Any = None
        self.group: Any = None
        self.results: list[dict[str, Any]] = results if results is not None else []
        self.pre_start_resets: list[str] = []
        self.abort = abort or threading.Event()

    # -- life cycle -------------------------------------------------------------------------
    def open(self) -> None:
        from rehab_bringup.client import GraphClient

        self.client = GraphClient(self.domain_id, self.namespace)

    def _reopen_client(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None
        self.open()

    def close(self) -> None:
        if self.group is not None:
            self.group.stop()
            self.group = None
        if self.client is not None:
            self.client.close()
            self.client = None

    def graph(self, trial: TrialPlan) -> list[NodeSpec]:
        return trial_graph(trial, lockstep=self.lockstep,
                           bag_dir=str(self.dir / 'bag' / trial.label),
                           session_id=self.session_id, protocol_id=self.protocol.id,
                           robot_config=self.protocol.robot, shape=self.shape,
                           driver=self.driver,
                           can_channel=f'session-{self.domain_id}-{trial.index}')

    def run_all(self) -> None:
        for trial in self.protocol.trials:
            self.results.append(self.run_trial(trial))

    def run_queue(self, queue: list[TrialPlan], lock: threading.Lock) -> None:
        """Worker thread: take trials from the shared queue until it is empty."""
        try:
            self.open()
            while not self.abort.is_set():
                with lock:
                    if not queue:
                        return
                    trial = queue.pop(0)
                self.results.append(self.run_trial(trial))
        except (SessionAborted, KeyboardInterrupt):
            self.abort.set()
        finally:
            self.close()

    def _check_alive(self) -> None:
        if self.abort.is_set():   # another worker's thread was told to stop (Ctrl-C)
            raise KeyboardInterrupt
        dead = self.group.dead() if self.group is not None else []
        if dead:
            p = dead[0]
            raise SessionError(f'node {p.name} ({p.spec.package} {p.spec.executable}) exited '
                               f'with code {p.popen.returncode}; log {p.log_path}:\n'
                               f'{p.tail(15)}')

    def run_trial(self, trial: TrialPlan) -> dict[str, Any]:
        from rehab_bringup.process import ProcessGroup

        t0 = time.monotonic()
        result: dict[str, Any] = {
            'index': trial.index, 'label': trial.label, 'condition': trial.condition,
            'vars': dict(trial.variables), 'subject': trial.subject,
            'patient_seed': trial.patient_seed, 'repetition': trial.repetition,
            'patient_subject': trial.population_subject,
            'subject_traits': trial.subject_traits(),
            'bag': str(Path('bag') / trial.label), 'status': 'running', 'metrics': {},
        }
        specs = self.graph(trial)
        # issue 19: the controller loads the subject's last adaptation state (state_file)
        from rehab_records.runner import carry_adaptation
        specs = carry_adaptation(specs, trial.subject, trial.label, self.dir, self.records,
                                 self.progress.message, load=self.carry)
        self.pre_start_resets = []
        result['pre_start_resets'] = self.pre_start_resets
        try:
            for attempt in range(MAX_STARTS):
                # A fresh participant per graph: the runner's view of the domain then holds
                # no entries of earlier trials' nodes (seen: 180 s without discovering a
                # READY supervisor's start_session, three graphs in a row, one worker).
                self._reopen_client()
                self.group = ProcessGroup(
                    self.domain_id, self.dir / 'logs' / (trial.label + (
                        f'-attempt{attempt + 1}' if attempt else '')),
                    str(self.dir), self.namespace)
                try:
                    for spec in specs:
                        self.group.start(spec)
                    summary, watch = self._drive(trial, specs, t0)
                    break
                except _RestartTrial as exc:
                    self.pre_start_resets.append(str(exc))
                    self.progress.message(f'  {trial.label}: {exc}; restarting the graph')
                    self.group.stop()
                    self.group = None
                    if attempt + 1 == MAX_STARTS:
                        raise SessionError(f'{exc} ({MAX_STARTS} attempts)') from None
                    bag = self.dir / 'bag' / trial.label
                    if bag.exists():
                        import shutil
                        shutil.rmtree(bag)
            result['summary'] = summary
            metrics = trial_metrics(summary)
            metrics.setdefault('assistance_count', float(watch.assistance_count))
            for k, v in watch.controller_parameters.items():
                metrics[f'controller.{k}'] = v
            metrics['runner.sim_time'] = float(watch.elapsed)
            metrics['runner.assistance_count'] = float(watch.assistance_count)
            result['metrics'] = metrics
            result['status'] = 'done'
            result['end_reason'] = watch.end_reason
            result['sim_time'] = watch.elapsed
            result['start_sim_time'] = watch.start_sim_time
        except SessionError as exc:
            result['status'] = 'failed'
            result['error'] = str(exc)
            self.progress.message(f'trial {trial.label} failed: {exc}')
        except KeyboardInterrupt:
            result['status'] = 'aborted'
            self._abort()
            result['wall_time'] = time.monotonic() - t0
            self.results.append(result)
            raise SessionAborted('interrupted') from None
        finally:
            if self.group is not None:
                codes = self.group.stop()
                result['exit_codes'] = codes
                self.group = None
        result['wall_time'] = time.monotonic() - t0
        return result

    def _abort(self) -> None:
        """Ctrl-C: e-stop the supervisor, close the bag, then the caller reaps the nodes."""
        from std_srvs.srv import Trigger

        self.progress.message('interrupted: e-stop, closing the bag, stopping the nodes')
        if self.client is None:
            return
        for node, suffix in (('supervisor', 'estop'), ('recorder', 'stop')):
            try:
                name = self.client.find_service(node, suffix)
                if name:
                    self.client.call(Trigger, name, timeout=3.0)
            except (TimeoutError, Exception) as exc:  # noqa: BLE001 - best effort on abort
                self.progress.message(f'  {node} {suffix}: {exc}')

    def _drive(self, trial: TrialPlan, specs: Sequence[NodeSpec], t0: float
               ) -> tuple[dict[str, Any], Any]:
        from std_srvs.srv import Trigger

        from rehab_interfaces.srv import StartSession

        c = self.client
        check = self._check_alive
        c.reset_watch()
        names = {name for s in specs for name in (s.nodes or [s.name])}
        started = False
        try:
            c.spin_until(lambda: names <= c.node_names(), STARTUP_TIMEOUT,
                         f'nodes {sorted(names)} to appear', check)
            start_srv = c.wait_service('supervisor', 'start_session', STARTUP_TIMEOUT, check)
            summary_srv = c.wait_service('metrics', 'summary', STARTUP_TIMEOUT, check)
            stop_srv = c.find_service('supervisor', 'stop_session')
            if 'recorder' in names:
                rec_ns = c.namespace or '/'
                c.spin_until(lambda: any(
                    i.node_name == 'recorder' and i.node_namespace == rec_ns
                    for i in c.node.get_subscriptions_info_by_topic(c.resolve('robot_state'))),
                    STARTUP_TIMEOUT, 'the recorder to subscribe to robot_state', check)
            # Discover the start_session server before READY: the idle ticks between READY
            # and the start (scheduled disturbances count from the simulator's tick 0) stay
            # as few as possible.
            c.call_ready(StartSession, start_srv, CALL_TIMEOUT, check)
            self._wait_ready(trial, 'the supervisor to be READY')
            req = StartSession.Request()
            req.session_id = self.session_id
            req.protocol = self.protocol.id
            req.subject_id = trial.subject
            req.mode = int(MODE_NAMES[str(trial.config['mode'])])
            req.trial = int(trial.index)
            deadline = time.monotonic() + READY_TIMEOUT
            while True:  # the supervisor may still be initialising: retry until READY
                res = c.call(StartSession, start_srv, req, CALL_TIMEOUT, check)
                if res.success:
                    started = True
                    break
                if time.monotonic() > deadline:
                    raise SessionError(f'supervisor refused start_session: {res.message}')
                end = time.monotonic() + 0.5
                while time.monotonic() < end:
                    c.spin_once(0.05)
            c.watch.start_sim_time = c.watch.sim_time
            if math.isnan(c.watch.start_sim_time):
                c.watch.start_sim_time = 0.0
            self._wait_end(trial, t0)
            if stop_srv:
                try:
                    c.call(Trigger, stop_srv, timeout=CALL_TIMEOUT, check=check)
                except TimeoutError as exc:
                    self.progress.message(f'  stop_session: {exc}')
            summary = self._caught_up_summary(summary_srv, c.watch.sim_time, check)
            rec_stop = c.find_service('recorder', 'stop')
            if rec_stop:
                try:
                    c.call(Trigger, rec_stop, timeout=CALL_TIMEOUT, check=check)
                except TimeoutError as exc:
                    self.progress.message(f'  recorder stop: {exc}')
        except TimeoutError as exc:
            if not started:
                # Nothing of the exercise ran yet (seen: a runner that never discovered the
                # supervisor's start_session in 180 s): a fresh graph is worth a try.
                raise _RestartTrial(f'{exc}{self._log_hint()}') from exc
            raise SessionError(f'{exc}{self._log_hint()}') from exc
        return summary, c.watch

    def _wait_ready(self, trial: TrialPlan, what: str) -> None:
        """Wait for READY. An e-stop latched before the exercise started (a node slow to come
        up on a loaded machine, a robot that moved while idle) restarts the trial's graph:
        the supervisor's ``reset`` is not used because the simulator offers a ``reset``
        service of the same name, which would rewind the clock under the metrics node."""
        c = self.client
        c.spin_until(lambda: c.watch.supervisor_state in (STATE_READY, STATE_ESTOP,
                                                          STATE_FAULT),
                     READY_TIMEOUT, what, self._check_alive)
        if c.watch.supervisor_state != STATE_READY:
            raise _RestartTrial(f'supervisor {STATE_NAMES[c.watch.supervisor_state]} before '
                                f'the start: {c.watch.supervisor_reason}')

    def _log_hint(self) -> str:
        if self.group is None:
            return ''
        return f' (node logs in {self.group.log_dir})'

    def _caught_up_summary(self, srv: str, end: float,
                           check: Callable[[], None]) -> dict[str, Any]:
        """The metrics summary once the metrics node has received robot_state and target
        up to ``end`` (robot time the trial ended at, s).

        A lock-step graph runs faster than real time, and the metrics node's readers may be
        a fraction of a second behind the loop; a summary taken at once then misses the end
        of the exercise (seen: 0.3 s of 8 s, which moved a hand RMS error by 15 %). Waits at
        most CATCH_UP_TIMEOUT, then takes what there is and says so in ``_catch_up``.
        """
        c = self.client
        deadline = time.monotonic() + CATCH_UP_TIMEOUT
        while True:
            summary = c.summary(srv, timeout=CALL_TIMEOUT * 2)
            newest = summary.get('input', {}).get('newest', {}) if isinstance(
                summary.get('input'), Mapping) else {}
            reached = [v for v in (newest.get('robot_state'), newest.get('target'))
                       if isinstance(v, (int, float))]
            behind = end - min(reached) if len(reached) == 2 else math.inf
            if math.isnan(end) or behind <= 1e-9:
                summary['_catch_up'] = {'caught_up': True, 'behind': 0.0}
                return summary
            if time.monotonic() > deadline:
                self.progress.message(f'  metrics node still {behind:.3f} s of robot time '
                                      f'behind the end of the trial after '
                                      f'{CATCH_UP_TIMEOUT:.0f} s: summary taken as it is')
                summary['_catch_up'] = {'caught_up': False, 'behind': behind}
                return summary
            end_wait = time.monotonic() + 0.2
            while time.monotonic() < end_wait:
                check()
                c.spin_once(0.05)

    def _wait_end(self, trial: TrialPlan, t0: float) -> None:
        c = self.client
        w = c.watch
        duration = trial.duration
        settle = float(trial.config['trials']['settle'])
        factor = float(trial.config['trials']['timeout_factor'])
        wall_limit = 60.0 + duration * factor
        started = time.monotonic()
        last_sim = w.sim_time
        last_move = time.monotonic()
        total = len(self.protocol.trials)
        while True:
            self._check_alive()
            c.spin_once(0.05)
            if math.isnan(w.start_sim_time) and not math.isnan(w.sim_time):
                w.start_sim_time = w.sim_time
            now = time.monotonic()
            if w.sim_time != last_sim:
                last_sim = w.sim_time
                last_move = now
            elapsed = w.elapsed
            frac = elapsed / duration if duration > 0 else 0.0
            self.progress.update(trial.index, total, f'{trial.condition} {trial.subject}',
                                 frac, elapsed, duration, now - t0)
            state = w.supervisor_state
            seen = w.states_seen
            if STATE_RUNNING in seen and STATE_DONE in seen[seen.index(STATE_RUNNING):]:
                # DONE first: what follows the exercise (e.g. an e-stop while the robot
                # settles) does not belong to the trial.
                w.end_reason = 'supervisor DONE'
                return
            if state in (STATE_ESTOP, STATE_FAULT) and STATE_RUNNING in seen:
                raise SessionError(f'supervisor went to {STATE_NAMES[state]}: '
                                   f'{w.supervisor_reason}')
            if elapsed >= duration + settle:
                w.end_reason = 'sim time reached the trial duration'
                return
            if now - started > wall_limit:
                raise SessionError(f'trial did not end within {wall_limit:.0f} s of wall time '
                                   f'(sim time {elapsed:.1f} of {duration:.1f} s)')
            if now - last_move > CLOCK_STALL_TIMEOUT:
                raise SessionError(f'the sim clock has not advanced for {CLOCK_STALL_TIMEOUT:.0f}'
                                   f' s (sim time {elapsed:.1f} s): is the lock-step loop stuck?')


# ------------------------------------------------------------------------------------------
# Session outputs
# ------------------------------------------------------------------------------------------

def evaluate_verdicts(protocol: Protocol, results: Sequence[Mapping[str, Any]]
                      ) -> list[assertions.Verdict]:
    trials = [assertions.TrialResult(str(r['condition']), dict(r.get('vars') or {}),
                                     str(r['subject']), int(r['repetition']),
                                     dict(r.get('metrics') or {}))
              for r in results if r.get('status') == 'done']
    verdicts: list[assertions.Verdict] = []
    for exp in protocol.expectations:
        verdicts += assertions.evaluate(exp.assertion, trials, protocol.constants,
                                        exp.for_each)
    not_run = [r['label'] for r in results if r.get('status') != 'done']
    missing = len(protocol.trials) - len(results)
    if not_run or missing:
        verdicts.append(assertions.Verdict(
            'every trial ran to its end', f'{len(protocol.trials)} trials done',
            len(protocol.trials) - len(not_run) - missing, False,
            f'not done: {", ".join(not_run)}' + (f'; {missing} not started' if missing else '')))
    return verdicts


def write_config(path: Path, protocol: Protocol, args: argparse.Namespace, domain_id: int,
                 graph0: Sequence[NodeSpec]) -> None:
    doc = {
        'protocol': protocol.id,
        'source': protocol.path,
        'short': protocol.short,
        'command': ' '.join(sys.argv),
        'options': {'realtime': bool(args.realtime),
                    'shape': getattr(args, 'shape', None) or default_shape(
                        not getattr(args, 'realtime', False)),
                    'driver': getattr(args, 'driver', 'sim'),
                    'domain_id': domain_id,
                    'namespace': args.namespace or '', 'subjects': args.subjects,
                    'patient': args.patient},
        'configuration': _jsonable(dict(protocol.data)),
        'trials': [{'index': t.index, 'label': t.label, 'condition': t.condition,
                    'vars': dict(t.variables), 'subject': t.subject,
                    'patient_seed': t.patient_seed, 'repetition': t.repetition,
                    'patient_subject': t.population_subject,
                    'population_seed': t.population_seed,
                    'overrides': dict(c.overrides)}
                   for t in protocol.trials
                   for c in protocol.conditions if c.name == t.condition],
        'graph': [n.as_dict() for n in graph0],
    }
    path.write_text(yaml.safe_dump(_jsonable(doc), sort_keys=False, width=100))


def write_report(session_dir: Path, results: Sequence[Mapping[str, Any]],
                 verdicts: Sequence[assertions.Verdict], title: str) -> str:
    """report.html from the live trial summaries through rehab_metrics' report functions
    (the same page rehab-report builds from the bags), headed by the verdicts table."""
    import html

    from rehab_metrics.core.report import build_figures, render_html

    summaries = [dict(r['summary']) for r in results if isinstance(r.get('summary'), Mapping)]
    if not summaries:
        _fallback_report(session_dir)
        return 'fallback (no trial finished)'
    page = render_html(summaries, build_figures(summaries), title)
    rows = ''.join(
        f'<tr><td>{html.escape(v.assertion)}</td><td>{html.escape(str(v.expected))}</td>'
        f'<td>{html.escape(str(v.to_json()["value"]))}</td>'
        f'<td>{"pass" if v.passed else "<b>FAIL</b>"}</td></tr>' for v in verdicts)
    table = (f'<h2>Expected outcome</h2><table><tr><th>assertion</th><th>expected</th>'
             f'<th>value</th><th>verdict</th></tr>{rows}</table>')
    table += _subjects_table(results)
    marker = '</h1>'
    page = page.replace(marker, marker + table, 1) if marker in page else page + table
    (session_dir / 'report.html').write_text(page, encoding='utf-8')
    return 'rehab_metrics.core.report'


#: Traits of a drawn virtual subject the report lists (field, unit).
SUBJECT_TRAITS = (('strength', 'x healthy'), ('feedback_stiffness', 'N*m/rad'),
                  ('reaction_delay', 's'), ('feedforward_fraction', '-'),
                  ('tone_stiffness', 'N*m/rad'), ('tremor_amplitude', 'N*m'))


def _subjects_table(results: Sequence[Mapping[str, Any]]) -> str:
    """One row per drawn virtual subject with its main traits ('' for a population of one)."""
    import html

    people: dict[str, Mapping[str, Any]] = {}
    for r in results:
        traits = r.get('subject_traits') or {}
        if traits:
            people.setdefault(str(r.get('subject', '')), traits)
    if not people:
        return ''
    head = ''.join(f'<th>{k} ({u})</th>' for k, u in SUBJECT_TRAITS)
    rows = ''.join(
        f'<tr><td>{html.escape(name)}</td>' + ''.join(
            f'<td>{t[k]:.3g}</td>' if isinstance(t.get(k), (int, float)) else '<td>-</td>'
            for k, _ in SUBJECT_TRAITS) + '</tr>'
        for name, t in people.items())
    return (f'<h2>Virtual subjects</h2><p>Drawn around the profile (population seed); '
            f'a dash: as the profile.</p><table><tr><th>subject</th>{head}</tr>{rows}</table>')


def _fallback_report(session_dir: Path) -> None:
    import html

    verdicts = json.loads((session_dir / 'verdicts.json').read_text())
    metrics = json.loads((session_dir / 'metrics.json').read_text())
    rows = ''.join(
        f'<tr><td>{html.escape(v["assertion"])}</td>'
        f'<td>{html.escape(str(v["expected"]))}</td><td>{html.escape(str(v["value"]))}</td>'
        f'<td>{"pass" if v["passed"] else "FAIL"}</td></tr>' for v in verdicts)
    trials = ''.join(f'<tr><td>{html.escape(t["label"])}</td><td>{t["status"]}</td>'
                     f'<td><pre>{html.escape(json.dumps(t.get("metrics", {}), indent=1))}</pre>'
                     f'</td></tr>' for t in metrics['trials'])
    (session_dir / 'report.html').write_text(
        f'<!doctype html><html><head><meta charset="utf-8"><title>{metrics["protocol"]}</title>'
        f'</head><body><h1>{html.escape(metrics["protocol"])}</h1><h2>Verdicts</h2><table '
        f'border=1><tr><th>assertion</th><th>expected</th><th>value</th><th></th></tr>{rows}'
        f'</table><h2>Trials</h2><table border=1>{trials}</table></body></html>')


def write_outputs(session_dir: Path, protocol: Protocol, results: Sequence[Mapping[str, Any]],
                  wall: float, aborted: bool) -> tuple[list[assertions.Verdict], str]:
    verdicts = evaluate_verdicts(protocol, results)
    metrics_doc = {
        'protocol': protocol.id, 'title': protocol.title, 'seed': protocol.seed,
        'short': protocol.short, 'aborted': aborted, 'wall_time': wall,
        'trials': [_jsonable(dict(r)) for r in results],
    }
    (session_dir / 'metrics.json').write_text(json.dumps(_jsonable(metrics_doc), indent=2))
    (session_dir / 'verdicts.json').write_text(
        json.dumps([v.to_json() for v in verdicts], indent=2))
    try:
        how = write_report(session_dir, results, verdicts,
                           f'{protocol.id}: {protocol.title} ({session_dir.name})')
    except Exception as exc:  # noqa: BLE001 - a report problem must not lose the session
        _fallback_report(session_dir)
        how = f'fallback ({exc})'
    return verdicts, how


# ------------------------------------------------------------------------------------------
# Command line
# ------------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='rehab-session',
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=(
            'Run a therapy protocol (a session preset of config/protocols/) on the ROS 2 '
            'graph: simulator with a virtual patient, supervisor, trajectory, controller, '
            'metrics and recorder, each its own process.'),
        epilog=(
            'Units: durations in seconds of session (sim) time, angles in rad, efforts in '
            'N*m or N (see docs/protocols.md).\n'
            'Outputs: <out>/<UTC timestamp>-<protocol>/ with bag/, metrics.json, report.html,\n'
            'config.yaml, verdicts.json and logs/; its path is the last line printed.\n'
            'Exit status: 0 all verdicts pass, 1 a verdict failed, 2 bad configuration,\n'
            '130 interrupted (Ctrl-C e-stops the robot, closes the bag and stops every node).\n'
            'Examples:\n'
            '  rehab-session --list\n'
            '  rehab-session elbow-follow --short\n'
            '  rehab-session elbow-metrics --subjects 3 --dry-run\n'
            '  rehab-session finger-game --domain-id 42 --namespace /station2'))
    p.add_argument('protocol', nargs='?', help='protocol id (see --list) or a path to a '
                   'protocol YAML file')
    p.add_argument('--list', action='store_true', help='list the protocols, one per line: '
                   'id, seed section, what it shows')
    p.add_argument('--dry-run', action='store_true', help='validate and print the plan '
                   '(trials, nodes, parameters, assertions) without running anything')
    p.add_argument('--short', action='store_true', help="run the protocol's short (CI) "
                   'variant: fewer / shorter trials, same assertions')
    p.add_argument('--realtime', action='store_true', help='pace the simulator on the wall '
                   'clock (default: lock-step, deterministic and load independent)')
    p.add_argument('--shape', choices=SHAPES, default=None,
                   help='how the nodes are grouped in processes: nodes (one process each), '
                   "fastpath (controller inside the simulator's process), station (sim, "
                   'trajectory, controller and supervisor in one process and loop; '
                   'docs/realtime.md). Default: station')
    p.add_argument('--fast-path', action='store_const', const='fastpath', dest='shape',
                   help='the same as --shape fastpath')
    p.add_argument('--driver', choices=DRIVERS, default='sim',
                   help='what plays the robot: sim (MuJoCo, the default) or canopen-emulated '
                   '(the CiA-402 CANopen driver with emulated drives on a local bus, the '
                   'MuJoCo plant behind them: a dry run of the hardware path, shape nodes; '
                   'docs/hardware.md)')
    p.add_argument('--subjects', type=int, metavar='N', help='number of virtual subjects '
                   '(overrides patient.subjects)')
    p.add_argument('--patient', metavar='PROFILE', help='virtual patient profile (overrides '
                   'patient.profile; see rehab_sim/config/patients)')
    p.add_argument('--out', metavar='DIR', default='sessions', help='parent directory of the '
                   'session folder (default: ./sessions)')
    p.add_argument('--domain-id', type=int, metavar='N', help='ROS_DOMAIN_ID 0..101 for the '
                   'graph (default: a free one, file-locked)')
    p.add_argument('--namespace', metavar='NS', default='', help='ROS namespace of the '
                   'station, e.g. /station2 (topics and services are relative)')
    p.add_argument('--jobs', type=int, metavar='N', default=None,
                   help='trials run at once, each graph on its own ROS domain (in-process: '
                   'each in its own process) (default '
                   f'{DEFAULT_JOBS} in lock-step, 1 in real time: a real-time trial is a '
                   'robot and owns the cores; --domain-id sets the first, the others are '
                   'free ids)')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    p.add_argument('--records', metavar='URL', help='records store the session is written '
                   'to and the adaptation state comes from: a file, sqlite:///PATH or '
                   'postgresql://... (default <out>/records.sqlite; none: off; '
                   'docs/records.md)')
    p.add_argument('--carry-adaptation', action='store_true',
                   help="start each trial's controller where the subject's last recorded "
                   'session left its adaptation (a patient across therapy sessions). '
                   'Default off: a protocol run starts from fresh models, so the same seed '
                   'gives the same result whatever the store holds')
    # issue 14: the in-process loop (rehab_bringup.inprocess), no DDS, no bag
    p.add_argument('--in-process', action='store_true',
                   help='run every trial in this process through one deterministic loop of '
                   'the cores (no DDS, no bag): the same metrics, verdicts and report')
    return p


def list_lines() -> list[str]:
    lines = []
    for pid in list_protocols():
        try:
            proto = load_protocol(pid)
        except ConfigError as exc:
            lines.append(f'{pid:24s} INVALID: {exc}')
            continue
        seed = proto.seed
        lines.append(f'{pid:24s} seed {seed.get("document", "?")} '
                     f'sec. {seed.get("section", "?"):8s} {seed.get("shows", proto.title)}')
    return lines


def plan_text(protocol: Protocol, lockstep: bool, shape: str | None = None,
              driver: str = 'sim') -> str:
    d = protocol.data
    out = [f'protocol  {protocol.id}{" (short)" if protocol.short else ""}: {protocol.title}',
           f'seed      {protocol.seed.get("document")} sec. {protocol.seed.get("section")}: '
           f'{protocol.seed.get("shows", "")}',
           f'robot     {d["robot"]} (control rate {protocol.robot.control_rate:g} Hz), mode '
           f'{d["mode"]}, {"lock-step" if lockstep else "real-time"}',
           f'controller {d["controller"]["name"]} gains {json.dumps(d["controller"]["gains"])}',
           f'trajectory {d["trajectory"]["kind"]} {json.dumps(d["trajectory"]["params"])}',
           f'patient   {d["patient"]["profile"]} x {d["patient"]["subjects"]} subject(s), '
           f'seed {d["patient"]["seed"]}',
           f'trials    {len(protocol.trials)} = {len(protocol.conditions)} condition(s) x '
           f'{d["patient"]["subjects"]} subject(s) x {d["trials"]["repetitions"]} '
           f'repetition(s), {d["trials"]["duration"]:g} s each '
           f'({protocol.total_sim_time():g} s of session time)']
    for c in protocol.conditions:
        out.append(f'  condition {c.name}: vars {json.dumps(c.variables)} set '
                   f'{json.dumps(c.overrides)}')
    out.append('expect')
    for e in protocol.expectations:
        fe = f'   (for each {e.for_each})' if e.for_each else ''
        out.append(f'  {e.assertion.text}{fe}')
    if protocol.trials:
        out.append(f'graph of trial {protocol.trials[0].label}:')
        for n in trial_graph(protocol.trials[0], lockstep=lockstep, bag_dir='<session>/bag/'
                             + protocol.trials[0].label, robot_config=protocol.robot,
                             protocol_id=protocol.id, shape=shape, driver=driver):
            if n.nodes:
                out.append(f'  {n.package} {n.executable} --ros-args (nodes '
                           f'{", ".join(n.nodes)} in one process)')
                for node, params in n.nodes.items():
                    for k, v in params.items():
                        out.append(f'      {node}.{k}: {json.dumps(v)}')
                continue
            out.append(f'  {n.package} {n.executable} --ros-args -r __node:={n.name}')
            for k, v in n.parameters.items():
                out.append(f'      {k}: {json.dumps(v)}')
    return '\n'.join(out)


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.list:
        for line in list_lines():
            print(line)
        return 0
    if not args.protocol:
        build_parser().print_usage(sys.stderr)
        print('rehab-session: error: give a PROTOCOL (see --list)', file=sys.stderr)
        return 2
    if args.domain_id is not None and not 0 <= args.domain_id <= 101:
        print('rehab-session: error: --domain-id must be in 0..101', file=sys.stderr)
        return 2
    if args.driver != 'sim' and args.shape not in (None, 'nodes'):
        print(f'rehab-session: error: --driver {args.driver} runs the driver as its own '
              f'process: it takes --shape nodes, not --shape {args.shape}', file=sys.stderr)
        return 2
    if args.jobs is None:
        args.jobs = DEFAULT_JOBS if not args.realtime else 1
    if args.jobs < 1:
        print('rehab-session: error: --jobs must be >= 1', file=sys.stderr)
        return 2
    if args.subjects is not None and args.subjects < 1:
        print('rehab-session: error: --subjects must be >= 1', file=sys.stderr)
        return 2
    try:
        protocol = load_protocol(args.protocol, short=args.short, subjects=args.subjects,
                                 patient=args.patient)
        from rehab_bringup.validate import validate_node_params
        validate_node_params(protocol)
    except ConfigError as exc:
        print(f'rehab-session: invalid configuration: {exc}', file=sys.stderr)
        return 2
    lockstep = not args.realtime
    if args.dry_run:
        print(plan_text(protocol, lockstep, args.shape, args.driver))
        return 0
    if args.in_process:   # issue 14: rehab_bringup.inprocess
        from rehab_bringup.inprocess import run_session
        return run_session(protocol, args)
    return run(protocol, args, lockstep)


def run(protocol: Protocol, args: argparse.Namespace, lockstep: bool) -> int:
    from rehab_bringup.process import DomainLease

    progress = Progress(enabled=not args.quiet)
    # A session folder is about a person: owner-only, for every file the runner and its
    # nodes (which inherit the mask) write - bags, logs, metrics, reports (issue 15).
    os.umask(0o077)
    session_dir = Path(args.out).resolve() / f'{_utc_stamp()}-{protocol.id}'
    n = 1
    while session_dir.exists():
        session_dir = session_dir.with_name(f'{_utc_stamp()}-{protocol.id}-{n}')
        n += 1
    (session_dir / 'bag').mkdir(parents=True)
    try:
        lease = DomainLease(args.domain_id)
    except RuntimeError as exc:
        print(f'rehab-session: {exc}', file=sys.stderr)
        return 2
    ns = args.namespace.strip()
    if ns and not ns.startswith('/'):
        ns = '/' + ns
    jobs = max(1, min(args.jobs, len(protocol.trials)))
    leases = [lease]
    try:
        for _ in range(1, jobs):
            leases.append(DomainLease(None))   # further workers: free, file-locked ids
    except RuntimeError as exc:
        for extra in leases:
            extra.release()
        print(f'rehab-session: {exc}', file=sys.stderr)
        return 2
    abort = threading.Event()
    results: list[dict[str, Any]] = []
    runners = [Runner(protocol, session_dir, domain_id=ls.domain_id, namespace=ns,
                      lockstep=lockstep, progress=progress, abort=abort, results=results,
                      shape=args.shape, driver=args.driver)
               for ls in leases]
    runner = runners[0]
    from rehab_records.runner import record_session, store_url_from_option  # issue 19
    for r in runners:
        r.records = store_url_from_option(getattr(args, 'records', None), args.out)
        r.carry = bool(getattr(args, 'carry_adaptation', False))
    write_config(session_dir / 'config.yaml', protocol, args, lease.domain_id,
                 runner.graph(protocol.trials[0]))
    domains = ', '.join(str(ls.domain_id) for ls in leases)
    progress.message(f'rehab-session: {protocol.id}{" (short)" if protocol.short else ""}: '
                     f'{len(protocol.trials)} trial(s) on ROS domain {domains}'
                     f'{" namespace " + ns if ns else ""} -> {session_dir}')
    old_term = signal.signal(signal.SIGTERM, _raise_interrupt)
    # Explicitly, not Python's default: a shell starts a background job (`&`) with SIGINT
    # ignored, and the default handler then never comes (seen: `kill -INT` did nothing).
    signal.signal(signal.SIGINT, _raise_interrupt)
    t0 = time.monotonic()
    aborted = False
    try:
        try:
            if jobs == 1:
                runner.open()
                runner.run_all()
            else:
                queue = list(protocol.trials)
                lock = threading.Lock()
                threads = [threading.Thread(target=r.run_queue, args=(queue, lock),
                                            name=f'trials-{i}', daemon=True)
                           for i, r in enumerate(runners)]
                for th in threads:
                    th.start()
                try:
                    while any(th.is_alive() for th in threads):
                        for th in threads:
                            th.join(0.2)
                except KeyboardInterrupt:
                    abort.set()
                    for th in threads:
                        th.join(60.0)
                aborted = abort.is_set()
        except (SessionAborted, KeyboardInterrupt):
            aborted = True
        finally:
            # Ignore further Ctrl-C while reaping: a second one must not orphan a node.
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
            try:
                for r in runners:
                    r.close()
            finally:
                for ls in leases:
                    ls.release()
        progress.done()
        results.sort(key=lambda r: int(r['index']))
        verdicts, how = write_outputs(session_dir, protocol, results,
                                      time.monotonic() - t0, aborted)
        record_session(session_dir, runner.records, progress.message)  # issue 19
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, old_term)
    wall = time.monotonic() - t0
    for v in verdicts:
        mark = 'PASS' if v.passed else 'FAIL'
        value = v.value if not isinstance(v.value, float) else f'{v.value:.6g}'
        progress.message(f'  {mark}  {v.assertion}: value {value}, expected {v.expected}'
                         f'{"  (" + v.detail + ")" if v.detail and not v.passed else ""}')
    progress.message(f'rehab-session: {len(results)} trial(s) in {wall:.1f} s, '
                     f'{sum(v.passed for v in verdicts)}/{len(verdicts)} verdicts pass; '
                     f'report {session_dir / "report.html"} (by {how})')
    print(session_dir, flush=True)
    if aborted:
        return 130
    return 0 if verdicts and all(v.passed for v in verdicts) else 1


if __name__ == '__main__':
    sys.exit(main())
