"""From a joint-speed profile to the myRIO's speed command, and the rig-limit check.

Signal chain (SPEC §1): joint speed ω × gear ratio N → motor speed → volts, with
±``vc_full_scale_v`` = ±VCM (``ServoDrive``), written by the 12-bit myRIO output
(``AnalogOutput``: codes 0…4095 ↔ −10 V … +9.995 V, LSB = 20 V / 4096).

Quantisation rule: code = round-to-nearest((V − v_min) / LSB) with ties to the
even code (IEEE ``rint``, as LabVIEW's "Round To Nearest"), then clamped to
[0, 2^bits − 1]; the voltage written is v_min + code · LSB. 0 V is code 2048 and
comes back as exactly 0 V.

Rig-limit check (:func:`check_rig_limits`), rigid-body, lossless, no friction:

* peak command V_pk = ω_max N / (VCM in rad/s per volt) must lie in
  [max(v_min, −VC_fs), min(v_max, +VC_fs)]: the output range (−10…+9.995 V) and
  the servo's full scale; a command the quantiser would clamp is infeasible;
* peak motor speed |ω_max| N ≤ ``max_speed_rpm``;
* peak motor torque (J_rotor N + k J_load / N) |α|_pk ≤ ``max_torque_nm``
  (rotor accelerated at N α, load torque reflected through the gear);
* peak gearbox output torque k J_load |α|_pk ≤ ``max_output_torque_nm``
  (the torque the gear must pass to the arm);

with ω_max and |α|_pk the profile's own (:class:`~mbc_profiles.core.motion.MotionProfile`;
for a trapezoid |α|_pk = max(|ω_max| / t_a, |ω_max| / t_d)), J_load the arm's inertia about
the joint (including sensor and hub; supplied by the plant core) and k the
``dynamic_load_factor`` (1 = rigid body; up to 2 covers the elastic overshoot of
a flexible load under a step in acceleration). The elastic arm is not simulated
here: the plant enforces the real torque limits at run time.

:func:`command_batch` gives the command at the control rate f_c: tick k is at
t_k = k / f_c (from the integer k, no accumulated sum) and carries the quantised
voltage of ω(t_k), held over [t_k, t_k+1) (zero-order hold), for
k = 0 … round((t_m + t_r) f_c) inclusive: the last tick sits at t_m + t_r, so the
record (and every sensor sample before t_m + t_r, which the G-Link emits once the
following tick exists) covers the whole residual window. Every value is an
element-wise function of k, so a slice of the trial is bit for bit the same ticks
evaluated on their own (the profile server evaluated each flow-control block alone before
its bags were recorded; it now encodes the whole trial at its start).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbc_daq.core.analysis import DEFAULT_RESIDUAL_TIME_S
from mbc_plant.core.constants import RPM_TO_RAD_PER_S
from mbc_plant.core.rig import AnalogOutput, HarmonicDrive, Rig, ServoDrive
from mbc_profiles.core.motion import MotionProfile
from mbc_profiles.core.profiles import Feasibility, FloatArray, InfeasibleProfileError

IntArray = NDArray[np.int64]



class CommandError(ValueError):
    """A command conversion or stream argument is outside its allowed range."""


def _fmt(x: float) -> str:
    return f"{x + 0.0:.4g}"


def motor_speed_radps(omega_joint_radps: ArrayLike, *,
                      gearbox: HarmonicDrive | None = None) -> FloatArray:
    """Motor speed = joint speed × gear ratio, rad/s."""
    gear = gearbox if gearbox is not None else HarmonicDrive()
    return np.asarray(omega_joint_radps, dtype=np.float64) * gear.ratio


def motor_speed_to_volts(omega_motor_radps: ArrayLike, *,
                         servo: ServoDrive | None = None) -> FloatArray:
    """Speed command for a motor speed: ±vc_full_scale_v at ±VCM (unquantised), V."""
    drive = servo if servo is not None else ServoDrive()
    return np.asarray(omega_motor_radps, dtype=np.float64) / drive.rad_per_s_per_volt


def command_volts(omega_joint_radps: ArrayLike, *, rig: Rig | None = None) -> FloatArray:
    """Ideal (unquantised) speed command for a joint speed, V."""
    r = rig if rig is not None else Rig()
    return motor_speed_to_volts(motor_speed_radps(omega_joint_radps, gearbox=r.gearbox),
                                servo=r.servo)


def volts_to_code(volts_v: ArrayLike, *, output: AnalogOutput | None = None) -> IntArray:
    """DAC code for a voltage: nearest code (ties to even), clamped to the code range."""
    out = output if output is not None else AnalogOutput()
    v = np.asarray(volts_v, dtype=np.float64)
    if not np.isfinite(v).all():
        raise CommandError("volts_v contains NaN or inf; a speed command must be finite")
    codes = np.rint((v - out.v_min_v) / out.lsb_v)
    return np.clip(codes, 0, (1 << out.bits) - 1).astype(np.int64)


def code_to_volts(code: ArrayLike, *, output: AnalogOutput | None = None) -> FloatArray:
    """Voltage the output writes for a DAC code: v_min + code · LSB."""
    out = output if output is not None else AnalogOutput()
    c = np.asarray(code)
    if c.dtype.kind not in "iu":
        raise CommandError(f"code must be an integer array, got dtype {c.dtype}")
    if c.size and (c.min() < 0 or c.max() > (1 << out.bits) - 1):
        raise CommandError(
            f"code outside the allowed range [0, {(1 << out.bits) - 1}]")
    return out.v_min_v + c.astype(np.float64) * out.lsb_v


def quantise_volts(volts_v: ArrayLike, *,
                   output: AnalogOutput | None = None) -> tuple[IntArray, FloatArray]:
    """(code, written voltage) for ideal voltages: what the 12-bit output produces."""
    codes = volts_to_code(volts_v, output=output)
    return codes, code_to_volts(codes, output=output)


@dataclass(frozen=True)
class RigCheck:
    """The rig-limit figures of a design and the combined feasibility.

    Figures are NaN when the design's durations are already infeasible; then
    ``feasibility`` carries the design's own reasons.
    """

    peak_command_v: float
    peak_motor_speed_rpm: float
    peak_abs_alpha_radps2: float
    peak_motor_torque_nm: float
    peak_gearbox_torque_nm: float
    j_load_kgm2: float
    feasibility: Feasibility

    @property
    def feasible(self) -> bool:
        return self.feasibility.feasible


def check_rig_limits(design: MotionProfile, *, j_load_kgm2: float, rig: Rig | None = None,
                     dynamic_load_factor: float = 1.0) -> RigCheck:
    """Can the rig follow this design? Checks listed in the module docstring."""
    r = rig if rig is not None else Rig()
    if not (math.isfinite(j_load_kgm2) and j_load_kgm2 >= 0.0):
        raise CommandError(f"j_load_kgm2 = {j_load_kgm2!r} is outside the allowed range [0, inf)")
    if not (math.isfinite(dynamic_load_factor) and dynamic_load_factor >= 1.0):
        raise CommandError(
            f"dynamic_load_factor = {dynamic_load_factor!r} is outside the allowed range [1, inf)")
    if not design.feasible:
        nan = math.nan
        return RigCheck(nan, nan, nan, nan, nan, j_load_kgm2, design.feasibility)

    n = r.gearbox.ratio
    w_max = design.omega_max_radps
    peak_v = float(command_volts(w_max, rig=r))
    speed_rpm = abs(w_max) * n / RPM_TO_RAD_PER_S
    alpha = design.peak_abs_alpha_radps2
    j_load = dynamic_load_factor * j_load_kgm2
    motor_nm = (r.servo.rotor_inertia_kgm2 * n + j_load / n) * alpha
    gear_nm = j_load * alpha

    reasons: list[str] = []
    fs = r.servo.vc_full_scale_v
    high, high_name = ((r.output.v_max_v, "the myRIO output range") if r.output.v_max_v <= fs
                       else (fs, "the servo full scale VC (= VCM)"))
    low, low_name = ((r.output.v_min_v, "the myRIO output range") if r.output.v_min_v >= -fs
                     else (-fs, "the servo full scale VC (= VCM)"))
    if peak_v > high:
        reasons.append(f"peak command {_fmt(peak_v)} V exceeds {high:+.4g} V ({high_name}); "
                       "lengthen t_m or raise VCM")
    elif peak_v < low:
        reasons.append(f"peak command {_fmt(peak_v)} V is below {low:+.4g} V ({low_name}); "
                       "lengthen t_m or raise VCM")
    if speed_rpm > r.servo.max_speed_rpm:
        reasons.append(f"peak motor speed {_fmt(speed_rpm)} r/min exceeds the motor's "
                       f"{_fmt(r.servo.max_speed_rpm)} r/min")
    if motor_nm > r.servo.max_torque_nm:
        reasons.append(
            f"peak motor torque {_fmt(motor_nm)} N·m exceeds the motor's "
            f"{_fmt(r.servo.max_torque_nm)} N·m ((J_rotor N + J_load / N) |α| with "
            f"|α| = {_fmt(alpha)} rad/s²); lengthen t_a / t_d")
    if gear_nm > r.gearbox.max_output_torque_nm:
        reasons.append(
            f"peak gearbox output torque {_fmt(gear_nm)} N·m exceeds the gearbox's "
            f"{_fmt(r.gearbox.max_output_torque_nm)} N·m (J_load |α| with "
            f"|α| = {_fmt(alpha)} rad/s²); lengthen t_a / t_d")
    return RigCheck(
        peak_command_v=peak_v, peak_motor_speed_rpm=speed_rpm, peak_abs_alpha_radps2=alpha,
        peak_motor_torque_nm=motor_nm, peak_gearbox_torque_nm=gear_nm, j_load_kgm2=j_load_kgm2,
        feasibility=design.feasibility.plus(*reasons))


def max_joint_speed_radps(*, rig: Rig | None = None) -> float:
    """The largest |ω| check_rig_limits accepts: the command range (output range and servo
    full scale) and the motor's maximum speed, whichever is lower."""
    r = rig if rig is not None else Rig()
    v_high = min(r.output.v_max_v, r.servo.vc_full_scale_v)
    v_low = max(r.output.v_min_v, -r.servo.vc_full_scale_v)
    by_volts = min(v_high, -v_low) * r.servo.rad_per_s_per_volt / r.gearbox.ratio
    by_motor = r.servo.max_speed_rpm * RPM_TO_RAD_PER_S / r.gearbox.ratio
    return min(by_volts, by_motor)


def max_joint_alpha_radps2(*, j_load_kgm2: float, rig: Rig | None = None,
                           dynamic_load_factor: float = 1.0) -> float:
    """The largest |α| check_rig_limits accepts: the motor's and the gearbox's torque limits
    through the same rigid-body formulas, inverted."""
    r = rig if rig is not None else Rig()
    n = r.gearbox.ratio
    j_load = dynamic_load_factor * j_load_kgm2
    by_motor = r.servo.max_torque_nm / (r.servo.rotor_inertia_kgm2 * n + j_load / n)
    by_gear = r.gearbox.max_output_torque_nm / j_load if j_load > 0.0 else math.inf
    return min(by_motor, by_gear)


@dataclass(frozen=True)
class CommandBlock:
    """Ticks k0…k1−1 of a trial's command: times, ideal reference and output."""

    tick: IntArray
    t_s: FloatArray
    omega_radps: FloatArray
    theta_rad: FloatArray
    volts_v: FloatArray
    dac_code: IntArray

    def __len__(self) -> int:
        return int(self.tick.size)


def trial_tick_count(*, t_m_s: float, t_r_s: float, control_rate_hz: float) -> int:
    """Number of control ticks of a trial: round((t_m + t_r) f_c) + 1 (ticks 0 … t_m + t_r).

    The tick at t_m + t_r itself is included so that a sensor sample in the last
    control period before t_m + t_r is emitted (the G-Link needs the tick after it).
    """
    if not (math.isfinite(t_r_s) and t_r_s >= 0.0):
        raise CommandError(f"t_r_s = {t_r_s!r} is outside the allowed range [0, inf)")
    if not (math.isfinite(t_m_s) and t_m_s > 0.0):
        raise CommandError(f"t_m_s = {t_m_s!r} is outside the allowed range (0, inf)")
    return round((t_m_s + t_r_s) * control_rate_hz) + 1


def _command_ticks(design: MotionProfile, rig: Rig, t_r_s: float) -> int:
    """The trial's tick count; InfeasibleProfileError for a profile that has no command."""
    if not design.feasible:
        raise InfeasibleProfileError(
            f"no command for an infeasible profile: {design.feasibility.reason}")
    return trial_tick_count(t_m_s=design.t_m_s, t_r_s=t_r_s,
                            control_rate_hz=rig.control_rate_hz)


def _block(design: MotionProfile, rig: Rig, k0: int, k1: int) -> CommandBlock:
    tick = np.arange(k0, k1, dtype=np.int64)
    t_s = tick / rig.control_rate_hz
    omega = design.omega_radps(t_s)
    codes, volts = quantise_volts(command_volts(omega, rig=rig), output=rig.output)
    return CommandBlock(tick=tick, t_s=t_s, omega_radps=omega, theta_rad=design.theta_rad(t_s),
                        volts_v=volts, dac_code=codes)


def command_batch(design: MotionProfile, *, rig: Rig | None = None,
                  t_r_s: float = DEFAULT_RESIDUAL_TIME_S) -> CommandBlock:
    """The whole trial's command at once (ticks 0 … trial_tick_count − 1)."""
    r = rig if rig is not None else Rig()
    return _block(design, r, 0, _command_ticks(design, r, t_r_s))
