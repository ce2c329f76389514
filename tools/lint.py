"""Lint (ruff, mirroring ament_flake8: 99 columns, single quotes) and type-check the cores.

Run by `make test` before the tests; exits non-zero on any finding.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
CORES = sorted(str(p.relative_to(ROOT)) for p in [*(ROOT / 'src').glob('*/*/core'),
                                                 *(ROOT / 'src').glob('*/*/*/core')]
               if any(p.glob('*.py')))
# rehab_records is typed throughout, not only its core (issue 19).
CORES += [f'src/rehab_records/rehab_records/{p}' for p in ('errors.py', 'runner.py', 'cli')]


def run(label: str, cmd: list[str]) -> bool:
    print(f'[lint] {label}: {" ".join(cmd[1:])}', flush=True)
    ok = subprocess.run(cmd, cwd=ROOT).returncode == 0
    if not ok:
        print(f'[lint] {label} FAILED', flush=True)
    return ok


def main() -> int:
    ok = run('ruff', [str(BIN / 'ruff'), 'check', 'src', 'tests', 'tools', 'bench'])
    ok = run('mypy --strict (cores)', [str(BIN / 'mypy'), '--strict', '--ignore-missing-imports',
                                        '--no-error-summary', *CORES]) and ok
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
