"""A ROS lab builds the workspace with colcon: prove the install tree is what `ros2 run` needs.

colcon (from PyPI) builds the packages against the project environment, exactly as `colcon
build` does against /opt/ros/jazzy in a lab. We then check the layout `ros2 run` and
`ros2 launch` rely on, and run an executable from the install tree importing the installed
(not the editable) package.

The default suite builds the ament_python packages only (``colcon_build.sh --python-only``,
about 30 s), against the rehab_interfaces that ``tools/setup_env.sh`` built with the same
CMake/ament_cmake into the environment, whose installed layout it checks; the whole
workspace, rehab_interfaces' rosidl generation through colcon included (minutes on this
machine), is the ``slow`` test at the end (``make test-all``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
VENV = Path(sys.executable).parent.parent
#: colcon building the ament_python packages on a loaded 2-core machine (about 30 s idle).
COLCON_TIMEOUT = 900
#: ... and every package, rosidl included (about 200 s idle; 900 s was seen not to suffice
#: at a load average of 17).
WHOLE_TIMEOUT = 2400

EXECUTABLES = {
    'rehab_sim': ['sim_node'],
    'rehab_control': ['controller_node', 'trajectory_node', 'supervisor_node', 'rehab-gains'],
    'rehab_metrics': ['metrics_node', 'recorder_node', 'replay_node', 'rehab-analyze',
                      'rehab-report'],
    'rehab_bringup': ['rehab-session', 'rehab-station'],
    'rehab_ui': ['ui_node'],
}


def _colcon(out: Path, *options: str, timeout: float = COLCON_TIMEOUT) -> Path:
    result = subprocess.run(['bash', str(ROOT / 'tools' / 'colcon_build.sh'), str(out),
                             *options], capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    return out / 'install'


@pytest.fixture(scope='module')
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _colcon(tmp_path_factory.mktemp('colcon'), '--python-only')


def _check_interfaces(prefix: Path) -> None:
    """rehab_interfaces as ament_cmake installs it under ``prefix``: package.xml, the ament
    index marker, the rosidl Python module and the typesupport libraries."""
    assert (prefix / 'share' / 'rehab_interfaces' / 'package.xml').is_file()
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / \
        'rehab_interfaces'
    assert marker.is_file(), 'no ament index marker for rehab_interfaces'
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    assert (site / 'rehab_interfaces' / 'msg' / '_robot_state.py').is_file()
    libs = [p.name for p in (prefix / 'lib').glob('librehab_interfaces*.so')]
    assert any('rosidl_typesupport_c' in name for name in libs), libs


def test_the_environment_holds_rehab_interfaces_as_an_underlay() -> None:
    _check_interfaces(VENV)


def test_every_node_is_where_ros2_run_looks(install: Path) -> None:
    for pkg, exes in EXECUTABLES.items():
        for exe in exes:
            path = install / pkg / 'lib' / pkg / exe
            assert path.is_file() and os.access(path, os.X_OK), f'missing {path}'


def test_share_tree_and_ament_index(install: Path) -> None:
    for pkg in EXECUTABLES:
        assert (install / pkg / 'share' / pkg / 'package.xml').is_file(), pkg
        marker = install / pkg / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg
        assert marker.is_file(), f'no ament index marker for {pkg}'
    launch = sorted((install / 'rehab_bringup' / 'share' / 'rehab_bringup' / 'launch')
                    .glob('*.launch.py'))
    assert launch, 'no launch files installed for rehab_bringup'
    # models and configs travel with the Python packages
    sim_site = next((install / 'rehab_sim' / 'lib').glob('python3*/site-packages'))
    assert list((sim_site / 'rehab_sim' / 'config' / 'patients').glob('*.yaml'))
    # the pages ui_node serves travel with rehab_ui
    ui_site = next((install / 'rehab_ui' / 'lib').glob('python3*/site-packages'))
    for page in ('patient.html', 'console.html', 'patient.js', 'console.js', 'common.js'):
        assert (ui_site / 'rehab_ui' / 'web' / page).is_file(), page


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
    control, interfaces = where.stdout.split()
    assert control.startswith(str(install)), f'imported {control} instead of the install tree'
    # --python-only: the interfaces come from the underlay (the environment)
    assert interfaces.startswith((str(install), str(VENV))), interfaces


@pytest.mark.slow
@pytest.mark.timeout(WHOLE_TIMEOUT + 60)
def test_the_whole_workspace_builds_with_colcon(tmp_path: Path) -> None:
    """Every package, rehab_interfaces' rosidl generation included, as `colcon build` in a
    lab's workspace (slow: minutes of CMake on this machine)."""
    install = _colcon(tmp_path, timeout=WHOLE_TIMEOUT)
    _check_interfaces(install / 'rehab_interfaces')
    for pkg, exes in EXECUTABLES.items():
        for exe in exes:
            assert (install / pkg / 'lib' / pkg / exe).is_file(), (pkg, exe)
