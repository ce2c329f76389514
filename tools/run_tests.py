"""Run the test suite as CI does: every test except those marked slow.

pytest's exit code 5 (no tests collected) is turned into a failure with a clear message:
a run that tested nothing must never look green.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str]) -> int:
    cmd = [sys.executable, '-m', 'pytest', '-m', 'not slow', '-q', *argv]
    print(f'[test] {" ".join(cmd[1:])}', flush=True)
    code = subprocess.run(cmd, cwd=ROOT).returncode
    if code == 5:
        print('[test] ERROR: pytest collected no tests', file=sys.stderr)
        return 1
    return code


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
