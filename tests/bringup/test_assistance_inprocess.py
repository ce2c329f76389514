"""Seed 002's assistance on deviation, through the in-process loop (the cores the station
process hosts, in its tick order): active-assisted elbow therapy with the as-needed
controller; every 2 s the supervisor compares the deviation with epsilon = 1.5 deg and
assists by stiff position control when it is exceeded. A relaxed subject falls behind and
needs more assistance than a healthy one.

The same comparison through the node graph (sim_node, supervisor_node, trajectory_node,
controller_node over DDS) is tests/graph/test_control_assistance.py, ``slow``; the
in-process loop gives a lock-step graph run's metrics to 1e-9 (tests/bringup/test_inprocess.py).
"""

from __future__ import annotations

from pathlib import Path

import yaml

from rehab_bringup.core.protocol import load_protocol
from rehab_bringup.inprocess import run_trial
from rehab_bringup.session import evaluate_verdicts

PROTOCOL = {
    'id': 'assist-on-deviation',
    'title': 'Assistance on deviation: relaxed vs healthy subject',
    'seed': {'document': '002', 'section': '3.3', 'shows': 'assistance when behind',
             'published': 'the supervisor assists when the deviation exceeds epsilon'},
    'robot': 'elbow',
    'mode': 'active_assist',
    'controller': {'name': 'free_regressor',
                   # stiff position control while assisting: full effort at 3 deg
                   'modes': {'assist_error': [0.05]}},
    'trajectory': {'exercise': 'elbow_flexion_20s',
                   'params': {'amplitude': [1.5], 'completion_time': 8.0}},
    'patient': {'profile': 'healthy', 'subjects': 1, 'seed': 0},
    'supervisor': {'epsilon': 0.02618, 'check_period': 2.0},
    'trials': {'duration': 8.0, 'repetitions': 1, 'conditions': [
        {'name': 'relaxed', 'vars': {'relaxed': 1}, 'set': {'patient.profile': 'relaxed'}},
        {'name': 'healthy', 'vars': {'relaxed': 0}}]},
    'expect': [{'check': 'assistance_count[relaxed=1] >= 1',
                'why': 'a relaxed subject falls behind by more than epsilon'},
               {'check': 'assistance_time[relaxed=1] > assistance_time[relaxed=0]',
                'why': 'the relaxed subject is assisted for longer'}],
}


def test_relaxed_subject_needs_more_assistance_than_healthy(tmp_path: Path) -> None:
    path = tmp_path / 'assist-on-deviation.yaml'
    path.write_text(yaml.safe_dump(PROTOCOL, sort_keys=False))
    protocol = load_protocol(path)
    records = [run_trial(protocol, plan, session_id='assist') for plan in protocol.trials]
    assert [r['status'] for r in records] == ['done', 'done'], [r.get('error') for r in records]
    relaxed, healthy = (r['metrics'] for r in records)
    print(f"\nassistances relaxed {relaxed['assistance_count']:.0f} "
          f"({relaxed['assistance_time']:.2f} s), healthy {healthy['assistance_count']:.0f} "
          f"({healthy['assistance_time']:.2f} s)")
    failed = [f'{v.assertion}: {v.value} vs {v.expected}'
              for v in evaluate_verdicts(protocol, records) if not v.passed]
    assert not failed, failed
    # More assistance: more entries, or - when the elbow's 1.2 N*m motor cannot bring the
    # fully relaxed arm back within epsilon and the assistance lasts to the end - a much
    # longer one.
    assert relaxed['assistance_count'] >= healthy['assistance_count']
    assert (relaxed['assistance_count'] > healthy['assistance_count']
            or relaxed['assistance_time'] > 2.0 * healthy['assistance_time'])
