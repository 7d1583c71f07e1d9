"""The in-process ROS test harness: message exchange, domain isolation, bounded spinning."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from mbc_plant.ros_domain import (
    DOMAIN_ID_MAX,
    DOMAIN_ID_MIN,
    DOMAIN_RANGE_ENV,
    DomainIdError,
    DomainIdUnavailableError,
    claim_domain_id,
    domain_id_candidates,
)
from tests.ros_harness import (
    HarnessError,
    RosTestGraph,
    ros_test_graph,
    spin_for,
    spin_until,
)

pytestmark = pytest.mark.ros

RELIABLE_ALL = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_ALL)


def _recorder(bucket: list[str]) -> Callable[[String], None]:
    """A subscription callback appending each message's text to `bucket`."""
    def record(msg: String) -> None:
        bucket.append(msg.data)
    return record


def _exchange(graph: RosTestGraph, *, topic: str, payloads: list[str]) -> list[str]:
    """Publish `payloads` from one node to another in `graph`; return what arrived."""
    talker = graph.create_node("talker")
    listener = graph.create_node("listener")
    received: list[str] = []
    listener.create_subscription(String, topic, _recorder(received), RELIABLE_ALL)
    publisher = talker.create_publisher(String, topic, RELIABLE_ALL)
    graph.spin_until(lambda: publisher.get_subscription_count() >= 1, timeout_s=20.0,
                     what=f"the listener to match the talker on {topic}")
    for text in payloads:
        publisher.publish(String(data=text))
    graph.spin_until(lambda: len(received) >= len(payloads), timeout_s=20.0,
                     what=f"{len(payloads)} messages on {topic}",
                     diagnostics=lambda: f"received so far: {received!r}")
    return received


def test_two_nodes_in_one_process_exchange_messages(ros_graph: RosTestGraph) -> None:
    payloads = [f"sample {i}: θ = {i * 0.25:.2f} rad" for i in range(10)]
    received = _exchange(ros_graph, topic="/harness/chatter", payloads=payloads)
    # Reliable, keep-all, one publisher: every message, once, in order, intact.
    assert received == payloads
    assert ros_graph.context.get_domain_id() == ros_graph.domain_id


@pytest.mark.parametrize("kind", ["events", "single"])
def test_both_executor_kinds_deliver(ros_domain_id: int, kind: str) -> None:
    with ros_test_graph(domain_id=ros_domain_id, executor_kind=kind) as graph:
        # The pinned rclpy has a working EventsExecutor: no silent fallback here.
        assert graph.executor_kind == kind
        assert _exchange(graph, topic=f"/harness/{kind}", payloads=["a", "b", "c"]) == \
            ["a", "b", "c"]


@pytest.mark.ros_executor("single")
def test_marker_selects_executor(ros_graph: RosTestGraph) -> None:
    assert ros_graph.executor_kind == "single"
    assert type(ros_graph.executor).__name__ == "SingleThreadedExecutor"


def test_contexts_on_different_domains_do_not_see_each_other(
        make_ros_graph: Callable[..., RosTestGraph]) -> None:
    """Public graphs (those of tests with nodes in other processes) rely on their domain."""
    graph_a = make_ros_graph(private=False)
    graph_b = make_ros_graph(private=False)
    assert graph_a.domain_id != graph_b.domain_id
    assert graph_b.context.get_domain_id() == graph_b.domain_id

    topic_a, topic_b = "/harness/only_in_a", "/harness/only_in_b"
    pub_a = graph_a.create_node("pub_a").create_publisher(String, topic_a, RELIABLE_ALL)
    pub_b = graph_b.create_node("pub_b").create_publisher(String, topic_b, RELIABLE_ALL)
    # Each domain has an observer subscribed to BOTH topics.
    got: dict[str, list[str]] = {"a<-a": [], "a<-b": [], "b<-a": [], "b<-b": []}
    observer_a = graph_a.create_node("observer_a")
    observer_b = graph_b.create_node("observer_b")
    for observer, side in ((observer_a, "a"), (observer_b, "b")):
        for topic, source in ((topic_a, "a"), (topic_b, "b")):
            observer.create_subscription(String, topic, _recorder(got[f"{side}<-{source}"]),
                                         RELIABLE_ALL)
    both = [graph_a.executor, graph_b.executor]

    def publish_both() -> None:
        pub_a.publish(String(data="from a"))
        pub_b.publish(String(data="from b"))

    # Positive control: within each domain, discovery and delivery work...
    def delivered_within_domains() -> bool:
        publish_both()
        return bool(got["a<-a"]) and bool(got["b<-b"])

    spin_until(both, delivered_within_domains, timeout_s=20.0,
               what="each domain's observer to receive its own domain's topic",
               diagnostics=lambda: f"received: { {k: len(v) for k, v in got.items()} }")
    # ...and after that has been shown, keep both graphs busy for a while longer.
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        publish_both()
        spin_for(both, 0.05)

    assert got["a<-b"] == [] and got["b<-a"] == []
    assert observer_a.count_publishers(topic_a) == 1
    assert observer_a.count_publishers(topic_b) == 0
    assert observer_b.count_publishers(topic_b) == 1
    assert observer_b.count_publishers(topic_a) == 0
    names_a = {name for name, _ in observer_a.get_topic_names_and_types()}
    nodes_b = set(observer_b.get_node_names())
    assert "pub_a" not in nodes_b and "observer_a" not in nodes_b
    assert {"pub_b", "observer_b"} <= nodes_b
    assert topic_a in names_a


def test_spin_until_fails_with_what_it_waited_for(ros_graph: RosTestGraph) -> None:
    start = time.monotonic()
    with pytest.raises(pytest.fail.Exception) as failure:
        ros_graph.spin_until(lambda: False, timeout_s=0.3, what="the impossible",
                             diagnostics=lambda: "state: nothing happened")
    elapsed = time.monotonic() - start
    message = str(failure.value)
    assert "timed out after 0.3 s waiting for the impossible" in message
    assert "state: nothing happened" in message
    assert 0.3 <= elapsed < 2.0


def test_spin_until_returns_as_soon_as_the_condition_holds(ros_graph: RosTestGraph) -> None:
    calls: list[None] = []

    def third_time_lucky() -> bool:
        calls.append(None)
        return len(calls) >= 3

    elapsed = ros_graph.spin_until(third_time_lucky, timeout_s=10.0, what="three calls")
    assert len(calls) == 3
    assert elapsed < 1.0


@pytest.mark.parametrize("timeout_s", [0.0, -1.0, float("inf"), float("nan"), 121.0])
def test_waits_are_bounded(ros_graph: RosTestGraph, timeout_s: float) -> None:
    with pytest.raises(HarnessError, match="timeout_s"):
        spin_until(ros_graph.executor, lambda: True, timeout_s=timeout_s, what="x")
    with pytest.raises(HarnessError, match="timeout_s"):
        spin_for(ros_graph.executor, timeout_s)


def test_teardown_destroys_nodes_executor_and_context(ros_domain_id: int) -> None:
    graph = RosTestGraph(domain_id=ros_domain_id)
    nodes = [graph.create_node(f"n{i}") for i in range(3)]
    assert graph.context.ok()
    graph.close()
    assert not graph.context.ok()
    assert graph.nodes == ()
    for node in nodes:
        with pytest.raises(Exception, match="destruction was requested"):
            node.get_name()
    with pytest.raises(HarnessError, match="closed"):
        graph.create_node("late")
    graph.close()  # idempotent


def test_foreign_node_is_rejected(ros_graph: RosTestGraph,
                                  make_ros_graph: Callable[..., RosTestGraph]) -> None:
    other = make_ros_graph()
    stranger = other.create_node("stranger")
    with pytest.raises(HarnessError, match="another context"):
        ros_graph.add_node(stranger)


def test_subprocess_env_carries_the_domain_of_a_public_graph(
        ros_graph: RosTestGraph, make_ros_graph: Callable[..., RosTestGraph]) -> None:
    public = make_ros_graph(private=False)
    env = public.subprocess_env({"PATH": "/bin"})
    assert env["ROS_DOMAIN_ID"] == str(public.domain_id)
    assert env["PATH"] == "/bin"
    with pytest.raises(HarnessError, match="private test graph cannot be joined"):
        ros_graph.subprocess_env()


# --------------------------------------------------------------------------- domain ids


def test_session_domain_id_is_in_the_safe_range(ros_domain_id: int) -> None:
    assert DOMAIN_ID_MIN <= ros_domain_id <= DOMAIN_ID_MAX


def test_claims_in_one_process_are_distinct(tmp_path: Path) -> None:
    claims = [claim_domain_id(candidates=[7, 8, 9], lock_dir=tmp_path) for _ in range(3)]
    try:
        assert sorted(c.domain_id for c in claims) == [7, 8, 9]
        with pytest.raises(DomainIdUnavailableError, match=r"7\.\.9"):
            claim_domain_id(candidates=[7, 8, 9], lock_dir=tmp_path)
    finally:
        for claim in claims:
            claim.release()
    again = claim_domain_id(candidates=[8], lock_dir=tmp_path)
    assert again.domain_id == 8  # released ids can be claimed again
    again.release()
    assert not again.held


_OTHER_RUN = textwrap.dedent("""
    import sys
    sys.path.insert(0, sys.argv[1])
    from pathlib import Path
    from mbc_plant.ros_domain import DomainIdUnavailableError, claim_domain_id
    candidates = [int(x) for x in sys.argv[3].split(",")]
    try:
        claim = claim_domain_id(candidates=candidates, lock_dir=Path(sys.argv[2]))
    except DomainIdUnavailableError:
        print("none")
    else:
        print(claim.domain_id)
""")


def _claim_in_other_process(lock_dir: Path, candidates: list[int]) -> str:
    repo = Path(__file__).resolve().parents[2]
    result = subprocess.run(
        [sys.executable, "-c", _OTHER_RUN, str(repo), str(lock_dir),
         ",".join(map(str, candidates))],
        capture_output=True, text=True, timeout=60, check=True)
    return result.stdout.strip()


def test_a_concurrent_run_never_gets_a_held_id(tmp_path: Path) -> None:
    held = claim_domain_id(candidates=[20, 21], lock_dir=tmp_path)
    try:
        other = _claim_in_other_process(tmp_path, [20, 21])
        assert other in {"20", "21"} and int(other) != held.domain_id
        second = claim_domain_id(candidates=[20, 21], lock_dir=tmp_path)
        try:
            assert _claim_in_other_process(tmp_path, [20, 21]) == "none"
        finally:
            second.release()
    finally:
        held.release()
    # The other process exited, so the kernel dropped its lock: both ids are free again.
    assert _claim_in_other_process(tmp_path, [20]) == "20"


def test_the_session_id_is_held_against_other_runs(ros_domain_id: int) -> None:
    # Another process using the default lock folder cannot get this session's id.
    from mbc_plant.ros_domain import DEFAULT_LOCK_DIR, LOCK_DIR_ENV

    lock_dir = Path(os.environ.get(LOCK_DIR_ENV, DEFAULT_LOCK_DIR))
    assert _claim_in_other_process(lock_dir, [ros_domain_id]) == "none"


def test_domain_candidates_from_environment() -> None:
    assert domain_id_candidates({}) == list(range(1, 102))
    assert domain_id_candidates({"ROS_DOMAIN_ID": "5"}) == \
        [i for i in range(1, 102) if i != 5]
    assert domain_id_candidates({DOMAIN_RANGE_ENV: "60-62"}) == [60, 61, 62]
    assert domain_id_candidates({DOMAIN_RANGE_ENV: "60-62", "ROS_DOMAIN_ID": "61"}) == \
        [60, 62]
    for bad in ("60", "x-y", "62-60", "0-300"):
        with pytest.raises(DomainIdError, match=DOMAIN_RANGE_ENV):
            domain_id_candidates({DOMAIN_RANGE_ENV: bad})


def test_given_or_claimed_claims_only_when_not_given(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    from mbc_plant.ros_domain import DOMAIN_RANGE_ENV, LOCK_DIR_ENV, given_or_claimed

    monkeypatch.setenv(LOCK_DIR_ENV, str(tmp_path))
    monkeypatch.setenv(DOMAIN_RANGE_ENV, "30-30")
    with given_or_claimed(55) as domain:
        assert domain == 55
        claim_domain_id(candidates=[30], lock_dir=tmp_path).release()  # 30 was not taken
    with pytest.raises(RuntimeError, match="boom"), given_or_claimed(None) as domain:
        assert domain == 30
        with pytest.raises(DomainIdError):  # held for the block
            claim_domain_id(candidates=[30], lock_dir=tmp_path)
        raise RuntimeError("boom")
    claim_domain_id(candidates=[30], lock_dir=tmp_path).release()  # released despite the raise
