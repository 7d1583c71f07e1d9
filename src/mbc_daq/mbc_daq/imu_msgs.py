"""G-Link samples as ROS messages, and the DAQ objects a trial descriptor configures.

Conventions (sensor_msgs/Imu, REP 145): the G-Link measures acceleration only, so
``orientation_covariance[0] = -1`` and ``angular_velocity_covariance[0] = -1`` (not
provided); ``linear_acceleration_covariance`` is diagonal with noise² + LSB²/12 (white noise
plus uniform quantisation error, (m/s²)²) on the raw stream and all zeros ("unknown") on the
filtered stream, whose noise is coloured by the filter. Stamps are the aligned true sample
instants rounded to whole nanoseconds (mbc_plant.sim_time.seconds_to_ns).
"""

from __future__ import annotations

from typing import Any

from mbc_daq.core.filters import ButterworthDesign
from mbc_daq.core.glink import GLinkConfig
from mbc_plant.sim_time import seconds_to_ns, split_ns
from mbc_plant.trial_descriptor import TrialDescriptor

UNKNOWN_COVARIANCE = (-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
"""Element 0 = −1: this quantity is not measured (sensor_msgs/Imu)."""
ZERO_COVARIANCE = (0.0,) * 9
"""All zeros: covariance unknown (sensor_msgs/Imu)."""


def glink_config(descriptor: TrialDescriptor) -> GLinkConfig:
    """The trial's G-Link configuration, noise seed included (the trial's own seed)."""
    return GLinkConfig(
        sample_rate_hz=descriptor.daq_rate_hz, control_rate_hz=descriptor.control_rate_hz,
        start_offset_s=descriptor.daq_start_offset_s,
        clock_drift_ppm=descriptor.daq_clock_drift_ppm,
        anti_alias_hz=descriptor.daq_anti_alias_hz, range_g=descriptor.daq_range_g,
        bits=descriptor.daq_bits, noise_rms_mg=descriptor.noise_rms_mg,
        seed=descriptor.noise_seed)


def stream_filter_design(descriptor: TrialDescriptor) -> ButterworthDesign:
    """The causal Butterworth of /glink/imu_filtered: the trial's cut-off and order at f_s."""
    return ButterworthDesign(sample_rate_hz=descriptor.daq_rate_hz,
                             cutoff_hz=descriptor.cutoff_hz, order=descriptor.filter_order)


def reading_variance_mps2_sq(config: GLinkConfig) -> float:
    """Per-axis variance of a reading: noise² + LSB²/12, (m/s²)²."""
    return config.noise_rms_mps2**2 + config.lsb_mps2**2 / 12.0


def covariance_diagonal(variance: float) -> tuple[float, ...]:
    return (variance, 0.0, 0.0, 0.0, variance, 0.0, 0.0, 0.0, variance)


def prepare_imu(msg: Any, *, frame_id: str, linear_covariance: tuple[float, ...]) -> None:
    """Set the per-trial constant fields of an Imu message that is reused for every sample."""
    msg.header.frame_id = frame_id
    msg.orientation.x = msg.orientation.y = msg.orientation.z = msg.orientation.w = 0.0
    msg.orientation_covariance = UNKNOWN_COVARIANCE
    msg.angular_velocity_covariance = UNKNOWN_COVARIANCE
    msg.linear_acceleration_covariance = linear_covariance


def set_stamp_s(stamp: Any, t_s: float) -> int:
    """Write the stamp nearest to t_s into a builtin_interfaces/Time; returns it in ns."""
    ns = seconds_to_ns(t_s)
    stamp.sec, stamp.nanosec = split_ns(ns)
    return ns
