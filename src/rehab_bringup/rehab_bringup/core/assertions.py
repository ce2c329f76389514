"""Expected outcomes of a protocol: a small assertion language over the trial metrics.

Grammar (whitespace free; see docs/protocols.md for the user guide)::

    assertion  := expr (cmp expr)+                 chained: a > b > c means a > b and b > c
                | expr 'within' number ['%'] 'of' expr     |a - b| <= tol (or tol % of |b|)
                | expr 'in' '[' expr ',' expr ']'          lo <= a <= hi
    cmp        := '<' | '<=' | '>' | '>=' | '==' | '!='
    expr       := term (('+' | '-') term)*
    term       := unary (('*' | '/') unary)*
    unary      := '-' unary | atom
    atom       := number | '(' expr ')' | func '(' expr ')' | name [selector]
    selector   := '[' key '=' value (',' key '=' value)* ']'
    func       := mean | median | min | max | std | cv | sum | count | abs | iqr | range

A ``name`` is a variable bound by the condition (``for_each``) or a protocol constant, else
a metric: the values of that metric over every trial the selector (and the ``for_each``
group) matches, reduced with the function around it (``mean`` when none). A selector key is
a condition variable or one of ``condition``, ``subject``, ``repetition``; values compare as
numbers when both sides are numbers.

Example: ``motor_power[Q=4] > motor_power[Q=1]``, ``success_rate within 0.1 of
alpha/(alpha+1)`` with ``for_each: alpha``, ``cv(rom_max) < 0.1``.

ROS-free and pure: trial results come in as plain mappings.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from rehab_bringup.errors import AssertionSyntaxError

__all__ = ['Assertion', 'TrialResult', 'Verdict', 'evaluate', 'parse']

CMP_OPS: dict[str, Callable[[float, float], bool]] = {
    '<': lambda a, b: a < b, '<=': lambda a, b: a <= b,
    '>': lambda a, b: a > b, '>=': lambda a, b: a >= b,
    '==': lambda a, b: a == b, '!=': lambda a, b: a != b,
}


def _iqr(v: Sequence[float]) -> float:
    s = sorted(v)
    return _quantile(s, 0.75) - _quantile(s, 0.25)


def _quantile(s: Sequence[float], q: float) -> float:
    if not s:
        return math.nan
    pos = (len(s) - 1) * q
    lo = math.floor(pos)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (pos - lo)


def _mean(v: Sequence[float]) -> float:
    return sum(v) / len(v) if v else math.nan


def _std(v: Sequence[float]) -> float:
    if len(v) < 2:
        return 0.0 if v else math.nan
    m = _mean(v)
    return math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1))


REDUCERS: dict[str, Callable[[Sequence[float]], float]] = {
    'mean': _mean,
    'median': lambda v: _quantile(sorted(v), 0.5),
    'min': lambda v: min(v) if v else math.nan,
    'max': lambda v: max(v) if v else math.nan,
    'std': _std,
    'cv': lambda v: _std(v) / abs(_mean(v)) if v and _mean(v) != 0 else math.nan,
    'sum': lambda v: float(sum(v)),
    'count': lambda v: float(len(v)),
    'iqr': _iqr,
    'range': lambda v: (max(v) - min(v)) if v else math.nan,
}
FUNCS = (*REDUCERS, 'abs')
SELECTOR_BUILTINS = ('condition', 'subject', 'repetition')

_TOKEN = re.compile(r"""
    (?P<ws>\s+)
  | (?P<num>(\d+\.\d*|\.\d+|\d+)([eE][-+]?\d+)?)
  | (?P<str>'[^']*'|"[^"]*")
  | (?P<name>[A-Za-z_][A-Za-z0-9_.]*)
  | (?P<op><=|>=|==|!=|[<>+\-*/()\[\],=%])
""", re.VERBOSE)


@dataclass(frozen=True)
class Tok:
    kind: str
    text: str
    pos: int


def _tokenize(text: str) -> list[Tok]:
    out: list[Tok] = []
    i = 0
    while i < len(text):
        m = _TOKEN.match(text, i)
        if m is None:
            raise AssertionSyntaxError(f'{text!r}: unexpected character {text[i]!r} at {i}')
        kind = m.lastgroup or ''
        if kind != 'ws':
            out.append(Tok(kind, m.group(), i))
        i = m.end()
    out.append(Tok('end', '', len(text)))
    return out


# --- expression tree ---------------------------------------------------------------------

@dataclass(frozen=True)
class Num:
    value: float


@dataclass(frozen=True)
class Ref:
    """A variable or a metric with an optional selector."""

    name: str
    selector: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class Call:
    func: str
    arg: Any


@dataclass(frozen=True)
class BinOp:
    op: str
    left: Any
    right: Any


@dataclass(frozen=True)
class Neg:
    arg: Any


@dataclass(frozen=True)
class Assertion:
    """A parsed assertion: ``kind`` is 'cmp', 'within' or 'in'."""

    text: str
    kind: str
    operands: tuple[Any, ...]
    ops: tuple[str, ...] = ()
    tolerance: float = 0.0
    relative: bool = False

    def names(self) -> set[str]:
        """Every name referenced (variables and metrics)."""
        out: set[str] = set()

        def visit(n: Any) -> None:
            if isinstance(n, Ref):
                out.add(n.name)
            elif isinstance(n, Call):
                visit(n.arg)
            elif isinstance(n, BinOp):
                visit(n.left)
                visit(n.right)
            elif isinstance(n, Neg):
                visit(n.arg)
        for o in self.operands:
            visit(o)
        return out

    def selector_keys(self) -> set[str]:
        out: set[str] = set()

        def visit(n: Any) -> None:
            if isinstance(n, Ref):
                out.update(k for k, _ in n.selector)
            elif isinstance(n, Call):
                visit(n.arg)
            elif isinstance(n, BinOp):
                visit(n.left)
                visit(n.right)
            elif isinstance(n, Neg):
                visit(n.arg)
        for o in self.operands:
            visit(o)
        return out


class _Parser:
    def __init__(self, text: str) -> None:
        self.text = text
        self.toks = _tokenize(text)
        self.i = 0

    def peek(self) -> Tok:
        return self.toks[self.i]

    def take(self) -> Tok:
        t = self.toks[self.i]
        self.i += 1
        return t

    def expect(self, text: str) -> Tok:
        t = self.take()
        if t.text != text:
            got = repr(t.text) if t.kind != 'end' else 'the end'
            raise self.fail(f'expected {text!r}, found {got}', t)
        return t

    def fail(self, msg: str, tok: Tok | None = None) -> AssertionSyntaxError:
        pos = (tok or self.peek()).pos
        return AssertionSyntaxError(f'{self.text!r}: {msg} at column {pos + 1}')

    def parse(self) -> Assertion:
        if self.peek().kind == 'end':
            raise self.fail('empty assertion')
        first = self.expr()
        t = self.peek()
        if t.kind == 'name' and t.text == 'within':
            self.take()
            tol_tok = self.take()
            if tol_tok.kind != 'num':
                raise self.fail('expected a number after "within"', tol_tok)
            relative = False
            if self.peek().text == '%':
                self.take()
                relative = True
            self.expect('of')
            other = self.expr()
            self.end()
            return Assertion(self.text, 'within', (first, other), (),
                             float(tol_tok.text), relative)
        if t.kind == 'name' and t.text == 'in':
            self.take()
            self.expect('[')
            lo = self.expr()
            self.expect(',')
            hi = self.expr()
            self.expect(']')
            self.end()
            return Assertion(self.text, 'in', (first, lo, hi))
        operands = [first]
        ops: list[str] = []
        while self.peek().text in CMP_OPS:
            ops.append(self.take().text)
            operands.append(self.expr())
        if not ops:
            raise self.fail('expected a comparison (<, <=, >, >=, ==, !=), "within" or "in"')
        self.end()
        return Assertion(self.text, 'cmp', tuple(operands), tuple(ops))

    def end(self) -> None:
        t = self.peek()
        if t.kind != 'end':
            raise self.fail(f'unexpected {t.text!r}', t)

    def expr(self) -> Any:
        node = self.term()
        while self.peek().text in ('+', '-'):
            op = self.take().text
            node = BinOp(op, node, self.term())
        return node

    def term(self) -> Any:
        node = self.unary()
        while self.peek().text in ('*', '/'):
            op = self.take().text
            node = BinOp(op, node, self.unary())
        return node

    def unary(self) -> Any:
        if self.peek().text == '-':
            self.take()
            return Neg(self.unary())
        return self.atom()

    def atom(self) -> Any:
        t = self.take()
        if t.kind == 'num':
            return Num(float(t.text))
        if t.text == '(':
            node = self.expr()
            self.expect(')')
            return node
        if t.kind == 'name':
            if t.text in ('within', 'of', 'in'):
                raise self.fail(f'{t.text!r} needs a value before it', t)
            if self.peek().text == '(':
                if t.text not in FUNCS:
                    raise self.fail(f'unknown function {t.text!r}; valid: {", ".join(FUNCS)}',
                                    t)
                self.take()
                arg = self.expr()
                self.expect(')')
                return Call(t.text, arg)
            selector: list[tuple[str, str]] = []
            if self.peek().text == '[':
                self.take()
                while True:
                    key = self.take()
                    if key.kind != 'name':
                        raise self.fail('expected a selector key', key)
                    self.expect('=')
                    val = self.take()
                    if val.kind not in ('name', 'num', 'str') and val.text != '-':
                        raise self.fail('expected a selector value', val)
                    text = val.text
                    if val.text == '-':
                        num = self.take()
                        if num.kind != 'num':
                            raise self.fail('expected a number after "-"', num)
                        text = '-' + num.text
                    if val.kind == 'str':
                        text = text[1:-1]
                    selector.append((key.text, text))
                    if self.peek().text == ',':
                        self.take()
                        continue
                    self.expect(']')
                    break
            return Ref(t.text, tuple(selector))
        raise self.fail(f'unexpected {t.text!r}' if t.kind != 'end' else 'unexpected end', t)


def parse(text: str) -> Assertion:
    """Parse one assertion; raise AssertionSyntaxError with the column on bad syntax."""
    if not isinstance(text, str):
        raise AssertionSyntaxError(f'an assertion must be a string, got {text!r}')
    return _Parser(text).parse()


# --- evaluation ----------------------------------------------------------------------------

@dataclass(frozen=True)
class TrialResult:
    """One trial's identity and its flat metrics (name -> number)."""

    condition: str
    variables: Mapping[str, Any]
    subject: str
    repetition: int
    metrics: Mapping[str, float]

    def label(self, key: str) -> Any:
        if key == 'condition':
            return self.condition
        if key == 'subject':
            return self.subject
        if key == 'repetition':
            return self.repetition
        return self.variables.get(key)


@dataclass
class Verdict:
    """One checked assertion, as written to verdicts.json."""

    assertion: str
    expected: str
    value: Any
    passed: bool
    detail: str = ''
    group: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {'assertion': self.assertion, 'expected': self.expected,
                               'value': _json_num(self.value), 'passed': self.passed}
        if self.group:
            out['group'] = self.group
        if self.detail:
            out['detail'] = self.detail
        return out


def _json_num(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, list):
        return [_json_num(x) for x in v]
    return v


def _same(a: Any, b: str) -> bool:
    if a is None:
        return False
    try:
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    except (TypeError, ValueError):
        return str(a) == b


class _MissingMetric(LookupError):
    pass


class _Evaluator:
    def __init__(self, trials: Sequence[TrialResult], variables: Mapping[str, float]) -> None:
        self.trials = trials
        self.variables = variables

    def values(self, ref: Ref) -> list[float]:
        chosen = [t for t in self.trials
                  if all(_same(t.label(k), v) for k, v in ref.selector)]
        vals = [float(t.metrics[ref.name]) for t in chosen if ref.name in t.metrics]
        vals = [v for v in vals if math.isfinite(v)]
        if not vals:
            sel = ', '.join(f'{k}={v}' for k, v in ref.selector)
            where = f' [{sel}]' if sel else ''
            raise _MissingMetric(f'no finite value of metric {ref.name!r}{where} in '
                                 f'{len(chosen)} matching trial(s)')
        return vals

    def eval(self, node: Any) -> float:
        if isinstance(node, Num):
            return node.value
        if isinstance(node, Ref):
            if not node.selector and node.name in self.variables:
                return float(self.variables[node.name])
            return _mean(self.values(node))
        if isinstance(node, Call):
            if node.func == 'abs':
                return abs(self.eval(node.arg))
            if not isinstance(node.arg, Ref) or node.arg.name in self.variables:
                raise _MissingMetric(f'{node.func}() takes a metric, not an expression')
            return REDUCERS[node.func](self.values(node.arg))
        if isinstance(node, Neg):
            return -self.eval(node.arg)
        if isinstance(node, BinOp):
            a, b = self.eval(node.left), self.eval(node.right)
            if node.op == '+':
                return a + b
            if node.op == '-':
                return a - b
            if node.op == '*':
                return a * b
            return a / b if b != 0 else math.copysign(math.inf, a) if a else math.nan
        raise TypeError(node)


def _fmt(x: float) -> str:
    return f'{x:.6g}'


def evaluate(assertion: Assertion, trials: Sequence[TrialResult],
             constants: Mapping[str, float] | None = None,
             for_each: str | None = None) -> list[Verdict]:
    """Check ``assertion`` over ``trials``; one verdict, or one per ``for_each`` group."""
    groups: list[tuple[dict[str, Any], list[TrialResult]]] = []
    if for_each:
        seen: dict[str, list[TrialResult]] = {}
        for t in trials:
            seen.setdefault(repr(t.label(for_each)), []).append(t)
        for members in seen.values():
            groups.append(({for_each: members[0].label(for_each)}, members))
    else:
        groups.append(({}, list(trials)))
    out: list[Verdict] = []
    for bound, members in groups:
        variables = dict(constants or {})
        if for_each:
            cond_vars = members[0].variables
            variables.update({k: v for k, v in cond_vars.items()
                              if isinstance(v, (int, float)) and not isinstance(v, bool)})
        text = assertion.text
        if bound:
            text = f'{text} [{", ".join(f"{k}={v}" for k, v in bound.items())}]'
        ev = _Evaluator(members, variables)
        try:
            out.append(_check(assertion, ev, text, bound))
        except (_MissingMetric, ZeroDivisionError) as exc:
            out.append(Verdict(text, '(not evaluable)', None, False, str(exc), bound))
    return out


def _check(a: Assertion, ev: _Evaluator, text: str, bound: dict[str, Any]) -> Verdict:
    if a.kind == 'within':
        value, ref = ev.eval(a.operands[0]), ev.eval(a.operands[1])
        tol = a.tolerance / 100.0 * abs(ref) if a.relative else a.tolerance
        passed = abs(value - ref) <= tol
        return Verdict(text, f'{_fmt(ref)} +/- {_fmt(tol)}', value, passed, group=bound)
    if a.kind == 'in':
        value, lo, hi = (ev.eval(o) for o in a.operands)
        return Verdict(text, f'in [{_fmt(lo)}, {_fmt(hi)}]', value, lo <= value <= hi,
                       group=bound)
    vals = [ev.eval(o) for o in a.operands]
    passed = all(CMP_OPS[op](vals[i], vals[i + 1]) and not math.isnan(vals[i])
                 and not math.isnan(vals[i + 1]) for i, op in enumerate(a.ops))
    if len(vals) == 2:
        return Verdict(text, f'{a.ops[0]} {_fmt(vals[1])}', vals[0], passed, group=bound)
    chain = ' '.join(f'{op} value[{i + 1}]' for i, op in enumerate(a.ops))
    return Verdict(text, f'value[0] {chain}', vals, passed, group=bound)
