"""`make setup` is idempotent: a second run with nothing changed rebuilds nothing."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_second_setup_run_does_no_work() -> None:
    result = subprocess.run(['bash', str(ROOT / 'tools' / 'setup_env.sh')],
                            capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stdout.splitlines() if line.startswith('[setup]')]
    assert lines == [f'[setup] environment ready: {ROOT / ".venv"}'], lines


def test_setup_reports_missing_tools_clearly(tmp_path: Path) -> None:
    # A PATH without cmake: the script must stop before touching anything and say why.
    fake_bin = tmp_path / 'bin'
    fake_bin.mkdir()
    base_python = Path(sys.base_prefix) / 'bin' / 'python3'
    (fake_bin / 'python3').symlink_to(base_python.resolve())
    for tool in ('bash', 'cat', 'sha256sum', 'cut', 'dirname', 'printf'):
        found = subprocess.run(['bash', '-c', f'command -v {tool}'], capture_output=True,
                               text=True).stdout.strip()
        if found:
            (fake_bin / tool).symlink_to(found)
    result = subprocess.run(['bash', str(ROOT / 'tools' / 'setup_env.sh')],
                            capture_output=True, text=True, timeout=60,
                            env={'PATH': str(fake_bin), 'HOME': str(tmp_path),
                                 'REHAB_VENV': str(tmp_path / 'venv')})
    assert result.returncode != 0
    assert "'cmake' not found" in result.stderr
    assert not (tmp_path / 'venv').exists()
