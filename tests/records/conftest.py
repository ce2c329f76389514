"""Fixtures of the records tests: every store test runs on SQLite and on PostgreSQL.

The PostgreSQL server is real and throw-away: ``initdb`` of Debian's postgresql package makes
a cluster in a temporary folder, ``pg_ctl`` starts it on a free loopback port (as ``nobody``
when the tests run as root: postgres refuses to run as root) and stops it after the last
test. Each test gets a database of its own. Missing server binaries fail the tests, with
the way to install them: the records code must be proven on both back ends.
"""

from __future__ import annotations

import glob
import itertools
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

#: Wall-time bounds of the server's life cycle (s).
PG_START_TIMEOUT = 60
PG_STOP_TIMEOUT = 30


def pg_bindir() -> Path | None:
    found = sorted(glob.glob('/usr/lib/postgresql/*/bin/initdb'),
                   key=lambda p: int(Path(p).parent.parent.name))
    if found:
        return Path(found[-1]).parent
    initdb = shutil.which('initdb')
    return Path(initdb).resolve().parent if initdb else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


class PostgresServer:
    def __init__(self) -> None:
        bindir = pg_bindir()
        if bindir is None:
            pytest.fail('PostgreSQL server binaries (initdb, pg_ctl) not found: run `make '
                        "setup` (tools/setup_env.sh installs Debian's postgresql package) or "
                        '`apt-get install postgresql`')
        self.bindir = bindir
        self.root = Path(tempfile.mkdtemp(prefix='rehab-records-pg-'))
        self.data = self.root / 'data'
        self.prefix: list[str] = []
        if os.geteuid() == 0:
            nobody = pwd.getpwnam('nobody')
            os.chown(self.root, nobody.pw_uid, nobody.pw_gid)
            self.prefix = ['runuser', '-u', 'nobody', '--']
        self.port = _free_port()
        self._run('initdb', '-D', str(self.data), '-U', 'postgres', '-A', 'trust', '-E',
                  'UTF8', '--no-sync', '--no-instructions')
        self._run('pg_ctl', '-D', str(self.data), '-l', str(self.root / 'server.log'), '-w',
                  '-t', str(PG_START_TIMEOUT), '-o',
                  f'-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1 '
                  '-c fsync=off -c max_connections=40', 'start')
        self._n = itertools.count()

    def _run(self, tool: str, *args: str) -> None:
        cmd = [*self.prefix, str(self.bindir / tool), *args]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=PG_START_TIMEOUT + 30,
                           cwd=self.root)
        if r.returncode != 0:
            log = self.root / 'server.log'
            raise RuntimeError(f'{" ".join(cmd)} failed ({r.returncode}):\n{r.stdout}\n'
                               f'{r.stderr}\n{log.read_text() if log.exists() else ""}')

    def url(self, database: str = 'postgres') -> str:
        return f'postgresql://postgres@127.0.0.1:{self.port}/{database}'

    def new_database(self) -> str:
        import psycopg
        name = f'records_{os.getpid()}_{next(self._n)}'
        with psycopg.connect(f'host=127.0.0.1 port={self.port} user=postgres dbname=postgres',
                             autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE {name}')
        return self.url(name)

    def stop(self) -> None:
        try:
            self._run('pg_ctl', '-D', str(self.data), '-m', 'fast', '-w', '-t',
                      str(PG_STOP_TIMEOUT), 'stop')
        finally:
            shutil.rmtree(self.root, ignore_errors=True)


@pytest.fixture(scope='session')
def postgres() -> Iterator[PostgresServer]:
    server = PostgresServer()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture(params=['sqlite', 'postgresql'])
def store_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """A fresh, empty store: an SQLite file, or a new database on the test's server."""
    if request.param == 'sqlite':
        return str(tmp_path / 'lab' / 'records.sqlite')
    server: PostgresServer = request.getfixturevalue('postgres')
    return server.new_database()
