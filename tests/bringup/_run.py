"""Run rehab-session as a subprocess (as an operator would) and read its session folder."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SESSION_EXE = str(Path(sys.executable).parent / 'rehab-session')


@dataclass
class SessionRun:
    returncode: int
    stdout: str
    stderr: str
    wall: float
    folder: Path | None

    def verdicts(self) -> list[dict[str, Any]]:
        assert self.folder is not None
        return json.loads((self.folder / 'verdicts.json').read_text())

    def explain(self) -> str:
        lines = [f'rc={self.returncode} wall={self.wall:.1f}s folder={self.folder}',
                 self.stderr[-4000:]]
        if self.folder is not None and (self.folder / 'metrics.json').is_file():
            m = json.loads((self.folder / 'metrics.json').read_text())
            for t in m['trials']:
                lines.append(f"{t['label']}: {t['status']} {t.get('error', '')[:1500]}")
        return '\n'.join(lines)


def run_session(args: list[str], out: Path, domain: int, timeout: float) -> SessionRun:
    t0 = time.monotonic()
    proc = subprocess.run([SESSION_EXE, *args, '--out', str(out), '--domain-id', str(domain)],
                          capture_output=True, text=True, timeout=timeout, check=False)
    wall = time.monotonic() - t0
    lines = proc.stdout.strip().splitlines()
    folder = Path(lines[-1]) if lines and Path(lines[-1]).is_dir() else None
    return SessionRun(proc.returncode, proc.stdout, proc.stderr, wall, folder)
