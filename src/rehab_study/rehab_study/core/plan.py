"""The trials of a study: the protocol's expansion over N subjects, under the study's seed.

A study is a protocol loaded with ``patient.subjects = N`` (``load_protocol(..., subjects=N)``,
the same expansion a session uses: conditions x subjects x repetitions) and, when the study
seed S differs from the protocol's ``patient.seed``, reseeded as the protocol loader seeds:
the population is drawn with S and trial (subject s, repetition r) gets the noise seed
``S + s + N r`` (rehab_bringup.core.protocol ``_expand``), shared across conditions, so the
design stays paired. Trial i of a study is therefore a pure function of (protocol, short,
N, S, i): any machine that loads the same protocol files runs the same trial.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rehab_bringup.core.protocol import Protocol, TrialPlan, load_protocol

__all__ = ['StudyKey', 'TrialSpec', 'study_protocol', 'trial_specs']


@dataclass(frozen=True)
class StudyKey:
    """What identifies a study: a rerun with the same key resumes it."""

    protocol: str        # protocol id or path, as given
    short: bool
    subjects: int
    seed: int

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class TrialSpec:
    """One task of a study: enough to rebuild trial ``index`` anywhere (small, picklable).

    ``trial_fn`` names the trial function (:mod:`rehab_study.trial`): ``inprocess`` (the
    in-process loop) or ``synthetic[:delay_s[:fail_dir]]`` (a fast stand-in).
    """

    study: StudyKey
    index: int
    label: str
    condition: str
    subject: str
    repetition: int
    trial_fn: str = 'inprocess'


def study_protocol(key: StudyKey) -> Protocol:
    """The protocol of ``key`` expanded over its subjects and reseeded with its seed."""
    proto = load_protocol(key.protocol, short=key.short, subjects=key.subjects)
    base = int(proto.data['patient']['seed'])
    if key.seed == base:
        return proto
    configs: dict[int, Mapping[str, Any]] = {}
    trials: list[TrialPlan] = []
    for t in proto.trials:
        if id(t.config) not in configs:
            cfg = copy.deepcopy(dict(t.config))
            cfg['patient']['seed'] = key.seed
            configs[id(t.config)] = cfg
        n = int(t.config['patient']['subjects'])
        trials.append(dataclasses.replace(
            t, config=configs[id(t.config)], population_seed=key.seed,
            patient_seed=key.seed + t.subject_index + n * t.repetition))
    data = copy.deepcopy(dict(proto.data))
    data['patient']['seed'] = key.seed
    return dataclasses.replace(proto, data=data, trials=tuple(trials))


def trial_specs(key: StudyKey, protocol: Protocol, trial_fn: str = 'inprocess'
                ) -> list[TrialSpec]:
    """One spec per trial of ``protocol`` (which is ``study_protocol(key)``)."""
    return [TrialSpec(key, t.index, t.label, t.condition, t.subject, t.repetition, trial_fn)
            for t in protocol.trials]
