"""The pseudonym rule: what a subject id may be, wherever it enters (protocols, the
supervisor's start_session, the recorder, the records store).

A pseudonym is a code, not a name: an optional lowercase prefix (a site or a virtual
patient profile, letters, digits and ``_``), a hyphen, and a code of up to three letters and
one to four digits: ``p017``, ``site2-p0017``, ``healthy-s00``, ``arm_healthy-s03``.
Uppercase letters, dots, spaces, ``@``, more than one hyphen and a four-digit code that
reads as a year (19xx, 20xx) are refused, so ``Jane.Doe-1950-03-14``, ``jane-doe-1950``,
``JaneDoe`` and ``jdoe1950`` never enter the store. The rule cannot recognise every name
(``ann-p1`` passes); handing out codes is the site's job, the rule stops the usual slips.
"""

from __future__ import annotations

import re

__all__ = ['PATTERN', 'PSEUDONYM_RULE', 'PseudonymError', 'check_pseudonym', 'is_pseudonym']


class PseudonymError(ValueError):
    """A subject id is not a pseudonym (it might identify a person)."""

_PATTERN = re.compile(r'(?:(?P<prefix>[a-z][a-z0-9_]{0,23})-)?'
                      r'(?P<code>[a-z]{0,3}(?P<num>\d{1,4}))')
_YEAR = re.compile(r'(?:19|20)\d\d')
#: The shape of a pseudonym (a form field can check it as the user types; check_pseudonym
#: also refuses a four-digit code that reads as a year).
PATTERN = _PATTERN

PSEUDONYM_RULE = ('[prefix-]code: prefix = a lowercase letter then up to 23 of a-z 0-9 _, '
                  'code = up to 3 lowercase letters then 1-4 digits, not a year 19xx/20xx '
                  '(e.g. p017, site2-p0017, healthy-s00)')


def check_pseudonym(value: object) -> str:
    """Return ``value`` if it is an acceptable pseudonym, else raise PseudonymError."""
    if not isinstance(value, str):
        raise PseudonymError(f'subject id {value!r} is not a string')
    m = _PATTERN.fullmatch(value)
    if m is None:
        raise PseudonymError(f'subject id {value!r} is not a pseudonym ({PSEUDONYM_RULE}); '
                             'names, birth dates and other identifying text are refused')
    if len(m.group('num')) == 4 and _YEAR.fullmatch(m.group('num')):
        raise PseudonymError(f'subject id {value!r}: the code {m.group("code")!r} reads as a '
                             'year; use a code that cannot be a birth year')
    return value


def is_pseudonym(value: object) -> bool:
    try:
        check_pseudonym(value)
    except PseudonymError:
        return False
    return True
