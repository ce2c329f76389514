"""rehab-session's command line without running a graph: --help, --list, --dry-run, errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from rehab_bringup.core.protocol import list_protocols

EXE = str(Path(sys.executable).parent / 'rehab-session')


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([EXE, *args], capture_output=True, text=True, timeout=120,
                          check=False)


def test_help_names_the_options_and_units() -> None:
    r = _run('--help')
    assert r.returncode == 0
    for word in ('--short', '--realtime', '--subjects', '--out', '--domain-id', '--namespace',
                 '--list', '--dry-run', 'seconds', 'rad', 'Exit status'):
        assert word in r.stdout


def test_list_has_one_line_per_protocol_with_its_seed() -> None:
    r = _run('--list')
    assert r.returncode == 0
    lines = r.stdout.strip().splitlines()
    assert len(lines) == len(list_protocols())
    for line, pid in zip(lines, list_protocols(), strict=True):
        assert line.startswith(pid) and ' seed 00' in line and 'INVALID' not in line


def test_dry_run_prints_the_plan() -> None:
    r = _run('elbow-metrics', '--short', '--subjects', '2', '--dry-run')
    assert r.returncode == 0, r.stderr
    assert 'trials    2 = 1 condition(s) x 2 subject(s)' in r.stdout
    assert ('rehab_control station_node --ros-args (nodes sim, trajectory, controller, '
            'supervisor in one process)') in r.stdout
    assert '      sim.patient_subject: 0' in r.stdout
    assert 'cv(motor_function_index.elbow) < 0.05' in r.stdout
    r = _run('elbow-metrics', '--short', '--dry-run', '--shape', 'nodes')
    assert r.returncode == 0 and 'rehab_sim sim_node --ros-args -r __node:=sim' in r.stdout


def test_bad_protocol_exits_2_with_the_reason(tmp_path: Path) -> None:
    r = _run('no-such-protocol', '--dry-run')
    assert r.returncode == 2 and 'no such protocol' in r.stderr
    bad = tmp_path / 'bad.yaml'
    bad.write_text('id: bad\nrobot: elbow\n')
    r = _run(str(bad), '--dry-run')
    assert r.returncode == 2 and f'{bad}:1: controller: missing' in r.stderr


def test_bad_arguments_exit_2() -> None:
    assert _run('elbow-follow', '--subjects', '0', '--dry-run').returncode == 2
    assert _run('elbow-follow', '--domain-id', '500', '--dry-run').returncode == 2
    assert _run().returncode == 2
