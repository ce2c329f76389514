"""The records store on SQLite and on a real PostgreSQL server: write, read, idempotent
import, migration from schema version 1, two concurrent writer processes, privacy."""

from __future__ import annotations

import dataclasses
import json
import math
import multiprocessing
import os
import stat
from pathlib import Path

import pytest
import sqlalchemy as sa
from rehab_records.cli import records as records_cli
from rehab_records.core.folder import read_session_folder
from rehab_records.core.schema import LATEST_VERSION, repetitions_from_metrics, v1_tables
from rehab_records.core.store import RecordsStore, normalize_url
from rehab_records.errors import PseudonymError, RecordsError

from rehab_sim.core.pseudonym import check_pseudonym, is_pseudonym

from . import _golden
from ._workers import record_copies

NOW = '2026-12-17T12:00:00Z'


def _record_all(url: str) -> list[str]:
    with RecordsStore.open(url) as store:
        return [store.record(read_session_folder(f), recorded_at=NOW, recorded_by='import')
                for f in _golden.folders()]


def test_write_then_read_gives_the_session_folders_back(store_url: str) -> None:
    assert _record_all(store_url) == ['added'] * 3
    with RecordsStore.open(store_url) as store:
        assert store.version == LATEST_VERSION == 2
        summaries = store.sessions()
        assert [s.uid for s in summaries] == [f.name for f in _golden.folders()]
        assert store.patients() == [_golden.SUBJECT]
        for folder in _golden.folders():
            doc = _golden.metrics_doc(folder)
            s = store.session(folder.name)
            assert s.protocol == doc['protocol'] == 'records-finger-aan'
            assert s.started_at == (f'{folder.name[0:4]}-{folder.name[4:6]}-{folder.name[6:8]}T'
                                    f'{folder.name[9:11]}:{folder.name[11:13]}:'
                                    f'{folder.name[13:15]}Z')
            assert s.device.robot == 'finger' and s.device.kind == 'simulation'
            versions = json.loads((folder / 'versions.json').read_text())
            assert dict(s.software) == versions['software'] and s.device.station == 'vm'
            verdicts = json.loads((folder / 'verdicts.json').read_text())
            assert [dict(v) for v in s.verdicts] == verdicts
            assert len(s.trials) == len(doc['trials']) == 1
            for t, raw in zip(s.trials, doc['trials'], strict=True):
                assert (t.subject, t.label, t.status) == (raw['subject'], raw['label'],
                                                          raw['status'])
                assert set(t.metrics) == set(raw['metrics'])
                for k, v in raw['metrics'].items():
                    assert _golden.same(t.metrics[k], float(v)), k   # exact, bit for bit
                units = raw['summary']['session']['units']
                assert all(t.units[k] == u for k, u in units.items())
                assert t.units['cycles'] == '1' and t.units['controller.b_alpha.0'] is None
                assert t.assistance.count == int(raw['metrics']['assistance_count'])
                assert t.assistance.time == raw['metrics']['assistance_time']
                assert t.repetitions == int(raw['metrics']['cycles']) == 6
                assert t.exercise_time == raw['metrics']['duration']
                samples = store.samples(s.uid, t.index)
                assert samples is not None
                series = raw['summary']['series']
                assert list(samples.t) == series['t']
                assert samples.joints == ('index', 'middle')
                for ch in ('position', 'target', 'effort', 'interaction'):
                    assert [list(r) for r in samples.channels[ch]] == series[ch], ch
            end = json.loads((folder / 'adaptation' / '000-field-healthy-s00-r0.json')
                             .read_text())
            (ad,) = s.adaptation
            assert dict(ad.state) == end['state'] and ad.controller == 'rbf_aan'
        # The chain of states: each session started from the state the previous one ended.
        history = store.adaptation_history(_golden.SUBJECT, 'finger', 'rbf_aan')
        assert [a.loaded_id for a in history] == [None, history[0].id, history[1].id]
        assert store.latest_adaptation(_golden.SUBJECT, 'finger', 'rbf_aan') == history[-1]
        assert store.latest_adaptation(_golden.SUBJECT, 'finger', 'success_rate_pd') is None


def test_import_is_idempotent_and_refuses_silent_overwrites(store_url: str,
                                                            tmp_path: Path) -> None:
    lab = tmp_path / 'old-sessions'
    for f in _golden.folders():
        _golden.copy_session(f, lab)
    args = ['import', str(lab), '--records', store_url]
    assert records_cli.main(args) == 0
    assert records_cli.main(args) == 0
    with RecordsStore.open(store_url) as store:
        assert len(store.sessions()) == 3
        with store.engine.connect() as conn:
            n_metrics = conn.execute(sa.select(sa.func.count()).select_from(
                store.t.metrics)).scalar_one()
        assert n_metrics == sum(len(_golden.metrics_doc(f)['trials'][0]['metrics'])
                                for f in _golden.folders())
    # The same folder name with other content: refused, then replaced on request.
    changed = lab / _golden.folders()[0].name
    doc = json.loads((changed / 'metrics.json').read_text())
    doc['trials'][0]['metrics']['position_error_rms.index'] = 0.5
    (changed / 'metrics.json').write_text(json.dumps(doc))
    assert records_cli.main(['import', str(changed), '--records', store_url]) == 1
    assert records_cli.main(['import', str(changed), '--records', store_url,
                             '--replace']) == 0
    with RecordsStore.open(store_url) as store:
        assert len(store.sessions()) == 3
        assert store.session(changed.name).trials[0].metrics['position_error_rms.index'] == 0.5


def _insert_v1(conn: sa.Connection, folder: Path) -> None:
    """Write one real session the way schema version 1 stored it (no repetitions, no
    samples)."""
    t = v1_tables()
    rec = read_session_folder(folder)
    patient = conn.execute(sa.insert(t['patients']).values(
        pseudonym=rec.trials[0].subject, created_at=NOW).returning(t['patients'].c.id)
    ).scalar_one()
    device = conn.execute(sa.insert(t['devices']).values(
        robot=rec.device.robot, kind=rec.device.kind, station=rec.device.station,
        model=rec.device.model).returning(t['devices'].c.id)).scalar_one()
    session = conn.execute(sa.insert(t['sessions']).values(
        uid=rec.uid, protocol=rec.protocol, title=rec.title, started_at=rec.started_at,
        wall_time=rec.wall_time, short=rec.short, aborted=rec.aborted, clock=rec.clock,
        device_id=device, content_hash=rec.content_hash, source_path=rec.source_path,
        recorded_at=NOW, recorded_by='import').returning(t['sessions'].c.id)).scalar_one()
    for tr in rec.trials:
        trial = conn.execute(sa.insert(t['trials']).values(
            session_id=session, idx=tr.index, label=tr.label, condition=tr.condition,
            patient_id=patient, controller=tr.controller, status=tr.status,
            end_reason=tr.end_reason, repetition=tr.repetition, variables='{}',
            exercise_time=tr.exercise_time, wall_time=tr.wall_time)
            .returning(t['trials'].c.id)).scalar_one()
        conn.execute(sa.insert(t['metrics']), [
            {'trial_id': trial, 'name': k, 'value': v, 'unit': tr.units.get(k)}
            for k, v in tr.metrics.items()])
        conn.execute(sa.insert(t['assistance']).values(
            trial_id=trial, count=tr.assistance.count, time=tr.assistance.time))


def test_migration_from_version_1_keeps_the_data_and_backfills(store_url: str) -> None:
    old_folder, new_folder = _golden.folders()[0], _golden.folders()[1]
    with RecordsStore.open(store_url, target_version=1) as v1:
        assert v1.version == 1
        with v1.engine.begin() as conn:
            assert 'samples' not in sa.inspect(conn).get_table_names()
            assert 'repetitions' not in {c['name'] for c in
                                         sa.inspect(conn).get_columns('trials')}
            _insert_v1(conn, old_folder)
    with RecordsStore.open(store_url) as store:       # opening migrates 1 -> 2
        assert store.version == 2
        with store.engine.connect() as conn:
            log = conn.execute(sa.text('SELECT version, description FROM schema_version '
                                       'ORDER BY version')).all()
        assert [v for v, _ in log] == [1, 2] and 'repetitions' in log[1][1]
        old = store.session(old_folder.name)
        raw = _golden.metrics_doc(old_folder)['trials'][0]['metrics']
        assert all(_golden.same(old.trials[0].metrics[k], float(v)) for k, v in raw.items())
        # backfilled from the stored metrics: 6 cycles of the finger exercise
        assert old.trials[0].repetitions == repetitions_from_metrics(raw) == 6
        assert store.samples(old.uid, 0) is None          # v1 never had them
        assert store.record(read_session_folder(new_folder), recorded_at=NOW,
                            recorded_by='import') == 'added'
        assert store.samples(new_folder.name, 0) is not None
        assert store.migrate() == []                       # nothing left to apply
        with store.engine.begin() as conn:                 # a store from newer software
            conn.execute(sa.text("INSERT INTO schema_version VALUES (3, 'x', 'future')"))
    with pytest.raises(RecordsError, match='schema version 3'):
        RecordsStore.open(store_url)


def test_two_processes_write_at_once_without_loss(store_url: str) -> None:
    per_worker = 8
    ctx = multiprocessing.get_context('spawn')
    barrier = ctx.Barrier(2)
    folder = str(_golden.folders()[0])
    procs = [ctx.Process(target=record_copies, args=(store_url, folder, w, per_worker,
                                                     barrier)) for w in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0]
    with RecordsStore.open(store_url) as store:
        uids = [s.uid for s in store.sessions()]
        assert len(uids) == 2 * per_worker == len(set(uids))
        # both writers created the same new patient: one row, every trial points to it
        assert store.patients() == ['site2-p017']
        with store.engine.connect() as conn:
            n_metrics = conn.execute(sa.select(sa.func.count()).select_from(
                store.t.metrics)).scalar_one()
            n_samples = conn.execute(sa.select(sa.func.count()).select_from(
                store.t.samples)).scalar_one()
        raw = _golden.metrics_doc(_golden.folders()[0])['trials'][0]
        assert n_metrics == 2 * per_worker * len(raw['metrics'])
        assert n_samples == 2 * per_worker * len(raw['summary']['series']['t']) * 2


def test_sqlite_store_is_owner_only(tmp_path: Path) -> None:
    path = tmp_path / 'lab' / 'records.sqlite'
    with RecordsStore.open(path) as store:
        store.record(read_session_folder(_golden.folders()[0]), recorded_at=NOW,
                     recorded_by='import')
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
        assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
        with store.engine.connect() as conn:   # open: the WAL and its index exist
            conn.execute(sa.text('SELECT 1'))
            for side in (path.with_name(path.name + '-wal'), path.with_name(path.name + '-shm')):
                assert side.exists() and stat.S_IMODE(side.stat().st_mode) == 0o600, side
    loose = tmp_path / 'loose.sqlite'
    loose.touch(mode=0o644)
    os.chmod(loose, 0o644)
    RecordsStore.open(loose).close()
    assert stat.S_IMODE(loose.stat().st_mode) == 0o600
    assert normalize_url(loose).get_backend_name() == 'sqlite'
    assert normalize_url('postgresql://u@h/db').drivername == 'postgresql+psycopg'


@pytest.mark.parametrize('good', ['p017', 'site2-p0017', 'healthy-s00', 'arm_healthy-s03',
                                  'relaxed-s12', 'p1'])
def test_pseudonyms_accepted(good: str) -> None:
    assert check_pseudonym(good) == good


@pytest.mark.parametrize('bad', ['Jane.Doe-1950-03-14', 'jane-doe-1950', 'JaneDoe', 'jdoe1950',
                                 'jane doe', 'jane@clinic.org', 'p2001', 'jane-doe', '',
                                 'healthy-s00-extra', 'p12345', 'x' * 30 + '-p1'])
def test_identifying_subject_ids_refused(bad: str) -> None:
    assert not is_pseudonym(bad)
    with pytest.raises(PseudonymError):
        check_pseudonym(bad)


def test_a_session_with_a_real_name_is_refused_whole(store_url: str, tmp_path: Path) -> None:
    folder = _golden.copy_session(_golden.folders()[0], tmp_path)
    doc = json.loads((folder / 'metrics.json').read_text())
    doc['trials'][0]['subject'] = 'Jane.Doe-1950-03-14'
    (folder / 'metrics.json').write_text(json.dumps(doc))
    with pytest.raises(PseudonymError):
        read_session_folder(folder)
    rec = read_session_folder(_golden.folders()[0])
    bad = dataclasses.replace(rec, trials=[dataclasses.replace(rec.trials[0],
                                                               subject='Jane.Doe')])
    with RecordsStore.open(store_url) as store:
        with pytest.raises(PseudonymError):
            store.record(bad, recorded_at=NOW, recorded_by='import')
        assert store.sessions() == [] and store.patients() == []
    assert records_cli.main(['import', str(folder), '--records', store_url]) == 1


def test_nan_metrics_survive_the_store(store_url: str) -> None:
    rec = read_session_folder(_golden.folders()[0])
    tr = rec.trials[0]
    metrics = {**tr.metrics, 'individuation.index': math.nan, 'task_error_rms': math.inf}
    rec = dataclasses.replace(rec, trials=[dataclasses.replace(tr, metrics=metrics)])
    with RecordsStore.open(store_url) as store:
        store.record(rec, recorded_at=NOW, recorded_by='runner')
        back = store.session(rec.uid).trials[0].metrics
    assert math.isnan(back['individuation.index']) and back['task_error_rms'] == math.inf


def test_a_new_store_folder_made_by_another_station_meanwhile_is_no_error(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Two stations open a new SQLite store at once: the folder may appear between the
    check and the mkdir (a CI rehearsal failed with FileExistsError in the second one)."""
    from rehab_records.core import store as store_module

    lab = tmp_path / 'lab'
    lab.mkdir(mode=0o700)
    real_exists = Path.exists
    monkeypatch.setattr(Path, 'exists',
                        lambda self: False if self == lab else real_exists(self))
    store_module._prepare_sqlite_file(lab / 'records.sqlite')
    assert stat.S_IMODE((lab / 'records.sqlite').stat().st_mode) == 0o600
