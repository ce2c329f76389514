#!/usr/bin/env python3
"""Run the whole bench/ suite, print one table and write bench/results/<date>-<host>.json.

    .venv/bin/python bench/run.py            # full run (`make bench`, ~15 min on a quiet box)
    .venv/bin/python bench/run.py --quick    # smoke run (`make bench-quick`, ~2 min)
    .venv/bin/python bench/run.py --soak     # the issue's 10-minute loop and recorder soaks
    .venv/bin/python bench/run.py --only estop,offline

Each benchmark is its own script (see docs/benchmarks.md), run as a subprocess with
``--json``; each measures its limit beside it in the same run, so the ``ratio`` column is
comparable on a loaded machine. The result file is
``{"machine": {...}, "date": ..., "mode": ..., "results": [...], "scripts": {...}}`` with
the load average at the start and the end in ``machine``; a ``--quick`` run writes
``<date>-<host>-quick.json`` so it never replaces a full run of the same day.

Exit code: 0 when every benchmark ran (``--quick`` never asserts timings); a full run also
exits 1 when a target is missed; 2 when a benchmark crashed or timed out.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import RESULTS_DIR, ROOT, format_table, machine, result  # noqa: E402

PY = str(ROOT / '.venv' / 'bin' / 'python')
BENCH = ROOT / 'bench'

# name -> (script, full args, quick args, soak args (None = as full))
SUITE: dict[str, tuple[str, list[str], list[str], list[str] | None]] = {
    'control_step': ('control_step.py', [], ['--quick'], None),
    'sim_rates': ('sim_rates.py', ['--seconds', '3'],
                  ['--quick', '--robots', 'elbow,rehabroby'], None),
    'loop': ('loop_latency.py',
             ['--robots', 'elbow,rehabroby', '--peers', 'echo,sim,fastpath', '--pair',
              'elbow,rehabroby', '--pair-peers', 'sim,fastpath', '--duration', '15',
              '--sim-duration', '40', '--pair-duration', '30'],
             ['--robots', 'elbow', '--peers', 'echo,sim,fastpath', '--pair',
              'elbow,rehabroby', '--pair-peers', 'fastpath', '--quick'],
             ['--robots', 'elbow', '--peers', 'echo,sim,fastpath', '--duration', '60',
              '--sim-duration', '600']),
    # Publisher depth 1000 = rehab_sim.contract.control_qos(), what the sim and controller
    # publish with (recorder.py's own default of 10 predates that contract change).
    # Full: 6 topics x 1 kHz x 100 s = 600 k messages (the soak runs 3 and 6 topics).
    'recorder': ('recorder.py', ['--topics', '6', '--duration', '100',
                                 '--publisher-depth', '1000'],
                 ['--quick', '--topics', '3', '--publisher-depth', '1000'],
                 ['--topics', '3', '6', '--duration', '300', '--publisher-depth', '1000']),
    # The whole station (docs/realtime.md): CPU per node process and the loop beside the raw
    # echo, every robot in the station shape, the elbow also in the one-process-per-node
    # shape, the two-robot machine; then lock-step throughput per robot.
    'station': ('station.py', ['--robots', 'elbow,rehabroby,finger,planar_arm,lowerlimb',
                               '--pair', 'elbow,rehabroby', '--duration', '15'],
                ['--quick', '--robots', 'elbow'], None),
    'station_nodes': ('station.py', ['--robots', 'elbow', '--shapes', 'nodes',
                                     '--duration', '15'],
                      ['--quick', '--robots', 'elbow', '--shapes', 'nodes', '--no-echo'],
                      None),
    'station_lockstep': ('station.py', ['--lockstep', '--robots',
                                        'elbow,rehabroby,finger,planar_arm,lowerlimb',
                                        '--duration', '10'],
                         ['--quick', '--lockstep', '--robots', 'elbow'], None),
    'crash_loss': ('crash_loss.py', ['--trials', '10'], ['--quick'], None),
    # CANopen driver stack: SYNC rate and jitter with 1 and 6 emulated drives beside a bare
    # python-can loop on the same bus (docs/hardware.md).
    'canopen': ('canopen.py', ['--cycles', '3000'], ['--quick'], None),
    'estop': ('estop.py', ['--trials', '500'], ['--quick'], None),
    'offline': ('offline.py', ['--minutes', '60', '--repeats', '3'], ['--quick'],
                ['--minutes', '60']),
}
TIMEOUT_S = {'full': 1500.0, 'quick': 400.0, 'soak': 2400.0}


def run_one(name: str, mode: str, tmp: Path) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    script, full, quick, soak = SUITE[name]
    args = {'full': full, 'quick': quick, 'soak': soak if soak is not None else full}[mode]
    out = tmp / f'{name}.json'
    cmd = [PY, str(BENCH / script), *args, '--json', str(out)]
    print(f'== {name}: {" ".join(cmd[1:])}', flush=True)
    t0 = time.monotonic()
    info: dict[str, Any] = {'cmd': cmd[1:]}
    try:
        proc = subprocess.run(cmd, cwd=ROOT, timeout=TIMEOUT_S[mode],
                              env=dict(os.environ, PYTHONUNBUFFERED='1'))
        info['returncode'] = proc.returncode
    except subprocess.TimeoutExpired:
        info['returncode'] = None
        info['error'] = f'timed out after {TIMEOUT_S[mode]:.0f} s'
    info['wall_s'] = round(time.monotonic() - t0, 1)
    if info['returncode'] == 0 and out.exists():
        data = json.loads(out.read_text())
        info.update(loadavg_start=data.get('loadavg_start'), loadavg_end=data.get('loadavg_end'),
                    details=data.get('details'))
        return data['results'], info
    info.setdefault('error', f'exit code {info["returncode"]}')
    row = result(f'{name}: CRASHED ({info["error"]})', None, '-')
    row['met'] = False
    return [row], info


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    g = ap.add_mutually_exclusive_group()
    g.add_argument('--quick', action='store_true', help='short smoke run; never fails on timing')
    g.add_argument('--soak', action='store_true', help='10-minute loop and recorder soaks')
    ap.add_argument('--only', default='', help='comma-separated subset of: ' + ', '.join(SUITE))
    ap.add_argument('--out', type=Path, default=None, help='result file (default: '
                    'bench/results/<date>-<host>[-quick].json)')
    args = ap.parse_args()
    mode = 'quick' if args.quick else 'soak' if args.soak else 'full'
    names = [n for n in args.only.split(',') if n] or list(SUITE)
    unknown = [n for n in names if n not in SUITE]
    if unknown:
        ap.error(f'unknown benchmark(s) {unknown}; valid: {", ".join(SUITE)}')
    mach = machine()
    mach['loadavg_start'] = mach.pop('loadavg')
    started = dt.datetime.now(dt.timezone.utc)
    print(f'bench {mode} on {mach["host"]}: {mach["cpu_model"]}, {mach["cores"]} cores, load '
          f'average {mach["loadavg_start"]}', flush=True)
    rows: list[dict[str, Any]] = []
    scripts: dict[str, Any] = {}
    crashed = False
    with tempfile.TemporaryDirectory(prefix='rehab-bench-') as tmp:
        for name in names:
            got, info = run_one(name, mode, Path(tmp))
            crashed |= info.get('returncode') != 0
            for r in got:
                r['benchmark'] = name
            rows += got
            scripts[name] = info
    mach['loadavg_end'] = [round(x, 2) for x in os.getloadavg()]
    wall = (dt.datetime.now(dt.timezone.utc) - started).total_seconds()
    doc = {'machine': mach, 'date': started.isoformat(timespec='seconds'), 'mode': mode,
           'wall_s': round(wall, 1), 'results': rows, 'scripts': scripts}
    path = args.out or RESULTS_DIR / (f'{started:%Y-%m-%d}-{mach["host"]}'
                                      f'{"-quick" if mode == "quick" else ""}.json')
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1, default=str) + '\n')
    print()
    print(format_table(rows))
    missed = [r['name'] for r in rows if r['met'] is False]
    print(f'\n{mode} run, {wall / 60:.1f} min, load average {mach["loadavg_start"]} -> '
          f'{mach["loadavg_end"]}; targets met {sum(r["met"] is True for r in rows)}/'
          f'{sum(r["met"] is not None for r in rows)}; written {path}')
    if crashed:
        return 2
    if mode != 'quick' and missed:
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
