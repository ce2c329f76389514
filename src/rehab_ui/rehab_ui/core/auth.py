"""Who may do what: the station secret, the Host check and the Origin check.

Rules (issue 17, docs/ui.md):

* A command that can move the robot or change its settings needs the station's secret,
  sent as ``Authorization: Bearer <secret>``: none -> 401, a wrong one -> 403. Stopping
  (e-stop, pause, stop) never needs it, as a physical stop button has no password.
* Every request must name an allowed host in its ``Host`` header (loopback names and the
  configured ones), so a page on another domain that resolves to this machine (DNS
  rebinding) is refused.
* A request that carries an ``Origin`` (every browser request that could be forged does)
  must come from this station's own origin; another origin is refused, stop or not. A
  request without one comes from a program, not from a page, and cannot be forged by a
  page.

The secret is random bytes given by the caller (``secrets.token_bytes`` in the node), so
this module stays deterministic and testable.
"""

from __future__ import annotations

import base64
import enum
import hmac
import ipaddress
from collections.abc import Iterable
from dataclasses import dataclass

__all__ = ['LOOPBACK_HOSTS', 'MIN_SECRET_LENGTH', 'AccessPolicy', 'SecretCheck',
           'check_secret', 'encode_secret', 'parse_bearer', 'split_host', 'validate_secret']

#: Secrets shorter than this (characters) are refused: 16 random bytes give 22.
MIN_SECRET_LENGTH = 16
LOOPBACK_HOSTS = frozenset({'localhost', '127.0.0.1', '::1'})
_SECRET_CHARS = frozenset('ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_.~')


def encode_secret(random_bytes: bytes) -> str:
    """A URL-safe secret from ``random_bytes`` (at least 12 bytes)."""
    if len(random_bytes) < 12:
        raise ValueError(f'a secret needs at least 12 random bytes, got {len(random_bytes)}')
    return base64.urlsafe_b64encode(random_bytes).decode('ascii').rstrip('=')


def validate_secret(secret: str, where: str = 'secret') -> str:
    """``secret`` stripped of surrounding white space, or ValueError saying why not."""
    s = secret.strip()
    if len(s) < MIN_SECRET_LENGTH:
        raise ValueError(f'{where}: a station secret needs at least {MIN_SECRET_LENGTH} '
                         f'characters, got {len(s)}')
    bad = sorted(set(s) - _SECRET_CHARS)
    if bad:
        raise ValueError(f'{where}: characters {bad!r} are not allowed in a secret '
                         '(letters, digits and - _ . ~ only)')
    return s


class SecretCheck(enum.IntEnum):
    """Outcome of a secret check; the value is the HTTP status to answer with."""

    OK = 200
    MISSING = 401
    WRONG = 403


def parse_bearer(authorization: str | None) -> str | None:
    """The token of an ``Authorization: Bearer <token>`` header, None if there is none."""
    if not authorization:
        return None
    scheme, _, token = authorization.strip().partition(' ')
    if scheme.lower() != 'bearer' or not token.strip():
        return None
    return token.strip()


def check_secret(expected: str, given: str | None) -> SecretCheck:
    """Compare in constant time; no secret given -> MISSING, another one -> WRONG."""
    if given is None or given == '':
        return SecretCheck.MISSING
    if hmac.compare_digest(expected.encode('utf-8'), given.encode('utf-8')):
        return SecretCheck.OK
    return SecretCheck.WRONG


def split_host(host_header: str) -> tuple[str, int | None]:
    """``'[::1]:8080'`` -> ``('::1', 8080)``; ``'localhost'`` -> ``('localhost', None)``.

    Raises ValueError for a malformed header.
    """
    h = host_header.strip()
    if not h:
        raise ValueError('empty Host header')
    port: int | None = None
    if h.startswith('['):
        end = h.find(']')
        if end < 0:
            raise ValueError(f'malformed Host header {host_header!r}')
        name, rest = h[1:end], h[end + 1:]
        if rest:
            if not rest.startswith(':'):
                raise ValueError(f'malformed Host header {host_header!r}')
            port = _port(rest[1:], host_header)
        return name.lower(), port
    if h.count(':') == 1:
        name, _, p = h.partition(':')
        return name.lower(), _port(p, host_header)
    if ':' in h:  # a bare IPv6 address without brackets is not a valid Host header
        raise ValueError(f'malformed Host header {host_header!r}')
    return h.lower(), None


def _port(text: str, header: str) -> int:
    if not text.isdigit() or not 0 < int(text) < 65536:
        raise ValueError(f'malformed port in Host header {header!r}')
    return int(text)


@dataclass(frozen=True)
class AccessPolicy:
    """The access rules of one server: its port and the host names it answers to."""

    port: int
    allowed_hosts: frozenset[str] = LOOPBACK_HOSTS

    @classmethod
    def for_bind(cls, bind_host: str, port: int, extra_hosts: Iterable[str] = ()
                 ) -> AccessPolicy:
        """Loopback names, the bound address (unless a wildcard) and ``extra_hosts``."""
        hosts = set(LOOPBACK_HOSTS)
        b = bind_host.strip().strip('[]').lower()
        if b and b not in ('0.0.0.0', '::'):
            hosts.add(b)
        hosts.update(h.strip().strip('[]').lower() for h in extra_hosts if h.strip())
        return cls(int(port), frozenset(hosts))

    def host_ok(self, host_header: str | None) -> bool:
        """The Host header names an allowed host and this server's port."""
        if not host_header:
            return False
        try:
            name, port = split_host(host_header)
        except ValueError:
            return False
        if port is not None and port != self.port:
            return False
        if port is None and self.port != 80:
            return False
        return name in self.allowed_hosts or _is_loopback_ip(name)

    def origin_ok(self, origin: str | None, host_header: str | None) -> bool:
        """No Origin (not a page), or exactly ``http://<Host>`` of an allowed host."""
        if origin is None:
            return True
        if not self.host_ok(host_header) or host_header is None:
            return False
        return origin.strip().lower() == f'http://{host_header.strip().lower()}'


def _is_loopback_ip(name: str) -> bool:
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False
