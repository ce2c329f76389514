"""A session folder (what rehab-session leaves) read into plain records.

Reads ``metrics.json`` (per trial: identity, status, flat metrics, the metrics node's
summary), ``config.yaml`` (robot, clock, station namespace, node graph), ``verdicts.json``
and, when present, ``versions.json`` (software versions the runner wrote when it recorded the
session) and ``adaptation/<trial>.json`` / ``<trial>.start.json`` (the controller's state
file at the end of the trial and what the runner loaded into it at the start).
Nothing here touches a database, a clock or the network.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rehab_records.core.schema import repetitions_from_metrics
from rehab_records.errors import SessionFolderError
from rehab_sim.core.pseudonym import check_pseudonym

__all__ = ['ADAPTATION_DIR', 'VERSIONS_FILE', 'AdaptationEnd', 'Assistance', 'Device',
           'SessionRecord', 'TrialRecord', 'TrialSamples', 'read_session_folder',
           'started_at_of', 'trial_units']

ADAPTATION_DIR = 'adaptation'
VERSIONS_FILE = 'versions.json'
_STAMP = re.compile(r'^(\d{4})(\d{2})(\d{2})T(\d{2})(\d{2})(\d{2})Z')
#: Processes that host rehab_sim's simulator (alone, in the fast path or in the station
#: process): the device is simulated. Anything else in the sim role is a hardware driver.
_SIM_EXECUTABLES = ('sim_node', 'fastpath_node', 'station_node')


@dataclass(frozen=True)
class Device:
    robot: str
    kind: str          # simulation | hardware
    station: str       # host and ROS namespace ('' when unknown)
    model: str         # what the device is (the driver executable or the simulated model)


@dataclass(frozen=True)
class Assistance:
    """Assistance episodes of one trial: the analyzer's count and time (s) and the
    supervisor's own report (None when the graph had no supervisor report)."""

    count: int
    time: float
    reported_count: int | None
    reported_time: float | None


@dataclass(frozen=True)
class TrialSamples:
    """The metrics node's decimated series of one trial (``summary.series``)."""

    joints: tuple[str, ...]
    t: tuple[float, ...]
    #: channel -> per sample, per joint values (None: not available)
    channels: Mapping[str, tuple[tuple[float | None, ...], ...]]


@dataclass(frozen=True)
class AdaptationEnd:
    """The controller's adaptation state at the end of a trial, and where it started."""

    robot: str
    controller: str
    joints: tuple[str, ...]
    state: Mapping[str, Any]
    loaded_id: int | None   # the store row the trial started from (None: fresh)


@dataclass(frozen=True)
class TrialRecord:
    index: int
    label: str
    condition: str
    subject: str
    controller: str
    status: str
    end_reason: str | None
    repetition: int
    variables: Mapping[str, Any]
    exercise_time: float | None
    wall_time: float | None
    metrics: Mapping[str, float]
    units: Mapping[str, str]
    assistance: Assistance
    repetitions: int
    samples: TrialSamples | None
    adaptation: AdaptationEnd | None


@dataclass(frozen=True)
class SessionRecord:
    uid: str
    protocol: str
    title: str
    started_at: str
    wall_time: float | None
    short: bool
    aborted: bool
    clock: str
    device: Device
    software: Mapping[str, str]
    verdicts: Sequence[Mapping[str, Any]]
    trials: Sequence[TrialRecord]
    content_hash: str
    source_path: str
    subjects: tuple[str, ...] = field(default=())


def started_at_of(uid: str) -> str | None:
    """``20261217T034552Z-elbow-follow`` -> ``2026-12-17T03:45:52Z`` (None: no stamp)."""
    m = _STAMP.match(uid)
    if m is None:
        return None
    y, mo, d, h, mi, s = m.groups()
    return f'{y}-{mo}-{d}T{h}:{mi}:{s}Z'


def _load_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding='utf-8'))
    except FileNotFoundError:
        raise SessionFolderError(f'{path} is missing: not a finished session folder') from None
    except (OSError, ValueError) as exc:
        raise SessionFolderError(f'{path}: cannot read: {exc}') from exc


def _num(x: Any) -> float | None:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    return float(x)


def trial_units(summary: Mapping[str, Any]) -> dict[str, str]:
    """Unit text of every metric name of one trial summary (session, then trial units)."""
    units: dict[str, str] = {}
    for src in [(summary.get('session') or {}).get('units') or {},
                *[(tr.get('units') or {}) for tr in summary.get('trials') or []]]:
        for k, v in src.items():
            units.setdefault(str(k), str(v))
    if summary.get('notes'):
        units.setdefault('notes_judged', 'notes')
    return units


def _samples(summary: Mapping[str, Any]) -> TrialSamples | None:
    series = summary.get('series') or {}
    joints = tuple(str(j) for j in summary.get('joints') or [])
    t = series.get('t') or []
    if not joints or not t:
        return None
    channels: dict[str, tuple[tuple[float | None, ...], ...]] = {}
    for name in ('position', 'target', 'effort', 'assistance', 'interaction'):
        rows = series.get(name) or []
        if len(rows) != len(t):
            continue
        channels[name] = tuple(
            tuple(_finite_or_none(row[j]) if j < len(row) else None
                  for j in range(len(joints))) for row in rows)
    return TrialSamples(joints, tuple(float(x) for x in t), channels)


def _finite_or_none(x: Any) -> float | None:
    v = _num(x)
    return v if v is not None and math.isfinite(v) else None


def _assistance(metrics: Mapping[str, float]) -> Assistance:
    def opt(name: str) -> float | None:
        v = metrics.get(name)
        return v if v is not None and math.isfinite(v) else None

    count = opt('assistance_count')
    time = opt('assistance_time')
    rc, rt = opt('assistance_count_reported'), opt('assistance_time_reported')
    return Assistance(int(round(count)) if count is not None else 0,
                      time if time is not None else 0.0,
                      int(round(rc)) if rc is not None else None, rt)


def _adaptation(folder: Path, label: str) -> AdaptationEnd | None:
    end = folder / ADAPTATION_DIR / f'{label}.json'
    if not end.is_file():
        return None
    data = _load_json(end)
    if not isinstance(data, dict) or 'state' not in data:
        raise SessionFolderError(f'{end}: not a controller state file (no "state")')
    if 'records_state_id' in data:
        # Still the file the runner wrote: the controller never saved over it.
        return None
    start = folder / ADAPTATION_DIR / f'{label}.start.json'
    loaded: int | None = None
    if start.is_file():
        sdata = _load_json(start)
        raw = sdata.get('records_state_id') if isinstance(sdata, dict) else None
        loaded = int(raw) if isinstance(raw, int) else None
    return AdaptationEnd(str(data.get('robot', '')), str(data.get('controller', '')),
                         tuple(str(j) for j in data.get('joints') or []),
                         dict(data['state']), loaded)


def _device(config: Mapping[str, Any], station: str) -> Device:
    cfg = config.get('configuration') or {}
    robot = str(cfg.get('robot') or '')
    graph = config.get('graph') or []
    executables = [str(n.get('executable', '')) for n in graph if isinstance(n, dict)]
    sim = any(e in _SIM_EXECUTABLES for e in executables)
    if not executables and robot:
        sim = True   # a folder without a graph list comes from a simulated run
    namespace = str((config.get('options') or {}).get('namespace') or '')
    station = station or namespace
    driver = next((e for e in executables if e in _SIM_EXECUTABLES), '')
    if sim:
        model = f'rehab_sim MuJoCo model of {robot} with a virtual patient ({driver or "sim"})'
    else:
        hw = [n for n in graph if isinstance(n, dict) and n.get('role') == 'sim']
        model = f'hardware driver {hw[0].get("executable")}' if hw else 'hardware driver'
    return Device(robot, 'simulation' if sim else 'hardware', station, model)


def _hash(folder: Path, names: Sequence[str]) -> str:
    h = hashlib.sha256()
    for name in names:
        p = folder / name
        if p.is_file():
            h.update(name.encode() + b'\0' + p.read_bytes() + b'\0')
    adapt = folder / ADAPTATION_DIR
    if adapt.is_dir():
        for p in sorted(adapt.glob('*.json')):
            h.update(p.name.encode() + b'\0' + p.read_bytes() + b'\0')
    return h.hexdigest()


def read_session_folder(folder: Path) -> SessionRecord:
    """Read a finished (or interrupted) session folder; raise SessionFolderError when it is
    not one and PseudonymError when a trial's subject is not a pseudonym."""
    folder = Path(folder)
    if not folder.is_dir():
        raise SessionFolderError(f'{folder} is not a directory')
    doc = _load_json(folder / 'metrics.json')
    if not isinstance(doc, dict) or not isinstance(doc.get('trials'), list):
        raise SessionFolderError(f'{folder / "metrics.json"}: no "trials" list; not a '
                                 'rehab-session metrics.json')
    try:
        config = yaml.safe_load((folder / 'config.yaml').read_text(encoding='utf-8')) or {}
    except FileNotFoundError:
        config = {}
    except (OSError, yaml.YAMLError) as exc:
        raise SessionFolderError(f'{folder / "config.yaml"}: cannot read: {exc}') from exc
    verdicts_path = folder / 'verdicts.json'
    verdicts = _load_json(verdicts_path) if verdicts_path.is_file() else []
    versions_path = folder / VERSIONS_FILE
    software: dict[str, str] = {}
    station = ''
    if versions_path.is_file():
        raw = _load_json(versions_path)
        if not isinstance(raw, dict):
            raise SessionFolderError(f'{versions_path}: not a JSON object')
        software = {str(k): str(v) for k, v in (raw.get('software') or {}).items()}
        station = str(raw.get('station') or '')
    cfg = config.get('configuration') or {}
    controller = str((cfg.get('controller') or {}).get('name') or '')
    uid = folder.name
    started = started_at_of(uid)
    if started is None:
        raise SessionFolderError(f'{folder}: the folder name does not start with a UTC stamp '
                                 '(YYYYMMDDTHHMMSSZ-<protocol>) as rehab-session names it')
    trials: list[TrialRecord] = []
    for raw_trial in doc['trials']:
        tr = dict(raw_trial)
        subject = check_pseudonym(tr.get('subject'))
        metrics = {str(k): float(v) for k, v in (tr.get('metrics') or {}).items()
                   if _num(v) is not None}
        summary = tr.get('summary') or {}
        units = trial_units(summary)
        duration = metrics.get('duration')
        trials.append(TrialRecord(
            index=int(tr['index']), label=str(tr.get('label', tr['index'])),
            condition=str(tr.get('condition', '')), subject=subject,
            controller=controller, status=str(tr.get('status', 'unknown')),
            end_reason=(str(tr['end_reason']) if tr.get('end_reason') is not None
                        else (str(tr['error'])[:500] if tr.get('error') else None)),
            repetition=int(tr.get('repetition', 0)), variables=dict(tr.get('vars') or {}),
            exercise_time=duration if duration is not None and math.isfinite(duration)
            else None,
            wall_time=_num(tr.get('wall_time')), metrics=metrics, units=units,
            assistance=_assistance(metrics), repetitions=repetitions_from_metrics(metrics),
            samples=_samples(summary), adaptation=_adaptation(folder, str(tr.get('label')))))
    options = config.get('options') or {}
    return SessionRecord(
        uid=uid, protocol=str(doc.get('protocol', config.get('protocol', ''))),
        title=str(doc.get('title', '')), started_at=started, wall_time=_num(doc.get('wall_time')),
        short=bool(doc.get('short', False)), aborted=bool(doc.get('aborted', False)),
        clock='realtime' if options.get('realtime') else 'lockstep',
        device=_device(config, station), software=software,
        verdicts=[dict(v) for v in verdicts], trials=trials,
        content_hash=_hash(folder, ('metrics.json', 'verdicts.json', 'config.yaml',
                                    VERSIONS_FILE)),
        source_path=str(folder.resolve()),
        subjects=tuple(dict.fromkeys(t.subject for t in trials)))
