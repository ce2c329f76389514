"""A study's trials aggregated over the population: per-condition distributions of every
metric, effect sizes between conditions with bootstrap intervals, and the protocol's
verdicts, which come in from the session runner's own evaluation
(``rehab_bringup.session.evaluate_verdicts`` over every trial of the population, the
assertion language of ``rehab_bringup.core.assertions``): ``success_rate[alpha=1]`` is
then the population mean.
"""

from __future__ import annotations

import itertools
import zlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from rehab_bringup.core.assertions import Verdict
from rehab_bringup.core.protocol import Protocol
from rehab_study.core.stats import Distribution, Effect, describe, effect_size

__all__ = ['distributions', 'effects', 'key_metrics', 'summarize']


def _done(records: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return [r for r in records if r.get('status') == 'done']


def _value(r: Mapping[str, Any], metric: str) -> float:
    v = (r.get('metrics') or {}).get(metric)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else np.nan


def distributions(records: Sequence[Mapping[str, Any]], conditions: Sequence[str]
                  ) -> dict[str, dict[str, Distribution]]:
    """condition -> metric -> distribution over the condition's finished trials."""
    out: dict[str, dict[str, Distribution]] = {}
    done = _done(records)
    for cond in conditions:
        members = [r for r in done if r.get('condition') == cond]
        names = sorted({str(k) for r in members for k in (r.get('metrics') or {})})
        out[cond] = {m: describe([_value(r, m) for r in members]) for m in names}
    return out


def _seed(study_seed: int, a: str, b: str, metric: str) -> int:
    """A stable bootstrap seed per (study, pair, metric): same report on every machine."""
    return (study_seed * 1_000_003 + zlib.crc32(f'{a}|{b}|{metric}'.encode())) % 2**63


def effects(records: Sequence[Mapping[str, Any]], conditions: Sequence[str],
            metrics: Sequence[str], seed: int, resamples: int = 2000
            ) -> list[dict[str, Any]]:
    """Hedges' g of each metric between every pair of conditions (b minus a).

    Paired (g_z) over the subjects and repetitions that finished both conditions when there
    are at least two such pairs: the protocol runs every subject in every condition with the
    same noise seed. Independent groups (g_s) otherwise.
    """
    done = _done(records)
    by_cond: dict[str, dict[tuple[str, int], Mapping[str, Any]]] = {
        c: {(str(r['subject']), int(r['repetition'])): r for r in done
            if r.get('condition') == c} for c in conditions}
    out: list[dict[str, Any]] = []
    for a, b in itertools.combinations(conditions, 2):
        common = sorted(set(by_cond[a]) & set(by_cond[b]))
        paired = len(common) >= 2
        for m in metrics:
            if paired:
                xa = [_value(by_cond[a][k], m) for k in common]
                xb = [_value(by_cond[b][k], m) for k in common]
            else:
                xa = [_value(r, m) for r in by_cond[a].values()]
                xb = [_value(r, m) for r in by_cond[b].values()]
            eff: Effect = effect_size(xa, xb, paired=paired, seed=_seed(seed, a, b, m),
                                      resamples=resamples)
            out.append({'a': a, 'b': b, 'metric': m, **eff.to_json()})
    return out


def key_metrics(protocol: Protocol, records: Sequence[Mapping[str, Any]],
                fallback: int = 4) -> list[str]:
    """The metrics the protocol's assertions name (that the trials have), else the first
    ``fallback`` metrics by name."""
    have = sorted({str(k) for r in _done(records) for k in (r.get('metrics') or {})})
    named: list[str] = []
    for exp in protocol.expectations:
        for n in sorted(exp.assertion.names()):
            if n in have and n not in named:
                named.append(n)
    return named or have[:fallback]


def summarize(protocol: Protocol, records: Sequence[Mapping[str, Any]],
              verdicts: Sequence[Verdict], seed: int, resamples: int = 2000
              ) -> dict[str, Any]:
    """The study's summary document (summary.json, embedded in report.html); ``verdicts``
    are the protocol's, evaluated on ``records``."""
    conditions = [c.name for c in protocol.conditions]
    dist = distributions(records, conditions)
    keys = key_metrics(protocol, records)
    shared = sorted(set.intersection(*(set(d) for d in dist.values()))) if dist else []
    eff = effects(records, conditions, shared, seed, resamples)
    done = _done(records)
    return {
        'protocol': protocol.id, 'title': protocol.title, 'short': protocol.short,
        'conditions': conditions, 'key_metrics': keys,
        'trials': {'planned': len(protocol.trials), 'done': len(done),
                   'not_done': len(records) - len(done),
                   'missing': len(protocol.trials) - len(records)},
        'subjects': len({str(r['subject']) for r in records}),
        'distributions': {c: {m: d.to_json() for m, d in per.items()}
                          for c, per in dist.items()},
        'effects': eff,
        'verdicts': [v.to_json() for v in verdicts],
        'passed': bool(verdicts) and all(v.passed for v in verdicts),
    }
