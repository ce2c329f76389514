"""canopen_driver_node refuses to start, exit code 2, with the reason on stderr."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import yaml

from rehab_sim.canopen.files import config_dir
from tests.support import timeouts
from tests.support.ros_harness import VENV_BIN, ros_env

pytestmark = pytest.mark.timeout(120)


def _run(domain: int, *params: str) -> subprocess.CompletedProcess[str]:
    cmd = [str(VENV_BIN / 'canopen_driver_node'), '--ros-args']
    for p in params:
        cmd += ['-p', p]
    return subprocess.run(cmd, capture_output=True, text=True, env=ros_env(domain),
                          timeout=timeouts.NODE_START + timeouts.SHUTDOWN)


def test_a_bad_description_names_every_key(domain: int, tmp_path: Path) -> None:
    data = yaml.safe_load((config_dir() / 'elbow.yaml').read_text())
    del data['joints'][0]['encoder_counts']
    data['joints'][0]['direction'] = 0
    data['sensors'][0]['channel'] = 7
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(data))
    res = _run(domain, 'robot:=elbow', f'hardware:={bad}')
    assert res.returncode == 2, res.stderr
    for line in ('joints[0].encoder_counts: missing', 'joints[0].direction: must be 1 or -1',
                 'sensors[0].channel: analogue inputs are 1..4'):
        assert line in res.stderr, res.stderr


def test_nodes_that_do_not_answer_are_named(domain: int, tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv('REHAB_CAN_DIR', str(tmp_path))
    data = yaml.safe_load((config_dir() / 'elbow.yaml').read_text())
    data['boot_timeout'] = 1.0
    hw = tmp_path / 'elbow.yaml'
    hw.write_text(yaml.safe_dump(data))
    res = _run(domain, 'robot:=elbow', f'hardware:={hw}', 'can_channel:=nobody')
    assert res.returncode == 2, res.stderr
    assert 'node(s) 1, 32 did not answer' in res.stderr, res.stderr


def test_unknown_mode_and_robot(domain: int) -> None:
    res = _run(domain, 'robot:=elbow', 'mode:=fast')
    assert res.returncode == 2 and "mode 'fast' unknown" in res.stderr, res.stderr
    res = _run(domain, 'robot:=knee')
    assert res.returncode == 2 and 'valid robots' in res.stderr, res.stderr
