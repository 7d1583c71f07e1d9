"""Namespaces and simulated time (issue 14, item 4): rigs under ``-r __ns:=…`` share a domain.

Every rig topic is relative (mbc_plant.rig_topics.relative), so a graph in namespace /rig1 and
one in /rig2 on the same ROS domain run the same trial at the same time without seeing each
other, and each bag is byte for byte the bag of that trial in the default namespace: bags
record the canonical names, and nothing else in a bag depends on the namespace. A bag's
descriptor holds its absolute bag_dir, so each namespaced bag is compared with a
default-namespace bag written earlier to the same path (then moved away), as the jobs test
does. ``use_sim_time`` makes every node's clock follow its rig's ``<namespace>/clock`` while
the protocol's timeouts stay on the steady clock.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from rcl_interfaces.msg import Log
from rclpy.clock import ROSClock
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from mbc_plant import rig_topics as rt
from mbc_plant.arm_files import paper_arm
from mbc_plant.sim_time import tick_ns
from mbc_profiles.paper_design import paper_task
from mbc_profiles.server_node import ServerState
from mbc_profiles.sweep.plan import TrialJob, plan_trial
from mbc_profiles.sweep.runner import GraphRunner
from tests.graph._support import SWEEP_ID, NodeProcesses, assert_same_recording, reference_request
from tests.ros_harness import init_context, spin_until

pytestmark = [pytest.mark.ros, pytest.mark.slow]

RIG_NODES = (rt.SERVER, rt.PLANT, rt.GLINK, rt.ANALYZER)
ROS_GLOBAL_TOPICS = {"/rosout", "/parameter_events"}
"""Topics every rclpy node has outside its namespace (by ROS design, not rig topics)."""
CASES = ("rig1", "rig2", "sim_time", "processes")
"""One output path per namespaced run below; each first gets the default-namespace bag."""


def _job(output_dir: Path) -> TrialJob:
    """The L363 reference trial (t_r 0.5 s) with its bag in output_dir/<trial_id>/."""
    request = reference_request()
    [trial] = request.trials()
    settings = request.settings
    planned = plan_trial(trial, arm=paper_arm(trial.arm_key), task=paper_task(trial.arm_key),
                         plant=settings.build_plant(paper_arm(trial.arm_key)), settings=settings,
                         sweep_id=SWEEP_ID, trial_index=0, output_dir=output_dir,
                         progress_every=rt.DEFAULT_PROGRESS_EVERY_TICKS)
    assert planned.job is not None
    return planned.job


@dataclass(frozen=True)
class Case:
    """Where a namespaced run writes its bag, and the default-namespace bag of that path."""

    out: Path
    job: TrialJob
    default_bag: Path

    @property
    def bag(self) -> Path:
        return Path(self.job.descriptor.bag_dir)


@pytest.fixture(scope="module")
def cases(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Case]]:
    """The reference trial in the default namespace, once per case's output path."""
    from tests.ros_harness import claim_domain_id

    base = tmp_path_factory.mktemp("namespaces")
    out: dict[str, Case] = {}
    claim = claim_domain_id()
    try:
        with GraphRunner(domain_id=claim.domain_id) as runner:
            for name in CASES:
                case = Case(out=base / name / "out", job=_job(base / name / "out"),
                            default_bag=base / name / "default")
                outcome = runner.run_job(case.job)
                assert outcome.ok, outcome.reason
                case.bag.rename(case.default_bag)
                out[name] = case
    finally:
        claim.release()
    yield out


def assert_same_bag_bytes(bag: Path, default_bag: Path) -> None:
    """Every file of the bag (MCAP and metadata.yaml) byte for byte."""
    names = sorted(p.name for p in bag.iterdir())
    assert names == sorted(p.name for p in default_bag.iterdir())
    assert names and all((bag / n).read_bytes() == (default_bag / n).read_bytes()
                         for n in names), f"{bag} differs from {default_bag}"


def _endpoints_outside(node: Node, name: str, namespace: str) -> list[str]:
    """Topics and services of the node (name, namespace) that are not under namespace/."""
    found = [t for t, _ in node.get_publisher_names_and_types_by_node(name, namespace)]
    found += [t for t, _ in node.get_subscriber_names_and_types_by_node(name, namespace)]
    found += [s for s, _ in node.get_service_names_and_types_by_node(name, namespace)]
    return [t for t in found if not t.startswith(namespace + "/") and t not in ROS_GLOBAL_TOPICS]


def test_two_rigs_in_one_domain_run_the_same_trial_and_record_the_default_bag(
        cases: dict[str, Case], graph_domain_id: int) -> None:
    """Two composed graphs in one Context (/rig1, /rig2), the trial running in both at once;
    each bag equals the default-namespace bag byte for byte."""
    context = init_context(graph_domain_id)
    try:
        with GraphRunner(context=context, namespace="/rig1") as rig1, \
                GraphRunner(context=context, namespace="/rig2") as rig2:
            runners = {"/rig1": rig1, "/rig2": rig2}
            probe = rig1.server
            for namespace in runners:
                assert not [(n, t) for n in RIG_NODES
                            for t in _endpoints_outside(probe, n, namespace)]
                services = {s for s, _ in probe.get_service_names_and_types_by_node(
                    rt.PLANT, namespace)}
                assert f"{namespace}/{rt.PLANT}/reset" in services
            topics = {t for t, _ in probe.get_topic_names_and_types()}
            assert {"/rig1/mbc/trial", "/rig2/mbc/trial", "/rig1/clock", "/rig2/clock",
                    "/rig1/diagnostics", "/rig2/glink/imu"} <= topics
            assert not {rt.TRIAL, rt.CLOCK, rt.SPEED_COMMAND, rt.GLINK_IMU} & topics

            futures = {rig1: rig1.server.start_trial(cases["rig1"].job),
                       rig2: rig2.server.start_trial(cases["rig2"].job)}
            overlap = []

            def both_done() -> bool:
                if rig1.server.state is rig2.server.state is ServerState.RUNNING:
                    overlap.append(True)
                return all(f.done() for f in futures.values())

            spin_until([rig1.executor, rig2.executor], both_done, timeout_s=90.0,
                       what="the trial in /rig1 and /rig2")
            outcomes = {r: f.result() for r, f in futures.items()}
            assert all(o.ok for o in outcomes.values()), [o.reason for o in outcomes.values()]
            assert overlap, "the two rigs' trials did not run at the same time"
    finally:
        context.try_shutdown()
    for name in ("rig1", "rig2"):
        assert_same_bag_bytes(cases[name].bag, cases[name].default_bag)


def _rosout_listener(context: Context, lines: list[Log]) -> Node:
    listener = Node("log_listener", context=context)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    listener.create_subscription(Log, "/rosout", lines.append, qos)
    return listener


def test_use_sim_time_clocks_follow_the_rigs_clock_and_timeouts_stay_steady(
        cases: dict[str, Case], graph_domain_id: int) -> None:
    """With use_sim_time every node's clock is the simulated time of its rig's /rig2/clock
    (a use_sim_time node in "/" sees no clock), the bag is unchanged, each node logs one
    start-up line with its namespace; a server in /rig3, whose rig nodes do not exist (only
    /rig2's of the same names), fails its trial on the steady-clock trial timeout although its
    simulated time never advances."""
    job = cases["sim_time"].job
    sim = [Parameter("use_sim_time", value=True)]
    context = init_context(graph_domain_id)
    lines: list[Log] = []
    try:
        listener = _rosout_listener(context, lines)
        bystander = Node("bystander", context=context, parameter_overrides=sim)
        with GraphRunner(context=context, namespace="/rig2", server_parameters=sim,
                         node_parameters={n: sim for n in RIG_NODES[1:]},
                         extra_nodes=[listener, bystander]) as rig2:
            for node in rig2.owned_nodes:  # the server and the three rig nodes
                clock = node.get_clock()
                assert isinstance(clock, ROSClock) and clock.ros_time_is_active
            outcome = rig2.run_job(job)
            assert outcome.ok, outcome.reason
            last_ns = tick_ns(job.descriptor.n_ticks - 1, job.descriptor.control_rate_hz)
            for node in rig2.owned_nodes:
                now_ns = node.get_clock().now().nanoseconds
                assert 0 < now_ns <= last_ns, (node.get_name(), now_ns, last_ns)
            assert bystander.get_clock().now().nanoseconds == 0  # no /clock in "/"

            def started(namespace: str) -> set[str]:
                return {line.name for line in lines if f"up, namespace {namespace}:" in
                        line.msg and "use_sim_time=True" in line.msg}

            spin_until(rig2.executor, lambda: len(started("/rig2")) == len(RIG_NODES),
                       timeout_s=30.0, what="the start-up lines of /rig2",
                       diagnostics=lambda: f"got {[(m.name, m.msg) for m in lines]}")
            assert started("/rig2") == {f"rig2.{n}" for n in RIG_NODES}

            with GraphRunner(context=context, namespace="/rig3", external_nodes=True,
                             server_parameters=[*sim, Parameter("trial_timeout_s",
                                                                value=1.0)]) as rig3:
                failed = rig3.run_job(_job(cases["sim_time"].out.parent / "rig3"))
                assert rig3.server.get_clock().now().nanoseconds == 0
    finally:
        context.try_shutdown()
    assert not failed.ok
    assert "timed out after 1 s" in failed.reason, failed.reason
    assert "node(s) plant, glink, analyzer not found in the ROS graph" in failed.reason, \
        failed.reason
    assert_same_bag_bytes(cases["sim_time"].bag, cases["sim_time"].default_bag)


def test_external_nodes_under_a_namespace_record_the_default_bag(
        cases: dict[str, Case], graph_domain_id: int, tmp_path: Path) -> None:
    """``python -m mbc_plant.plant_node --ros-args -r __ns:=/rig2`` (and glink, analyzer)
    with the server in /rig2: the same messages as the composed default-namespace bag (DDS pads
    payloads between processes, see assert_same_recording), each node's start-up line naming
    its namespace."""
    nodes = NodeProcesses(graph_domain_id, log_dir=tmp_path,
                          extra_args=("-r", "__ns:=/rig2", "-p", "use_sim_time:=true"))
    try:
        context = init_context(graph_domain_id)
        try:
            with GraphRunner(context=context, namespace="/rig2", external_nodes=True,
                             server_parameters=[Parameter("trial_timeout_s",
                                                          value=60.0)]) as runner:
                outcome = runner.run_job(cases["processes"].job)
        finally:
            context.try_shutdown()
        logs = {name: nodes.log(name) for name in nodes}
        assert outcome.ok, (outcome.reason, {n: log[-2000:] for n, log in logs.items()})
    finally:
        nodes.close()
    for name, log in logs.items():
        [line] = [line for line in log.splitlines() if " up, namespace " in line]
        assert f"/rig2/{name} up, namespace /rig2: match_timeout_s=10.0" in line, line
        assert "use_sim_time=True" in line, line
    assert_same_recording(cases["processes"].bag, cases["processes"].default_bag,
                          allow_transport_padding=True)
