"""The runner finds a node's service even when two nodes of that name are in the graph.

A full elbow-metrics run once waited 180 s, three graphs in a row, for the start_session
service of a supervisor that was READY: the by-node query answers for the first node of
that name the runner's participant knows, and that can be an entry without the service
(a graph that has just gone, or another node of that name). Here a second 'supervisor'
without services sits beside the real one; the runner must still find the service.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context
from std_srvs.srv import Trigger

from rehab_bringup.client import GraphClient
from tests.support import timeouts

pytestmark = pytest.mark.graph


@pytest.fixture
def two_supervisors(domain: int) -> Iterator[GraphClient]:
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    contexts, nodes = [], []
    for with_service in (False, True):
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain)
        node = rclpy.create_node('supervisor', context=ctx)
        if with_service:
            node.create_service(Trigger, '~/start_session', lambda req, res: res)
        contexts.append(ctx)
        nodes.append(node)
    client = GraphClient(domain)
    try:
        yield client
    finally:
        client.close()
        for node, ctx in zip(nodes, contexts, strict=True):
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)


def test_service_is_found_beside_a_namesake_without_it(two_supervisors: GraphClient) -> None:
    c = two_supervisors
    c.spin_until(lambda: sum(n == 'supervisor' for n, _ in
                             c.node.get_node_names_and_namespaces()) == 2,
                 timeouts.NODE_START, 'both supervisor nodes to be discovered')
    name = c.wait_service('supervisor', 'start_session', timeouts.NODE_START)
    assert name == '/supervisor/start_session'
