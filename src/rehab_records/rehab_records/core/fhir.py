"""FHIR R4 (4.0.1) export of one stored session, validated with ``fhir.resources``.

One ``collection`` Bundle per session holds:

* one **Patient** per subject: an identifier with the pseudonym, nothing else (no name,
  birth date, gender, address, telecom, narrative); ``meta.security`` says PSEUDED;
* one **Device**: the robot (simulated or the hardware driver), the station, and the
  software versions the session ran with (``Device.version``);
* one **Encounter** per subject: the session (protocol as its type, start and end, the
  exercise minutes as its length);
* one **Observation** per metric and finished trial: the metric family as the code
  (``position_error_rms``), one component per joint or sensor channel (``elbow``) or a
  plain value, every quantity with its UCUM unit; a value that is not a number is a
  ``dataAbsentReason`` (not-a-number, positive-/negative-infinity).

Identifiers are deterministic (UUID 5 of the session uid), so the same session exports to
the same Bundle. Controller internals (``controller.*``) and runner bookkeeping (``runner.*``)
are not patient observations and stay out. :func:`parse_bundle` reads a Bundle back into
plain values, for the round-trip check and for a clinic's import scripts.
"""

from __future__ import annotations

import json
import math
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rehab_records.core.store import StoredSession, StoredTrial
from rehab_records.errors import ExportError

__all__ = ['CODE_SYSTEMS', 'ParsedBundle', 'UCUM', 'bundle_for_session', 'exported_metric',
           'observation_count',
           'parse_bundle', 'privacy_findings', 'validate_bundle']

BASE = 'https://rehab-ros.org/fhir'
CODE_SYSTEMS = {
    'metric': f'{BASE}/CodeSystem/metric',
    'joint': f'{BASE}/CodeSystem/joint',
    'protocol': f'{BASE}/CodeSystem/protocol',
    'robot': f'{BASE}/CodeSystem/robot',
    'software': f'{BASE}/CodeSystem/software',
    'export': f'{BASE}/CodeSystem/export',
    'pseudonym': f'{BASE}/NamingSystem/pseudonym',
    'session': f'{BASE}/NamingSystem/session',
    'trial': f'{BASE}/NamingSystem/trial',
    'device': f'{BASE}/NamingSystem/device',
}
UCUM_SYSTEM = 'http://unitsofmeasure.org'
ABSENT_SYSTEM = 'http://terminology.hl7.org/CodeSystem/data-absent-reason'
PSEUDED = {'system': 'http://terminology.hl7.org/CodeSystem/v3-ObservationValue',
           'code': 'PSEUDED', 'display': 'pseudonymized'}
_NAMESPACE = uuid.UUID('6f1d3c8e-1f55-5a8e-9d1e-3a52b0c2e019')

#: The analyzer's unit text -> UCUM code.
UCUM = {'1': '1', 'm': 'm', 'rad': 'rad', 'deg': 'deg', 'N': 'N', 'N*m': 'N.m', 'J': 'J',
        'W': 'W', 's': 's', 'N*rad': 'N.rad', 'N*s/m': 'N.s/m', 'notes': '{notes}',
        'Hz': 'Hz', 'm/s': 'm/s', 'rad/s': 'rad/s'}

#: Readable names of the metric families (the code is the family itself).
DISPLAY = {
    'motor_function_index': 'motor function index P (seed 000)',
    'rom_max': 'range of motion ROM, maximum', 'rom_min': 'range of motion, minimum',
    'strength': 'strength S (seed 000)', 'work': 'work W (seed 000)',
    'strength_index': 'strength index from the force sensor',
    'work_index': 'work index from the force sensor',
    'position_error_rms': 'RMS joint tracking error', 'position_error_max': 'peak joint error',
    'position_error_mean_abs': 'mean absolute joint error',
    'assistance_count': 'assistance episodes', 'assistance_time': 'time assisted',
    'success_rate': 'success rate (note game, last window)',
    'success_rate_overall': 'success rate (note game, all notes)',
    'duration': 'exercise time', 'cycles': 'movement cycles',
    'cycle_rms_ref_vs_mean': 'RMS of reference vs mean cycle',
    'cycle_mean_rms': 'mean RMS error per cycle', 'cycle_sd_rms': 'SD of RMS error per cycle',
    'effort_rms': 'RMS robot effort', 'motor_power': 'mean motor power',
}
_EXCLUDED_PREFIXES = ('controller.', 'runner.')
_EXCLUDED = ('samples', 'trials')


def exported_metric(name: str) -> bool:
    """Is this stored metric a patient observation the Bundle carries?"""
    return not name.startswith(_EXCLUDED_PREFIXES) and name not in _EXCLUDED


def _family(name: str) -> tuple[str, str | None]:
    """``position_error_rms.elbow`` -> (``position_error_rms``, ``elbow``)."""
    if '.' in name:
        fam, comp = name.rsplit('.', 1)
        return fam, comp
    return name, None


def _uid(*parts: object) -> str:
    return str(uuid.uuid5(_NAMESPACE, '/'.join(str(p) for p in parts)))


def _quantity(value: float, unit: str | None) -> dict[str, Any]:
    """valueQuantity or dataAbsentReason for one number."""
    if math.isnan(value):
        return {'dataAbsentReason': {'coding': [{'system': ABSENT_SYSTEM,
                                                 'code': 'not-a-number'}]}}
    if math.isinf(value):
        code = 'positive-infinity' if value > 0 else 'negative-infinity'
        return {'dataAbsentReason': {'coding': [{'system': ABSENT_SYSTEM, 'code': code}]}}
    q: dict[str, Any] = {'value': value}
    if unit is not None:
        if unit not in UCUM:
            raise ExportError(f'unit {unit!r} has no UCUM code in rehab_records.core.fhir.UCUM')
        q.update(unit=unit, system=UCUM_SYSTEM, code=UCUM[unit])
    return {'valueQuantity': q}


def _observations(session: StoredSession, trial: StoredTrial, refs: Mapping[str, str]
                  ) -> list[dict[str, Any]]:
    families: dict[str, list[tuple[str | None, str]]] = {}
    for name in sorted(trial.metrics):
        if exported_metric(name):
            fam, comp = _family(name)
            families.setdefault(fam, []).append((comp, name))
    out: list[dict[str, Any]] = []
    for fam, members in families.items():
        code: dict[str, Any] = {'system': CODE_SYSTEMS['metric'], 'code': fam}
        if fam in DISPLAY:
            code['display'] = DISPLAY[fam]
        obs: dict[str, Any] = {
            'resourceType': 'Observation',
            'id': _uid(session.uid, trial.index, fam),
            'identifier': [{'system': CODE_SYSTEMS['trial'],
                            'value': f'{session.uid}/{trial.index}/{fam}'}],
            'status': 'final',
            'category': [{'coding': [{
                'system': 'http://terminology.hl7.org/CodeSystem/observation-category',
                'code': 'therapy', 'display': 'Therapy'}]}],
            'code': {'coding': [code]},
            'subject': {'reference': refs['patient']},
            'encounter': {'reference': refs['encounter']},
            'effectiveDateTime': session.started_at,
            'device': {'reference': refs['device']},
        }
        plain = [m for m in members if m[0] is None]
        if plain:
            obs.update(_quantity(trial.metrics[plain[0][1]], trial.units.get(plain[0][1])))
        comps = [m for m in members if m[0] is not None]
        if comps:
            obs['component'] = [
                {'code': {'coding': [{'system': CODE_SYSTEMS['joint'], 'code': comp}]},
                 **_quantity(trial.metrics[name], trial.units.get(name))}
                for comp, name in comps]
        out.append(obs)
    return out


def bundle_for_session(session: StoredSession, exported_at: str) -> dict[str, Any]:
    """The session's Bundle as a JSON-ready dict (validate with :func:`validate_bundle`)."""
    entries: list[dict[str, Any]] = []

    def add(resource: dict[str, Any]) -> str:
        url = f'urn:uuid:{resource["id"]}'
        entries.append({'fullUrl': url, 'resource': resource})
        return url

    dev = session.device
    device: dict[str, Any] = {
        'resourceType': 'Device', 'id': _uid(session.uid, 'device'),
        'identifier': [{'system': CODE_SYSTEMS['device'],
                        'value': f'{dev.robot}@{dev.station}' if dev.station else dev.robot}],
        'deviceName': [{'name': dev.robot, 'type': 'model-name'}],
        'type': {'coding': [{'system': CODE_SYSTEMS['robot'], 'code': dev.robot,
                             'display': dev.model[:200]}]},
        'property': [{'type': {'coding': [{'system': CODE_SYSTEMS['robot'], 'code': 'kind'}]},
                      'valueCode': [{'coding': [{'system': CODE_SYSTEMS['robot'],
                                                 'code': dev.kind}]}]}],
    }
    if session.software:
        device['version'] = [
            {'type': {'coding': [{'system': CODE_SYSTEMS['software'], 'code': k}]},
             'value': v} for k, v in sorted(session.software.items())]
    device_url = add(device)
    done = [t for t in session.trials if t.status == 'done']
    subjects = list(dict.fromkeys(t.subject for t in session.trials))
    for subject in subjects:
        patient_url = add({
            'resourceType': 'Patient', 'id': _uid('patient', subject),
            'meta': {'security': [PSEUDED]},
            'identifier': [{'system': CODE_SYSTEMS['pseudonym'], 'value': subject}],
        })
        mine = [t for t in done if t.subject == subject]
        minutes = sum(t.exercise_time or 0.0 for t in mine) / 60.0
        enc: dict[str, Any] = {
            'resourceType': 'Encounter', 'id': _uid(session.uid, 'encounter', subject),
            'identifier': [{'system': CODE_SYSTEMS['session'], 'value': session.uid}],
            'status': 'finished' if not session.aborted else 'cancelled',
            'class': {'system': 'http://terminology.hl7.org/CodeSystem/v3-ActCode',
                      'code': 'AMB', 'display': 'ambulatory'},
            'type': [{'coding': [{'system': CODE_SYSTEMS['protocol'],
                                  'code': session.protocol}]}],
            'subject': {'reference': patient_url},
            'period': {'start': session.started_at},
            'length': {'value': minutes, 'unit': 'min', 'system': UCUM_SYSTEM,
                       'code': 'min'},
        }
        end = _end_of(session)
        if end is not None:
            enc['period']['end'] = end
        enc_url = add(enc)
        refs = {'patient': patient_url, 'encounter': enc_url, 'device': device_url}
        for t in mine:
            for obs in _observations(session, t, refs):
                add(obs)
    return {
        'resourceType': 'Bundle', 'id': _uid(session.uid, 'bundle'),
        'meta': {'security': [PSEUDED], 'tag': [{
            'system': CODE_SYSTEMS['export'], 'code': 'rehab-ros-session',
            'display': 'rehab-ros session export: pseudonymous patients, device, encounter, '
                       'metric observations'}]},
        'identifier': {'system': CODE_SYSTEMS['session'], 'value': session.uid},
        'type': 'collection', 'timestamp': exported_at, 'entry': entries,
    }


def _end_of(session: StoredSession) -> str | None:
    if session.wall_time is None or not math.isfinite(session.wall_time):
        return None
    import datetime as dt
    start = dt.datetime.strptime(session.started_at, '%Y-%m-%dT%H:%M:%SZ').replace(
        tzinfo=dt.timezone.utc)
    end = start + dt.timedelta(seconds=math.ceil(session.wall_time))
    return end.strftime('%Y-%m-%dT%H:%M:%SZ')


def validate_bundle(bundle: Mapping[str, Any]) -> Any:
    """Parse the Bundle and each resource with fhir.resources' R4 models; ExportError names
    the first problem. Returns the parsed Bundle model."""
    import fhir.resources
    from fhir.resources import construct_fhir_element
    from fhir.resources.bundle import Bundle

    if getattr(fhir.resources, '__fhir_version__', '') != '4.0.1':
        raise ExportError(f'fhir.resources models FHIR {fhir.resources.__fhir_version__}, '
                          'not R4 4.0.1 (pin fhir.resources==6.4.0)')
    try:
        model = Bundle.parse_obj(bundle)
        for entry in bundle.get('entry') or []:
            res = entry['resource']
            construct_fhir_element(res['resourceType'], res)
    except Exception as exc:  # noqa: BLE001 - pydantic's ValidationError and friends
        raise ExportError(f'the Bundle does not validate as FHIR R4: {exc}') from exc
    return model


#: Keys that would carry a person's identity or free text about them.
_FORBIDDEN_KEYS = ('name', 'birthDate', 'telecom', 'address', 'gender', 'photo', 'contact',
                   'text', 'note', 'maritalStatus', 'communication', 'deceasedBoolean',
                   'deceasedDateTime', 'multipleBirthBoolean', 'multipleBirthInteger')


def privacy_findings(bundle: Mapping[str, Any]) -> list[str]:
    """Paths in the Bundle where identity or free text could sit; [] for a clean Bundle.

    ``Device.deviceName.name`` (the robot's model name) is the only ``name`` allowed."""
    found: list[str] = []

    def walk(node: Any, path: str, resource: str) -> None:
        if isinstance(node, Mapping):
            rtype = str(node.get('resourceType', resource))
            for k, v in node.items():
                p = f'{path}.{k}'
                if k in _FORBIDDEN_KEYS and not (rtype == 'Device' and p.endswith(
                        'deviceName[0].name')):
                    found.append(f'{p} ({rtype})')
                walk(v, p, rtype)
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, f'{path}[{i}]', resource)

    walk(bundle, 'Bundle', 'Bundle')
    return found


@dataclass(frozen=True)
class ParsedBundle:
    session_uid: str
    subjects: tuple[str, ...]
    #: (subject, trial index) -> metric name -> value (NaN / +-inf for an absent number)
    metrics: Mapping[tuple[str, int], Mapping[str, float]]
    #: metric name -> UCUM code
    units: Mapping[str, str]
    encounter_minutes: Mapping[str, float]
    device_versions: Mapping[str, str]


def _value_of(node: Mapping[str, Any]) -> tuple[float, str | None]:
    if 'valueQuantity' in node:
        q = node['valueQuantity']
        return float(q['value']), q.get('code')
    code = node['dataAbsentReason']['coding'][0]['code']
    return {'not-a-number': math.nan, 'positive-infinity': math.inf,
            'negative-infinity': -math.inf}[code], None


def parse_bundle(text: str | bytes | Mapping[str, Any]) -> ParsedBundle:
    """Read an exported Bundle back: validates it, then returns its values."""
    data: Mapping[str, Any] = json.loads(text) if isinstance(text, (str, bytes)) else text
    validate_bundle(data)
    by_url = {e['fullUrl']: e['resource'] for e in data.get('entry') or []}
    pseudonym = {url: r['identifier'][0]['value'] for url, r in by_url.items()
                 if r['resourceType'] == 'Patient'}
    metrics: dict[tuple[str, int], dict[str, float]] = {}
    units: dict[str, str] = {}
    minutes: dict[str, float] = {}
    versions: dict[str, str] = {}
    for r in by_url.values():
        if r['resourceType'] == 'Encounter':
            minutes[pseudonym[r['subject']['reference']]] = float(r['length']['value'])
        elif r['resourceType'] == 'Device':
            versions = {v['type']['coding'][0]['code']: v['value']
                        for v in r.get('version') or []}
        elif r['resourceType'] == 'Observation':
            subject = pseudonym[r['subject']['reference']]
            uid, index, fam = r['identifier'][0]['value'].rsplit('/', 2)
            key = (subject, int(index))
            bucket = metrics.setdefault(key, {})
            if 'valueQuantity' in r or 'dataAbsentReason' in r:
                bucket[fam], unit = _value_of(r)
                if unit is not None:
                    units[fam] = unit
            for comp in r.get('component') or []:
                name = f'{fam}.{comp["code"]["coding"][0]["code"]}'
                bucket[name], unit = _value_of(comp)
                if unit is not None:
                    units[name] = unit
    return ParsedBundle(str(data['identifier']['value']), tuple(pseudonym.values()), metrics,
                        units, minutes, versions)


def observation_count(bundle: Mapping[str, Any]) -> dict[str, int]:
    """resourceType -> how many the Bundle holds."""
    counts: dict[str, int] = {}
    for e in bundle.get('entry') or []:
        rt = str(e['resource']['resourceType'])
        counts[rt] = counts.get(rt, 0) + 1
    return counts

