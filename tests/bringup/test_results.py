"""The runner's trial metrics: read from the analyzer summary, nothing recomputed."""

from __future__ import annotations

import re

import yaml

from rehab_bringup.core.assertions import parse
from rehab_bringup.core.protocol import config_dir
from rehab_bringup.core.results import trial_metrics
from rehab_metrics.core.session import SessionAnalyzer
from tests.metrics.test_session import RATE, state, target

# Metric families the runner used to derive from the decimated series; the analyzer
# produces them now (docs/protocols.md "Metric names").
FROM_ANALYZER = re.compile(r'^(effort_rms|effort_max|motor_power|assistance_rms|'
                           r'interaction_mean|interaction_rms|final_error|'
                           r'segment(\d+)\.(error_rms|torque_peak)|'
                           r'task_error_rms|task_error_max)(\.|$)')


def test_trial_metrics_lifts_session_and_trial_values() -> None:
    summary = {
        'session': {'metrics': {'assistance_count': 2, 'effort_rms.knee': 1.5,
                                'rom_max.knee': None, 'label': 'x'}},
        'trials': [{'metrics': {'effort_rms.knee': 9.0, 'segment1.error_rms.knee': 0.01,
                                'final_error.knee': 0.02, 'cycles': True}}],
        'notes': [{}, {}, {}],
        'series': {'t': [0.0, 1.0], 'effort': [[100.0], [100.0]]},
    }
    assert trial_metrics(summary) == {'assistance_count': 2.0, 'effort_rms.knee': 1.5,
                                      'segment1.error_rms.knee': 0.01,
                                      'final_error.knee': 0.02, 'notes_judged': 3.0}
    assert trial_metrics({}) == {}


def _protocol_metric_names() -> set[str]:
    names: set[str] = set()
    for path in sorted((config_dir() / 'protocols').glob('*.yaml')):
        data = yaml.safe_load(path.read_text())
        variables = set(data.get('constants') or {})
        for cond in (data.get('trials') or {}).get('conditions') or []:
            variables |= set(cond.get('vars') or {})
        for item in data.get('expect') or []:
            text = item['check'] if isinstance(item, dict) else str(item)
            names |= parse(text).names() - variables
    return names


def _summary(stream: list) -> dict:
    an = SessionAnalyzer()
    an.feed_all(stream)
    return an.summary()


def test_every_protocol_metric_of_the_moved_families_is_in_the_summary() -> None:
    wanted = {n for n in _protocol_metric_names() if FROM_ANALYZER.match(n)}
    assert {'effort_rms.elbow', 'effort_max.knee', 'final_error.hip',
            'segment2.error_rms.ankle', 'task_error_rms'} <= wanted
    joints = tuple(sorted({n.rsplit('.', 1)[1] for n in wanted if '.' in n}))
    segments = max(int(m.group(2)) for n in wanted if (m := FROM_ANALYZER.match(n))
                   and m.group(2)) + 1
    n = len(joints)
    joint_stream, task_stream = [], []
    for k in range(int(segments * RATE)):
        t = k / RATE
        joint_stream += [('target', t, target(t, [0.1] * n, segment=int(k // RATE),
                                              names=joints)),
                         ('robot_state', t, state(t, [0.0] * n, names=joints,
                                                  velocity=[0.1] * n))]
        task_stream += [('target', t, target(t, [0.3, 0.1], names=('x', 'y'), space=1)),
                        ('robot_state', t, state(t, [0.0], robot='planar_arm',
                                                 task={'x': 0.3, 'y': 0.09}))]
    produced = set(trial_metrics(_summary(joint_stream))) | set(
        trial_metrics(_summary(task_stream)))
    assert wanted - produced == set()
