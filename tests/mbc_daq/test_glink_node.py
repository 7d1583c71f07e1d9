"""The G-Link node fed serialized truth directly (no DDS in between): what it publishes, byte
for byte and in order, does not depend on how the ticks come in callbacks.

The node steps the G-Link and the Butterworth once per callback (the ticks it is handed and
those already queued behind it) and publishes the samples in runs that end at the progress
reports. One tick per callback is the reference: every run is then one tick, so it is what the
node published before it stepped a callback's ticks at once. A block the G-Link refuses (a
non-finite truth) is stepped run by run, so the runs before it go out and the fault names the
refused run's ticks.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections import deque
from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu

from mbc_daq import glink_node
from mbc_daq.glink_node import GLinkNode
from mbc_daq.imu_msgs import (
    ZERO_COVARIANCE,
    covariance_diagonal,
    glink_config,
    prepare_imu,
    reading_variance_mps2_sq,
)
from mbc_plant import rig_topics as rt
from mbc_plant.arm_files import paper_arm
from mbc_plant.core.arm_model import arm_to_json
from mbc_plant.rig_cdr_encoders import imu_encoder, sensor_truth_encoder
from mbc_plant.rig_node import TrialState
from mbc_plant.rig_reports import GLinkProgress
from mbc_plant.sim_time import NS_PER_S, tick_ns_table
from mbc_plant.trial_descriptor import TrialDescriptor, descriptor_to_status

pytestmark = pytest.mark.ros

N_TICKS = 260
EVERY = 25

Published = list[tuple[str, bytes]]


def _descriptor() -> TrialDescriptor:
    # ±2 g range and truth up to ≈ 3 g: the saturation counts of the reports move
    return TrialDescriptor(
        arm_definition=arm_to_json(paper_arm("L363")), task_definition="{}",
        trial_id="L363-M1-glink-test", sweep_id="glink-test", trial_index=0, arm="L363",
        family="M1", params={}, design_f1_hz=None, theta_m_rad=1.0, t_m_s=0.2, t_r_s=0.01,
        t_a_s=0.01, t_c_s=0.01, t_d_s=0.01, omega_max_radps=10.0, n_ticks=N_TICKS,
        control_rate_hz=1000.0, progress_every_ticks=EVERY, daq_rate_hz=617.0,
        daq_start_offset_s=0.0013, daq_clock_drift_ppm=50.0, daq_anti_alias_hz=500.0,
        daq_range_g=2.0, daq_bits=12, noise_rms_mg=1.5, noise_seed=3, cutoff_hz=30.0,
        filter_order=2, plant_calibrate_f1_hz=None, plant_n_modes=2, plant_n_elements=4,
        bag_dir="/nonexistent")


def _truth(d: TrialDescriptor, *, bad_tick: int | None = None) -> list[bytes]:
    encode = sensor_truth_encoder().encode
    out = []
    for k, t_ns in enumerate(tick_ns_table(d.n_ticks, d.control_rate_hz)):
        sec, nanosec = divmod(t_ns, NS_PER_S)
        x = 30.0 * math.sin(k / 9.0) if k != bad_tick else math.nan
        out.append(encode(sec, nanosec, x, 0.5 * math.cos(k / 5.0), 9.81, 0.0, 0.1, 0.0))
    return out


class Fed:
    """A GLinkNode whose truth callback is called directly, ``take_queued`` handing it the
    rest of each batch, its publishers recording what it publishes in order."""

    def __init__(self, node: GLinkNode, monkeypatch: pytest.MonkeyPatch) -> None:
        self.node = node
        self.published: Published = []
        self.ticks: list[int] = []
        """The first tick of the callback that published each message."""
        self.faults: list[str] = []
        self._tick = 0
        self._queued: deque[bytes] = deque()
        samples = {node._imu_pub: self._recorder(rt.GLINK_IMU),
                   node._filtered_pub: self._recorder(rt.GLINK_IMU_FILTERED),
                   node._timeref_pub: self._recorder(rt.GLINK_TIME_REFERENCE)}

        @contextlib.contextmanager
        def raw_publishers(*publishers: Any) -> Iterator[tuple[Any, ...]]:
            yield tuple(samples[publisher] for publisher in publishers)

        monkeypatch.setattr(glink_node, "raw_publishers", raw_publishers)
        monkeypatch.setattr(node._progress_pub, "publish", self._recorder(rt.GLINK_PROGRESS))
        monkeypatch.setattr(node._diag_pub, "publish", self._on_diagnostic)
        monkeypatch.setattr(glink_node, "take_queued", self._take_queued)

    def _recorder(self, topic: str) -> Any:
        def publish(data: bytes) -> None:
            self.published.append((topic, data))
            self.ticks.append(self._tick)
        return publish

    def _on_diagnostic(self, array: Any) -> None:
        self.faults += [str(s.message) for s in array.status]

    def _take_queued(self, subscription: Any, *, limit: int) -> list[bytes]:
        assert subscription is self.node._truth_sub
        return [self._queued.popleft() for _ in range(min(limit, len(self._queued)))]

    def run(self, d: TrialDescriptor, truth: list[bytes], batches: list[int]) -> TrialState:
        node = self.node
        self.published, self.ticks, self.faults = [], [], []
        # what RigNode does on /mbc/trial once DDS has matched the endpoints
        node.trial = d
        node.prepare_trial(d, bytes(serialize_message(descriptor_to_status(d))))
        node.state = TrialState.RUNNING
        callback = node._truth_sub.callback
        tick, n_callbacks = 0, 0
        while tick < len(truth) and node.state is TrialState.RUNNING:
            size = batches[n_callbacks % len(batches)]
            self._queued = deque(truth[tick + 1:tick + size])
            queued = len(self._queued)
            self._tick = tick
            callback(truth[tick])
            tick += 1 + queued - len(self._queued)
            n_callbacks += 1
        return node.state


@pytest.fixture
def fed(ros_graph: Any, monkeypatch: pytest.MonkeyPatch) -> Iterator[Fed]:
    node = GLinkNode(context=ros_graph.context)
    ros_graph.add_node(node)
    yield Fed(node, monkeypatch)


def _reports(published: Published) -> list[GLinkProgress]:
    return [GLinkProgress.from_cdr(data) for topic, data in published
            if topic == rt.GLINK_PROGRESS]


def test_one_tick_per_callback_reference(fed: Fed) -> None:
    d = _descriptor()
    assert fed.run(d, _truth(d), [1]) is TrialState.DONE
    reports = _reports(fed.published)
    assert [r.tick for r in reports] == [*range(EVERY - 1, N_TICKS, EVERY), N_TICKS - 1]
    assert reports[-1].final and not any(r.final for r in reports[:-1])
    n_imu = sum(topic == rt.GLINK_IMU for topic, _ in fed.published)
    assert reports[-1].n_samples == n_imu > 0
    assert reports[-1].saturation_x > 0  # the saturation path is exercised
    assert fed.faults == []


@given(batches=st.lists(st.integers(1, 2 * N_TICKS), min_size=1, max_size=8))
@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_published_bytes_do_not_depend_on_the_batching(fed: Fed, batches: list[int]) -> None:
    d = _descriptor()
    truth = _truth(d)
    fed.run(d, truth, [1])
    reference = fed.published
    assert fed.run(d, truth, batches) is TrialState.DONE
    assert fed.published == reference
    assert fed.faults == []


@given(batch=st.integers(2, N_TICKS), bad_tick=st.integers(0, N_TICKS - 1))
@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_a_refused_tick_faults_after_the_runs_before_its_run(fed: Fed, batch: int,
                                                             bad_tick: int) -> None:
    """The runs of a callback before the one holding a non-finite truth are published as
    they were when each run was stepped on its own, then the fault names that run."""
    d = _descriptor()
    fed.run(d, _truth(d), [1])
    clean = list(zip(fed.published, fed.ticks, strict=True))
    assert fed.run(d, _truth(d, bad_tick=bad_tick), [batch]) is TrialState.FAULTED
    # the refused run: the progress grid's run holding bad_tick, within its callback's ticks
    k0 = bad_tick - bad_tick % batch
    run_start = bad_tick - bad_tick % EVERY
    start, end = max(k0, run_start), min(k0 + batch, run_start + EVERY, N_TICKS) - 1
    assert fed.faults == [f"G-Link step at ticks {start}…{end} failed: GLinkInputError: "
                          f"accel_mps2 has non-finite values in ticks {start}…{end}"]
    # what the ticks before that run published, one tick per callback, and nothing more
    assert fed.published == [message for message, tick in clean if tick < start]


def _expected_imu(covariance: tuple[float, ...], values: tuple[Any, ...]) -> bytes:
    template = Imu()
    prepare_imu(template, frame_id=rt.GLINK_FRAME, linear_covariance=covariance)
    return imu_encoder(template).encode(*values)


def test_each_trial_publishes_its_own_covariance(fed: Fed) -> None:
    """The Imu encoders are kept per covariance across trials: a trial of other noise gets
    its own covariance, a trial of the first trial's noise that one again, and the filtered
    stream all zeros."""
    node = fed.node
    values = (12, 345, 0.5, -0.0, 9.81)
    quiet = _descriptor()
    noisy = dataclasses.replace(quiet, noise_rms_mg=quiet.noise_rms_mg * 3.0)
    published = []
    for d in (quiet, noisy, quiet):
        node.prepare_trial(d, b"")
        variance = reading_variance_mps2_sq(glink_config(d))
        assert node._imu_encoder is not None and node._filtered_encoder is not None
        got = node._imu_encoder.encode(*values)
        assert got == _expected_imu(covariance_diagonal(variance), values)
        assert node._filtered_encoder.encode(*values) == _expected_imu(ZERO_COVARIANCE, values)
        published.append(got)
    assert published[0] == published[2] != published[1]
