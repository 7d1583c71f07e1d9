"""`ros2 run mbc_daq glink`: the G-Link accelerometer as a node (SPEC §1, §4).

A thin adapter around mbc_daq.core.glink.GLink and mbc_daq.core.filters.CausalButterworth.
Per ``/mbc/sensor_truth`` message (tick k, checked to be the next tick) it calls
``GLink.step(row)`` and publishes every sample that tick completes:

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

import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import AccelStamped
from sensor_msgs.msg import Imu, TimeReference

from mbc_daq.core.filters import ButterworthDesign, CausalButterworth
from mbc_daq.core.glink import GLink
from mbc_daq.imu_msgs import (
    ZERO_COVARIANCE,
    covariance_diagonal,
    glink_config,
    prepare_imu,
    reading_variance_mps2_sq,
    set_stamp_s,
    stream_filter_design,
)
from mbc_plant import rig_topics as rt
from mbc_plant.rig_node import (
    Endpoint,
    RigNode,
    TrialState,
    publisher_endpoint,
    run_node_main,
    subscription_endpoint,
)
from mbc_plant.sim_time import join_ns, tick_ns_table
from mbc_plant.trial_descriptor import LEVEL_OK, TrialDescriptor, key_values


class GLinkNode(RigNode):
    """Samples the sensor truth on the G-Link's own clock and publishes Imu streams."""

    def __init__(self, *, node_name: str = rt.GLINK, **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self._glink: GLink | None = None
        self._filter: CausalButterworth | None = None
        self._designs: dict[tuple[float, float, int], ButterworthDesign] = {}
        self._row = np.zeros((1, 3))
        self._next_tick = 0
        self._n_ticks = 0
        self._every = 1
        self._tick_ns: list[int] = []

        qos = rt.stream_qos()
        self._imu_pub = self.create_publisher(Imu, rt.GLINK_IMU, qos)
        self._filtered_pub = self.create_publisher(Imu, rt.GLINK_IMU_FILTERED, qos)
        self._timeref_pub = self.create_publisher(TimeReference, rt.GLINK_TIME_REFERENCE, qos)
        self._progress_pub = self.create_publisher(DiagnosticStatus, rt.GLINK_PROGRESS,
                                                   rt.event_qos())
        self._truth_sub = self.create_subscription(AccelStamped, rt.SENSOR_TRUTH,
                                                   self._on_truth, qos)
        self._imu = Imu()
        self._filtered = Imu()
        self._timeref = TimeReference()
        self._timeref.source = rt.TIME_REFERENCE_SOURCE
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
        prepare_imu(self._imu, frame_id=rt.GLINK_FRAME,
                    linear_covariance=covariance_diagonal(reading_variance_mps2_sq(config)))
        prepare_imu(self._filtered, frame_id=rt.GLINK_FRAME, linear_covariance=ZERO_COVARIANCE)
        self._timeref.header.frame_id = rt.GLINK_FRAME
        self._next_tick = 0
        self._n_ticks = descriptor.n_ticks
        self._every = descriptor.progress_every_ticks
        self._tick_ns = tick_ns_table(descriptor.n_ticks, descriptor.control_rate_hz)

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

    def _on_truth(self, msg: AccelStamped) -> None:
        if self.state is not TrialState.RUNNING:
            self.stray(rt.SENSOR_TRUTH)
            return
        k = self._next_tick
        stamp = msg.header.stamp
        stamp_ns = join_ns(stamp.sec, stamp.nanosec)
        if k >= self._n_ticks or stamp_ns != self._tick_ns[k]:
            expected = self._tick_ns[k] if k < self._n_ticks else None
            self.fault(f"{rt.SENSOR_TRUTH}: got a message stamped {stamp_ns} ns, expected "
                       f"tick {k} of {self._n_ticks} at {expected} ns")
            return
        assert self._glink is not None and self._filter is not None
        linear = msg.accel.linear
        row = self._row
        row[0, 0] = linear.x
        row[0, 1] = linear.y
        row[0, 2] = linear.z
        try:
            samples = self._glink.step(row)
            filtered = self._filter.step(samples.accel_mps2) if len(samples) else None
        except Exception as err:
            self.fault(f"G-Link step at tick {k} failed: {type(err).__name__}: {err}")
            return
        if filtered is not None:
            self._publish_samples(samples.t_true_s, samples.t_sensor_s, samples.accel_mps2,
                                  filtered)
        self._next_tick = k + 1
        if self._next_tick == self._n_ticks or self._next_tick % self._every == 0:
            self._publish_progress(k, final=self._next_tick == self._n_ticks)
        if self._next_tick == self._n_ticks:
            self.trial_finished()

    def _publish_samples(self, t_true_s: Any, t_sensor_s: Any, readings: Any,
                         filtered: Any) -> None:
        imu, filt, timeref = self._imu, self._filtered, self._timeref
        for i in range(t_true_s.shape[0]):
            set_stamp_s(imu.header.stamp, float(t_true_s[i]))
            acc = imu.linear_acceleration
            acc.x, acc.y, acc.z = (float(v) for v in readings[i])
            self._imu_pub.publish(imu)
            filt.header.stamp = imu.header.stamp
            facc = filt.linear_acceleration
            facc.x, facc.y, facc.z = (float(v) for v in filtered[i])
            self._filtered_pub.publish(filt)
            timeref.header.stamp = imu.header.stamp
            set_stamp_s(timeref.time_ref, float(t_sensor_s[i]))
            self._timeref_pub.publish(timeref)

    def _publish_progress(self, tick: int, *, final: bool) -> None:
        assert self._glink is not None and self.trial is not None
        sx, sy, sz = self._glink.saturation_counts
        status = DiagnosticStatus(
            level=bytes([LEVEL_OK]), name=self.get_name(), message=self.trial.trial_id,
            hardware_id=self.trial.sweep_id,
            values=key_values({"tick": str(tick), "n_samples": str(self._glink.n_samples),
                               "saturation_x": str(sx), "saturation_y": str(sy),
                               "saturation_z": str(sz), "final": "1" if final else "0"}))
        self._progress_pub.publish(status)


def main(args: Sequence[str] | None = None) -> int:
    """Run the G-Link node until shut down."""
    return run_node_main(lambda: GLinkNode(), args=args, program="glink")


if __name__ == "__main__":
    sys.exit(main())
