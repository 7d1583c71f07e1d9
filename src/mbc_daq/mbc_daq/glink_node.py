"""`ros2 run mbc_daq glink`: the G-Link accelerometer as a node (SPEC §1, §4).

A thin adapter around mbc_daq.core.glink.GLink and mbc_daq.core.filters.CausalButterworth.
Per ``/mbc/sensor_truth`` message (tick k, checked to be the next tick) it calls
``GLink.step`` and publishes every sample that tick completes (truth messages already waiting
behind tick k are taken in the same callback, ``ros_take.take_queued``, and stepped at once,
the cores being bit-identical for any blocking; the samples go out in runs that end at the
progress reports):

* ``/glink/imu`` sensor_msgs/Imu, frame "glink_link", stamp = aligned true instant t_j
  (ns-rounded), linear_acceleration = the quantised reading (m/s²), orientation and angular
  velocity marked unknown (covariance[0] = −1), linear_acceleration_covariance diagonal
  noise² + LSB²/12;
* ``/glink/imu_filtered``: the readings through the causal Butterworth of the trial's cut-off
  and order (30 Hz, 2nd order by default) started in steady state at the first sample
  (CausalButterworth initial="steady": no start-up transient on the 1 g vertical axis);
  covariance all zeros (unknown: the filter colours the noise);
* ``/glink/time_reference`` sensor_msgs/TimeReference: stamp = aligned time, time_ref = the
  sensor-clock time τ_j, source "glink".

Every M ticks (the descriptor's progress_every_ticks) and at the last tick it publishes
``/glink/progress`` (DiagnosticStatus, message = trial_id; values ``tick`` = last processed
tick, ``n_samples`` = samples emitted so far, ``saturation_x|y|z``, ``final``), which the
analyzer uses to know it has every sample. The descriptor resets the G-Link, the filter and
the noise generator (seeded with the trial's seed).
"""

from __future__ import annotations

import struct
import sys
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import AccelStamped
from sensor_msgs.msg import Imu, TimeReference

from mbc_daq.core.filters import ButterworthDesign, CausalButterworth
from mbc_daq.core.glink import GLink, GLinkInputError, GLinkSamples
from mbc_daq.imu_msgs import (
    ZERO_COVARIANCE,
    covariance_diagonal,
    glink_config,
    prepare_imu,
    reading_variance_mps2_sq,
    stream_filter_design,
)
from mbc_plant import rig_topics as rt
from mbc_plant.rig_cdr import decode_accel_stamped_run
from mbc_plant.rig_cdr_encoders import (
    CdrEncoder,
    imu_encoder,
    time_reference_encoder,
)
from mbc_plant.rig_node import (
    RIG_NODE_PARAMETERS,
    Endpoint,
    RigNode,
    TrialState,
    publisher_endpoint,
    subscription_endpoint,
)
from mbc_plant.rig_reports import GLinkProgress
from mbc_plant.ros_main import Executable, run_main, spin_until_shutdown
from mbc_plant.ros_publish import raw_publishers
from mbc_plant.ros_take import take_queued
from mbc_plant.sim_time import StampArrays, stamps_of_seconds, tick_ns_array, ticks_in_sequence
from mbc_plant.trial_descriptor import TrialDescriptor

EXECUTABLE = Executable(
    package="mbc_daq", name="glink", node_name=rt.GLINK, params_file="daq.yaml",
    parameters=RIG_NODE_PARAMETERS, example=("match_timeout_s:=30.0",),
    about=f"""The G-Link accelerometer node alone: samples {rt.SENSOR_TRUTH} on the sensor's
    own clock (617 Hz or the trial's rate), saturates at ±10 g, quantises to 12 bit, adds
    noise and publishes {rt.GLINK_IMU}, the causal 30 Hz Butterworth stream
    {rt.GLINK_IMU_FILTERED}, {rt.GLINK_TIME_REFERENCE} and {rt.GLINK_PROGRESS}. Rate, noise,
    seed and filter come from each trial descriptor ({rt.TRIAL}), not from parameters.

    It serves trials until Ctrl-C or SIGTERM (exit status 0). Run it with `ros2 run mbc_plant
    plant` and `ros2 run mbc_daq analyzer` on the same ROS_DOMAIN_ID, driven by `ros2 run
    mbc_profiles sweep --ros-args -p external_nodes:=true` or `ros2 run mbc_profiles
    server`.""")

_NO_STAMPS: StampArrays = (np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.uint32))
SampleMessages = tuple[tuple[bytes, ...], tuple[bytes, ...], tuple[bytes, ...]]
"""A step's samples as their imu, imu_filtered and time_reference messages (one tuple of
each, in sample order)."""
_NO_MESSAGES: SampleMessages = ((), (), ())


class GLinkNode(RigNode):
    """Samples the sensor truth on the G-Link's own clock and publishes Imu streams."""

    ROLE = "G-Link accelerometer (DAQ) with the causal Butterworth stream"

    def __init__(self, *, node_name: str = rt.GLINK, **node_kwargs: Any) -> None:
        super().__init__(node_name, parameters=EXECUTABLE.parameters, **node_kwargs)
        self._node_name = self.get_name()  # fixed at construction; rclpy asks rcl every time
        self._glink: GLink | None = None
        self._filter: CausalButterworth | None = None
        self._designs: dict[tuple[float, float, int], ButterworthDesign] = {}
        self._next_tick = 0
        self._n_ticks = 0
        self._every = 1
        self._tick_ns: npt.NDArray[np.int64] = np.zeros(0, dtype=np.int64)
        self._true_stamps: StampArrays = _NO_STAMPS
        self._sensor_stamps: StampArrays = _NO_STAMPS
        self._progress_cdr: Callable[..., bytes] | None = None

        qos = rt.stream_qos()
        self._imu_pub = self.create_publisher(Imu, rt.relative(rt.GLINK_IMU), qos)
        self._filtered_pub = self.create_publisher(Imu, rt.relative(rt.GLINK_IMU_FILTERED), qos)
        self._timeref_pub = self.create_publisher(
            TimeReference, rt.relative(rt.GLINK_TIME_REFERENCE), qos)
        self._progress_pub = self.create_publisher(
            DiagnosticStatus, rt.relative(rt.GLINK_PROGRESS), rt.event_qos())
        self._truth_sub = self.create_subscription(AccelStamped, rt.relative(rt.SENSOR_TRUTH),
                                                   self._on_truth, qos, raw=True)
        # Per-sample messages go out as CDR bytes (mbc_plant.rig_cdr_encoders: same bytes);
        # the Imu encoders carry the trial's covariances, so prepare_trial picks them.
        self._imu_encoder: CdrEncoder | None = None
        self._filtered_encoder: CdrEncoder | None = None
        self._imu_encoders: dict[bytes, CdrEncoder] = {}
        self._timeref_encoder = time_reference_encoder(
            frame_id=rt.GLINK_FRAME, source=rt.TIME_REFERENCE_SOURCE)
        self.finish_init()

    # -- RigNode -----------------------------------------------------------------------------

    def prepare_trial(self, descriptor: TrialDescriptor, cdr_bytes: bytes) -> None:
        config = glink_config(descriptor)
        key = (descriptor.daq_rate_hz, descriptor.cutoff_hz, descriptor.filter_order)
        design = self._designs.get(key)
        if design is None:
            design = stream_filter_design(descriptor)
            self._designs[key] = design
        self._glink = GLink(config=config)
        self._filter = CausalButterworth(design=design, initial="steady")
        self._imu_encoder = self._imu_encoder_of(
            covariance_diagonal(reading_variance_mps2_sq(config)))
        self._filtered_encoder = self._imu_encoder_of(ZERO_COVARIANCE)
        self._next_tick = 0
        self._n_ticks = descriptor.n_ticks
        self._every = descriptor.progress_every_ticks
        self._tick_ns = tick_ns_array(descriptor.n_ticks, descriptor.control_rate_hz)
        # The stamps of every sample the trial can emit, once: they depend on the
        # configuration alone (stamps_of_seconds is elementwise: the same integers)
        grid = self._glink.sample_grid(descriptor.n_ticks)
        self._true_stamps = stamps_of_seconds(grid.t_true_s)
        self._sensor_stamps = stamps_of_seconds(grid.t_sensor_s)
        # GLinkProgress.to_cdr of this trial's envelope (node, trial, sweep), made once
        self._progress_cdr = GLinkProgress.cdr_encoder(
            node=self._node_name, trial_id=descriptor.trial_id, sweep_id=descriptor.sweep_id)

    def _imu_encoder_of(self, linear_covariance: tuple[float, ...]) -> CdrEncoder:
        """The Imu encoder of a linear acceleration covariance, built (and checked against
        rclpy's serializer, ≈ 0.35 ms) once per covariance: the same for every trial of a
        sweep's DAQ settings."""
        key = struct.pack(f"<{len(linear_covariance)}d", *linear_covariance)  # the bits
        encoder = self._imu_encoders.get(key)
        if encoder is None:
            imu = Imu()
            prepare_imu(imu, frame_id=rt.GLINK_FRAME, linear_covariance=linear_covariance)
            encoder = self._imu_encoders[key] = imu_encoder(imu)
        return encoder

    def reset_to_rest(self) -> None:
        if self._glink is not None:
            self._glink.reset()
        self._filter = None
        self._next_tick = 0

    def stop_trial(self, reason: str) -> None:
        self._n_ticks = 0

    def required_endpoints(self) -> Sequence[Endpoint]:
        return (publisher_endpoint(self._imu_pub, rt.topic_spec(rt.GLINK_IMU)),
                publisher_endpoint(self._filtered_pub, rt.topic_spec(rt.GLINK_IMU_FILTERED)),
                publisher_endpoint(self._timeref_pub, rt.topic_spec(rt.GLINK_TIME_REFERENCE)),
                publisher_endpoint(self._progress_pub, rt.topic_spec(rt.GLINK_PROGRESS)),
                subscription_endpoint(self._truth_sub, rt.topic_spec(rt.SENSOR_TRUTH)))

    # -- per tick ----------------------------------------------------------------------------

    def _on_truth(self, data: bytes) -> None:
        if self.state is not TrialState.RUNNING:
            self.stray(rt.SENSOR_TRUTH)
            return
        k0 = self._next_tick
        # This tick and the ones already waiting, stepped at once (GLink and the filter are
        # bit-identical for any blocking) and published in runs that end where a progress
        # report is due.
        batch = [data, *take_queued(self._truth_sub, limit=max(self._n_ticks - k0 - 1, 0))]
        stamps_ns, accel = decode_accel_stamped_run(batch)
        n_ok = ticks_in_sequence(stamps_ns, k0, self._tick_ns)
        rows = np.ascontiguousarray(accel[:n_ok, :3])  # the linear acceleration of each tick
        if n_ok and not self._step(k0, rows):
            return
        if n_ok < len(batch):
            k = k0 + n_ok
            expected = int(self._tick_ns[k]) if k < self._n_ticks else None
            self.fault(f"{rt.SENSOR_TRUTH}: got a message stamped {int(stamps_ns[n_ok])} ns, "
                       f"expected tick {k} of {self._n_ticks} at {expected} ns")

    def _run_ends(self, k0: int, n: int) -> list[int]:
        """The last tick of each run of ticks k0 … k0 + n − 1 cut where progress is due."""
        k_last = k0 + n - 1
        first = k0 + self._every - 1 - k0 % self._every
        return [*range(first, k_last, self._every), k_last]

    def _step(self, k0: int, rows: Any) -> bool:
        """Ticks k0 … k0 + len(rows) − 1 through the G-Link and filter at once; their samples
        published run by run (_run_ends), each run followed by its progress if due; False if
        the step failed (trial faulted)."""
        assert self._glink is not None and self._filter is not None
        glink = self._glink
        ends = self._run_ends(k0, rows.shape[0])
        n_before, sat_before = glink.n_samples, glink.saturation_counts
        try:
            samples = glink.step(rows)
            filtered = self._filter.step(samples.accel_mps2) if len(samples) else None
        except Exception as err:
            if isinstance(err, GLinkInputError) and len(ends) > 1:
                # GLink refuses a block before it changes any state: step the runs one at a
                # time, so the runs before the refused one go out and the fault names its
                # ticks, as when each run came in its own callback.
                starts = [k0, *(end + 1 for end in ends[:-1])]
                return all(self._step(a, rows[a - k0:b + 1 - k0])
                           for a, b in zip(starts, ends, strict=True))
            self.fault(f"G-Link step at ticks {k0}…{ends[-1]} failed: "
                       f"{type(err).__name__}: {err}")
            return False
        messages = (_NO_MESSAGES if filtered is None
                    else self._encode_samples(samples, filtered))
        cuts, saturated = samples.emitted_by(ends)
        start = 0
        for end, cut, sat in zip(ends, cuts.tolist(), saturated.tolist(), strict=True):
            self._publish_samples(messages, start, cut)
            start = cut
            self._next_tick = end + 1
            final = self._next_tick == self._n_ticks
            if final or self._next_tick % self._every == 0:
                self._publish_progress(end, n_samples=n_before + cut,
                                       saturation=[a + b for a, b in zip(sat_before, sat,
                                                                         strict=True)],
                                       final=final)
        if self._next_tick == self._n_ticks:
            self.trial_finished()
        return True

    def _encode_samples(self, samples: GLinkSamples, filtered: Any) -> SampleMessages:
        """The samples' imu, imu_filtered and time_reference messages, in sample order."""
        assert self._imu_encoder is not None and self._filtered_encoder is not None
        readings = samples.accel_mps2
        j0 = int(samples.index[0])
        j1 = j0 + len(samples)
        sec, nanosec = (s[j0:j1] for s in self._true_stamps)
        imus = self._imu_encoder.encode_many(sec, nanosec, readings[:, 0], readings[:, 1],
                                             readings[:, 2])
        filtereds = self._filtered_encoder.encode_many(sec, nanosec, filtered[:, 0],
                                                       filtered[:, 1], filtered[:, 2])
        timerefs = self._timeref_encoder.encode_many(
            sec, nanosec, *(s[j0:j1] for s in self._sensor_stamps))
        return imus, filtereds, timerefs

    def _publish_samples(self, messages: SampleMessages, start: int, stop: int) -> None:
        imus, filtereds, timerefs = messages
        with raw_publishers(self._imu_pub, self._filtered_pub, self._timeref_pub) as (
                publish_imu, publish_filtered, publish_timeref):
            for imu, filtered_imu, timeref in zip(imus[start:stop], filtereds[start:stop],
                                                  timerefs[start:stop], strict=True):
                publish_imu(imu)  # sample by sample, as before: the subscribers' arrival order
                publish_filtered(filtered_imu)
                publish_timeref(timeref)

    def _publish_progress(self, tick: int, *, n_samples: int, saturation: Sequence[int],
                          final: bool) -> None:
        assert self._progress_cdr is not None
        sx, sy, sz = saturation
        self._progress_pub.publish(self._progress_cdr(
            tick=tick, n_samples=n_samples, saturation_x=sx, saturation_y=sy,
            saturation_z=sz, final=final))


def main(args: Sequence[str] | None = None) -> int:
    """Run the G-Link node until shut down (``--help``: EXECUTABLE); args = the whole argv."""
    return run_main(EXECUTABLE, args=args, build=GLinkNode, run=spin_until_shutdown)


if __name__ == "__main__":
    sys.exit(main())
