"""FHIR R4 and CSV export: every Bundle validates, export -> parse -> values is exact, no
identity or free text about a patient, owner-only files, and the export says what it holds."""

from __future__ import annotations

import copy
import csv
import dataclasses
import json
import math
import stat
from pathlib import Path

import pytest
from rehab_records.cli import records as records_cli
from rehab_records.core.fhir import (
    UCUM,
    bundle_for_session,
    exported_metric,
    parse_bundle,
    privacy_findings,
    validate_bundle,
)
from rehab_records.core.folder import read_session_folder
from rehab_records.core.store import RecordsStore
from rehab_records.errors import ExportError

from . import _golden

NOW = '2026-12-17T12:00:00Z'


@pytest.fixture
def filled(store_url: str) -> str:
    with RecordsStore.open(store_url) as store:
        for f in _golden.folders():
            store.record(read_session_folder(f), recorded_at=NOW, recorded_by='import')
    return store_url


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def test_fhir_export_validates_round_trips_exactly_and_is_private(filled: str,
                                                                  tmp_path: Path) -> None:
    for folder in _golden.folders():
        out = tmp_path / folder.name
        assert records_cli.main(['export', folder.name, '--fhir', '--records', filled,
                                 '--out', str(out)]) == 0
        assert _mode(out) == 0o700
        bundle_path = out / f'{folder.name}.fhir.json'
        assert _mode(bundle_path) == 0o600 and _mode(out / 'MANIFEST.txt') == 0o600
        text = bundle_path.read_text()
        bundle = json.loads(text)
        validate_bundle(bundle)
        assert bundle['type'] == 'collection'
        assert privacy_findings(bundle) == []
        kinds = [e['resource']['resourceType'] for e in bundle['entry']]
        assert kinds.count('Patient') == 1 and kinds.count('Device') == 1
        assert kinds.count('Encounter') == 1 and kinds.count('Observation') > 30
        (patient,) = [e['resource'] for e in bundle['entry']
                      if e['resource']['resourceType'] == 'Patient']
        assert set(patient) == {'resourceType', 'id', 'meta', 'identifier'}
        assert patient['identifier'][0]['value'] == _golden.SUBJECT
        for word in ('birthDate', '"name": "healthy', '"text"', '"gender"', '"address"'):
            assert word not in text
        # export -> parse -> values: exact
        parsed = parse_bundle(text)
        raw = _golden.metrics_doc(folder)['trials'][0]
        expected = {k: float(v) for k, v in raw['metrics'].items() if exported_metric(k)}
        got = parsed.metrics[(_golden.SUBJECT, 0)]
        assert set(got) == set(expected)
        assert all(_golden.same(got[k], v) for k, v in expected.items())
        units = raw['summary']['session']['units']
        assert all(parsed.units[k] == UCUM[u] for k, u in units.items()
                   if k in expected and not math.isnan(expected[k]))
        assert parsed.units['rom_max.index'] == 'm' and parsed.units['strength.index'] == 'N'
        assert parsed.encounter_minutes[_golden.SUBJECT] == expected['duration'] / 60.0
        versions = json.loads((folder / 'versions.json').read_text())['software']
        assert parsed.device_versions == versions
        manifest = (out / 'MANIFEST.txt').read_text()
        assert 'Patients appear by pseudonym only: healthy-s00.' in manifest
        assert 'no name, birth date' in manifest and 'Observation' in manifest


def test_csv_export_per_trial_is_exact(filled: str, tmp_path: Path) -> None:
    folder = _golden.folders()[1]
    out = tmp_path / 'x'
    assert records_cli.main(['export', folder.name[:16], '--csv', '--fhir', '--records',
                             filled, '--out', str(out)]) == 0
    raw = _golden.metrics_doc(folder)['trials'][0]
    label = raw['label']
    metrics_csv = out / 'csv' / f'{label}.metrics.csv'
    samples_csv = out / 'csv' / f'{label}.samples.csv'
    for p in (metrics_csv, samples_csv, out / 'csv' / 'MANIFEST.txt',
              out / 'fhir' / f'{folder.name}.fhir.json'):
        assert _mode(p) == 0o600, p
    with metrics_csv.open() as fh:
        rows = list(csv.DictReader(fh))
    assert {r['name']: float(r['value']) for r in rows} == {
        k: float(v) for k, v in raw['metrics'].items()}
    with samples_csv.open() as fh:
        table = list(csv.reader(fh))
    header, body = table[0], table[1:]
    series = raw['summary']['series']
    assert header[:3] == ['t', 'position.index', 'position.middle']
    assert [float(r[0]) for r in body] == series['t']
    col = header.index('effort.middle')
    assert [float(r[col]) for r in body] == [row[1] for row in series['effort']]
    assert 'samples.csv' in (out / 'csv' / 'MANIFEST.txt').read_text()


def test_absent_numbers_and_a_broken_bundle(filled: str) -> None:
    with RecordsStore.open(filled) as store:
        s = store.session(_golden.folders()[0].name)
    t = s.trials[0]
    odd = {**t.metrics, 'individuation.index': math.nan, 'task_error_rms': math.inf,
           'work.middle': -math.inf}
    s = dataclasses.replace(s, trials=[dataclasses.replace(t, metrics=odd, units={
        **t.units, 'individuation.index': '1', 'task_error_rms': 'm'})])
    bundle = bundle_for_session(s, NOW)
    back = parse_bundle(json.dumps(bundle)).metrics[(_golden.SUBJECT, 0)]
    assert math.isnan(back['individuation.index'])
    assert back['task_error_rms'] == math.inf and back['work.middle'] == -math.inf
    # validation can fail: an Observation without its required status
    broken = copy.deepcopy(bundle)
    obs = next(e['resource'] for e in broken['entry']
               if e['resource']['resourceType'] == 'Observation')
    del obs['status']
    with pytest.raises(ExportError, match='does not validate'):
        validate_bundle(broken)
    # and the privacy check catches a name slipped into a Patient
    leaky = copy.deepcopy(bundle)
    pat = next(e['resource'] for e in leaky['entry']
               if e['resource']['resourceType'] == 'Patient')
    pat['name'] = [{'family': 'Doe'}]
    pat['birthDate'] = '1950-03-14'
    assert len(privacy_findings(leaky)) == 2
    with pytest.raises(ExportError, match='unit'):
        bundle_for_session(dataclasses.replace(s, trials=[dataclasses.replace(
            s.trials[0], units={**s.trials[0].units, 'rom_max.index': 'furlong'})]), NOW)


def test_a_session_of_two_subjects_exports_one_patient_and_encounter_each(
        store_url: str, tmp_path: Path) -> None:
    folder = _golden.copy_session(_golden.folders()[0], tmp_path)
    doc = json.loads((folder / 'metrics.json').read_text())
    other = copy.deepcopy(doc['trials'][0])
    other.update(index=1, subject='relaxed-s00', label='001-field-relaxed-s00-r0')
    other['metrics']['position_error_rms.index'] = 0.25
    other['status'] = 'done'
    failed = copy.deepcopy(other)
    failed.update(index=2, label='002-field-relaxed-s00-r0', status='failed')
    doc['trials'] += [other, failed]
    (folder / 'metrics.json').write_text(json.dumps(doc))
    with RecordsStore.open(store_url) as store:
        store.record(read_session_folder(folder), recorded_at=NOW, recorded_by='import')
        s = store.session(folder.name)
    bundle = bundle_for_session(s, NOW)
    validate_bundle(bundle)
    assert privacy_findings(bundle) == []
    kinds = [e['resource']['resourceType'] for e in bundle['entry']]
    assert kinds.count('Patient') == 2 and kinds.count('Encounter') == 2
    parsed = parse_bundle(json.dumps(bundle))
    assert set(parsed.metrics) == {(_golden.SUBJECT, 0), ('relaxed-s00', 1)}  # no failed
    assert parsed.metrics[('relaxed-s00', 1)]['position_error_rms.index'] == 0.25
    for e in bundle['entry']:
        r = e['resource']
        if r['resourceType'] == 'Observation':
            enc = next(x['resource'] for x in bundle['entry']
                       if x['fullUrl'] == r['encounter']['reference'])
            assert enc['subject'] == r['subject']
