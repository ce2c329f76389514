"""The records store: one SQLite file per lab by default, the same schema on PostgreSQL.

``RecordsStore.open(url)`` takes a path (``/lab/records.sqlite``), an SQLite URL
(``sqlite:////lab/records.sqlite``) or a PostgreSQL URL (``postgresql://user@host/db``, driven
by psycopg 3). It creates an SQLite file on first use with mode 0600 (its directory 0700 when
it is created too), tightens an existing file to 0600, and brings the schema to the latest
version (``schema.MIGRATIONS``), refusing a store newer than this code.

Concurrency: several stations may write at once. SQLite runs in WAL mode, every write
transaction starts with ``BEGIN IMMEDIATE`` (writers queue on the lock, waiting up to
``busy_timeout``); PostgreSQL relies on its row locks, and a migration holds an advisory lock.
Rows that several sessions share (patients, devices) are inserted with ``ON CONFLICT DO
NOTHING`` and read back, so two writers adding the same new patient both succeed.

Time never comes from a clock here: ``record`` takes the recording time as an argument.
"""

from __future__ import annotations

import json
import math
import os
import stat
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from sqlalchemy.engine import URL, make_url

from rehab_records.core.folder import (
    Assistance,
    Device,
    SessionRecord,
    TrialRecord,
    TrialSamples,
)
from rehab_records.core.schema import LATEST_VERSION, MIGRATIONS, Tables, current_tables, dumps
from rehab_records.errors import RecordsError
from rehab_sim.core.pseudonym import check_pseudonym

__all__ = ['RecordsStore', 'StoredAdaptation', 'StoredSession', 'StoredTrial',
           'SessionSummary', 'normalize_url', 'safe_url']

BUSY_TIMEOUT_MS = 60_000
_ADVISORY_KEY = 190_019   # pg_advisory_xact_lock key of the schema migration
_SAMPLE_CHANNELS = ('position', 'target', 'effort', 'assistance', 'interaction')


def normalize_url(url: str | Path) -> URL:
    """A path or URL -> the SQLAlchemy URL with its driver (pysqlite, psycopg 3)."""
    text = str(url)
    if '://' not in text:
        return URL.create('sqlite', database=str(Path(text).expanduser().resolve()))
    u = make_url(text)
    if u.get_backend_name() == 'postgresql':
        return u.set(drivername='postgresql+psycopg')
    if u.get_backend_name() == 'sqlite':
        return u
    raise RecordsError(f'records URL {u.render_as_string(hide_password=True)}: only sqlite '
                       'and postgresql are supported')


def safe_url(url: str | Path) -> str:
    """The URL as it may be printed (no password)."""
    try:
        return normalize_url(url).render_as_string(hide_password=True)
    except (RecordsError, sa.exc.ArgumentError):
        return '<invalid records URL>'


def _prepare_sqlite_file(path: Path) -> None:
    """Create the store's file (0600) and folder (0700) if they are missing; safe when two
    stations open a new store at once (either may create them first)."""
    if not path.parent.exists():
        # exist_ok: another process may create it between the check and the mkdir (seen in
        # CI: two stations opening a new store, FileExistsError in the second).
        path.parent.mkdir(parents=True, mode=0o700, exist_ok=True)
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
    except FileExistsError:
        mode = stat.S_IMODE(path.stat().st_mode)
        if mode & 0o077:
            path.chmod(mode & 0o700)
        return
    os.close(fd)


def _nan_to_none(v: float | None) -> float | None:
    return None if v is None or math.isnan(v) else float(v)


def _none_to_nan(v: Any) -> float:
    return math.nan if v is None else float(v)


@dataclass(frozen=True)
class SessionSummary:
    uid: str
    protocol: str
    started_at: str
    robot: str
    subjects: tuple[str, ...]
    trials: int
    trials_done: int
    verdicts: int
    verdicts_passed: int
    recorded_by: str


@dataclass(frozen=True)
class StoredTrial:
    index: int
    label: str
    condition: str
    subject: str
    controller: str
    status: str
    end_reason: str | None
    repetition: int
    repetitions: int | None
    variables: Mapping[str, Any]
    exercise_time: float | None
    wall_time: float | None
    metrics: Mapping[str, float]           # NaN where the analyzer had no number
    units: Mapping[str, str | None]
    assistance: Assistance


@dataclass(frozen=True)
class StoredAdaptation:
    id: int
    subject: str
    robot: str
    controller: str
    session_uid: str
    trial_index: int
    joints: tuple[str, ...]
    state: Mapping[str, Any]
    loaded_id: int | None


@dataclass(frozen=True)
class StoredSession:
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
    trials: Sequence[StoredTrial]
    adaptation: Sequence[StoredAdaptation]
    content_hash: str
    source_path: str
    recorded_at: str
    recorded_by: str


class RecordsStore:
    """Open with :meth:`open`; close with :meth:`close` (or use it as a context manager)."""

    def __init__(self, engine: sa.Engine, tables: Tables) -> None:
        self.engine = engine
        self.t = tables
        self.dialect = engine.dialect.name

    # -- opening, schema ------------------------------------------------------------------
    @classmethod
    def open(cls, url: str | Path, *, target_version: int | None = None) -> RecordsStore:
        """Connect and migrate to ``target_version`` (default: the latest)."""
        u = normalize_url(url)
        if u.get_backend_name() == 'sqlite':
            if not u.database or u.database == ':memory:':
                raise RecordsError('an in-memory SQLite store cannot be shared: give a file')
            _prepare_sqlite_file(Path(u.database))
            engine = sa.create_engine(u, poolclass=sa.pool.NullPool)
            _sqlite_events(engine)
        else:
            engine = sa.create_engine(u, pool_pre_ping=True, pool_size=2, max_overflow=2)
        store = cls(engine, current_tables())
        try:
            store.migrate(LATEST_VERSION if target_version is None else target_version)
        except sa.exc.OperationalError as exc:
            engine.dispose()
            raise RecordsError(f'records store {u.render_as_string(hide_password=True)}: '
                               f'{str(exc.orig).strip()}') from exc
        except BaseException:
            engine.dispose()
            raise
        return store

    def close(self) -> None:
        self.engine.dispose()

    def __enter__(self) -> RecordsStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextmanager
    def _write(self) -> Iterator[sa.Connection]:
        with self.engine.connect() as conn:
            conn.execution_options(rehab_write=True)
            with conn.begin():
                yield conn

    @contextmanager
    def _read(self) -> Iterator[sa.Connection]:
        with self.engine.connect() as conn, conn.begin():
            yield conn

    @staticmethod
    def _version_of(conn: sa.Connection) -> int:
        if not sa.inspect(conn).has_table('schema_version'):
            return 0
        v = conn.execute(sa.text('SELECT MAX(version) FROM schema_version')).scalar()
        return int(v or 0)

    @property
    def version(self) -> int:
        with self._read() as conn:
            return self._version_of(conn)

    def migrate(self, target: int = LATEST_VERSION) -> list[int]:
        """Apply the migrations up to ``target``; returns the versions applied."""
        if not 1 <= target <= LATEST_VERSION:
            raise RecordsError(f'schema version {target} does not exist (1..{LATEST_VERSION})')
        applied: list[int] = []
        with self._write() as conn:
            if self.dialect == 'postgresql':
                conn.execute(sa.text('SELECT pg_advisory_xact_lock(:k)'), {'k': _ADVISORY_KEY})
            current = self._version_of(conn)
            if current > LATEST_VERSION:
                raise RecordsError(f'the records store is at schema version {current}; this '
                                   f'rehab_records knows versions up to {LATEST_VERSION}: '
                                   'update the software before using this store')
            for m in MIGRATIONS:
                if current < m.version <= target:
                    m.apply(conn)
                    conn.execute(sa.text(
                        'INSERT INTO schema_version (version, applied_at, description) '
                        'VALUES (:v, :at, :d)'), {'v': m.version, 'at': _now_text(conn),
                                                  'd': m.description})
                    applied.append(m.version)
        return applied

    # -- writing --------------------------------------------------------------------------
    def _insert(self, table: sa.Table) -> Any:
        if self.dialect == 'postgresql':
            from sqlalchemy.dialects.postgresql import insert as pg_insert
            return pg_insert(table)
        from sqlalchemy.dialects.sqlite import insert as sqlite_insert
        return sqlite_insert(table)

    def _patient_id(self, conn: sa.Connection, pseudonym: str, now: str) -> int:
        p = self.t.patients
        conn.execute(self._insert(p).values(pseudonym=check_pseudonym(pseudonym),
                                            created_at=now)
                     .on_conflict_do_nothing(index_elements=['pseudonym']))
        return int(conn.execute(sa.select(p.c.id).where(p.c.pseudonym == pseudonym))
                   .scalar_one())

    def _device_id(self, conn: sa.Connection, d: Device) -> int:
        t = self.t.devices
        conn.execute(self._insert(t).values(robot=d.robot, kind=d.kind, station=d.station,
                                            model=d.model)
                     .on_conflict_do_nothing(index_elements=['robot', 'kind', 'station']))
        return int(conn.execute(sa.select(t.c.id).where(
            t.c.robot == d.robot, t.c.kind == d.kind, t.c.station == d.station)).scalar_one())

    def record(self, rec: SessionRecord, *, recorded_at: str, recorded_by: str,
               replace: bool = False) -> str:
        """Write one session; returns 'added', 'unchanged' (the same content is already
        there) or 'replaced'. A session of the same uid with other content is refused
        unless ``replace``."""
        t = self.t
        for tr in rec.trials:
            check_pseudonym(tr.subject)
        with self._write() as conn:
            row = conn.execute(sa.select(t.sessions.c.id, t.sessions.c.content_hash)
                               .where(t.sessions.c.uid == rec.uid)).first()
            outcome = 'added'
            if row is not None:
                if row.content_hash == rec.content_hash:
                    return 'unchanged'
                if not replace:
                    raise RecordsError(
                        f'session {rec.uid} is in the store already with other content '
                        '(another station, or the folder changed since); give --replace '
                        'to overwrite it')
                conn.execute(sa.delete(t.sessions).where(t.sessions.c.id == row.id))
                outcome = 'replaced'
            device_id = self._device_id(conn, rec.device)
            session_id = int(conn.execute(sa.insert(t.sessions).values(
                uid=rec.uid, protocol=rec.protocol, title=rec.title, started_at=rec.started_at,
                wall_time=rec.wall_time, short=rec.short, aborted=rec.aborted,
                clock=rec.clock, device_id=device_id, content_hash=rec.content_hash,
                source_path=rec.source_path, recorded_at=recorded_at,
                recorded_by=recorded_by).returning(t.sessions.c.id)).scalar_one())
            if rec.software:
                conn.execute(sa.insert(t.software), [
                    {'session_id': session_id, 'component': k, 'version': v}
                    for k, v in sorted(rec.software.items())])
            if rec.verdicts:
                conn.execute(sa.insert(t.verdicts), [
                    {'session_id': session_id, 'idx': i,
                     'assertion': str(v.get('assertion', '')),
                     'expected': str(v.get('expected', '')), 'value': dumps(v.get('value')),
                     'passed': bool(v.get('passed', False))}
                    for i, v in enumerate(rec.verdicts)])
            patients = {s: self._patient_id(conn, s, recorded_at)
                        for s in dict.fromkeys(tr.subject for tr in rec.trials)}
            for tr in rec.trials:
                self._record_trial(conn, session_id, patients[tr.subject], tr)
        return outcome

    def _record_trial(self, conn: sa.Connection, session_id: int, patient_id: int,
                      tr: TrialRecord) -> None:
        t = self.t
        trial_id = int(conn.execute(sa.insert(t.trials).values(
            session_id=session_id, idx=tr.index, label=tr.label, condition=tr.condition,
            patient_id=patient_id, controller=tr.controller, status=tr.status,
            end_reason=tr.end_reason, repetition=tr.repetition, variables=dumps(tr.variables),
            exercise_time=tr.exercise_time, wall_time=tr.wall_time,
            repetitions=tr.repetitions).returning(t.trials.c.id)).scalar_one())
        if tr.metrics:
            conn.execute(sa.insert(t.metrics), [
                {'trial_id': trial_id, 'name': k, 'value': _nan_to_none(v),
                 'unit': tr.units.get(k)} for k, v in sorted(tr.metrics.items())])
        a = tr.assistance
        conn.execute(sa.insert(t.assistance).values(
            trial_id=trial_id, count=a.count, time=a.time, reported_count=a.reported_count,
            reported_time=a.reported_time))
        if tr.samples is not None:
            self._record_samples(conn, trial_id, tr.samples)
        ad = tr.adaptation
        if ad is not None:
            loaded = ad.loaded_id
            if loaded is not None and conn.execute(
                    sa.select(t.adaptation_states.c.id)
                    .where(t.adaptation_states.c.id == loaded)).first() is None:
                loaded = None
            conn.execute(sa.insert(t.adaptation_states).values(
                patient_id=patient_id, robot=ad.robot, controller=ad.controller,
                session_id=session_id, trial_id=trial_id, joints=json.dumps(list(ad.joints)),
                state=json.dumps(ad.state, sort_keys=True), loaded_id=loaded))

    def _record_samples(self, conn: sa.Connection, trial_id: int, s: TrialSamples) -> None:
        rows: list[dict[str, Any]] = []
        for k, t in enumerate(s.t):
            for j, joint in enumerate(s.joints):
                row: dict[str, Any] = {'trial_id': trial_id, 'k': k, 'j': j, 'joint': joint,
                                       't': t}
                for ch in _SAMPLE_CHANNELS:
                    values = s.channels.get(ch)
                    row[ch] = values[k][j] if values is not None else None
                rows.append(row)
        for i in range(0, len(rows), 5000):
            conn.execute(sa.insert(self.t.samples), rows[i:i + 5000])

    # -- reading --------------------------------------------------------------------------
    def _session_row(self, conn: sa.Connection, uid: str) -> Any:
        s = self.t.sessions
        row = conn.execute(sa.select(s).where(s.c.uid == uid)).first()
        if row is not None:
            return row
        rows = conn.execute(sa.select(s).where(s.c.uid.startswith(uid, autoescape=True))
                            .order_by(s.c.started_at)).all()
        if len(rows) == 1:
            return rows[0]
        if not rows:
            raise RecordsError(f'no session {uid!r} in the store (rehab-records list)')
        raise RecordsError(f'{uid!r} matches {len(rows)} sessions: '
                           f'{", ".join(r.uid for r in rows[:5])}...; give more of it')

    def sessions(self, subject: str | None = None) -> list[SessionSummary]:
        """Every session (of ``subject``), oldest first."""
        t = self.t
        with self._read() as conn:
            q = (sa.select(t.sessions.c.id, t.sessions.c.uid, t.sessions.c.protocol,
                           t.sessions.c.started_at, t.sessions.c.recorded_by, t.devices.c.robot)
                 .join(t.devices, t.devices.c.id == t.sessions.c.device_id)
                 .order_by(t.sessions.c.started_at, t.sessions.c.uid))
            if subject is not None:
                q = q.where(t.sessions.c.id.in_(
                    sa.select(t.trials.c.session_id)
                    .join(t.patients, t.patients.c.id == t.trials.c.patient_id)
                    .where(t.patients.c.pseudonym == subject)))
            out: list[SessionSummary] = []
            for r in conn.execute(q).all():
                trials = conn.execute(
                    sa.select(t.patients.c.pseudonym, t.trials.c.status)
                    .join(t.patients, t.patients.c.id == t.trials.c.patient_id)
                    .where(t.trials.c.session_id == r.id).order_by(t.trials.c.idx)).all()
                verdicts = conn.execute(sa.select(t.verdicts.c.passed)
                                        .where(t.verdicts.c.session_id == r.id)).all()
                out.append(SessionSummary(
                    r.uid, r.protocol, r.started_at, r.robot,
                    tuple(dict.fromkeys(x.pseudonym for x in trials)), len(trials),
                    sum(x.status == 'done' for x in trials), len(verdicts),
                    sum(bool(v.passed) for v in verdicts), r.recorded_by))
        return out

    def patients(self) -> list[str]:
        with self._read() as conn:
            return [str(r[0]) for r in conn.execute(
                sa.select(self.t.patients.c.pseudonym).order_by(self.t.patients.c.pseudonym))]

    def session(self, uid: str, subject: str | None = None) -> StoredSession:
        """One session by uid (or a unique prefix of it); only ``subject``'s trials when
        given."""
        t = self.t
        with self._read() as conn:
            s = self._session_row(conn, uid)
            d = conn.execute(sa.select(t.devices).where(t.devices.c.id == s.device_id)).one()
            software = {r.component: r.version for r in conn.execute(
                sa.select(t.software).where(t.software.c.session_id == s.id))}
            verdicts = [{'assertion': r.assertion, 'expected': r.expected,
                         'value': json.loads(r.value), 'passed': bool(r.passed)}
                        for r in conn.execute(sa.select(t.verdicts)
                                              .where(t.verdicts.c.session_id == s.id)
                                              .order_by(t.verdicts.c.idx))]
            q = (sa.select(t.trials, t.patients.c.pseudonym)
                 .join(t.patients, t.patients.c.id == t.trials.c.patient_id)
                 .where(t.trials.c.session_id == s.id).order_by(t.trials.c.idx))
            if subject is not None:
                q = q.where(t.patients.c.pseudonym == subject)
            trials = [self._trial(conn, r) for r in conn.execute(q).all()]
            adapt = self._adaptations(conn, t.adaptation_states.c.session_id == s.id)
        return StoredSession(
            s.uid, s.protocol, s.title, s.started_at, s.wall_time, bool(s.short),
            bool(s.aborted), s.clock, Device(d.robot, d.kind, d.station, d.model), software,
            verdicts, trials, adapt, s.content_hash, s.source_path, s.recorded_at,
            s.recorded_by)

    def _trial(self, conn: sa.Connection, r: Any) -> StoredTrial:
        t = self.t
        metrics: dict[str, float] = {}
        units: dict[str, str | None] = {}
        for m in conn.execute(sa.select(t.metrics).where(t.metrics.c.trial_id == r.id)
                              .order_by(t.metrics.c.name)):
            metrics[m.name] = _none_to_nan(m.value)
            units[m.name] = m.unit
        # a mapping: a Row's own ``count`` method hides the column ``count``
        a = conn.execute(sa.select(t.assistance).where(t.assistance.c.trial_id == r.id)
                         ).mappings().first()
        assistance = (Assistance(int(a['count']), float(a['time']), a['reported_count'],
                                 a['reported_time']) if a is not None
                      else Assistance(0, 0.0, None, None))
        return StoredTrial(
            int(r.idx), r.label, r.condition, r.pseudonym, r.controller, r.status,
            r.end_reason, int(r.repetition), r.repetitions, json.loads(r.variables),
            r.exercise_time, r.wall_time, metrics, units, assistance)

    def _adaptations(self, conn: sa.Connection, where: Any) -> list[StoredAdaptation]:
        t = self.t
        q = (sa.select(t.adaptation_states, t.patients.c.pseudonym, t.sessions.c.uid,
                       t.trials.c.idx)
             .join(t.patients, t.patients.c.id == t.adaptation_states.c.patient_id)
             .join(t.sessions, t.sessions.c.id == t.adaptation_states.c.session_id)
             .join(t.trials, t.trials.c.id == t.adaptation_states.c.trial_id)
             .where(where).order_by(t.sessions.c.started_at, t.sessions.c.uid, t.trials.c.idx))
        return [StoredAdaptation(int(r.id), r.pseudonym, r.robot, r.controller, r.uid,
                                 int(r.idx), tuple(json.loads(r.joints)), json.loads(r.state),
                                 r.loaded_id)
                for r in conn.execute(q).all()]

    def history(self, subject: str) -> list[StoredSession]:
        """Every session of ``subject``, oldest first, holding only the subject's trials."""
        check_pseudonym(subject)
        return [self.session(s.uid, subject) for s in self.sessions(subject)]

    def adaptation_history(self, subject: str, robot: str, controller: str
                           ) -> list[StoredAdaptation]:
        """The adaptation states ``subject``'s finished trials with this robot and
        controller ended with, oldest first (session start, then trial index)."""
        t = self.t
        with self._read() as conn:
            return self._adaptations(conn, sa.and_(
                t.patients.c.pseudonym == subject, t.adaptation_states.c.robot == robot,
                t.adaptation_states.c.controller == controller,
                t.trials.c.status == 'done'))

    def latest_adaptation(self, subject: str, robot: str, controller: str
                          ) -> StoredAdaptation | None:
        """The newest of :meth:`adaptation_history`, or None."""
        rows = self.adaptation_history(subject, robot, controller)
        return rows[-1] if rows else None

    def samples(self, uid: str, trial_index: int) -> TrialSamples | None:
        t = self.t
        with self._read() as conn:
            s = self._session_row(conn, uid)
            trial_id = conn.execute(sa.select(t.trials.c.id).where(
                t.trials.c.session_id == s.id, t.trials.c.idx == trial_index)).scalar()
            if trial_id is None:
                raise RecordsError(f'session {s.uid} has no trial {trial_index}')
            # Mappings, not rows: a Row's own ``t`` attribute hides the column ``t``.
            rows = conn.execute(sa.select(t.samples).where(t.samples.c.trial_id == trial_id)
                                .order_by(t.samples.c.k, t.samples.c.j)).mappings().all()
        if not rows:
            return None
        joints = [str(r['joint']) for r in sorted({int(r['j']): r for r in rows}.values(),
                                                  key=lambda r: int(r['j']))]
        n_k = max(int(r['k']) for r in rows) + 1
        times: list[float] = [math.nan] * n_k
        grid: dict[str, list[list[float | None]]] = {
            ch: [[None] * len(joints) for _ in range(n_k)] for ch in _SAMPLE_CHANNELS}
        for r in rows:
            times[int(r['k'])] = float(r['t'])
            for ch in _SAMPLE_CHANNELS:
                grid[ch][int(r['k'])][int(r['j'])] = r[ch]
        channels = {ch: tuple(tuple(row) for row in grid[ch]) for ch in _SAMPLE_CHANNELS
                    if any(v is not None for row in grid[ch] for v in row)}
        return TrialSamples(tuple(joints), tuple(times), channels)


def _now_text(conn: sa.Connection) -> str:
    """The database's own time for the migration log (the core never reads a clock)."""
    if conn.dialect.name == 'postgresql':
        q = "SELECT to_char(now() AT TIME ZONE 'UTC', 'YYYY-MM-DD\"T\"HH24:MI:SS\"Z\"')"
    else:
        q = "SELECT strftime('%Y-%m-%dT%H:%M:%SZ', 'now')"
    return str(conn.execute(sa.text(q)).scalar_one())


def _sqlite_events(engine: sa.Engine) -> None:
    """WAL, foreign keys, a busy timeout, and BEGIN IMMEDIATE for write transactions (the
    SQLAlchemy recipe for pysqlite: the driver's own transaction handling is turned off)."""

    @sa.event.listens_for(engine, 'connect')
    def _connect(dbapi_conn: Any, record: Any) -> None:
        dbapi_conn.isolation_level = None
        cur = dbapi_conn.cursor()
        cur.execute(f'PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}')
        cur.execute('PRAGMA foreign_keys = ON')
        cur.execute('PRAGMA journal_mode = WAL')
        cur.execute('PRAGMA synchronous = FULL')
        cur.close()

    @sa.event.listens_for(engine, 'begin')
    def _begin(conn: sa.Connection) -> None:
        write = conn.get_execution_options().get('rehab_write', False)
        conn.exec_driver_sql('BEGIN IMMEDIATE' if write else 'BEGIN')
