"""A whole live station for browser tests: ``rehab-station ... --lockstep --port 0`` as a
subprocess on the test's ROS domain, always reaped."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tests.support import timeouts
from tests.support.ros_harness import VENV_BIN, ros_env

#: rehab-station up: every node started and the ui listening (loaded 2-core machine).
STATION_START = 2 * timeouts.NODE_START


@dataclass
class Station:
    popen: subprocess.Popen[bytes]
    out: Path
    log: Path
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def folder(self) -> Path:
        return Path(self.info['folder'])

    @property
    def base(self) -> str:
        return self.info['console'].rsplit('/', 1)[0]

    @property
    def secret(self) -> str:
        return Path(self.info['secret_file']).read_text().strip()

    def output(self) -> str:
        return self.log.read_text(errors='replace') if self.log.exists() else ''

    def logs(self) -> str:
        parts = [f'----- rehab-station -----\n{self.output()}']
        if self.info:
            for p in sorted((self.folder / 'logs').glob('*.log')):
                parts.append(f'----- {p.name} -----\n{p.read_text(errors="replace")[-3000:]}')
        return '\n'.join(parts)

    def stop(self, timeout: float = 60.0) -> int:
        """Ctrl-C, as an operator would; SIGKILL of the group if it does not end."""
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait(timeouts.SHUTDOWN)
        return int(self.popen.returncode)


def start_station(domain: int, out: Path, args: Sequence[str]) -> Station:
    out.mkdir(parents=True, exist_ok=True)
    log = out / 'rehab-station.log'
    with open(log, 'wb') as fh:
        popen = subprocess.Popen(
            [str(VENV_BIN / 'rehab-station'), *args, '--lockstep', '--port', '0', '--out',
             str(out), '--domain-id', str(domain)],
            stdout=fh, stderr=subprocess.STDOUT, env=ros_env(domain), start_new_session=True)
    st = Station(popen, out, log)
    deadline = time.monotonic() + STATION_START
    while True:
        found = list(out.glob('*/station.json'))
        if found:
            try:
                st.info = json.loads(found[0].read_text())
                return st
            except json.JSONDecodeError:
                pass   # being written
        if popen.poll() is not None:
            raise RuntimeError(f'rehab-station exited with {popen.returncode}:\n{st.output()}')
        if time.monotonic() > deadline:
            st.stop()
            raise TimeoutError(f'rehab-station not up within {STATION_START:.0f} s:\n'
                               f'{st.logs()}')
        time.sleep(0.2)   # polling a file the station writes; bounded above
