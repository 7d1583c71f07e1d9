"""The graph's protocol pieces: stamps, the trial descriptor codec, parameter checks, faults."""

from __future__ import annotations

import dataclasses
import math
import struct
from fractions import Fraction
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mbc_plant import rig_topics as rt
from mbc_plant.arm_files import paper_arm
from mbc_plant.rig_cdr_encoders import diagnostic_status_cdr
from mbc_plant.rig_node import decode_trial_message
from mbc_plant.sim_time import (
    SimTimeError,
    cdr_stamp_ns,
    join_ns,
    seconds_to_ns,
    split_ns,
    tick_ns,
    tick_ns_table,
)
from mbc_plant.trial_descriptor import (
    DESCRIPTOR_VERSION,
    DescriptorError,
    TrialDescriptor,
    abort_status,
    descriptor_from_status,
    descriptor_to_cdr,
    descriptor_to_status,
    is_abort,
)
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.paper_design import paper_doe, paper_task
from mbc_profiles.trial_msg import build_descriptor

REFERENCE = next(t for t in paper_doe(arms=["L363"]) if t.trial_id == "L363-M1-rz1-z0.1-rc0")


def _descriptor(**changes: Any) -> TrialDescriptor:
    base = build_descriptor(REFERENCE, arm=paper_arm("L363"), task=paper_task("L363"),
                            settings=SweepSettings(t_r_s=0.5), sweep_id="s1",
                            trial_index=3, bag_dir=Path("/tmp/bags/x"), progress_every_ticks=50)
    return dataclasses.replace(base, **changes)


# -- simulated time ----------------------------------------------------------------------------

@given(st.integers(min_value=0, max_value=10**7))
def test_tick_stamps_at_1khz_are_exact_integers(k: int) -> None:
    assert tick_ns(k, 1000.0) == k * 1_000_000


@given(st.integers(min_value=0, max_value=10**7),
       st.sampled_from([600.0, 617.0, 750.0, 999.0, 1.0, 3.0]))
def test_tick_stamps_are_the_nearest_nanosecond(k: int, rate: float) -> None:
    exact = Fraction(k * 10**9) / Fraction(rate)
    assert abs(Fraction(tick_ns(k, rate)) - exact) <= Fraction(1, 2)


def test_tick_table_and_stamp_helpers() -> None:
    assert tick_ns_table(4, 1000.0) == [0, 1_000_000, 2_000_000, 3_000_000]
    assert split_ns(4_000_000_123) == (4, 123)
    assert join_ns(4, 123) == 4_000_000_123
    assert seconds_to_ns(1.0000000005) == 1_000_000_000  # ties to even, like numpy.rint
    assert seconds_to_ns(2.5e-9) == 2
    with pytest.raises(SimTimeError, match="tick"):
        tick_ns(-1, 1000.0)
    with pytest.raises(SimTimeError, match="control_rate_hz"):
        tick_ns(1, 0.0)
    with pytest.raises(SimTimeError, match="negative"):
        split_ns(-1)


@given(st.integers(min_value=0, max_value=2**31 - 1),
       st.integers(min_value=0, max_value=999_999_999))
def test_cdr_stamp_matches_deserialization(sec: int, nanosec: int) -> None:
    from rclpy.serialization import serialize_message

    for spec in rt.RIG_TOPICS:
        msg = spec.msg_type()
        if hasattr(msg, "header"):
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
            msg.header.frame_id = rt.GLINK_FRAME
        elif spec.msg_type.__name__ == "Clock":
            msg.clock.sec, msg.clock.nanosec = sec, nanosec
        else:
            continue
        assert cdr_stamp_ns(serialize_message(msg)) == sec * 1_000_000_000 + nanosec


def test_cdr_stamp_big_endian_and_errors() -> None:
    big = b"\x00\x00\x00\x00" + struct.pack(">iI", 7, 9) + b"\x00" * 8
    assert cdr_stamp_ns(big) == 7_000_000_009
    with pytest.raises(SimTimeError, match="too short"):
        cdr_stamp_ns(b"\x00\x01\x00\x00")
    with pytest.raises(SimTimeError, match="encapsulation"):
        cdr_stamp_ns(b"\x00\x07" + bytes(14))


# -- trial descriptor ----------------------------------------------------------------------------

def test_descriptor_of_a_trial_carries_the_batch_settings() -> None:
    d = _descriptor()
    settings = SweepSettings(t_r_s=0.5)
    from mbc_profiles.core.command import trial_tick_count
    assert d.n_ticks == trial_tick_count(t_m_s=1.0, t_r_s=0.5, control_rate_hz=1000.0)
    assert d.t_m_s == 1.0 and d.t_r_s == 0.5
    assert d.plant_calibrate_f1_hz == settings.plant_target_hz(paper_arm("L363")) == 6.850
    assert d.daq_rate_hz == 617.0 and d.cutoff_hz == 30.0 and d.filter_order == 2
    assert d.rig == settings.rig
    from mbc_profiles.core.trial import trial_seed
    assert d.noise_seed == trial_seed(0, REFERENCE.trial_id)
    assert d.params == {"r_z": 1.0, "zeta": 0.1, "r_c": 0.0}


finite = st.floats(min_value=1e-6, max_value=1e6, allow_nan=False, allow_infinity=False)


@given(t_r_s=finite, omega=st.floats(allow_nan=False, allow_infinity=False, width=64),
       drift=st.floats(min_value=-1e4, max_value=1e4), seed=st.integers(0, 2**63),
       aa=st.one_of(st.none(), finite), f1=st.one_of(st.none(), finite),
       zeta=st.floats(min_value=0.0, max_value=1.0))
def test_descriptor_round_trips_exactly_through_the_message(
        t_r_s: float, omega: float, drift: float, seed: int, aa: float | None,
        f1: float | None, zeta: float) -> None:
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.serialization import deserialize_message, serialize_message

    d = _descriptor(t_r_s=t_r_s, omega_max_radps=omega, daq_clock_drift_ppm=drift,
                    noise_seed=seed, daq_anti_alias_hz=aa, design_f1_hz=f1,
                    params={"r_z": 1.0, "zeta": zeta, "r_c": 0.0})
    wire = deserialize_message(serialize_message(descriptor_to_status(d)), DiagnosticStatus)
    assert descriptor_from_status(wire) == d
    assert not is_abort(wire)
    # the server's bytes: the message's, padding zeroed, as the nodes decode them
    data = descriptor_to_cdr(d)
    assert data == diagnostic_status_cdr(descriptor_to_status(d))
    status, decoded = decode_trial_message(data)
    assert decoded == d and status.values == wire.values


def test_the_rig_nodes_decode_a_trial_message_once_per_bytes() -> None:
    """The three nodes of a composed graph get one decoding of the same bytes (it is only
    read); an abort has no descriptor, a bad one its error, an undecodable message raises
    every time."""
    d = _descriptor(trial_id="L363-M1-rz1-z0.1-rc0")
    data = descriptor_to_cdr(d)
    first, again = decode_trial_message(data), decode_trial_message(bytes(bytearray(data)))
    assert first[1] == d and again[0] is first[0] and again[1] is first[1]
    other = decode_trial_message(descriptor_to_cdr(dataclasses.replace(d, noise_seed=7)))
    assert isinstance(other[1], TrialDescriptor) and other[1].noise_seed == 7
    abort = diagnostic_status_cdr(abort_status(trial_id="t", sweep_id="s", reason="r"))
    assert decode_trial_message(abort)[1] is None
    bad = diagnostic_status_cdr(descriptor_to_status(d)).replace(b"descriptor_version",
                                                                 b"descriptor_versioX")
    assert isinstance(decode_trial_message(bad)[1], DescriptorError)
    for _ in range(2):
        with pytest.raises(RuntimeError, match="failed to deserialize"):
            decode_trial_message(b"\x00\x01\x00\x00\xff")


@pytest.mark.parametrize(("edit", "needle"), [
    (lambda kv: [p for p in kv if p[0] != "t_r_s"], "key 't_r_s' is missing"),
    (lambda kv: [*kv, ("surprise", "1")], "unknown key"),
    (lambda kv: [(k, "x" if k == "n_ticks" else v) for k, v in kv], "n_ticks = 'x'"),
    (lambda kv: [(k, "nan" if k == "t_m_s" else v) for k, v in kv], "t_m_s = 'nan'"),
    (lambda kv: [(k, "1" if k == "descriptor_version" else v) for k, v in kv],
     # an older server's
     f"descriptor_version = '1'; this node reads version {DESCRIPTOR_VERSION}"),
    (lambda kv: [(k, "[1]" if k == "params" else v) for k, v in kv], "params"),
    (lambda kv: [*kv, ("t_r_s", "1.0")], "appears twice"),
    (lambda kv: [(k, "0" if k == "rig.gearbox.ratio" else v) for k, v in kv],
     "rig.gearbox"),
])
def test_bad_descriptors_are_refused_naming_the_key(edit: Any, needle: str) -> None:
    pairs = edit(_descriptor().to_key_values())
    with pytest.raises(DescriptorError, match=needle.replace("[", r"\[")):
        TrialDescriptor.from_key_values(trial_id="t", sweep_id="s", pairs=pairs)


def test_abort_is_not_a_descriptor() -> None:
    status = abort_status(trial_id="t", sweep_id="s", reason="because")
    assert is_abort(status) and status.message == "abort: because"
    with pytest.raises(DescriptorError, match="abort"):
        descriptor_from_status(status)


def test_topic_table_is_consistent() -> None:
    names = [t.name for t in rt.RIG_TOPICS]
    assert len(names) == len(set(names))
    recorded = {t.name for t in rt.RECORDED_TOPICS}
    assert recorded == {rt.TRIAL, rt.CLOCK, rt.SPEED_COMMAND, rt.REFERENCE, rt.JOINT_STATES,
                        rt.SENSOR_TRUTH, rt.PLANT_STATUS, rt.GLINK_IMU, rt.GLINK_IMU_FILTERED,
                        rt.GLINK_TIME_REFERENCE, rt.GLINK_PROGRESS}
    for spec in rt.RIG_TOPICS:
        assert spec.qos().reliability.name == "RELIABLE"
        if spec.qos_kind == "stream":
            assert spec.qos().depth == rt.STREAM_DEPTH
    assert rt.topic_spec(rt.TRIAL).qos().durability.name == "TRANSIENT_LOCAL"
    assert rt.topic_spec(rt.READY).qos().durability.name == "VOLATILE"
    # KEEP_LAST never drops: the most a topic can have in flight is below the depth.
    assert rt.MAX_WINDOW_TICKS + rt.MAX_WINDOW_TICKS // 2 < rt.STREAM_DEPTH


# -- nodes: parameters, ready handshake, faults ----------------------------------------------

@pytest.mark.ros
def test_undeclared_and_bad_overrides_are_refused(graph_domain_id: int) -> None:
    from rclpy.parameter import Parameter

    from mbc_daq.analyzer_node import AnalyzerNode
    from mbc_plant.plant_node import PlantNode
    from mbc_plant.ros_params import ParameterOverrideError
    from mbc_profiles.server_node import ProfileServer
    from tests.ros_harness import ros_test_graph

    with ros_test_graph(domain_id=graph_domain_id) as graph:
        with pytest.raises(ParameterOverrideError,
                           match=r"unknown parameter\(s\) bogus; valid parameters: "
                                 r"match_timeout_s"):
            PlantNode(context=graph.context, parameter_overrides=[Parameter("bogus", value=1)])
        with pytest.raises(ParameterOverrideError, match="compression = 'gzip' is not one of"):
            AnalyzerNode(context=graph.context,
                         parameter_overrides=[Parameter("compression", value="gzip")])
        with pytest.raises(ParameterOverrideError, match="match_timeout_s"):
            PlantNode(context=graph.context,
                      parameter_overrides=[Parameter("match_timeout_s", value=-1.0)])
        with pytest.raises(ParameterOverrideError, match="window / 2"):
            ProfileServer(context=graph.context,
                          parameter_overrides=[Parameter("window", value=50),
                                               Parameter("progress_every", value=40)])


@pytest.mark.ros
def test_plant_reports_ready_then_a_wrong_tick_as_a_fault(graph_domain_id: int) -> None:
    """The plant resets on the descriptor, reports ready once its endpoints match, and a
    command out of sequence is a fault on /diagnostics (never a silent skip)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import AccelStamped, Vector3Stamped
    from sensor_msgs.msg import JointState

    from mbc_plant.plant_node import PlantNode
    from mbc_plant.trial_descriptor import LEVEL_ERROR, LEVEL_OK, status_level
    from tests.ros_harness import ros_test_graph

    with ros_test_graph(domain_id=graph_domain_id) as graph:
        plant = PlantNode(context=graph.context)
        graph.add_node(plant)
        peer = graph.create_node("peer")
        got: dict[str, list[Any]] = {"ready": [], "diag": [], "joint": []}
        peer.create_subscription(DiagnosticStatus, rt.READY, got["ready"].append,
                                 rt.event_qos())
        peer.create_subscription(DiagnosticArray, rt.DIAGNOSTICS, got["diag"].append,
                                 rt.event_qos())
        peer.create_subscription(JointState, rt.JOINT_STATES, got["joint"].append,
                                 rt.stream_qos())
        for _ in range(2):  # the truth goes to glink and analyzer
            peer.create_subscription(AccelStamped, rt.SENSOR_TRUTH, lambda m: None,
                                     rt.stream_qos())
        peer.create_subscription(DiagnosticStatus, rt.PLANT_STATUS, lambda m: None,
                                 rt.event_qos())
        command = peer.create_publisher(Vector3Stamped, rt.SPEED_COMMAND, rt.stream_qos())
        trial = peer.create_publisher(DiagnosticStatus, rt.TRIAL, rt.latched_qos())

        bad = descriptor_to_status(_descriptor())
        bad.values = [kv for kv in bad.values if kv.key != "n_ticks"]
        bad.name = "bad-trial"
        graph.spin_until(lambda: plant.count_subscribers(rt.READY) > 0 and
                         trial.get_subscription_count() > 0,
                         timeout_s=10.0, what="ready and trial endpoints matched")
        trial.publish(bad)
        graph.spin_until(lambda: any(r.message == "bad-trial" for r in got["ready"]),
                         timeout_s=10.0, what="ready ERROR for a bad descriptor")
        [report] = [r for r in got["ready"] if r.message == "bad-trial"]
        assert status_level(report) == LEVEL_ERROR
        assert "n_ticks" in {kv.key: kv.value for kv in report.values}["detail"]

        descriptor = _descriptor()
        trial.publish(descriptor_to_status(descriptor))
        graph.spin_until(lambda: any(r.message == descriptor.trial_id and status_level(r) ==
                                     LEVEL_OK for r in got["ready"]),
                         timeout_s=10.0, what="plant ready OK")
        msg = Vector3Stamped()
        msg.header.frame_id = rt.COMMAND_FRAME
        msg.vector.z = 0.0
        command.publish(msg)
        graph.spin_until(lambda: len(got["joint"]) == 1, timeout_s=10.0, what="tick 0 output")
        msg.vector.z = 2.0  # tick 1 skipped
        msg.header.stamp.nanosec = 2_000_000
        command.publish(msg)
        graph.spin_until(lambda: bool(got["diag"]), timeout_s=10.0, what="fault report")
        [fault] = [s for a in got["diag"] for s in a.status]
        assert status_level(fault) == LEVEL_ERROR
        assert fault.name == "plant" and fault.hardware_id == descriptor.trial_id
        assert "expected tick 1" in fault.message
        msg.vector.z = 1.0
        msg.header.stamp.nanosec = 1_000_000
        command.publish(msg)
        graph.spin_for(0.3)
        assert len(got["joint"]) == 1  # the faulted trial is stopped
        assert math.isfinite(got["joint"][0].position[0])


@pytest.mark.ros
def test_every_node_of_a_composed_graph_answers_parameter_requests() -> None:
    """`ros2 param` works on every node of the sweep's composed graph on its default executor
    (the DrainingExecutor): list, get and describe through each node's parameter services."""
    from rclpy.node import Node
    from rclpy.parameter_client import AsyncParameterClient

    from mbc_plant.spin import spin_until
    from mbc_profiles.sweep.executors import EXECUTOR_DEFAULT, EXECUTOR_DRAIN
    from mbc_profiles.sweep.runner import GraphRunner

    assert EXECUTOR_DEFAULT == EXECUTOR_DRAIN
    with GraphRunner() as runner:
        probe = Node("param_probe", context=runner.context)
        runner.executor.add_node(probe)
        try:
            asked = {rt.SERVER: "window", rt.PLANT: "match_timeout_s",
                     rt.GLINK: "match_timeout_s", rt.ANALYZER: "compression"}
            clients = {name: AsyncParameterClient(probe, name) for name in asked}
            assert spin_until(runner.executor, lambda: all(
                c.services_are_ready() for c in clients.values()), timeout_s=20.0).done
            futures = {name: (c.list_parameters(), c.get_parameters([asked[name]]),
                              c.describe_parameters([asked[name]]))
                       for name, c in clients.items()}
            assert spin_until(runner.executor, lambda: all(
                f.done() for fs in futures.values() for f in fs), timeout_s=20.0).done
            nodes = {n.get_name(): n for n in runner.owned_nodes}
            for name, (listed, got, described) in futures.items():
                node = nodes[name]
                assert set(listed.result().result.names) == set(
                    node.list_parameters([], 0).names), name
                [value] = got.result().values
                local = node.get_parameter(asked[name]).get_parameter_value()
                assert (value.type, value.double_value, value.integer_value,
                        value.string_value) == (local.type, local.double_value,
                                                local.integer_value, local.string_value)
                [descriptor] = described.result().descriptors
                assert descriptor.description == node.describe_parameter(
                    asked[name]).description
        finally:
            runner.executor.remove_node(probe)
            probe.destroy_node()


@pytest.mark.ros
def test_a_private_graphs_own_endpoints_match_without_qos_event_handlers() -> None:
    """A composed private graph's nodes have no QoS-event handlers (mbc_plant.rig_node), so
    nothing would warn of an incompatible pair: every publisher and subscription on one topic,
    with the QoS the middleware gives them (system defaults resolved), have one type and
    compatible QoS, and every protocol pair of rig_topics is among them."""
    from rclpy.event_handler import EventHandler
    from rclpy.qos import QoSCompatibility, qos_check_compatible

    from mbc_profiles.sweep.runner import GraphRunner

    with GraphRunner() as runner:
        nodes = runner.owned_nodes
        assert [w for n in nodes for w in n.waitables if isinstance(w, EventHandler)] == []
        topics = {p.topic_name for n in nodes for p in n.publishers} | {
            s.topic_name for n in nodes for s in n.subscriptions}
        observer = nodes[0]
        pairs: set[tuple[str, str, str]] = set()
        for topic in sorted(topics):
            publishers = observer.get_publishers_info_by_topic(topic)
            subscriptions = observer.get_subscriptions_info_by_topic(topic)
            for publisher in publishers:
                for subscription in subscriptions:
                    where = (topic, publisher.node_name, subscription.node_name)
                    assert publisher.topic_type == subscription.topic_type, where
                    compatibility, reason = qos_check_compatible(publisher.qos_profile,
                                                                 subscription.qos_profile)
                    assert compatibility == QoSCompatibility.OK, (where, reason)
                    pairs.add(where)
        rig_nodes = (rt.PLANT, rt.GLINK, rt.ANALYZER)
        for spec in rt.RIG_TOPICS:
            senders = rig_nodes if spec.publisher in ("any node", ", ".join(rig_nodes)) \
                else (spec.publisher,)
            for sender in senders:
                for receiver in spec.subscribers:
                    assert (spec.name, sender, receiver) in pairs, (spec.name, sender, receiver)
