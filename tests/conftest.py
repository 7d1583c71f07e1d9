"""Shared pytest configuration and the ROS harness fixtures (see docs/TESTING.md).

Fixtures (all ROS ones import rclpy lazily, so numeric-core tests run without ROS):

- `ros_domain_id` (session): the ROS domain id this test session holds.
- `ros_domain_ids` (session): a DomainIdPool to claim further, distinct ids.
- `ros_graph` (function): a RosTestGraph (own Context on `ros_domain_id`, executor, nodes),
  closed at teardown. `ros_context`, `ros_executor` and `make_node` are its parts.
- `make_ros_graph` (function): factory for more isolated graphs, each on a newly claimed
  domain id (or one given); all closed, and their ids released, at teardown.
- marker `ros_executor("single"|"events")` picks the executor of that test's graphs.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest
from hypothesis import settings

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.executors import Executor
    from rclpy.node import Node

    from tests.ros_harness import DomainIdPool, RosTestGraph

# Hypothesis: no per-example deadline (2 shared cores make timings noisy); no example
# database, so a failure found once cannot silently replay (or hide) in later runs, and
# print_blob so the failure's output carries the @reproduce_failure line that replays it; on
# CI the examples are also derandomized so a run is reproducible (docs/TESTING.md).
settings.register_profile("dev", deadline=None, database=None, print_blob=True)
settings.register_profile("ci", deadline=None, database=None, print_blob=True, derandomize=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE",
                                     "ci" if os.environ.get("CI") else "dev"))


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "ros_executor(kind): executor of this test's ROS graphs ('events'|'single')")
    # DDS traffic of the tests stays on this machine; rcl log files go to a temp folder
    # instead of accumulating in ~/.ros/log. Both only if the caller did not choose.
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault(
        "ROS_LOG_DIR", str(Path(tempfile.gettempdir()) / f"mbc-rig-test-ros-log-{os.getuid()}"))


GRAPH_GROUP = "graph"
ROS_AND_SLOW_GROUP = "ros-and-slow"
"""With `make test`'s `-n 2 --dist loadgroup` (pytest-xdist), the composed-graph tests
(tests/graph) run one at a time in one group and the other `ros` or `slow` tests one at a
time in another, so at most two such tests run at once, one per core, and the unit tests
fill the gaps. Most of a graph test's wall time is waiting
(timeouts, discovery), which the other worker's tests overlap."""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if Path(str(item.path)).parent.name == "graph":
            item.add_marker(pytest.mark.xdist_group(GRAPH_GROUP))
        elif item.get_closest_marker("ros") or item.get_closest_marker("slow"):
            item.add_marker(pytest.mark.xdist_group(ROS_AND_SLOW_GROUP))


@pytest.fixture(scope="session")
def ros_domain_ids() -> Iterator[DomainIdPool]:
    from tests.ros_harness import DomainIdPool

    pool = DomainIdPool()
    try:
        yield pool
    finally:
        pool.release_all()


@pytest.fixture(scope="session")
def ros_domain_id(ros_domain_ids: DomainIdPool) -> int:
    return ros_domain_ids.claim()


def _executor_kind(request: pytest.FixtureRequest) -> str:
    from tests.ros_harness import executor_kind_from_env

    marker = request.node.get_closest_marker("ros_executor")
    if marker is not None:
        return str(marker.args[0])
    return executor_kind_from_env()


@pytest.fixture
def ros_graph(request: pytest.FixtureRequest, ros_domain_id: int) -> Iterator[RosTestGraph]:
    from tests.ros_harness import RosTestGraph

    graph = RosTestGraph(domain_id=ros_domain_id, executor_kind=_executor_kind(request))
    try:
        yield graph
    finally:
        graph.close()


@pytest.fixture
def ros_context(ros_graph: RosTestGraph) -> Context:
    return ros_graph.context


@pytest.fixture
def ros_executor(ros_graph: RosTestGraph) -> Executor:
    return ros_graph.executor


@pytest.fixture
def make_node(ros_graph: RosTestGraph) -> Callable[..., Node]:
    def make(name: str, **kwargs: Any) -> Node:
        return ros_graph.create_node(name, **kwargs)

    return make


@pytest.fixture
def make_ros_graph(request: pytest.FixtureRequest) -> Iterator[Callable[..., RosTestGraph]]:
    from tests.ros_harness import (
        DomainClaim,
        RosTestGraph,
        claim_domain_id,
        claim_empty_domain_id,
    )

    graphs: list[RosTestGraph] = []
    claims: list[DomainClaim] = []

    def make(*, domain_id: int | None = None, private: bool = True) -> RosTestGraph:
        if domain_id is None:
            claim = claim_empty_domain_id() if not private else claim_domain_id()
            claims.append(claim)
            domain_id = claim.domain_id
        graph = RosTestGraph(domain_id=domain_id, executor_kind=_executor_kind(request),
                             private=private)
        graphs.append(graph)
        return graph

    try:
        yield make
    finally:
        errors: list[BaseException] = []
        for graph in reversed(graphs):
            try:
                graph.close()
            except Exception as error:
                errors.append(error)
        for claim in claims:
            claim.release()
        if errors:
            raise errors[0]
