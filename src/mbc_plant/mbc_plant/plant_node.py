"""`ros2 run mbc_plant plant`: the drive + arm plant as a node (SPEC §4, docs/ARCHITECTURE.md).

A thin adapter around mbc_plant.core.plant.DrivePlant: per ``/mbc/speed_command`` message
(tick k) it checks k is the next tick, calls ``DrivePlant.step([volts])`` and publishes the
plant's outputs at t_k:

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
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import AccelStamped, Vector3Stamped
from sensor_msgs.msg import JointState

from mbc_plant import rig_topics as rt
from mbc_plant.core.plant import DrivePlant, PlantModel
from mbc_plant.core.rig import Rig, arm_case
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

PlantKey = tuple[str, Rig, float | None, int, int]


def plant_key(descriptor: TrialDescriptor) -> PlantKey:
    """What determines a trial's PlantModel: arm, rig, calibration target, modes, elements."""
    return (descriptor.arm, descriptor.rig, descriptor.plant_calibrate_f1_hz,
            descriptor.plant_n_modes, descriptor.plant_n_elements)


def build_plant_model(descriptor: TrialDescriptor) -> PlantModel:
    """The trial's plant, built exactly as mbc_profiles.core.trial.SweepSettings.build_plant."""
    return PlantModel.build(arm_case(descriptor.arm).geometry, rig=descriptor.rig,
                            calibrate_f1_hz=descriptor.plant_calibrate_f1_hz,
                            n_modes=descriptor.plant_n_modes,
                            n_elements=descriptor.plant_n_elements)


class PlantNode(RigNode):
    """Consumes the speed command tick by tick and publishes joint state and sensor truth."""

    def __init__(self, *, node_name: str = rt.PLANT, **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self._plants: dict[PlantKey, DrivePlant] = {}
        self._plant: DrivePlant | None = None
        self._v = np.zeros(1)
        self._next_tick = 0
        self._n_ticks = 0
        self._tick_ns: list[int] = []
        self._peak_motor_nm = 0.0
        self._peak_gearbox_nm = 0.0
        self._saturated_ticks = 0

        qos = rt.stream_qos()
        self._joint_pub = self.create_publisher(JointState, rt.JOINT_STATES, qos)
        self._truth_pub = self.create_publisher(AccelStamped, rt.SENSOR_TRUTH, qos)
        self._status_pub = self.create_publisher(DiagnosticStatus, rt.PLANT_STATUS,
                                                 rt.event_qos())
        self._command_sub = self.create_subscription(
            Vector3Stamped, rt.SPEED_COMMAND, self._on_command, qos)

        self._joint = JointState()
        self._joint.name = [rt.JOINT_NAME]
        self._truth = AccelStamped()
        self._truth.header.frame_id = rt.GLINK_FRAME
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
        self._tick_ns = tick_ns_table(descriptor.n_ticks, descriptor.control_rate_hz)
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

    def _on_command(self, msg: Vector3Stamped) -> None:
        if self.state is not TrialState.RUNNING:
            self.stray(rt.SPEED_COMMAND)
            return
        k = self._next_tick
        stamp = msg.header.stamp
        if msg.vector.z != k or k >= self._n_ticks or \
                join_ns(stamp.sec, stamp.nanosec) != self._tick_ns[k]:
            expected = self._tick_ns[k] if k < self._n_ticks else None
            self.fault(f"{rt.SPEED_COMMAND}: got tick {msg.vector.z!r} stamped "
                       f"{join_ns(stamp.sec, stamp.nanosec)} ns, expected tick {k} of "
                       f"{self._n_ticks} at {expected} ns")
            return
        assert self._plant is not None
        self._v[0] = msg.vector.x
        try:
            out = self._plant.step(self._v)
        except Exception as err:
            self.fault(f"plant step at tick {k} failed: {type(err).__name__}: {err}")
            return
        gear_nm = float(out.gearbox_torque_nm[0])
        joint = self._joint
        joint.header.stamp = stamp
        joint.position = [float(out.joint_angle_rad[0])]
        joint.velocity = [float(out.joint_speed_radps[0])]
        joint.effort = [gear_nm]
        self._joint_pub.publish(joint)
        force = out.sensor_specific_force_mps2[0]
        truth = self._truth
        truth.header.stamp = stamp
        linear = truth.accel.linear
        linear.x = float(force[0])
        linear.y = float(force[1])
        linear.z = float(force[2])
        truth.accel.angular.z = float(out.joint_accel_radps2[0])
        self._truth_pub.publish(truth)

        motor_nm = abs(float(out.motor_torque_nm[0]))
        if motor_nm > self._peak_motor_nm:
            self._peak_motor_nm = motor_nm
        if abs(gear_nm) > self._peak_gearbox_nm:
            self._peak_gearbox_nm = abs(gear_nm)
        if out.torque_saturated[0]:
            self._saturated_ticks += 1
        self._next_tick = k + 1
        if self._next_tick == self._n_ticks:
            self._publish_status()
            self.trial_finished()

    def _publish_status(self) -> None:
        assert self.trial is not None
        status = DiagnosticStatus(
            level=bytes([LEVEL_OK]), name=self.get_name(), message=self.trial.trial_id,
            hardware_id=self.trial.sweep_id,
            values=key_values({
                "n_ticks": str(self._n_ticks),
                "peak_motor_torque_nm": repr(self._peak_motor_nm),
                "peak_gearbox_torque_nm": repr(self._peak_gearbox_nm),
                "torque_saturated_ticks": str(self._saturated_ticks),
            }))
        self._status_pub.publish(status)


def main(args: Sequence[str] | None = None) -> int:
    """Run the plant node until shut down."""
    return run_node_main(lambda: PlantNode(), args=args, program="plant")


if __name__ == "__main__":
    sys.exit(main())
