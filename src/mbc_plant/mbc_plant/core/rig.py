"""Rig parameters (SPEC §1 and §2): the one place each hardware figure lives.

Every other module takes these objects as keyword arguments; nothing else
hard-codes a rig number. All values are SI unless the name says otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mbc_plant.core.constants import RPM_TO_RAD_PER_S


class RigParameterError(ValueError):
    """A rig parameter is outside its physical or allowed range."""


def _require(name: str, value: float, *, low: float, high: float = math.inf,
             low_inclusive: bool = False) -> None:
    ok_low = value >= low if low_inclusive else value > low
    if not (math.isfinite(value) and ok_low and value <= high):
        bracket = "[" if low_inclusive else "("
        raise RigParameterError(
            f"{name} = {value!r} is outside the allowed range {bracket}{low}, {high}]")


@dataclass(frozen=True)
class AnalogOutput:
    """myRIO-1900 analog output: ±10 V, 12 bit (LSB = 20 V / 4096 = 4.883 mV)."""

    v_min_v: float = -10.0
    span_v: float = 20.0
    bits: int = 12

    def __post_init__(self) -> None:
        _require("span_v", self.span_v, low=0.0)
        _require("bits", float(self.bits), low=1.0, high=32.0, low_inclusive=True)

    @property
    def lsb_v(self) -> float:
        return self.span_v / (1 << self.bits)

    @property
    def v_max_v(self) -> float:
        """Largest code's voltage: −10 V + 4095 LSB = +9.995 V."""
        return self.v_min_v + ((1 << self.bits) - 1) * self.lsb_v


@dataclass(frozen=True)
class ServoDrive:
    """MR-J2S-20A in analog speed-control mode driving an HC-KFS23 motor.

    The speed command VC maps ±vc_full_scale_v to ± vcm_rpm (parameter VCM).
    The speed loop is a digital PI running at speed_loop_rate_hz, tuned to
    speed_loop_bandwidth_hz (the drive's figure is not published: SPEC §1);
    the current loop is ideal, so the PI output is the motor torque.
    """

    vcm_rpm: float = 3000.0
    vc_full_scale_v: float = 10.0
    speed_loop_bandwidth_hz: float = 50.0
    speed_loop_integral_ratio: float = 4.0
    """PI zero placed at bandwidth / this ratio (integral time T_i = ratio / ω_bw)."""
    speed_loop_rate_hz: float = 4000.0
    rated_torque_nm: float = 0.64
    max_torque_nm: float = 1.9
    rated_speed_rpm: float = 3000.0
    max_speed_rpm: float = 4500.0
    rotor_inertia_kgm2: float = 0.26e-4

    def __post_init__(self) -> None:
        _require("vcm_rpm", self.vcm_rpm, low=0.0, high=self.max_speed_rpm)
        _require("vc_full_scale_v", self.vc_full_scale_v, low=0.0)
        _require("speed_loop_bandwidth_hz", self.speed_loop_bandwidth_hz, low=0.0, high=1000.0)
        _require("speed_loop_integral_ratio", self.speed_loop_integral_ratio, low=0.0)
        _require("speed_loop_rate_hz", self.speed_loop_rate_hz, low=0.0, high=1.0e6)
        _require("max_torque_nm", self.max_torque_nm, low=0.0)
        _require("rotor_inertia_kgm2", self.rotor_inertia_kgm2, low=0.0)

    @property
    def rad_per_s_per_volt(self) -> float:
        """Motor speed per volt of speed command."""
        return self.vcm_rpm * RPM_TO_RAD_PER_S / self.vc_full_scale_v


@dataclass(frozen=True)
class HarmonicDrive:
    """CSF-17-100 class harmonic drive: ratio, output-side stiffness K3, torque limit."""

    ratio: float = 100.0
    stiffness_nm_per_rad: float = 16000.0
    max_output_torque_nm: float = 108.0

    def __post_init__(self) -> None:
        _require("ratio", self.ratio, low=0.0)
        _require("stiffness_nm_per_rad", self.stiffness_nm_per_rad, low=0.0)
        _require("max_output_torque_nm", self.max_output_torque_nm, low=0.0)


@dataclass(frozen=True)
class Ply:
    """Orthotropic ply properties (SPEC §2, Table 1)."""

    e1_pa: float = 40.51e9
    e2_pa: float = 13.96e9
    e3_pa: float = 13.96e9
    nu12: float = 0.22
    nu13: float = 0.22
    nu23: float = 0.11
    g12_pa: float = 3.1e9
    g13_pa: float = 3.1e9
    g23_pa: float = 1.5e9
    density_kgpm3: float = 1510.0


@dataclass(frozen=True)
class PlyLayer:
    """One ply of a lay-up: its material, fibre angle from the arm axis and thickness."""

    material: Ply
    angle_deg: float
    thickness_m: float

    def __post_init__(self) -> None:
        _require("ply thickness_m", self.thickness_m, low=0.0)
        _require("ply angle_deg", self.angle_deg, low=-360.0, high=360.0, low_inclusive=True)


@dataclass(frozen=True)
class ArmGeometry:
    """One flexible composite link: section, lay-up, length and sensor."""

    length_m: float
    width_m: float = 0.020
    """Section dimension along the vertical (joint) axis."""
    thickness_m: float = 0.003
    """Section dimension in the plane of motion: the arm bends through it."""
    layup_deg: tuple[float, ...] = (0.0, 90.0, 0.0, 0.0, 90.0, 0.0)
    ply: Ply = field(default_factory=Ply)
    sensor_mass_kg: float = 0.054
    sensor_offset_from_tip_m: float = 0.040
    sensor_housing_m: tuple[float, float, float] = (0.058, 0.043, 0.026)
    """Sensor body (along the arm, vertical, across the arm in the plane of motion).
    Not published: used only for the sensor's rotary inertias, as a uniform block
    the size of a G-Link housing."""
    sensor_mount_offset_m: float = 0.0145
    """Sensor centre of mass from the arm's neutral axis, in the bending direction:
    bolted on the arm's side face, half the arm's thickness plus half the housing
    depth. It adds m·e² to the rotary inertia (in-plane bending and torsion)."""
    rayleigh_alpha_per_s: float = 0.00171
    rayleigh_beta_s: float = 0.00085
    plies: tuple[PlyLayer, ...] = ()
    """Explicit plies (material, angle, thickness each) from one face to the other through
    the thickness; empty: ``layup_deg`` plies of ``ply``, each thickness_m / n thick."""
    sensor_inertias_kgm2: tuple[float, float, float] | None = None
    """The sensor's rotary inertias (in-plane bending, out-of-plane bending, torsion) about
    its centre of mass, given; None: from sensor_housing_m and sensor_mount_offset_m."""

    def __post_init__(self) -> None:
        _require("length_m", self.length_m, low=0.0, high=10.0)
        _require("width_m", self.width_m, low=0.0)
        _require("thickness_m", self.thickness_m, low=0.0)
        _require("sensor_mass_kg", self.sensor_mass_kg, low=0.0, low_inclusive=True)
        _require("sensor_offset_from_tip_m", self.sensor_offset_from_tip_m, low=0.0,
                 high=self.length_m, low_inclusive=True)
        for axis, size in zip(("length", "height", "depth"), self.sensor_housing_m, strict=True):
            _require(f"sensor_housing_m ({axis})", size, low=0.0, low_inclusive=True)
        _require("sensor_mount_offset_m", self.sensor_mount_offset_m, low=0.0, high=1.0,
                 low_inclusive=True)
        _require("rayleigh_alpha_per_s", self.rayleigh_alpha_per_s, low=0.0, low_inclusive=True)
        _require("rayleigh_beta_s", self.rayleigh_beta_s, low=0.0, low_inclusive=True)
        if not self.layup_deg:
            raise RigParameterError("layup_deg is empty: give at least one ply angle")
        if self.plies:
            total = sum(p.thickness_m for p in self.plies)
            if not math.isclose(total, self.thickness_m, rel_tol=1e-9):
                raise RigParameterError(
                    f"the plies' thicknesses add up to {total!r} m, not thickness_m = "
                    f"{self.thickness_m!r} m")
        for axis, inertia in zip(("in-plane", "out-of-plane", "polar"),
                                 self.sensor_inertias_kgm2 or (), strict=False):
            _require(f"sensor_inertias_kgm2 ({axis})", inertia, low=0.0, low_inclusive=True)

    @property
    def layers(self) -> tuple[PlyLayer, ...]:
        """The plies through the thickness (explicit, or layup_deg of ply, equal thickness)."""
        if self.plies:
            return self.plies
        each = self.thickness_m / len(self.layup_deg)
        return tuple(PlyLayer(material=self.ply, angle_deg=a, thickness_m=each)
                     for a in self.layup_deg)

    @property
    def sensor_inertia_inplane_kgm2(self) -> float:
        """Sensor's rotary inertia about the vertical axis through its centre (in-plane bending)."""
        if self.sensor_inertias_kgm2 is not None:
            return self.sensor_inertias_kgm2[0]
        length, _, depth = self.sensor_housing_m
        return self.sensor_mass_kg * ((length**2 + depth**2) / 12.0
                                      + self.sensor_mount_offset_m**2)

    @property
    def sensor_inertia_outofplane_kgm2(self) -> float:
        """Sensor's rotary inertia about the horizontal cross axis (out-of-plane bending)."""
        if self.sensor_inertias_kgm2 is not None:
            return self.sensor_inertias_kgm2[1]
        length, height, _ = self.sensor_housing_m
        return self.sensor_mass_kg * (length**2 + height**2) / 12.0

    @property
    def sensor_inertia_polar_kgm2(self) -> float:
        """Sensor's rotary inertia about the arm's axis (torsion)."""
        if self.sensor_inertias_kgm2 is not None:
            return self.sensor_inertias_kgm2[2]
        _, height, depth = self.sensor_housing_m
        return self.sensor_mass_kg * ((height**2 + depth**2) / 12.0
                                      + self.sensor_mount_offset_m**2)

    @property
    def sensor_position_m(self) -> float:
        """Distance of the sensor's centre from the joint axis."""
        return self.length_m - self.sensor_offset_from_tip_m


@dataclass(frozen=True)
class Rig:
    """Everything between the myRIO output and the arm root."""

    output: AnalogOutput = field(default_factory=AnalogOutput)
    servo: ServoDrive = field(default_factory=ServoDrive)
    gearbox: HarmonicDrive = field(default_factory=HarmonicDrive)
    control_rate_hz: float = 1000.0

    def __post_init__(self) -> None:
        _require("control_rate_hz", self.control_rate_hz, low=1.0, high=1000.0,
                 low_inclusive=True)
        ratio = self.servo.speed_loop_rate_hz / self.control_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise RigParameterError(
                f"speed_loop_rate_hz = {self.servo.speed_loop_rate_hz} must be a whole "
                f"multiple of control_rate_hz = {self.control_rate_hz}")

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def servo_substeps(self) -> int:
        """Speed-loop updates per control period."""
        return round(self.servo.speed_loop_rate_hz / self.control_rate_hz)
