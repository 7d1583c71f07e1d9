"""What the offline-analysis tests share: synthetic G-Link signals, bags of them written as the
graph writes them (the graph's descriptor codec), the sweep they form, and the analyze CLI
run in-process.
"""

from __future__ import annotations

import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from rclpy.serialization import serialize_message
from scipy.signal import butter, sosfiltfilt
from sensor_msgs.msg import Imu

from mbc_daq.analyze import main
from mbc_daq.bag import QosDescription, Rosbag2McapWriter
from mbc_daq.offline.descriptor import LIVE_RMS_KEY, live_custom_data
from mbc_daq.offline.topics import TRIAL_TYPE
from mbc_plant import rig_topics as rt
from mbc_plant.arm_files import paper_arm
from mbc_plant.core.arm_model import arm_to_json
from mbc_plant.core.rig import Rig
from mbc_plant.sim_time import seconds_to_ns
from mbc_plant.trial_descriptor import TrialDescriptor, abort_status, descriptor_to_status
from tests.mbc_daq._bags import IMU

FS = 617.0
NS = 1_000_000_000
EPOCH_NS = 1_702_460_000 * NS + 123_456_789
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Signal:
    t_s: FloatArray
    accel: FloatArray  # n × 3

    @property
    def stamps_ns(self) -> npt.NDArray[np.int64]:
        return np.asarray([seconds_to_ns(float(t)) for t in self.t_s], dtype=np.int64)


def decay_signal(*, amp: float, t_m_s: float = 1.0, f_hz: float = 6.85, sigma: float = 0.4,
                 duration_s: float = 4.3, rate_hz: float = FS, seed: int = 0) -> Signal:
    """Motion-phase oscillation, then a decaying sinusoid after t_m, plus noise, on 3 axes."""
    t = np.arange(int(duration_s * rate_hz)) / rate_hz
    tau = t - t_m_s
    rng = np.random.default_rng(seed)
    x = np.where(tau < 0.0, 0.6 * amp * np.sin(2 * np.pi * 1.3 * t),
                 amp * np.exp(-sigma * tau) * np.sin(2 * np.pi * f_hz * tau))
    x = x + rng.normal(scale=0.02, size=t.size)
    y = 0.3 * amp * np.cos(2 * np.pi * 2.1 * t) + rng.normal(scale=0.02, size=t.size)
    z = -9.80665 + 2.0 * np.sin(2 * np.pi * 11.0 * t) + rng.normal(scale=0.02, size=t.size)
    return Signal(t_s=t, accel=np.column_stack([x, y, z]))


def imu_cdr(stamp_ns: int, accel: Sequence[float], *, frame_id: str = "glink") -> bytes:
    msg = Imu()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), NS)
    msg.header.frame_id = frame_id
    msg.orientation_covariance[0] = -1.0  # orientation unknown (sensor_msgs/Imu convention)
    msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = (
        float(a) for a in accel)
    return bytes(serialize_message(msg))


def descriptor(trial_id: str, *, t_m_s: float = 1.0, index: int = 0, t_r_s: float = 3.0,
               sweep_id: str = "20261213-000000-graph") -> TrialDescriptor:
    """The graph's trial descriptor (mbc_plant.trial_descriptor) of a trial id: what the
    server publishes on /mbc/trial and the analyzer writes into custom_data."""
    arm, family, *rest = trial_id.split("-")
    params: dict[str, float] = {}
    names = {"rz": "r_z", "z": "zeta", "rc": "r_c", "rn": "r_n"}
    for part in rest:
        key = part.rstrip("0123456789.")
        params[names[key]] = float(part[len(key):])
    return TrialDescriptor(
        arm_definition=arm_to_json(paper_arm(arm)), task_definition="{}",
        trial_id=trial_id, sweep_id=sweep_id, trial_index=index, arm=arm, family=family,
        params=params, design_f1_hz=6.839 if arm == "L363" else 4.173,
        theta_m_rad=math.radians(60.0 if arm == "L363" else 75.0), t_m_s=t_m_s, t_r_s=t_r_s,
        t_a_s=0.45 * t_m_s, t_c_s=0.1 * t_m_s, t_d_s=0.45 * t_m_s, omega_max_radps=2.0,
        n_ticks=round((t_m_s + t_r_s) * 1000.0) + 1, control_rate_hz=1000.0,
        progress_every_ticks=50, daq_rate_hz=FS, daq_start_offset_s=0.0,
        daq_clock_drift_ppm=0.0, daq_anti_alias_hz=500.0, daq_range_g=10.0, daq_bits=12,
        noise_rms_mg=1.5, noise_seed=12345, cutoff_hz=30.0, filter_order=2,
        plant_calibrate_f1_hz=None, plant_n_modes=3, plant_n_elements=24,
        bag_dir=f"/tmp/bags/{trial_id}", rig=Rig())


def write_bag(bag_dir: Path, signal: Signal, *, topic: str = "/glink/imu",
              desc: TrialDescriptor | None = None, where: str = "message",
              live_rms: float | None = None, stamps_ns: npt.NDArray[np.int64] | None = None,
              log_jitter_ns: int = 0, extra_imu_topics: Sequence[str] = (),
              custom: Mapping[str, str] | None = None) -> Path:
    """A rosbag2 bag of Imu samples (+ the trial descriptor where asked)."""
    stamps = signal.stamps_ns if stamps_ns is None else stamps_ns
    data = dict(custom or {})
    if desc is not None and where in ("custom_data", "both"):
        data.update(live_custom_data(desc, rms_mps2=live_rms, saturation_count=0))
    elif live_rms is not None:
        data[LIVE_RMS_KEY] = repr(live_rms)
    rng = np.random.default_rng(99)
    with Rosbag2McapWriter(bag_dir, custom_data=data, fsync=False) as bag:
        if desc is not None and where in ("message", "both"):
            bag.add_topic(rt.TRIAL, TRIAL_TYPE, qos=QosDescription(depth=1))
            bag.write(rt.TRIAL, serialize_message(descriptor_to_status(desc)),
                      int(stamps[0]))
        for name in (topic, *extra_imu_topics):
            bag.add_topic(name, IMU, qos=QosDescription(depth=100))
        for stamp, row in zip(stamps, signal.accel, strict=True):
            jitter = int(rng.integers(0, log_jitter_ns)) if log_jitter_ns else 0
            bag.write(topic, imu_cdr(int(stamp), row), int(stamp) + jitter)
            for name in extra_imu_topics:
                bag.write(name, imu_cdr(int(stamp), 0.5 * row), int(stamp))
    return bag_dir


class Terminal(io.StringIO):
    """A stderr that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def run_cli(*args: str | os.PathLike[str], tty: bool = False) -> tuple[int, str, str]:
    out, err = io.StringIO(), Terminal() if tty else io.StringIO()
    code = main([str(a) for a in args], stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def run_json(tmp: Path, *args: str | os.PathLike[str]) -> tuple[int, dict[str, Any], str]:
    path = tmp / "analysis.json"
    path.unlink(missing_ok=True)
    code, _, err = run_cli(*args, "--json", path)
    return code, json.loads(path.read_text()) if path.exists() else {}, err


def scipy_rms(t: FloatArray, x: FloatArray, *, t_m: float, t_r: float, fs: float = FS,
              fc: float = 30.0, order: int = 2) -> float:
    """Independent pipeline: cut 0 ≤ t < t_m + t_r, sosfiltfilt, window t ≥ t_m, RMS."""
    record = (t >= 0.0) & (t < t_m + t_r - 1e-12)
    y = sosfiltfilt(butter(order, fc, fs=fs, output="sos"), x[record])
    window = t[record] >= t_m - 1e-12
    return float(np.sqrt(np.mean(y[window] ** 2)))


GRAPH_TRIAL = descriptor("L363-M1-rz1-z0.1-rc0", index=12)


def graph_status(*, abort: bool = False) -> Any:
    """The server's /mbc/trial message of GRAPH_TRIAL, or the abort of that trial."""
    if abort:
        return abort_status(trial_id=GRAPH_TRIAL.trial_id, sweep_id=GRAPH_TRIAL.sweep_id,
                            reason="plant fault")
    return descriptor_to_status(GRAPH_TRIAL)


def write_status_bag(bag_dir: Path, sig: Signal, statuses: Sequence[Any], *,
                     namespace: str = "") -> Path:
    """The graph's descriptor and G-Link topics; with a namespace as ``ros2 bag record``
    stores a namespaced rig's topics (their resolved names, imu_filtered too)."""
    trial, imu, filtered = (namespace + name for name in
                            (rt.TRIAL, rt.GLINK_IMU, rt.GLINK_IMU_FILTERED))
    with Rosbag2McapWriter(bag_dir, fsync=False) as bag:
        bag.add_topic(trial, TRIAL_TYPE, qos=QosDescription(depth=1))
        bag.add_topic(imu, IMU, qos=QosDescription(depth=100))
        bag.add_topic(filtered, IMU, qos=QosDescription(depth=100))
        for i, status in enumerate(statuses):
            bag.write(trial, serialize_message(status), i)
        for stamp, row in zip(sig.stamps_ns, sig.accel, strict=True):
            bag.write(imu, imu_cdr(int(stamp), row), int(stamp))
            bag.write(filtered, imu_cdr(int(stamp), 0.5 * row), int(stamp))
    return bag_dir


SWEEP = [  # (trial id, amplitude): the rc2 reference candidate of L363 is the worse one
    ("L363-M1-rz1-z0.1-rc0", 1.0), ("L363-M1-rz1-z0.1-rc2", 1.3), ("L363-M1-rz2-z0.1-rc0", 0.4),
    ("L363-M2-rn1", 0.2), ("L363-M3-rz2-z0.7", 0.1),
    ("L500-M1-rz1-z0.1-rc0", 2.0), ("L500-M1-rz1-z0.1-rc2", 1.5), ("L500-M2-rn0", 0.5),
]


@dataclass(frozen=True)
class Sweep:
    root: Path
    signals: dict[str, Signal]

