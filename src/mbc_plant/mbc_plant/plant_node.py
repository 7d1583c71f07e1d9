"""`ros2 run mbc_plant plant`: the drive + arm plant as a node (SPEC §4, docs/ARCHITECTURE.md).

A thin adapter around mbc_plant.core.plant.DrivePlant: per ``/mbc/speed_command`` message
(tick k) it checks k is the next tick, calls ``DrivePlant.step`` and publishes the plant's
outputs at t_k. Commands already waiting behind tick k are taken in the same callback and
stepped as one run (``ros_take.take_queued``; DrivePlant is bit-identical for any blocking),
each tick still published on its own:

* ``/mbc/joint_states`` sensor_msgs/JointState: position φ (rad), velocity φ̇ (rad/s),
  effort = gearbox output torque (N·m), name ["arm_joint"];
* ``/mbc/sensor_truth`` geometry_msgs/AccelStamped, frame "glink_link": linear = the sensor's
  specific force (m/s²; x bending, y toward the joint, z up), angular.z = joint acceleration
  φ̈ (rad/s²);

and after the last tick ``/mbc/plant/status`` (DiagnosticStatus: peak motor and gearbox
torque, torque-saturated ticks). On each trial descriptor it resets to rest at θ = 0 with the
arm's PlantModel (built once per arm and settings, then cached).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import AccelStamped, Vector3Stamped
from sensor_msgs.msg import JointState

from mbc_plant import rig_topics as rt
from mbc_plant.core.plant import DrivePlant, PlantModel
from mbc_plant.core.rig import Rig
from mbc_plant.rig_cdr import decode_vector3_stamped_run
from mbc_plant.rig_cdr_encoders import (
    joint_state_encoder,
    sensor_truth_encoder,
)
from mbc_plant.rig_node import (
    RIG_NODE_PARAMETERS,
    Endpoint,
    RigNode,
    TrialState,
    publisher_endpoint,
    subscription_endpoint,
)
from mbc_plant.rig_reports import PlantStatus
from mbc_plant.ros_main import Executable, run_main, spin_until_shutdown
from mbc_plant.ros_publish import raw_publishers
from mbc_plant.ros_take import take_queued
from mbc_plant.sim_time import StampArrays, tick_ns_array, tick_stamps, ticks_in_sequence
from mbc_plant.trial_descriptor import TrialDescriptor

PlantKey = tuple[str, Rig, float | None, int, int]
"""(arm_definition, rig, calibration target, modes, elements)."""

EXECUTABLE = Executable(
    package="mbc_plant", name="plant", node_name=rt.PLANT, params_file="plant.yaml",
    parameters=RIG_NODE_PARAMETERS, example=("match_timeout_s:=30.0",),
    about=f"""The plant node alone: servo speed loop, motor, harmonic drive and the flexible
    arm. On each trial descriptor ({rt.TRIAL}) it resets to rest with the trial's arm, then
    steps tick by tick on {rt.SPEED_COMMAND} and publishes {rt.JOINT_STATES},
    {rt.SENSOR_TRUTH} and, after the last tick, {rt.PLANT_STATUS}. Everything about a trial
    comes from the descriptor, not from parameters.

    It serves trials until Ctrl-C or SIGTERM (exit status 0). Run it with `ros2 run mbc_daq
    glink` and `ros2 run mbc_daq analyzer` on the same ROS_DOMAIN_ID, driven by `ros2 run
    mbc_profiles sweep --ros-args -p external_nodes:=true` or `ros2 run mbc_profiles
    server`.""")


def plant_key(descriptor: TrialDescriptor) -> PlantKey:
    """What determines a trial's PlantModel: the arm's definition, rig, calibration target,
    modes, elements."""
    return (descriptor.arm_definition, descriptor.rig, descriptor.plant_calibrate_f1_hz,
            descriptor.plant_n_modes, descriptor.plant_n_elements)


def build_plant_model(descriptor: TrialDescriptor) -> PlantModel:
    """The trial's plant, built exactly as mbc_profiles.core.trial.SweepSettings.build_plant."""
    return PlantModel.build(descriptor.arm_model.geometry, rig=descriptor.rig,
                            calibrate_f1_hz=descriptor.plant_calibrate_f1_hz,
                            n_modes=descriptor.plant_n_modes,
                            n_elements=descriptor.plant_n_elements)


class PlantNode(RigNode):
    """Consumes the speed command tick by tick and publishes joint state and sensor truth."""

    ROLE = "plant (servo speed loop, motor, harmonic drive, reduced-modal arm)"

    def __init__(self, *, node_name: str = rt.PLANT, **node_kwargs: Any) -> None:
        super().__init__(node_name, parameters=EXECUTABLE.parameters, **node_kwargs)
        self._plants: dict[PlantKey, DrivePlant] = {}
        self._plant: DrivePlant | None = None
        self._next_tick = 0
        self._n_ticks = 0
        self._tick_ns: npt.NDArray[np.int64] = np.zeros(0, dtype=np.int64)
        self._stamps: StampArrays = (np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.uint32))
        self._peak_motor_nm = 0.0
        self._peak_gearbox_nm = 0.0
        self._saturated_ticks = 0

        qos = rt.stream_qos()
        self._joint_pub = self.create_publisher(JointState, rt.relative(rt.JOINT_STATES), qos)
        self._truth_pub = self.create_publisher(AccelStamped, rt.relative(rt.SENSOR_TRUTH), qos)
        self._status_pub = self.create_publisher(
            DiagnosticStatus, rt.relative(rt.PLANT_STATUS), rt.event_qos())
        self._command_sub = self.create_subscription(
            Vector3Stamped, rt.relative(rt.SPEED_COMMAND), self._on_command, qos, raw=True)
        # Per-tick messages go out as CDR bytes (mbc_plant.rig_cdr_encoders: same bytes).
        self._joint_encoder = joint_state_encoder(joint_name=rt.JOINT_NAME)
        self._truth_encoder = sensor_truth_encoder(frame_id=rt.GLINK_FRAME)
        self.finish_init()

    # -- RigNode -----------------------------------------------------------------------------

    def prepare_trial(self, descriptor: TrialDescriptor, cdr_bytes: bytes) -> None:
        key = plant_key(descriptor)
        plant = self._plants.get(key)
        if plant is None:
            plant = DrivePlant(build_plant_model(descriptor))
            self._plants[key] = plant
        plant.reset()
        self._plant = plant
        self._next_tick = 0
        self._n_ticks = descriptor.n_ticks
        self._tick_ns = tick_ns_array(descriptor.n_ticks, descriptor.control_rate_hz)
        self._stamps = tick_stamps(descriptor.n_ticks, descriptor.control_rate_hz)
        self._peak_motor_nm = 0.0
        self._peak_gearbox_nm = 0.0
        self._saturated_ticks = 0

    def reset_to_rest(self) -> None:
        if self._plant is not None:
            self._plant.reset()
        self._next_tick = 0

    def stop_trial(self, reason: str) -> None:
        self._n_ticks = 0

    def required_endpoints(self) -> Sequence[Endpoint]:
        return (publisher_endpoint(self._joint_pub, rt.topic_spec(rt.JOINT_STATES)),
                publisher_endpoint(self._truth_pub, rt.topic_spec(rt.SENSOR_TRUTH)),
                publisher_endpoint(self._status_pub, rt.topic_spec(rt.PLANT_STATUS)),
                subscription_endpoint(self._command_sub, rt.topic_spec(rt.SPEED_COMMAND)))

    # -- per tick ----------------------------------------------------------------------------

    def _on_command(self, data: bytes) -> None:
        if self.state is not TrialState.RUNNING:
            self.stray(rt.SPEED_COMMAND)
            return
        k0 = self._next_tick
        # This tick and the ones already waiting: one DrivePlant.step over the run (bit for
        # bit the same as tick by tick), then each tick's messages in order.
        batch = [data, *take_queued(self._command_sub, limit=max(self._n_ticks - k0 - 1, 0))]
        stamps_ns, vectors = decode_vector3_stamped_run(batch)
        n_ok = ticks_in_sequence(stamps_ns, k0, self._tick_ns, numbers=vectors[:, 2])
        if n_ok:
            self._step(k0, np.ascontiguousarray(vectors[:n_ok, 0]))
        if n_ok < len(batch):
            k = k0 + n_ok
            expected = int(self._tick_ns[k]) if k < self._n_ticks else None
            self.fault(f"{rt.SPEED_COMMAND}: got tick {float(vectors[n_ok, 2])!r} stamped "
                       f"{int(stamps_ns[n_ok])} ns, expected tick {k} of {self._n_ticks} at "
                       f"{expected} ns")

    def _step(self, k0: int, volts: npt.NDArray[np.float64]) -> None:
        """Ticks k0 … k0 + len(volts) − 1 through the plant, their outputs published."""
        assert self._plant is not None
        try:
            out = self._plant.step(volts)
        except Exception as err:
            self.fault(f"plant step at ticks {k0}…{k0 + len(volts) - 1} failed: "
                       f"{type(err).__name__}: {err}")
            return
        gear_nm = out.gearbox_torque_nm
        force = out.sensor_specific_force_mps2
        sec, nanosec = (s[k0:k0 + len(volts)] for s in self._stamps)
        joints = self._joint_encoder.encode_many(sec, nanosec, out.joint_angle_rad,
                                                 out.joint_speed_radps, gear_nm)
        truths = self._truth_encoder.encode_many(sec, nanosec, force[:, 0], force[:, 1],
                                                 force[:, 2], 0.0, 0.0, out.joint_accel_radps2)
        with raw_publishers(self._joint_pub, self._truth_pub) as (publish_joint,
                                                                   publish_truth):
            for joint, truth in zip(joints, truths, strict=True):  # tick by tick, as received
                publish_joint(joint)
                publish_truth(truth)
        # np.max's own reduction, without its Python wrapper
        peak = np.maximum.reduce
        self._peak_motor_nm = max(self._peak_motor_nm, float(peak(np.abs(out.motor_torque_nm))))
        self._peak_gearbox_nm = max(self._peak_gearbox_nm, float(peak(np.abs(gear_nm))))
        self._saturated_ticks += int(np.count_nonzero(out.torque_saturated))
        self._next_tick = k0 + len(volts)
        if self._next_tick == self._n_ticks:
            self._publish_status()
            self.trial_finished()

    def _publish_status(self) -> None:
        assert self.trial is not None
        status = PlantStatus(
            node=self.get_name(), trial_id=self.trial.trial_id, sweep_id=self.trial.sweep_id,
            n_ticks=self._n_ticks, peak_motor_torque_nm=self._peak_motor_nm,
            peak_gearbox_torque_nm=self._peak_gearbox_nm,
            torque_saturated_ticks=self._saturated_ticks)
        self._status_pub.publish(status.to_cdr())

def main(args: Sequence[str] | None = None) -> int:
    """Run the plant node until shut down (``--help``: EXECUTABLE); args = the whole argv."""
    return run_main(EXECUTABLE, args=args, build=PlantNode, run=spin_until_shutdown)


if __name__ == "__main__":
    sys.exit(main())
