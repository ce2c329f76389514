"""What the session runner calls: carry the adaptation state in, record the session after.

``rehab-session`` calls two functions (``src/rehab_bringup/rehab_bringup/session.py``):

* :func:`carry_adaptation` before each trial: it asks the store for the subject's last
  adaptation state with this robot and controller (:func:`adaptation_state_for`), writes it
  to ``<session>/adaptation/<trial>.json`` in the controller's ``state_file`` format and
  points the controller node's ``state_file`` parameter at it. The controller loads it at
  start-up and saves over it at DONE and at shutdown. ``<trial>.start.json`` keeps what was
  loaded (the store row id), so the record says where each trial's model came from.
* :func:`record_session` once the session files are written: it adds ``versions.json``
  (software versions and the station) and writes the folder into the store, the end states
  included. A store that cannot be reached loses nothing: the folder holds everything, and
  ``rehab-records import`` adds it later.

Trials of one session all start from the state stored before the session (they may run in
parallel, and a protocol compares its conditions from the same start); the next session
starts from the state of the subject's last finished trial.
"""

from __future__ import annotations

import datetime as dt
import json
import platform
import socket
import subprocess
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, is_dataclass, replace
from importlib import metadata
from pathlib import Path
from typing import Any

import sqlalchemy as sa

from rehab_records.core.folder import ADAPTATION_DIR, VERSIONS_FILE, read_session_folder
from rehab_records.core.store import RecordsStore, StoredAdaptation, safe_url
from rehab_records.errors import PseudonymError, RecordsError, SessionFolderError

__all__ = ['DEFAULT_STORE_NAME', 'STATE_FILE_VERSION', 'RecordResult', 'adaptation_state_for',
           'state_refusal', 'store_url_from_option',
           'carry_adaptation', 'default_store_url', 'record_session', 'software_versions',
           'utc_now']

DEFAULT_STORE_NAME = 'records.sqlite'
#: The controller node's state file format (rehab_control.nodes.controller_node.save_state).
STATE_FILE_VERSION = 1
_COMPONENTS = ('rehab_sim', 'rehab_control', 'rehab_metrics', 'rehab_bringup',
               'rehab_records', 'mujoco', 'numpy', 'rosbags', 'mcap', 'SQLAlchemy',
               'ros-jazzy-rclpy')

Say = Callable[[str], None]


def _quiet(_: str) -> None:
    return None


def utc_now() -> str:
    return dt.datetime.now(dt.timezone.utc).strftime('%Y-%m-%dT%H:%M:%SZ')


def default_store_url(out_dir: str | Path) -> str:
    """The lab's store beside its session folders: ``<out>/records.sqlite``."""
    return str(Path(out_dir).expanduser().resolve() / DEFAULT_STORE_NAME)


def store_url_from_option(value: str | None, out_dir: str | Path) -> str | None:
    """``--records`` as given: None/'' -> the lab default, 'none' / 'off' -> no store."""
    if value is None or value == '':
        return default_store_url(out_dir)
    if value.lower() in ('none', 'off'):
        return None
    return value


def state_refusal(state: Mapping[str, Any], params: Mapping[str, Any]) -> str | None:
    """Why the controller the node parameters ``params`` describe would refuse ``state``
    (its ``set_state`` raising: another model, RBF count or joint count), or None."""
    from rehab_control.core.registry import make_controller
    from rehab_sim.core.robots import get_robot
    try:
        spec = get_robot(str(params.get('robot', '')))
        gains = {k[len('gains.'):]: v for k, v in params.items() if k.startswith('gains.')}
        ctrl = make_controller(str(params.get('controller', '')), spec.n_joints, gains)
        ctrl.set_state(dict(state))
    except Exception as exc:  # noqa: BLE001 - whatever the node would fail on, refuse here
        return f'{type(exc).__name__}: {exc}'
    return None


def adaptation_state_for(subject: str, robot: str, controller: str, store_url: str,
                         params: Mapping[str, Any] | None = None) -> StoredAdaptation | None:
    """The adaptation state ``subject``'s last finished trial with ``robot`` and
    ``controller`` ended with, or None (fresh model). With the controller node's
    ``params``, the newest state that controller configuration accepts (a protocol's
    conditions may use another model of the same controller: each resumes its own)."""
    with RecordsStore.open(store_url) as store:
        history = store.adaptation_history(subject, robot, controller)
    if params is None:
        return history[-1] if history else None
    for stored in reversed(history):
        if state_refusal(stored.state, params) is None:
            return stored
    return None


def _controller_params(spec: Any) -> Mapping[str, Any] | None:
    if getattr(spec, 'role', None) == 'controller':
        return dict(getattr(spec, 'parameters', {}))
    nodes = getattr(spec, 'nodes', None) or {}
    if 'controller' in nodes:
        return dict(nodes['controller'])
    return None


def _with_state_file(spec: Any, path: str) -> Any:
    if not is_dataclass(spec) or isinstance(spec, type):
        raise TypeError(f'{spec!r} is not a node spec')
    node: Any = spec
    if getattr(node, 'role', None) == 'controller':
        return replace(node, parameters={**node.parameters, 'state_file': path})
    nodes = {k: dict(v) for k, v in node.nodes.items()}
    nodes['controller']['state_file'] = path
    return replace(node, nodes=nodes)


def carry_adaptation(specs: Sequence[Any], subject: str, label: str, session_dir: Path,
                     store_url: str | None, say: Say = _quiet, load: bool = True
                     ) -> list[Any]:
    """The trial's node specs with the controller's ``state_file`` set (the final state
    is saved there and recorded), the file filled from the store when ``load``; ``specs``
    unchanged without a store or a controller node."""
    specs = list(specs)
    if store_url is None:
        return specs
    index = next((i for i, s in enumerate(specs) if _controller_params(s) is not None), None)
    if index is None:
        return specs
    params = _controller_params(specs[index]) or {}
    if params.get('state_file'):
        return specs   # the protocol names its own state file: leave it alone
    robot, controller = str(params.get('robot', '')), str(params.get('controller', ''))
    folder = Path(session_dir) / ADAPTATION_DIR
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f'{label}.json'
    try:
        stored = (adaptation_state_for(subject, robot, controller, store_url, params)
                  if load else None)
    except (RecordsError, PseudonymError, sa.exc.SQLAlchemyError) as exc:
        say(f'  records: no adaptation state loaded for {subject} ({exc}); the trial starts '
            'with a fresh model')
        stored = None
    start: dict[str, Any] = {'records_state_id': None, 'subject': subject, 'robot': robot,
                             'controller': controller}
    if stored is not None:
        data = {'version': STATE_FILE_VERSION, 'controller': controller, 'robot': robot,
                'joints': list(stored.joints), 'state': dict(stored.state),
                'records_state_id': stored.id}
        path.write_text(json.dumps(data, indent=1), encoding='utf-8')
        start.update(records_state_id=stored.id, from_session=stored.session_uid,
                     from_trial=stored.trial_index, state=dict(stored.state))
        say(f'  records: {label}: {controller} starts where {subject} ended in '
            f'{stored.session_uid} trial {stored.trial_index} (state {stored.id})')
    (folder / f'{label}.start.json').write_text(json.dumps(start, indent=1), encoding='utf-8')
    specs[index] = _with_state_file(specs[index], str(path))
    return specs


def _git_commit() -> str | None:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(['git', '-C', str(here), 'rev-parse', 'HEAD'], capture_output=True,
                             text=True, timeout=5, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return None
    commit = out.stdout.strip()
    if out.returncode != 0 or not commit:
        return None
    dirty = subprocess.run(['git', '-C', str(here), 'status', '--porcelain',
                            '--untracked-files=no'], capture_output=True, text=True, timeout=10,
                           check=False).stdout.strip()
    return commit + (' (with uncommitted changes)' if dirty else '')


def software_versions() -> dict[str, str]:
    """Versions of the project's packages and the libraries a session depends on."""
    out: dict[str, str] = {'python': platform.python_version(), 'ros_distro': 'jazzy'}
    for name in _COMPONENTS:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    commit = _git_commit()
    if commit:
        out['rehab-ros git commit'] = commit
    return out


def _station(session_dir: Path) -> str:
    ns = ''
    cfg = Path(session_dir) / 'config.yaml'
    if cfg.is_file():
        import yaml
        try:
            ns = str(((yaml.safe_load(cfg.read_text(encoding='utf-8')) or {})
                      .get('options') or {}).get('namespace') or '')
        except (OSError, yaml.YAMLError):
            ns = ''
    return socket.gethostname() + ns


@dataclass(frozen=True)
class RecordResult:
    outcome: str          # added | unchanged | replaced | failed
    message: str


def record_session(session_dir: Path, store_url: str | None, say: Say = _quiet
                   ) -> RecordResult:
    """Write a finished session folder (and its versions) into the store. Never raises for
    a store or folder problem: the result says what happened."""
    if store_url is None:
        return RecordResult('failed', 'no records store')
    session_dir = Path(session_dir)
    versions = session_dir / VERSIONS_FILE
    try:
        if not versions.exists():
            versions.write_text(json.dumps({'station': _station(session_dir),
                                            'software': software_versions()}, indent=1),
                                encoding='utf-8')
        rec = read_session_folder(session_dir)
        with RecordsStore.open(store_url) as store:
            outcome = store.record(rec, recorded_at=utc_now(), recorded_by='runner')
    except (RecordsError, SessionFolderError, PseudonymError, OSError,
            sa.exc.SQLAlchemyError) as exc:
        msg = (f'records: session not recorded in {safe_url(store_url)}: {exc}; add it later '
               f'with: rehab-records import {session_dir}')
        say(msg)
        return RecordResult('failed', msg)
    n = sum(1 for t in rec.trials if t.adaptation is not None)
    msg = (f'records: {rec.uid} {outcome} in {safe_url(store_url)} ({len(rec.trials)} '
           f'trial(s), {n} adaptation state(s))')
    say(msg)
    return RecordResult(outcome, msg)

