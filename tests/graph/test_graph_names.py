"""The whole graph of one station: every service name has exactly one server.

Two nodes serving one name both receive every request and the caller keeps whichever
answer arrives first (the recorder's and the trajectory node's ``stop`` once did that, and a
session read its bag before the recorder had closed it). Session-level services belong to
the supervisor; a node's own controls live under its name (``<node>/...``).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from tests.support import timeouts
from tests.support.ros_harness import Graph, RosClient

NODES = {
    'sim': ('sim_node', {'robot': 'elbow', 'mode': 'lockstep'}),
    'trajectory': ('trajectory_node', {'robot': 'elbow'}),
    'controller': ('controller_node', {'robot': 'elbow', 'controller': 'free_regressor'}),
    'supervisor': ('supervisor_node', {'robot': 'elbow'}),
    'metrics': ('metrics_node', {}),
    'recorder': ('recorder_node', {}),
}

#: Services that are the graph's public session API, served by the supervisor only.
SESSION_SERVICES = {'/estop', '/reset', '/pause', '/resume', '/set_mode', '/start_session',
                    '/stop_session'}


def test_every_service_name_has_one_server(graph: Graph, ros: RosClient,
                                           tmp_path: Path) -> None:
    for name, (exe, params) in NODES.items():
        if name == 'recorder':
            params = {'output': str(tmp_path / 'bag')}
        graph.start(exe, name=name, params=params)
    # parameter services (~/get_parameters, ...) are per node by construction: skip them
    own = ('/describe_parameters', '/get_parameter_types', '/get_parameters',
           '/get_type_description', '/list_parameters', '/set_parameters',
           '/set_parameters_atomically')

    def servers() -> dict[str, list[str]]:
        out: dict[str, list[str]] = defaultdict(list)
        for node in NODES:
            try:
                found = ros.node.get_service_names_and_types_by_node(node, '/')
            except Exception:  # noqa: BLE001 - the node is not discovered yet
                continue
            for srv, _types in found:
                if not srv.endswith(own):
                    out[srv].append(node)
        return out

    def all_up() -> bool:
        found = servers()
        return {n for nodes in found.values() for n in nodes} == set(NODES) and \
            all(s in found for s in SESSION_SERVICES)

    ros.spin_until(all_up, timeouts.NODE_START, 'every node to offer its services')
    found = servers()
    shared = {srv: nodes for srv, nodes in found.items() if len(nodes) > 1}
    assert not shared, f'service names served by more than one node: {shared}'
    assert all(found[s] == ['supervisor'] for s in SESSION_SERVICES), {
        s: found[s] for s in SESSION_SERVICES}
    assert '/recorder/stop' in found and '/sim/reset' in found
