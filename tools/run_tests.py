"""Run the test suite as CI does: every test except those marked slow or realtime (``--all``:
every test, the slow protocol runs and the wall-clock paced real-time sessions included,
which is ``make test-all``). Real-time sessions measure the machine as much as the code:
on a shared, loaded 2-core CI runner they stop on stale data that an idle machine never
shows, so they belong to the documented full run and the benchmarks, not to the gate.

pytest's exit code 5 (no tests collected) is turned into a failure with a clear message:
a run that tested nothing must never look green.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str]) -> int:
    marks = ['-m', 'not slow and not realtime']
    if '--all' in argv:   # make test-all: the slow and real-time tests too
        argv = [a for a in argv if a != '--all']
        marks = []
        os.environ.setdefault('REHAB_FUZZ_CASES', '10000')   # tests/faults/test_fuzz_inputs.py
    cmd = [sys.executable, '-m', 'pytest', *marks, '-q', '--durations=15', *argv]
    print(f'[test] {" ".join(cmd[1:])}', flush=True)
    code = subprocess.run(cmd, cwd=ROOT).returncode
    if code == 5:
        print('[test] ERROR: pytest collected no tests', file=sys.stderr)
        return 1
    return code


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
