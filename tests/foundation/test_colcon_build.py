"""A ROS lab builds the workspace with colcon: prove the install tree is what `ros2 run` needs.

colcon (from PyPI) builds all five packages against the project environment, exactly as
`colcon build` does against /opt/ros/jazzy in a lab. We then check the layout `ros2 run` and
`ros2 launch` rely on, and run an executable from the install tree importing the installed
(not the editable) package.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

EXECUTABLES = {
    'rehab_sim': ['sim_node'],
    'rehab_control': ['controller_node', 'trajectory_node', 'supervisor_node', 'rehab-gains'],
    'rehab_metrics': ['metrics_node', 'recorder_node', 'replay_node', 'rehab-analyze',
                      'rehab-report'],
    'rehab_bringup': ['rehab-session'],
}


@pytest.fixture(scope='module')
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('colcon')
    result = subprocess.run(['bash', str(ROOT / 'tools' / 'colcon_build.sh'), str(out)],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    return out / 'install'


def test_every_node_is_where_ros2_run_looks(install: Path) -> None:
    for pkg, exes in EXECUTABLES.items():
        for exe in exes:
            path = install / pkg / 'lib' / pkg / exe
            assert path.is_file() and os.access(path, os.X_OK), f'missing {path}'


def test_share_tree_and_ament_index(install: Path) -> None:
    for pkg in [*EXECUTABLES, 'rehab_interfaces']:
        assert (install / pkg / 'share' / pkg / 'package.xml').is_file(), pkg
        marker = install / pkg / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg
        assert marker.is_file(), f'no ament index marker for {pkg}'
    launch = sorted((install / 'rehab_bringup' / 'share' / 'rehab_bringup' / 'launch')
                    .glob('*.launch.py'))
    assert launch, 'no launch files installed for rehab_bringup'
    # rosidl output: the Python message module and its typesupport libraries
    site = next((install / 'rehab_interfaces' / 'lib').glob('python3*/site-packages'))
    assert (site / 'rehab_interfaces' / 'msg' / '_robot_state.py').is_file()
    libs = [p.name for p in (install / 'rehab_interfaces' / 'lib').glob('*.so')]
    assert any('rosidl_typesupport_c' in name for name in libs), libs
    # models and configs travel with the Python packages
    sim_site = next((install / 'rehab_sim' / 'lib').glob('python3*/site-packages'))
    assert list((sim_site / 'rehab_sim' / 'config' / 'patients').glob('*.yaml'))


def test_installed_executable_runs_from_the_install_tree(install: Path) -> None:
    sites = [str(p) for p in install.glob('*/lib/python3*/site-packages')]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sites))
    exe = install / 'rehab_control' / 'lib' / 'rehab_control' / 'rehab-gains'
    result = subprocess.run(
        [str(exe), 'pole-placement', '--inertia', '2', '--viscous', '0.0139',
         '--torque-constant', '1.98', '--zeta', '0.7071067811865476', '--time-constant', '0.4'],
        capture_output=True, text=True, env=env, timeout=60)
    assert result.returncode == 0, result.stderr
    gains = json.loads(result.stdout)
    assert abs(gains['k_p'] - 12.6301) / 12.6301 < 1e-3  # seed 002 Table 4.1, elbow axis
    assert abs(gains['k_d'] - 5.0435) / 5.0435 < 1e-3
    where = subprocess.run(
        [sys.executable, '-c', 'import rehab_control, rehab_interfaces.msg as m; '
         'print(rehab_control.__file__); print(m.__file__)'],
        capture_output=True, text=True, env=env, timeout=60)
    assert where.returncode == 0, where.stderr
    for line in where.stdout.split():
        assert line.startswith(str(install)), f'imported {line} instead of the install tree'
