"""The therapist console's commands: names, arguments, who may send them and when.

Every command the server accepts is in :data:`COMMANDS`. :func:`validate` turns a request
body into a :class:`Command` or raises :class:`CommandError` (400 / 404) saying what was
wrong; :func:`availability` says for the current supervisor state which commands would be
accepted now (the console enables its buttons from it, the server refuses the others with
409 before calling anything). Stopping commands (:attr:`Access.STOP`) need no secret and
are always forwarded: the supervisor decides, and a stop must never wait for the console's
opinion.

The supervisor's transition table (:data:`rehab_control.core.supervisor.TRANSITIONS`) is
the one source of what a state accepts.
"""

from __future__ import annotations

import enum
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from rehab_control.core.supervisor import TRANSITIONS, Event, Mode, State
from rehab_sim.core.pseudonym import PATTERN, check_pseudonym
from rehab_ui.errors import CommandError

__all__ = ['COMMANDS', 'PATH_NAME', 'PSEUDONYM', 'Access', 'Arg', 'Command', 'CommandSpec',
           'StationView', 'availability', 'validate']

PSEUDONYM = PATTERN   # the graph's pseudonym rule (rehab_sim.core.pseudonym)
SESSION_ID = re.compile(r'[A-Za-z0-9_.-]{1,64}')
PATH_NAME = re.compile(r'^[A-Za-z0-9_-]{1,64}$')
LABEL = re.compile(r'^[A-Za-z0-9 _.:-]{0,32}$')
PROFILE = re.compile(r'^[a-z0-9_]{1,32}$')

#: States in which the controller commands zero effort: the limb can be moved by hand.
TRANSPARENT = frozenset({State.IDLE, State.INITIALIZING, State.READY, State.DONE})
#: States with a session under way.
SESSION = frozenset({State.RUNNING, State.ASSISTING, State.PAUSED})


class Access(enum.Enum):
    STOP = 'stop'          # stops the robot or the exercise: no secret, never rate-refused
    CONTROL = 'control'    # moves the robot or changes a setting: the station secret


@dataclass(frozen=True)
class Arg:
    """One argument: ``kind`` int | str | float, optional bounds / pattern / choices."""

    name: str
    kind: str
    required: bool = False
    low: float | None = None
    high: float | None = None
    pattern: re.Pattern[str] | None = None
    default: Any = None
    #: a rule beyond the pattern (raises ValueError with the reason), e.g. the pseudonym's
    rule: Callable[[str], object] | None = None

    def check(self, command: str, value: Any) -> Any:
        where = f'{command}.{self.name}'
        if self.kind == 'int':
            if isinstance(value, bool) or not isinstance(value, int):
                raise CommandError(400, f'{where} must be an integer, got {value!r}')
            v: Any = int(value)
        elif self.kind == 'float':
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise CommandError(400, f'{where} must be a number, got {value!r}')
            v = float(value)
            if v != v or v in (float('inf'), float('-inf')):
                raise CommandError(400, f'{where} must be finite, got {value!r}')
        elif self.kind == 'str':
            if not isinstance(value, str):
                raise CommandError(400, f'{where} must be a string, got {value!r}')
            v = value
            if self.pattern is not None and not self.pattern.fullmatch(v):
                raise CommandError(400, f'{where} {value!r} does not match '
                                        f'{self.pattern.pattern}')
            if self.rule is not None:
                try:
                    self.rule(v)
                except ValueError as exc:
                    raise CommandError(400, f'{where}: {exc}') from None
        else:  # pragma: no cover - a programming error in COMMANDS
            raise AssertionError(f'unknown argument kind {self.kind}')
        if self.low is not None and v < self.low:
            raise CommandError(400, f'{where} = {v} is below {self.low:g}')
        if self.high is not None and v > self.high:
            raise CommandError(400, f'{where} = {v} is above {self.high:g}')
        return v


@dataclass(frozen=True)
class CommandSpec:
    name: str
    access: Access
    description: str
    args: tuple[Arg, ...] = ()


@dataclass(frozen=True)
class Command:
    name: str
    args: Mapping[str, Any] = field(default_factory=dict)

    @property
    def spec(self) -> CommandSpec:
        return COMMANDS[self.name]


_MODE = Arg('mode', 'int', low=0, high=2)

COMMANDS: dict[str, CommandSpec] = {s.name: s for s in (
    CommandSpec('estop', Access.STOP, 'emergency stop: supervisor (and driver) e-stop'),
    CommandSpec('pause', Access.STOP, 'pause the exercise; the limb is held'),
    CommandSpec('stop', Access.STOP, 'end the exercise (stop_session)'),
    CommandSpec('preview_stop', Access.STOP, 'end a path preview (trajectory stop)'),
    CommandSpec('resume', Access.CONTROL, 'resume a paused exercise'),
    CommandSpec('start', Access.CONTROL, 'start a session (start_session)',
                (_MODE, Arg('subject_id', 'str', pattern=PSEUDONYM, rule=check_pseudonym),
                 Arg('session_id', 'str', pattern=SESSION_ID))),
    CommandSpec('reset', Access.CONTROL, 'release an e-stop / fault, or leave DONE'),
    CommandSpec('set_mode', Access.CONTROL, 'therapy mode', (
        Arg('mode', 'int', required=True, low=0, high=2),)),
    CommandSpec('set_level', Access.CONTROL, 'assistance level of the controller', (
        Arg('level', 'int', required=True, low=1, high=9),)),
    CommandSpec('set_patient', Access.CONTROL, 'virtual patient profile (simulator)', (
        Arg('profile', 'str', required=True, pattern=PROFILE),
        Arg('seed', 'int', low=0, high=2**31 - 1, default=0))),
    CommandSpec('teach_point', Access.CONTROL, 'record the current position as a way-point',
                (Arg('label', 'str', pattern=LABEL, default=''),)),
    CommandSpec('teach_delete', Access.CONTROL, 'delete one taught way-point', (
        Arg('index', 'int', required=True, low=0, high=9999),)),
    CommandSpec('teach_clear', Access.CONTROL, 'delete every taught way-point'),
    CommandSpec('save_path', Access.CONTROL, 'save the taught path', (
        Arg('name', 'str', required=True, pattern=PATH_NAME),)),
    CommandSpec('load_path', Access.CONTROL, 'load a saved path', (
        Arg('name', 'str', required=True, pattern=PATH_NAME),)),
    CommandSpec('preview', Access.CONTROL, "run the exercise's targets without assistance "
                '(the ghost shows the path; the robot stays transparent)'),
    CommandSpec('record_stop', Access.CONTROL, 'close the bag (recorder stop)'),
)}


def validate(name: str, payload: Any) -> Command:
    """The :class:`Command` ``name`` with ``payload``'s arguments, checked; CommandError else."""
    spec = COMMANDS.get(name)
    if spec is None:
        raise CommandError(404, f'unknown command {name!r}; known: {", ".join(COMMANDS)}')
    if payload is None:
        payload = {}
    if not isinstance(payload, Mapping):
        raise CommandError(400, f'{name}: the body must be a JSON object, got '
                                f'{type(payload).__name__}')
    known = {a.name for a in spec.args}
    unknown = sorted(set(payload) - known)
    if unknown:
        raise CommandError(400, f'{name}: unknown argument(s) {unknown}; valid: '
                                f'{sorted(known) or "none"}')
    args: dict[str, Any] = {}
    for a in spec.args:
        if a.name in payload:
            args[a.name] = a.check(name, payload[a.name])
        elif a.required:
            raise CommandError(400, f'{name}: argument {a.name!r} is required')
        elif a.default is not None:
            args[a.name] = a.default
    return Command(name, args)


@dataclass(frozen=True)
class StationView:
    """What the console knows of the station when it decides what is possible now."""

    state: State | None            # supervisor state; None before the first message
    at_rest: bool = False          # max |joint velocity| within the supervisor's rest bound
    robot_data: bool = False       # robot_state is flowing
    taught: int = 0                # way-points taught
    levels: int = 0                # assistance levels the controller offers
    preview_running: bool = False
    recording: bool = False


def _accepts(state: State | None, event: Event) -> bool:
    return state is not None and (state, event) in TRANSITIONS


def availability(view: StationView) -> dict[str, tuple[bool, str]]:
    """``command -> (possible now, why not)`` for the console's buttons and the server."""
    s = view.state
    name = s.name if s is not None else 'no supervisor state yet'
    out: dict[str, tuple[bool, str]] = {}

    def put(cmd: str, ok: bool, why: str) -> None:
        out[cmd] = (ok, '' if ok else why)

    for cmd in ('estop', 'pause', 'stop', 'preview_stop'):
        put(cmd, True, '')  # stops are always forwarded; the supervisor answers
    put('resume', _accepts(s, Event.RESUME), f'resume is possible only when PAUSED ({name})')
    put('start', _accepts(s, Event.START) and not view.preview_running,
        'a preview runs: stop it first' if view.preview_running and s is State.READY else
        f'a session starts only from READY ({name})')
    if s in (State.ESTOP, State.FAULT):
        put('reset', view.at_rest and view.robot_data,
            f'reset needs the robot at rest with fresh data ({name})')
    else:
        put('reset', _accepts(s, Event.RESET), f'nothing to reset in {name}')
    put('set_mode', _accepts(s, Event.SET_MODE), f'the mode cannot change in {name}')
    put('set_level', view.levels > 0 and s not in (State.ESTOP, State.FAULT),
        'this controller has no assistance levels' if view.levels == 0 else
        f'not in {name}')
    put('set_patient', s is not None and s not in SESSION,
        f'the patient cannot change during a session ({name})')
    transparent = s in TRANSPARENT and not view.preview_running
    put('teach_point', transparent and view.robot_data,
        f'teach-in needs the robot transparent (IDLE, READY or DONE) with robot data ({name})')
    for cmd in ('teach_delete', 'teach_clear', 'load_path'):
        put(cmd, s not in SESSION and not view.preview_running,
            f'not during a session or a preview ({name})')
    put('save_path', view.taught > 0, 'no way-points taught')
    put('preview', s in (State.READY, State.DONE) and not view.preview_running,
        f'a preview runs only in READY or DONE, once ({name})')
    put('record_stop', view.recording, 'not recording')
    return out


def check_available(command: Command, view: StationView) -> None:
    """CommandError 409 when ``command`` would be refused in ``view``'s state."""
    ok, why = availability(view).get(command.name, (False, 'unknown command'))
    if not ok:
        raise CommandError(409, f'{command.name}: {why}')


def mode_name(mode: int) -> str:
    try:
        return str(Mode(mode).name).lower()
    except ValueError:
        return f'mode {mode}'


def needs_secret(names: Sequence[str] = tuple(COMMANDS)) -> dict[str, bool]:
    return {n: COMMANDS[n].access is Access.CONTROL for n in names}
