"""The finger-aan model learned in one session is loaded in the next: the estimate starts
where it ended. Through the controller core's get_state/set_state and the store, and
through the real controller node's state_file as rehab-session wires it."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rehab_records.core.folder import read_session_folder
from rehab_records.core.store import RecordsStore
from rehab_records.runner import adaptation_state_for, carry_adaptation, state_refusal

from rehab_bringup.core.graph import NodeSpec, trial_graph
from rehab_bringup.core.protocol import load_protocol
from rehab_control.core.base import ControlInput
from rehab_control.core.registry import make_controller
from rehab_interfaces.msg import SessionState
from rehab_sim import contract
from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

from . import _golden

NOW = '2026-12-17T12:00:00Z'
PROTOCOL = _golden.DATA / 'records-finger-aan.yaml'
LABEL = '000-field-healthy-s00-r0'


def _controller_params(specs: list[NodeSpec]) -> dict[str, Any]:
    return dict(next(s for s in specs if s.role == 'controller').parameters)


def _gains(params: dict[str, Any]) -> dict[str, Any]:
    return {k[len('gains.'):]: v for k, v in params.items() if k.startswith('gains.')}


def _learn(ctrl: Any, seconds: float, field: float = 1.0) -> None:
    """Two fingers (m = 0.02 kg) driven by the controller along a 1 Hz flexion /
    extension, a viscous field resisting flexion only (seed 003 exp. 2): the sliding
    error of flexion feeds the flexion half of the direction-specific model."""
    dt, m = 1e-3, 0.02
    x, v = np.full(2, 0.05), np.zeros(2)
    for k in range(int(seconds / dt)):
        t = k * dt
        w = 2 * math.pi
        xd = 0.05 + 0.03 * math.sin(w * t) * np.ones(2)
        vd = 0.03 * w * math.cos(w * t) * np.ones(2)
        ad = -0.03 * w * w * math.sin(w * t) * np.ones(2)
        out = ctrl.step(ControlInput(t, x.copy(), v.copy(), np.zeros(2), xd, vd, ad), dt)
        resist = np.where(v > 0.0, -field * v, 0.0)
        acc = (out.effort + resist - 2.0 * (x - xd)) / m
        v = v + dt * acc
        x = x + dt * v


def _session_with_state(src: Path, parent: Path, name: str, state: dict[str, Any],
                        loaded_id: int | None) -> Path:
    """A real session folder whose controller ended with ``state`` (as the node writes it)."""
    folder = _golden.copy_session(src, parent, name)
    (folder / 'adaptation' / f'{LABEL}.json').write_text(json.dumps(
        {'version': 1, 'controller': 'rbf_aan', 'robot': 'finger',
         'joints': ['index', 'middle'], 'state': state}))
    (folder / 'adaptation' / f'{LABEL}.start.json').write_text(json.dumps(
        {'records_state_id': loaded_id}))
    return folder


def test_core_model_learned_in_one_session_starts_the_next(store_url: str,
                                                           tmp_path: Path) -> None:
    protocol = load_protocol(str(PROTOCOL))
    params = _controller_params(trial_graph(protocol.trials[0], lockstep=True, shape='nodes'))
    gains = _gains(params)
    first = make_controller('rbf_aan', 2, gains)
    _learn(first, 3.0)
    end = first.get_state()
    b_end = first.report()['b_alpha[0]']
    assert b_end != 0.0
    folder = _session_with_state(_golden.folders()[0], tmp_path,
                                 '20270101T090000Z-records-finger-aan', end, None)
    with RecordsStore.open(store_url) as store:
        store.record(read_session_folder(folder), recorded_at=NOW, recorded_by='runner')
    stored = adaptation_state_for(_golden.SUBJECT, 'finger', 'rbf_aan', store_url, params)
    assert stored is not None and dict(stored.state) == end
    second = make_controller('rbf_aan', 2, gains)
    second.set_state(dict(stored.state))
    assert np.array_equal(second.a_hat, first.a_hat)      # the estimate starts where it ended
    assert second.report()['b_alpha[0]'] == b_end
    # ... and goes on learning from there, not from zero
    fresh = make_controller('rbf_aan', 2, gains)
    _learn(second, 0.5)
    _learn(fresh, 0.5)
    assert not np.allclose(second.a_hat, fresh.a_hat)
    # A single-mass model of the same controller does not take the direction model's state:
    single = {**params, 'gains.model': 'single'}
    assert state_refusal(stored.state, single) is not None
    assert adaptation_state_for(_golden.SUBJECT, 'finger', 'rbf_aan', store_url,
                                single) is None


def test_state_file_round_trip_through_the_real_controller_node(
        graph: Graph, ros: RosClient, tmp_path: Path) -> None:
    url = str(tmp_path / 'records.sqlite')
    with RecordsStore.open(url) as store:
        for f in _golden.folders():
            store.record(read_session_folder(f), recorded_at=NOW, recorded_by='import')
        latest = store.latest_adaptation(_golden.SUBJECT, 'finger', 'rbf_aan')
    assert latest is not None
    protocol = load_protocol(str(PROTOCOL))
    session = tmp_path / '20270102T090000Z-records-finger-aan'
    specs = carry_adaptation(trial_graph(protocol.trials[0], lockstep=True, shape='nodes'),
                             _golden.SUBJECT, LABEL, session, url)
    params = _controller_params(specs)
    state_file = Path(params['state_file'])
    assert state_file == session / 'adaptation' / f'{LABEL}.json'
    assert json.loads(state_file.read_text())['records_state_id'] == latest.id
    proc = graph.start('controller_node', name='controller', params=params)
    ros.spin_until(lambda: 'adaptation state loaded' in proc.log() or not proc.alive(),
                   timeouts.NODE_START, 'the controller loading its state file')
    assert proc.alive(), proc.log()
    # The supervisor says DONE (the end of the exercise): the node saves over the file.
    sup = ros.node.create_publisher(SessionState, contract.SUPERVISOR_STATE,
                                    contract.latched_qos())
    sup.publish(SessionState(state=SessionState.STATE_DONE,
                             mode=SessionState.MODE_ACTIVE_ASSIST))

    def saved_by_node() -> bool:
        try:
            return 'records_state_id' not in json.loads(state_file.read_text())
        except ValueError:      # caught between the node's write and its rename
            return False

    ros.spin_until(saved_by_node, timeouts.MESSAGE, 'the controller saving at DONE')
    assert proc.stop() == 0, proc.log()
    saved = json.loads(state_file.read_text())
    assert saved['controller'] == 'rbf_aan' and saved['robot'] == 'finger'
    assert saved['state'] == dict(latest.state)      # it held exactly what it loaded
    # The next session's record says where its model came from.
    folder = _golden.copy_session(_golden.folders()[2], tmp_path, session.name + '-rec')
    (folder / 'adaptation' / f'{LABEL}.json').write_text(state_file.read_text())
    (folder / 'adaptation' / f'{LABEL}.start.json').write_text(
        (session / 'adaptation' / f'{LABEL}.start.json').read_text())
    with RecordsStore.open(url) as store:
        store.record(read_session_folder(folder), recorded_at=NOW, recorded_by='runner')
        newest = store.latest_adaptation(_golden.SUBJECT, 'finger', 'rbf_aan')
    assert newest is not None and newest.loaded_id == latest.id
    assert dict(newest.state) == dict(latest.state)


def test_carry_adaptation_leaves_what_it_should_alone(tmp_path: Path) -> None:
    protocol = load_protocol(str(PROTOCOL))
    specs = trial_graph(protocol.trials[0], lockstep=True, shape='nodes')
    assert carry_adaptation(specs, _golden.SUBJECT, LABEL, tmp_path, None) == specs
    url = str(tmp_path / 'empty.sqlite')
    fresh = carry_adaptation(specs, _golden.SUBJECT, LABEL, tmp_path / 's', url)
    path = Path(_controller_params(fresh)['state_file'])
    assert not path.exists()                  # nothing stored yet: the node starts fresh
    start = json.loads((path.parent / f'{LABEL}.start.json').read_text())
    assert start['records_state_id'] is None
    own = [NodeSpec(s.role, s.package, s.executable, s.name,
                    {**s.parameters, 'state_file': '/lab/p1.json'}) if s.role == 'controller'
           else s for s in specs]
    assert carry_adaptation(own, _golden.SUBJECT, LABEL, tmp_path / 's2', url) == own
    # a process holding several nodes (fast path, station): its controller node gets it
    ctrl = _controller_params(specs)
    combined = [NodeSpec('fastpath', 'rehab_control', 'fastpath_node', 'fastpath', {},
                         {'sim': {'robot': 'finger'}, 'controller': ctrl})]
    out = carry_adaptation(combined, _golden.SUBJECT, LABEL, tmp_path / 's3', url)
    assert out[0].nodes['controller']['state_file'].endswith(f'{LABEL}.json')
    assert out[0].nodes['sim'] == {'robot': 'finger'}


@pytest.mark.parametrize('model', ['direction', 'single'])
def test_each_model_resumes_its_own_state(tmp_path: Path, model: str) -> None:
    """A protocol whose conditions use both models of rbf_aan (finger-aan) resumes each
    from its own last state instead of failing the trial on the other's."""
    protocol = load_protocol(str(PROTOCOL))
    params = _controller_params(trial_graph(protocol.trials[0], lockstep=True, shape='nodes'))
    url = str(tmp_path / 'r.sqlite')
    states = {}
    for i, m in enumerate(('direction', 'single')):
        ctrl = make_controller('rbf_aan', 2, {**_gains(params), 'model': m})
        _learn(ctrl, 0.3)
        states[m] = ctrl.get_state()
        folder = _session_with_state(_golden.folders()[i], tmp_path / m,
                                     f'2027010{i + 3}T090000Z-records-finger-aan',
                                     states[m], None)
        with RecordsStore.open(url) as store:
            store.record(read_session_folder(folder), recorded_at=NOW, recorded_by='runner')
    got = adaptation_state_for(_golden.SUBJECT, 'finger', 'rbf_aan', url,
                               {**params, 'gains.model': model})
    assert got is not None and dict(got.state) == states[model]


def test_every_protocol_controller_can_resume_its_own_state() -> None:
    """The compatibility check builds each protocol's controller from the node parameters
    the runner starts it with: if that failed, no state would ever be carried."""
    from rehab_bringup.core.protocol import list_protocols
    from rehab_sim.core.robots import get_robot

    checked = set()
    for pid in list_protocols():
        firsts = {t.condition: t for t in reversed(load_protocol(pid).trials)}
        for trial in firsts.values():
            params = _controller_params(trial_graph(trial, lockstep=True, shape='nodes'))
            ctrl = make_controller(str(params['controller']),
                                   get_robot(str(params['robot'])).n_joints, _gains(params))
            assert state_refusal(ctrl.get_state(), params) is None, (pid, trial.condition)
            checked.add(str(params['controller']))
    assert {'free_regressor', 'rbf_aan', 'success_rate_pd', 'internal_model',
            'admittance_dob', 'exp_impedance'} <= checked
