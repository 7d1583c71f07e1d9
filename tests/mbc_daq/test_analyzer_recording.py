"""The analyzer's recorder fed serialized messages directly (no DDS in between): the bag, the
progress reports and the RMS do not depend on the order in which the topics' messages arrive.

A synthetic trial in the rig's message layout (mbc_plant.rig_cdr_encoders): 1 kHz ticks on
the five tick topics, 617 Hz G-Link samples emitted at the tick that completes them, G-Link
progress every M ticks and at the last, the plant status. The reference for the progress
reports is the watermark policy evaluated after every message (docs/ARCHITECTURE.md): the
analyzer evaluates it only where a count can move it, and must report at the same messages.
"""

from __future__ import annotations

import math
import random
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu

from mbc_daq.analyzer_node import LAYOUT, AnalyzerNode, imu_bending_samples
from mbc_daq.bag import bag_is_complete, iter_bag_messages
from mbc_daq.core.analysis import residual_rms
from mbc_plant import rig_topics as rt
from mbc_plant.arm_files import paper_arm
from mbc_plant.core.arm_model import arm_to_json
from mbc_plant.rig_cdr import CdrCodecError, decode_imu_linear_acceleration
from mbc_plant.rig_cdr_encoders import (
    clock_encoder,
    imu_encoder,
    joint_state_encoder,
    sensor_truth_encoder,
    speed_command_encoder,
    time_reference_encoder,
)
from mbc_plant.rig_node import TrialState
from mbc_plant.rig_reports import AnalyzerProgress, GLinkProgress, PlantStatus, TrialResult
from mbc_plant.sim_time import NS_PER_S, stamps_to_s, tick_ns_table
from mbc_plant.trial_descriptor import TrialDescriptor, descriptor_to_status

pytestmark = pytest.mark.ros

N_TICKS = 400
EVERY = 25
DAQ_HZ = 617.0
RANK = {spec.name: i for i, spec in enumerate(rt.RECORDED_TOPICS)}

Arrival = list[tuple[str, bytes]]


@dataclass(frozen=True)
class Sent:
    topic: str
    index: int
    log_time_ns: int
    data: bytes


def _descriptor(bag_dir: Path) -> TrialDescriptor:
    return TrialDescriptor(
        arm_definition=arm_to_json(paper_arm("L363")), task_definition="{}",
        trial_id="L363-M1-test", sweep_id="analyzer-test", trial_index=0, arm="L363",
        family="M1", params={}, design_f1_hz=None, theta_m_rad=1.0, t_m_s=0.2, t_r_s=0.1,
        t_a_s=0.05, t_c_s=0.1, t_d_s=0.05, omega_max_radps=10.0, n_ticks=N_TICKS,
        control_rate_hz=1000.0, progress_every_ticks=EVERY, daq_rate_hz=DAQ_HZ,
        daq_start_offset_s=0.0, daq_clock_drift_ppm=0.0, daq_anti_alias_hz=None,
        daq_range_g=2.0, daq_bits=12, noise_rms_mg=0.1, noise_seed=1, cutoff_hz=30.0,
        filter_order=2, plant_calibrate_f1_hz=None, plant_n_modes=2, plant_n_elements=4,
        bag_dir=str(bag_dir))


def _cdr(status: DiagnosticStatus) -> bytes:
    return bytes(serialize_message(status))


def _trial_streams(d: TrialDescriptor) -> dict[str, list[Sent]]:
    """Every message of the trial, per topic in publishing order."""
    ticks = tick_ns_table(d.n_ticks, d.control_rate_hz)
    clock = clock_encoder().encode
    command = speed_command_encoder().encode
    joint = joint_state_encoder().encode
    truth = sensor_truth_encoder().encode
    imu_template = Imu()
    imu_template.header.frame_id = rt.GLINK_FRAME
    imu = imu_encoder(imu_template).encode
    timeref = time_reference_encoder().encode
    out: dict[str, list[Sent]] = {spec.name: [] for spec in rt.RECORDED_TOPICS[1:]}

    def add(topic: str, log_ns: int, data: bytes) -> None:
        out[topic].append(Sent(topic, len(out[topic]), log_ns, data))

    n_samples = 0
    for k, t_ns in enumerate(ticks):
        sec, nanosec = divmod(t_ns, NS_PER_S)
        add(rt.CLOCK, t_ns, clock(sec, nanosec))
        add(rt.SPEED_COMMAND, t_ns, command(sec, nanosec, 0.01 * k, float(k % 7), float(k)))
        add(rt.REFERENCE, t_ns, joint(sec, nanosec, math.sin(k / 40), math.cos(k / 40), 0.0))
        add(rt.JOINT_STATES, t_ns, joint(sec, nanosec, math.sin(k / 41), 0.5, k * 1e-3))
        add(rt.SENSOR_TRUTH, t_ns, truth(sec, nanosec, 0.1, 0.2, 9.81, 0.0, 0.0, 0.3))
        while round(n_samples * NS_PER_S / DAQ_HZ) <= t_ns:  # samples this tick completes
            s_ns = round(n_samples * NS_PER_S / DAQ_HZ)
            s_sec, s_nanosec = divmod(s_ns, NS_PER_S)
            x = math.sin(2 * math.pi * 40.0 * s_ns / NS_PER_S) + 1e-3 * n_samples
            add(rt.GLINK_IMU, s_ns, imu(s_sec, s_nanosec, x, -0.5, 9.8))
            add(rt.GLINK_IMU_FILTERED, s_ns, imu(s_sec, s_nanosec, 0.9 * x, -0.5, 9.8))
            add(rt.GLINK_TIME_REFERENCE, s_ns, timeref(s_sec, s_nanosec, s_sec, s_nanosec + 7))
            n_samples += 1
        if (k + 1) % d.progress_every_ticks == 0 or k == d.n_ticks - 1:
            add(rt.GLINK_PROGRESS, t_ns, _cdr(GLinkProgress(
                node="test", trial_id=d.trial_id, sweep_id=d.sweep_id, tick=k,
                n_samples=n_samples, saturation_x=0, saturation_y=0, saturation_z=0,
                final=k == d.n_ticks - 1).to_msg()))
    add(rt.PLANT_STATUS, ticks[-1], _cdr(PlantStatus(
        node="test", trial_id=d.trial_id, sweep_id=d.sweep_id, n_ticks=d.n_ticks,
        peak_motor_torque_nm=1.5, peak_gearbox_torque_nm=2.5,
        torque_saturated_ticks=0).to_msg()))
    return out


def _lock_step_arrival(streams: dict[str, list[Sent]], block: int) -> Arrival:
    """Per block of ticks: the server's topics, the plant's, then the G-Link's. The p-th
    message of a topic arrives when the p-th in stamp order would (whatever it holds)."""
    group = {rt.CLOCK: 0, rt.SPEED_COMMAND: 0, rt.REFERENCE: 0, rt.JOINT_STATES: 1,
             rt.SENSOR_TRUTH: 1, rt.GLINK_IMU: 2, rt.GLINK_IMU_FILTERED: 2,
             rt.GLINK_TIME_REFERENCE: 2, rt.GLINK_PROGRESS: 3, rt.PLANT_STATUS: 4}
    slots: list[tuple[tuple[int, int, int, int], str, bytes]] = []
    for topic, sent in streams.items():
        times = sorted(s.log_time_ns for s in sent)
        slots += [((t_ns // (block * 1_000_000), group[topic], t_ns, p), topic, s.data)
                  for p, (t_ns, s) in enumerate(zip(times, sent, strict=True))]
    slots.sort(key=lambda slot: slot[0])
    return [(topic, data) for _, topic, data in slots]


def _random_arrival(streams: dict[str, list[Sent]], seed: int) -> Arrival:
    """A random interleaving that keeps each topic's own order (one reliable publisher)."""
    order = [topic for topic, sent in streams.items() for _ in sent]
    random.Random(seed).shuffle(order)
    position = dict.fromkeys(streams, 0)
    arrival: Arrival = []
    for topic in order:
        arrival.append((topic, streams[topic][position[topic]].data))
        position[topic] += 1
    return arrival


def _reference_reports(d: TrialDescriptor, arrival: Arrival) -> list[tuple[int, int]]:
    """(message position, reported tick) of each progress report: the watermark policy
    evaluated after every message."""
    counts = dict.fromkeys(RANK, 0)
    unconfirmed: list[tuple[int, int, bool]] = []
    glink_tick, reported, final, status = -1, -1, False, False
    reports: list[tuple[int, int]] = []
    for position, (topic, data) in enumerate(arrival):
        counts[topic] += 1
        if topic == rt.GLINK_PROGRESS:
            progress = GLinkProgress.from_msg(deserialize_message(data, DiagnosticStatus))
            unconfirmed.append((progress.tick, progress.n_samples, progress.final))
        status = status or topic == rt.PLANT_STATUS
        n_sample = min(counts[t] for t in (rt.GLINK_IMU, rt.GLINK_IMU_FILTERED,
                                           rt.GLINK_TIME_REFERENCE))
        while unconfirmed and unconfirmed[0][1] <= n_sample:
            glink_tick, _, is_final = unconfirmed.pop(0)
            final = final or is_final
        last_tick = min(counts[t] for t in LAYOUT.ticks) - 1
        if final and status and last_tick == d.n_ticks - 1:
            reports.append((position, d.n_ticks - 1))
            return reports
        recorded = min(last_tick, glink_tick)
        if glink_tick >= 0 and recorded - reported >= d.progress_every_ticks:
            reports.append((position, recorded))
            reported = recorded
    raise AssertionError("the trial never completed")


@dataclass
class Run:
    reports: list[tuple[int, int]]
    """(message position, tick) of each /mbc/analyzer/progress."""
    faults: list[str]
    result: TrialResult | None
    bag_dir: Path


class Recorder:
    """An AnalyzerNode whose subscription callbacks are called directly with the bytes."""

    def __init__(self, node: AnalyzerNode, descriptor: TrialDescriptor, tmp_path: Path,
                 monkeypatch: pytest.MonkeyPatch) -> None:
        self.node = node
        self.descriptor = descriptor
        self.tmp_path = tmp_path
        self.trial_bytes = bytes(serialize_message(descriptor_to_status(descriptor)))
        self.position = -1
        self.reports: list[tuple[int, int]] = []
        self.faults: list[str] = []
        monkeypatch.setattr(node._progress_pub, "publish", self._on_progress)
        monkeypatch.setattr(node._diag_pub, "publish", self._on_diagnostic)

    def _on_progress(self, data: bytes) -> None:
        self.reports.append((self.position, AnalyzerProgress.from_cdr(data).tick))

    def _on_diagnostic(self, array: Any) -> None:
        self.faults += [str(s.message) for s in array.status]

    def run(self, arrival: Arrival, name: str) -> Run:
        node, d = self.node, self.descriptor
        self.reports, self.faults = [], []
        node.last_result = None
        # what RigNode does on /mbc/trial once DDS has matched the endpoints
        node.trial = d
        node._stray_reported = False
        node.prepare_trial(d, self.trial_bytes)
        node.state = TrialState.RUNNING
        callbacks: dict[str, Callable[[bytes], None]] = {
            topic: sub.callback for topic, sub in node._subs.items()}
        for self.position, (topic, data) in enumerate(arrival):
            callbacks[topic](data)
        node.stop_trial("end of the test's messages")  # no-op once the trial has finished
        kept = self.tmp_path / name
        shutil.move(d.bag_dir, kept)
        return Run(reports=self.reports, faults=self.faults, result=node.last_result,
                   bag_dir=kept)


@pytest.fixture
def recorder(ros_graph: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
             ) -> Iterator[Recorder]:
    node = AnalyzerNode(context=ros_graph.context,
                        parameter_overrides=[Parameter("fsync", value=False)])
    ros_graph.add_node(node)
    yield Recorder(node, _descriptor(tmp_path / "bag"), tmp_path, monkeypatch)


def _bag_order(streams: dict[str, list[Sent]], trial_bytes: bytes) -> list[tuple[str, int, bytes]]:
    """(topic, log time, bytes) in the deterministic order: log time, topic rank, index."""
    sent = [Sent(rt.TRIAL, 0, 0, trial_bytes), *(s for ss in streams.values() for s in ss)]
    sent.sort(key=lambda s: (s.log_time_ns, RANK[s.topic], s.index))
    return [(s.topic, s.log_time_ns, s.data) for s in sent]


def _file_order(bag_dir: Path, *, complete: bool = True) -> list[tuple[str, int, bytes]]:
    return [(m.topic, m.log_time_ns, m.cdr_bytes) for m in iter_bag_messages(
        bag_dir, log_time_order=False, require_complete=complete)]


def test_bag_reports_and_rms_do_not_depend_on_arrival_order(recorder: Recorder) -> None:
    d = recorder.descriptor
    streams = _trial_streams(d)
    arrivals = {"lock_step": _lock_step_arrival(streams, block=50),
                "lock_step_7": _lock_step_arrival(streams, block=7),
                "random_1": _random_arrival(streams, seed=1),
                "random_2": _random_arrival(streams, seed=2)}
    runs = {name: recorder.run(arrival, name) for name, arrival in arrivals.items()}
    first = runs["lock_step"]
    expected_order = _bag_order(streams, recorder.trial_bytes)
    imu = [deserialize_message(s.data, Imu) for s in streams[rt.GLINK_IMU]]
    expected_rms = residual_rms(
        stamps_to_s([m.header.stamp.sec for m in imu], [m.header.stamp.nanosec for m in imu]),
        [m.linear_acceleration.x for m in imu], t_m_s=d.t_m_s, sample_rate_hz=d.daq_rate_hz,
        t_r_s=d.t_r_s, cutoff_hz=d.cutoff_hz, order=d.filter_order).rms_mps2
    for name, run in runs.items():
        assert run.faults == [], name
        assert run.result is not None and run.result.ok, name
        assert run.result.rms_mps2 == expected_rms, name
        assert run.result.n_messages == len(expected_order), name
        assert (run.result.peak_motor_torque_nm, run.result.peak_gearbox_torque_nm) == \
            (1.5, 2.5), name
        assert run.reports == _reference_reports(d, arrivals[name]), name
        assert bag_is_complete(run.bag_dir), name
        for file in ("bag_0.mcap", "metadata.yaml"):
            assert (run.bag_dir / file).read_bytes() == \
                (first.bag_dir / file).read_bytes(), (name, file)
    assert _file_order(first.bag_dir) == expected_order
    assert len({tuple(tick for _, tick in r.reports) for r in runs.values()}) > 1, \
        "the arrival orders must differ enough to move the progress reports"


def test_out_of_order_unchecked_stamps_are_sorted_into_the_bag_then_faulted(
        recorder: Recorder) -> None:
    """/glink/imu_filtered's stamps are compared with /glink/imu's only at the end. Sent all
    at once before anything else, with sample 200 moved before sample 6, its pending list
    is out of order across several watermarks; what is written must still be in bag order."""
    streams = _trial_streams(recorder.descriptor)
    expected_order = _bag_order(streams, recorder.trial_bytes)
    filtered = streams.pop(rt.GLINK_IMU_FILTERED)
    filtered.insert(6, filtered.pop(200))
    arrival = [(s.topic, s.data) for s in filtered] + _lock_step_arrival(streams, block=50)
    run = recorder.run(arrival, "out_of_order")
    assert run.faults == [f"{rt.GLINK_IMU_FILTERED} stamps differ from {rt.GLINK_IMU}"]
    assert run.result is None and not bag_is_complete(run.bag_dir)
    salvaged = _file_order(run.bag_dir, complete=False)
    assert len(salvaged) > len(expected_order) // 2
    assert salvaged == expected_order[:len(salvaged)]


def test_misstamped_messages_fault_the_trial(recorder: Recorder) -> None:
    streams = _trial_streams(recorder.descriptor)
    joint = streams[rt.JOINT_STATES]
    joint[100], joint[101] = joint[101], joint[100]
    run = recorder.run(_lock_step_arrival(streams, block=50), "joint")
    assert run.faults[0] == (f"{rt.JOINT_STATES}: message 100 stamped 101000000 ns, expected "
                             f"tick 100 of {N_TICKS} at 100000000 ns")
    assert run.result is None and recorder.node.state is TrialState.FAULTED

    streams = _trial_streams(recorder.descriptor)
    imu = streams[rt.GLINK_IMU]
    imu.insert(50, imu[49])
    run = recorder.run(_lock_step_arrival(streams, block=50), "imu")
    assert run.faults[0] == (f"{rt.GLINK_IMU}: sample 50 stamped {imu[49].log_time_ns} ns is "
                             f"not after the previous one ({imu[49].log_time_ns} ns)")
    assert run.result is None


def _imu(frame_id: str) -> Callable[..., bytes]:
    template = Imu()
    template.header.frame_id = frame_id
    return imu_encoder(template).encode


_IMU_ENCODERS = {frame: _imu(frame) for frame in ("", "g", rt.GLINK_FRAME)}
_samples = st.lists(st.tuples(
    st.sampled_from(sorted(_IMU_ENCODERS)), st.integers(-(1 << 31), (1 << 31) - 1),
    st.integers(0, NS_PER_S - 1), st.floats(allow_nan=True, allow_infinity=True),
    st.booleans()), max_size=8)


@settings(max_examples=200, deadline=None)
@given(samples=_samples, same_frame=st.booleans())
def test_imu_bending_samples_is_the_scalar_decoder_with_its_first_error(
        samples: list[tuple[str, int, int, float, bool]], same_frame: bool) -> None:
    """Runs of one length (array decode) and of mixed frame_ids, NaN/inf/-0.0 values,
    negative and largest stamps, and messages cut short (the scalar's error, first one)."""
    messages = []
    for frame, sec, nanosec, x, cut in samples:
        data = _IMU_ENCODERS[rt.GLINK_FRAME if same_frame else frame](sec, nanosec, x, 1.0, 2.0)
        messages.append(data[:30] if cut else data)
    try:
        expected = [decode_imu_linear_acceleration(m)[:2] for m in messages]
    except CdrCodecError as err:
        with pytest.raises(CdrCodecError) as info:
            imu_bending_samples(messages)
        assert str(info.value) == str(err)
        return
    stamps, values = imu_bending_samples(messages)
    assert stamps.dtype == np.int64 and stamps.tolist() == [ns for ns, _ in expected]
    assert values.dtype == np.float64
    assert values.tobytes() == np.array([x for _, x in expected], dtype=np.float64).tobytes()
