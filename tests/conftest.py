"""Shared pytest fixtures: an isolated ROS domain, node processes, an in-test ROS client."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

from tests.support.ros_harness import DomainLease, Graph, RosClient

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.pop('ROS_LOCALHOST_ONLY', None)


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]):  # type: ignore[no-untyped-def]
    report = yield
    setattr(item, f'rep_{report.when}', report)
    return report


@pytest.fixture
def domain() -> Iterator[int]:
    """A ROS_DOMAIN_ID no other test on this machine is using."""
    lease = DomainLease()
    try:
        yield lease.domain_id
    finally:
        lease.release()


@pytest.fixture
def graph(request: pytest.FixtureRequest, domain: int, tmp_path_factory: pytest.TempPathFactory
          ) -> Iterator[Graph]:
    """Node processes for one test; all reaped afterwards, their logs shown on failure."""
    g = Graph(domain, tmp_path_factory.mktemp('nodes'))
    try:
        yield g
    finally:
        g.stop_all()
        rep = getattr(request.node, 'rep_call', None)
        if rep is not None and rep.failed:
            print(g.logs())


@pytest.fixture
def ros(domain: int) -> Iterator[RosClient]:
    """An rclpy node inside the test process on the test's domain."""
    client = RosClient(domain)
    try:
        yield client
    finally:
        client.close()
