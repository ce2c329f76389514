"""Which driver the contract suite runs against.

``REHAB_DRIVER``: executable (console script in .venv/bin, or a path); default ``sim_node``.
``REHAB_DRIVER_PARAMS``: YAML mapping of ROS parameters for it; default a real-time sim of
the elbow without a patient, i.e. behaving like hardware (no /clock, wall-clock stamps).
A hardware driver passes the same suite with the robot at rest and nobody in it.
"""

from __future__ import annotations

import os
from typing import Any

import pytest
import yaml

DEFAULT_PARAMS: dict[str, Any] = {'robot': 'elbow', 'mode': 'realtime', 'patient': 'none',
                                  'initial_position': [1.0]}


@pytest.fixture
def driver() -> tuple[str, dict[str, Any]]:
    exe = os.environ.get('REHAB_DRIVER', 'sim_node')
    text = os.environ.get('REHAB_DRIVER_PARAMS', '')
    params = dict(DEFAULT_PARAMS) if not text else dict(yaml.safe_load(text) or {})
    return exe, params
