"""The expected-outcome assertion language: parsing, evaluation, verdicts."""

from __future__ import annotations

import math

import pytest

from rehab_bringup.core.assertions import TrialResult, evaluate, parse
from rehab_bringup.errors import AssertionSyntaxError


def _trials() -> list[TrialResult]:
    out = []
    for q, err, power in ((1, 0.10, 1.0), (1, 0.12, 1.2), (4, 0.03, 2.0), (4, 0.05, 2.2)):
        out.append(TrialResult(f'Q{q}', {'Q': q}, 's0', len(out) % 2,
                               {'rms_error': err, 'motor.power': power}))
    return out


def test_comparison_with_selectors_uses_the_mean() -> None:
    [v] = evaluate(parse('rms_error[Q=4] < rms_error[Q=1]'), _trials())
    assert v.passed
    assert v.value == pytest.approx(0.04)
    assert v.expected.startswith('< 0.11')


def test_failed_comparison_is_reported_with_its_value() -> None:
    [v] = evaluate(parse('motor.power[Q=4] < motor.power[Q=1]'), _trials())
    assert not v.passed and v.value == pytest.approx(2.1)


def test_functions_arithmetic_and_constants() -> None:
    t = _trials()
    [v] = evaluate(parse('max(rms_error) - min(rms_error) < 0.1'), t)
    assert v.passed and v.value == pytest.approx(0.09)
    [v] = evaluate(parse('count(rms_error[Q=1]) == 2'), t)
    assert v.passed
    [v] = evaluate(parse('mean(motor.power) in [k, 2 * k]'), t, constants={'k': 1.0})
    assert v.passed
    [v] = evaluate(parse('std(rms_error[Q=4]) < 0.02'), t)
    assert v.value == pytest.approx(math.sqrt(2) * 0.01)


def test_within_absolute_and_relative() -> None:
    t = _trials()
    assert evaluate(parse('rms_error[Q=1] within 0.01 of 0.11'), t)[0].passed
    assert not evaluate(parse('rms_error[Q=1] within 0.001 of 0.2'), t)[0].passed
    assert evaluate(parse('motor.power[Q=4] within 10% of 2.0'), t)[0].passed


def test_for_each_binds_condition_variables() -> None:
    trials = [TrialResult(f'a{a}', {'alpha': a}, 's', 0, {'success_rate': a / (a + 1) + 0.02})
              for a in (1, 3, 99)]
    verdicts = evaluate(parse('success_rate within 0.05 of alpha / (alpha + 1)'), trials,
                        for_each='alpha')
    assert [v.group for v in verdicts] == [{'alpha': 1}, {'alpha': 3}, {'alpha': 99}]
    assert all(v.passed for v in verdicts)
    assert verdicts[0].assertion.endswith('[alpha=1]')


def test_chained_comparison() -> None:
    trials = [TrialResult(c, {'ctrl': c}, 's', 0, {'e': e})
              for c, e in (('A', 0.07), ('B', 0.05), ('C', 0.03))]
    [v] = evaluate(parse('e[ctrl=A] > e[ctrl=B] > e[ctrl=C]'), trials)
    assert v.passed and v.value == [0.07, 0.05, 0.03]
    [v] = evaluate(parse('e[ctrl=A] > e[ctrl=C] > e[ctrl=B]'), trials)
    assert not v.passed


def test_string_selector_and_builtin_keys() -> None:
    trials = [TrialResult('x', {'model': 'direction'}, 's1', 0, {'b': 1.0}),
              TrialResult('y', {'model': 'single'}, 's2', 0, {'b': 0.2})]
    assert evaluate(parse('b[model=direction] > b[model=single]'), trials)[0].passed
    assert evaluate(parse("b[subject='s2'] < 0.5"), trials)[0].passed


def test_missing_metric_is_a_failed_verdict_not_an_exception() -> None:
    [v] = evaluate(parse('nope[Q=1] < 1'), _trials())
    assert not v.passed and v.value is None
    assert 'nope' in v.detail
    assert v.to_json()['value'] is None


@pytest.mark.parametrize('text, where', [
    ('rms_error <', 'column'),
    ('rms_error[Q=1 < 2', "expected ']'"),
    ('rms_error', 'expected a comparison'),
    ('foo(rms_error) < 1', 'unknown function'),
    ('x within y of 2', 'number after "within"'),
    ('a < 1 $', "unexpected character '$'"),
])
def test_syntax_errors_say_where(text: str, where: str) -> None:
    with pytest.raises(AssertionSyntaxError, match='column|character') as err:
        parse(text)
    assert where in str(err.value)
