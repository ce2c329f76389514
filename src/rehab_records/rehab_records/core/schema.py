"""The records schema (SQLAlchemy Core) and its migrations, one version at a time.

The same tables on SQLite and PostgreSQL: only portable types (``Integer``, ``String``,
``Text``, ``Double``, ``Boolean``), timestamps as ISO-8601 UTC text (``2026-12-17T03:45:52Z``,
sortable as text), JSON as text. ``schema_version`` holds one row per applied migration.

Version 1: patients (pseudonyms only), devices, sessions, software versions, trials,
metrics, verdicts, assistance, adaptation states.
Version 2: ``trials.repetitions`` (the therapy dose in movement repetitions, backfilled from
the stored metrics) and ``samples`` (each trial's decimated time series, so a CSV export
needs no bag).

A migration is a function of an open connection inside the caller's transaction. The
tables of an older version are frozen here (``_v1_tables``); the current schema is the
older one plus each version's change, so queries and migrations cannot drift apart.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import sqlalchemy as sa

__all__ = ['LATEST_VERSION', 'MIGRATIONS', 'Migration', 'Tables', 'current_tables',
           'dumps', 'plain', 'repetitions_from_metrics', 'v1_tables']


def _v1_tables(md: sa.MetaData) -> dict[str, sa.Table]:
    """Every table exactly as schema version 1 created it."""
    fk = sa.ForeignKey
    t: dict[str, sa.Table] = {}
    t['schema_version'] = sa.Table(
        'schema_version', md,
        sa.Column('version', sa.Integer, primary_key=True, autoincrement=False),
        sa.Column('applied_at', sa.String(32), nullable=False),
        sa.Column('description', sa.Text, nullable=False))
    t['patients'] = sa.Table(
        'patients', md,
        sa.Column('id', sa.Integer, primary_key=True),
        sa.Column('pseudonym', sa.String(40), nullable=False, unique=True),
        sa.Column('created_at', sa.String(32), nullable=False))
    t['devices'] = sa.Table(
        'devices', md,
        sa.Column('id', sa.Integer, primary_key=True),
        sa.Column('robot', sa.String(64), nullable=False),
        sa.Column('kind', sa.String(32), nullable=False),     # simulation | hardware
        sa.Column('station', sa.String(200), nullable=False),
        sa.Column('model', sa.Text, nullable=False),          # what the device is
        sa.UniqueConstraint('robot', 'kind', 'station', name='uq_devices'))
    t['sessions'] = sa.Table(
        'sessions', md,
        sa.Column('id', sa.Integer, primary_key=True),
        sa.Column('uid', sa.String(200), nullable=False, unique=True),
        sa.Column('protocol', sa.String(200), nullable=False),
        sa.Column('title', sa.Text, nullable=False),
        sa.Column('started_at', sa.String(32), nullable=False),
        sa.Column('wall_time', sa.Double, nullable=True),
        sa.Column('short', sa.Boolean, nullable=False),
        sa.Column('aborted', sa.Boolean, nullable=False),
        sa.Column('clock', sa.String(16), nullable=False),    # lockstep | realtime
        sa.Column('device_id', sa.Integer, fk('devices.id'), nullable=False),
        sa.Column('content_hash', sa.String(64), nullable=False),
        sa.Column('source_path', sa.Text, nullable=False),
        sa.Column('recorded_at', sa.String(32), nullable=False),
        sa.Column('recorded_by', sa.String(32), nullable=False))  # runner | import
    t['software'] = sa.Table(
        'software', md,
        sa.Column('session_id', sa.Integer, fk('sessions.id', ondelete='CASCADE'),
                  primary_key=True),
        sa.Column('component', sa.String(100), primary_key=True),
        sa.Column('version', sa.String(200), nullable=False))
    t['trials'] = sa.Table(
        'trials', md,
        sa.Column('id', sa.Integer, primary_key=True),
        sa.Column('session_id', sa.Integer, fk('sessions.id', ondelete='CASCADE'), nullable=False),
        sa.Column('idx', sa.Integer, nullable=False),
        sa.Column('label', sa.String(200), nullable=False),
        sa.Column('condition', sa.String(200), nullable=False),
        sa.Column('patient_id', sa.Integer, fk('patients.id'), nullable=False),
        sa.Column('controller', sa.String(64), nullable=False),
        sa.Column('status', sa.String(16), nullable=False),
        sa.Column('end_reason', sa.Text, nullable=True),
        sa.Column('repetition', sa.Integer, nullable=False),
        sa.Column('variables', sa.Text, nullable=False),      # JSON object
        sa.Column('exercise_time', sa.Double, nullable=True),  # s of exercise (metric duration)
        sa.Column('wall_time', sa.Double, nullable=True),
        sa.UniqueConstraint('session_id', 'idx', name='uq_trials'))
    t['metrics'] = sa.Table(
        'metrics', md,
        sa.Column('trial_id', sa.Integer, fk('trials.id', ondelete='CASCADE'), primary_key=True),
        sa.Column('name', sa.String(200), primary_key=True),
        sa.Column('value', sa.Double, nullable=True),         # NULL: not a number (NaN)
        sa.Column('unit', sa.String(32), nullable=True))      # the analyzer's unit text
    t['verdicts'] = sa.Table(
        'verdicts', md,
        sa.Column('session_id', sa.Integer, fk('sessions.id', ondelete='CASCADE'),
                  primary_key=True),
        sa.Column('idx', sa.Integer, primary_key=True),
        sa.Column('assertion', sa.Text, nullable=False),
        sa.Column('expected', sa.Text, nullable=False),
        sa.Column('value', sa.Text, nullable=False),          # JSON
        sa.Column('passed', sa.Boolean, nullable=False))
    t['assistance'] = sa.Table(
        'assistance', md,
        sa.Column('trial_id', sa.Integer, fk('trials.id', ondelete='CASCADE'), primary_key=True),
        sa.Column('count', sa.Integer, nullable=False),
        sa.Column('time', sa.Double, nullable=False),          # s
        sa.Column('reported_count', sa.Integer, nullable=True),
        sa.Column('reported_time', sa.Double, nullable=True))
    t['adaptation_states'] = sa.Table(
        'adaptation_states', md,
        sa.Column('id', sa.Integer, primary_key=True),
        sa.Column('patient_id', sa.Integer, fk('patients.id'), nullable=False),
        sa.Column('robot', sa.String(64), nullable=False),
        sa.Column('controller', sa.String(64), nullable=False),
        sa.Column('session_id', sa.Integer, fk('sessions.id', ondelete='CASCADE'), nullable=False),
        sa.Column('trial_id', sa.Integer, fk('trials.id', ondelete='CASCADE'), nullable=False,
                  unique=True),
        sa.Column('joints', sa.Text, nullable=False),         # JSON list
        sa.Column('state', sa.Text, nullable=False),          # JSON: Controller.get_state()
        sa.Column('loaded_id', sa.Integer, fk('adaptation_states.id', ondelete='SET NULL'),
                  nullable=True))                              # what the trial started from
    return t


def v1_tables() -> dict[str, sa.Table]:
    """Version 1's tables on a metadata of their own (migration tests write through them)."""
    return _v1_tables(sa.MetaData())


def _v2_samples(md: sa.MetaData) -> sa.Table:
    return sa.Table(
        'samples', md,
        sa.Column('trial_id', sa.Integer, sa.ForeignKey('trials.id', ondelete='CASCADE'),
                  primary_key=True),
        sa.Column('k', sa.Integer, primary_key=True, autoincrement=False),   # sample
        sa.Column('j', sa.Integer, primary_key=True, autoincrement=False),   # joint index
        sa.Column('joint', sa.String(64), nullable=False),
        sa.Column('t', sa.Double, nullable=False),             # s, robot clock
        sa.Column('position', sa.Double, nullable=True),      # rad or m
        sa.Column('target', sa.Double, nullable=True),
        sa.Column('effort', sa.Double, nullable=True),        # N*m or N
        sa.Column('assistance', sa.Double, nullable=True),
        sa.Column('interaction', sa.Double, nullable=True))


@dataclass(frozen=True)
class Tables:
    """The current schema's tables."""

    metadata: sa.MetaData
    schema_version: sa.Table
    patients: sa.Table
    devices: sa.Table
    sessions: sa.Table
    software: sa.Table
    trials: sa.Table
    metrics: sa.Table
    verdicts: sa.Table
    assistance: sa.Table
    adaptation_states: sa.Table
    samples: sa.Table


def current_tables() -> Tables:
    md = sa.MetaData()
    t = _v1_tables(md)
    t['trials'].append_column(sa.Column('repetitions', sa.Integer, nullable=True))   # v2
    samples = _v2_samples(md)                                                          # v2
    return Tables(md, samples=samples, **t)


def repetitions_from_metrics(metrics: Mapping[str, float | None]) -> int:
    """Movement repetitions of one trial, the unit of therapy dose next to minutes.

    Cycles of a cyclic exercise (``cycles``), else notes of the note game
    (``notes_judged``), else the trajectory's segments (distinct ``segment<k>.`` prefixes:
    one per movement), else one movement.
    """
    for key in ('cycles', 'notes_judged'):
        v = metrics.get(key)
        if v is not None and v == v and v >= 1:
            return int(round(v))
    segments = {name.split('.', 1)[0] for name in metrics
                if name.startswith('segment') and name[7:].split('.', 1)[0].isdigit()}
    return max(1, len(segments))


# --- migrations ----------------------------------------------------------------------------

def _to_v1(conn: sa.Connection) -> None:
    md = sa.MetaData()
    _v1_tables(md)
    md.create_all(conn)


def _to_v2(conn: sa.Connection) -> None:
    conn.execute(sa.text('ALTER TABLE trials ADD COLUMN repetitions INTEGER'))
    md = sa.MetaData()
    old = _v1_tables(md)
    _v2_samples(md).create(conn)
    metrics = old['metrics']
    per_trial: dict[int, dict[str, float | None]] = {}
    for trial_id, name, value in conn.execute(
            sa.select(metrics.c.trial_id, metrics.c.name, metrics.c.value)):
        per_trial.setdefault(int(trial_id), {})[str(name)] = value
    trials = sa.table('trials', sa.column('id'), sa.column('repetitions'))
    for (trial_id,) in conn.execute(sa.select(old['trials'].c.id)).all():
        reps = repetitions_from_metrics(per_trial.get(int(trial_id), {}))
        conn.execute(sa.update(trials).where(trials.c.id == trial_id)
                     .values(repetitions=reps))


@dataclass(frozen=True)
class Migration:
    version: int
    description: str
    apply: Callable[[sa.Connection], None]


MIGRATIONS: tuple[Migration, ...] = (
    Migration(1, 'patients, devices, sessions, software, trials, metrics, verdicts, '
                 'assistance, adaptation states', _to_v1),
    Migration(2, 'trials.repetitions (therapy dose, backfilled from metrics) and samples '
                 '(decimated time series per trial)', _to_v2),
)
LATEST_VERSION = MIGRATIONS[-1].version


def plain(value: object) -> object:
    """``value`` with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


def dumps(value: object) -> str:
    """JSON text as the store keeps it: sorted keys, non-finite numbers as null."""
    return json.dumps(plain(value), sort_keys=True, allow_nan=False, default=str)
