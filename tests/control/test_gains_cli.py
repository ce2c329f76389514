"""rehab-gains CLI: JSON output and exit code 2 on bad input."""

from __future__ import annotations

import json

import pytest

from rehab_control.cli.gains import main


def test_pole_placement_json(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(['pole-placement', '--inertia', '2', '--viscous', '0.0139',
                 '--torque-constant', '1.98', '--zeta', '0.70710678', '--time-constant', '0.4'])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out['k_p'] == pytest.approx(12.6301, rel=1e-3)
    assert out['k_d'] == pytest.approx(5.0435, rel=1e-3)


def test_exp_impedance_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['exp-impedance', '--slope', '30', '--max-error', '0.07',
                 '--max-torque', '10']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['K1'] == pytest.approx(0.81, abs=0.005)
    assert out['K2'] == pytest.approx(37.01, abs=0.01)


@pytest.mark.parametrize('argv', [
    ['exp-impedance', '--slope', '300', '--max-error', '0.05', '--max-torque', '10'],
    ['exp-impedance', '--slope', 'abc', '--max-error', '0.05', '--max-torque', '10'],
    ['pole-placement', '--inertia', '-2', '--viscous', '0', '--torque-constant', '1',
     '--zeta', '0.7', '--time-constant', '0.4'],
    ['pole-placement', '--inertia', '2'],
    ['nonsense'],
    [],
])
def test_bad_input_exits_2_with_message(argv: list[str], capsys: pytest.CaptureFixture[str]
                                        ) -> None:
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    assert 'error' in captured.err


def test_help_mentions_units(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['pole-placement', '--help']) == 0
    text = capsys.readouterr().out
    assert 'kg*m^2' in text and 'N*m/A' in text


def test_console_script_runs_as_a_process() -> None:
    import subprocess
    import sys
    from pathlib import Path

    script = Path(sys.executable).parent / 'rehab-gains'
    cmd = [str(script)] if script.exists() else [sys.executable, '-m', 'rehab_control.cli.gains']
    ok = subprocess.run([*cmd, 'exp-impedance', '--slope', '100', '--max-error', '0.05',
                         '--max-torque', '10'], capture_output=True, text=True, timeout=30)
    assert ok.returncode == 0
    assert json.loads(ok.stdout)['K1'] == pytest.approx(3.98, abs=0.005)
    bad = subprocess.run([*cmd, 'exp-impedance', '--slope', '100', '--max-error', '0.5',
                          '--max-torque', '10'], capture_output=True, text=True, timeout=30)
    assert bad.returncode == 2 and 'must exceed' in bad.stderr and bad.stdout == ''
