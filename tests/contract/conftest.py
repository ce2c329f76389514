"""Which driver the contract suite runs against.

``REHAB_DRIVER``: executable (console script in .venv/bin, or a path); default ``sim_node``.
``REHAB_DRIVER_PARAMS``: YAML mapping of ROS parameters for it; default a real-time sim of
the elbow without a patient, i.e. behaving like hardware (no /clock, wall-clock stamps).
A hardware driver passes the same suite with the robot at rest and nobody in it.
``REHAB_EMULATED_DRIVES=1`` with ``REHAB_DRIVER=canopen_driver_node``: each test first starts
``emulated_drives`` for the params' robot on a bus channel of its own (the driver gets it
as ``can_channel``; without a ``hardware`` param, the robot's shipped description with its
fault timing relaxed for a loaded machine), so the suite runs against the CANopen driver
without hardware.
"""

from __future__ import annotations

import os
from typing import Any

import pytest
import yaml

DEFAULT_PARAMS: dict[str, Any] = {'robot': 'elbow', 'mode': 'realtime', 'patient': 'none',
                                  'initial_position': [1.0]}


@pytest.fixture
def driver(request: pytest.FixtureRequest) -> tuple[str, dict[str, Any]]:
    exe = os.environ.get('REHAB_DRIVER', 'sim_node')
    text = os.environ.get('REHAB_DRIVER_PARAMS', '')
    params = dict(DEFAULT_PARAMS) if not text else dict(yaml.safe_load(text) or {})
    if os.environ.get('REHAB_EMULATED_DRIVES', '') not in ('', '0'):
        from tests.canopen.emulation import (
            bus_channel,
            loaded_machine_hardware,
            start_emulated_drives,
        )
        graph = request.getfixturevalue('graph')
        channel = bus_channel(graph)
        robot = str(params.get('robot', 'elbow'))
        if 'hardware' not in params:
            params['hardware'] = loaded_machine_hardware(
                robot, request.getfixturevalue('tmp_path'))
        start_emulated_drives(graph, robot, channel, hardware=params['hardware'])
        params['can_channel'] = channel
    return exe, params
