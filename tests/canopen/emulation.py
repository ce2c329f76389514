"""Start emulated CiA 402 drives for a graph test, on a bus channel of the test's own.

The channel is named after the test's ROS domain id, so concurrent test runs never share a
bus; :func:`start_emulated_drives` returns once the emulator's nodes are on the bus (their
endpoint exists), a bounded wait.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import yaml

from rehab_sim.canopen.files import hardware_path
from rehab_sim.canopen.localbus import channel_dir
from tests.support import timeouts
from tests.support.ros_harness import Graph, NodeProcess

DRIVER = 'canopen_driver_node'


def loaded_machine_hardware(name: str, directory: Path) -> str:
    """A copy of a hardware description whose wall-clock fault rules tolerate a loaded CI
    machine (heartbeat consumer 1 s, late PDOs after 0.5 s, drive set-point watchdog 2 s).

    The contract suite checks the contract, not the fault timing (tests/canopen/
    test_fault_stops.py does, with its own description): a test process starved for 100 ms
    on two busy cores must not fault the driver under it.
    """
    src = hardware_path(name)
    data = yaml.safe_load(src.read_text())
    rate = 500.0 if data['robot'] == 'rehabroby' else 1000.0
    data['heartbeat'] = {'producer_ms': 50, 'consumer_ms': 1000}
    data.setdefault('sync', {})['late_pdo_limit'] = int(0.5 * rate)
    data['drive_rpdo_timeout_ms'] = 2000
    out = directory / f'{src.stem}_loaded_machine.yaml'
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return str(out)


def bus_channel(graph: Graph, label: str = 'contract') -> str:
    return f'{label}-{graph.domain_id}-{len(graph.processes)}'


def start_emulated_drives(graph: Graph, robot: str, channel: str,
                          **params: Any) -> NodeProcess:
    """``emulated_drives`` for ``robot`` on ``channel``; waits until it is on the bus."""
    directory = channel_dir(channel)
    before = set(directory.glob('*.ep')) if directory.exists() else set()
    proc = graph.start('emulated_drives', name='emulated_drives',
                       params={'robot': robot, 'can_channel': channel, **params})
    deadline = time.monotonic() + timeouts.NODE_START
    while True:
        if directory.exists() and set(directory.glob('*.ep')) - before:
            return proc
        if not proc.alive():
            raise RuntimeError(f'emulated_drives exited ({proc.popen.returncode}):\n{proc.log()}')
        if time.monotonic() > deadline:
            raise TimeoutError(f'timed out after {timeouts.NODE_START:.0f} s waiting for the '
                               f'emulated drives on {channel}')
        time.sleep(0.05)   # polling a file the other process creates; not a synchronisation
