"""The driver contract suite (tests/contract) against canopen_driver_node with emulated drives.

The suite's own test functions, collected here a second time with a ``driver`` fixture that
starts ``emulated_drives`` for the robot on a bus channel of the test's own: the elbow (one
drive and an I/O node) and RehabRoby (six drives and an I/O node), with the shipped
descriptions' fault timing relaxed for a loaded machine (``loaded_machine_hardware``). The
same runs from the
command line: ``REHAB_DRIVER=canopen_driver_node REHAB_DRIVER_PARAMS='{robot: rehabroby}'
REHAB_EMULATED_DRIVES=1 .venv/bin/python -m pytest tests/contract``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.canopen.emulation import (
    DRIVER,
    bus_channel,
    loaded_machine_hardware,
    start_emulated_drives,
)
from tests.contract.test_driver_contract import (  # noqa: F401 - collected here again
    test_estop_and_reset,
    test_limits_and_rejections,
    test_no_command_means_a_safe_stop_and_command_is_applied,
    test_state_is_consistent_and_published_at_the_control_rate,
)
from tests.support.ros_harness import Graph

pytestmark = [pytest.mark.graph, pytest.mark.timeout(180)]


# RehabRoby's four runs are marked slow to keep the default run inside its time budget
# (about 15 s); `-m slow` or `-m ''` runs them.
@pytest.fixture(params=['elbow', pytest.param('rehabroby', marks=pytest.mark.slow)])
def driver(request: pytest.FixtureRequest, graph: Graph,
           tmp_path: Path) -> tuple[str, dict[str, Any]]:
    robot = str(request.param)
    channel = bus_channel(graph)
    hardware = loaded_machine_hardware(robot, tmp_path)
    start_emulated_drives(graph, robot, channel, hardware=hardware,
                          initial_position=[1.0] if robot == 'elbow' else [])
    # joint_states / interaction_wrench at 100 Hz and no busy-wait pacing: less CPU for the
    # driver leaves more for the suite's own 1 kHz controller on a loaded two-core machine.
    return DRIVER, {'robot': robot, 'can_channel': channel, 'hardware': hardware,
                    'aux_rate': 100.0, 'pace_guard': 0.0}
