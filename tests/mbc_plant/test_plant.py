"""The drive + arm plant (DrivePlant) against closed forms and independent references.

Streaming = batch, torque saturation and anti-windup, the PI speed loop, rest and
sign conventions, the quasi-static limit against the FE stiffness, free ringing
against the modal model, and modal truncation of a whole trial. The closed form of
SPEC §5 (A·|2 sin(ωT/2)|) is in test_prescribed_motion.py.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math

import numpy as np
import pytest
import scipy.optimize
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from mbc_plant.arm_files import paper_arm
from mbc_plant.core.constants import STANDARD_GRAVITY_MPS2
from mbc_plant.core.modal import DEFAULT_N_MODES, calibrate_stiffness_scale, in_plane_fe
from mbc_plant.core.plant import (
    DrivePlant,
    PlantInputError,
    PlantModel,
    PlantOutputs,
    coupled_mode_1,
    simulate,
)
from mbc_plant.core.rig import Rig, ServoDrive
from mbc_profiles.core.trial import SweepSettings, run_trial
from mbc_profiles.paper_design import paper_doe
from tests.paper import ARMS

FloatArray = np.ndarray
H_S = 1.0e-3  # control period of the default rig


@functools.cache
def _plant(arm_key: str, *, max_torque_nm: float | None = None,
           bandwidth_hz: float | None = None, n_modes: int = DEFAULT_N_MODES) -> PlantModel:
    """Calibrated plant of an arm on the default rig, optionally with one servo figure changed."""
    servo = ServoDrive()
    if max_torque_nm is not None:
        servo = dataclasses.replace(servo, max_torque_nm=max_torque_nm)
    if bandwidth_hz is not None:
        servo = dataclasses.replace(servo, speed_loop_bandwidth_hz=bandwidth_hz)
    return PlantModel.build(ARMS[arm_key].geometry, rig=Rig(servo=servo),
                            calibrate_f1_hz=ARMS[arm_key].plant_f1_hz, n_modes=n_modes)


def _volts_per_joint_radps(model: PlantModel) -> float:
    return model.rig.gearbox.ratio / model.rig.servo.rad_per_s_per_volt


def _j_total(model: PlantModel) -> float:
    return model.drive_inertia_output_kgm2 + model.modes.joint_inertia_kgm2


def _assert_outputs_identical(a: PlantOutputs, b: PlantOutputs) -> None:
    for f in dataclasses.fields(PlantOutputs):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name), err_msg=f.name)


# ---------------------------------------------------------------- streaming = batch

def _stress_command() -> FloatArray:
    """Saturating steps both ways (0 → +9.995 V → −10 V → 0), a ramp and a sine."""
    t = np.arange(900) * H_S
    return np.concatenate([np.full(150, 9.995), np.full(150, -10.0), np.zeros(100),
                           np.linspace(0.0, 6.0, 200), 6.0 * np.cos(2 * np.pi * 7.0 * t[:300])])


@functools.cache
def _stress_batch() -> PlantOutputs:
    return simulate(_plant("L363"), _stress_command())


def _stream(model: PlantModel, command: FloatArray, cuts: list[int]) -> PlantOutputs:
    plant = DrivePlant(model)
    edges = [0, *sorted(set(cuts)), command.size]
    parts = [plant.step(command[lo:hi]) for lo, hi in itertools.pairwise(edges)]
    assert plant.tick == command.size
    return PlantOutputs(**{
        f.name: np.concatenate([getattr(p, f.name) for p in parts])
        for f in dataclasses.fields(PlantOutputs)})


def test_the_stress_command_saturates_both_ways() -> None:
    out = _stress_batch()
    torque = out.motor_torque_nm[out.torque_saturated]
    assert np.any(torque == 1.9) and np.any(torque == -1.9)


@pytest.mark.parametrize("block", [1, 7, 333, 900])
def test_stepping_in_blocks_is_bit_identical_to_batch(block: int) -> None:
    command = _stress_command()
    cuts = list(range(block, command.size, block))
    _assert_outputs_identical(_stream(_plant("L363"), command, cuts), _stress_batch())


@settings(max_examples=15, deadline=None)
@given(cuts=st.lists(st.integers(min_value=0, max_value=900), max_size=12))
def test_stepping_at_random_splits_is_bit_identical_to_batch(cuts: list[int]) -> None:
    _assert_outputs_identical(_stream(_plant("L363"), _stress_command(), cuts), _stress_batch())


def test_reset_restarts_from_rest_and_empty_blocks_are_harmless() -> None:
    plant = DrivePlant(_plant("L363"))
    command = _stress_command()
    plant.step(command[:500])
    plant.reset()
    assert plant.tick == 0
    assert len(plant.step(np.array([]))) == 0
    _assert_outputs_identical(plant.step(command), _stress_batch())


def test_non_finite_command_is_rejected_with_its_index() -> None:
    with pytest.raises(PlantInputError, match=r"command_v\[2\]"):
        DrivePlant(_plant("L363")).step(np.array([0.0, 1.0, np.nan]))


# ---------------------------------------------------------------- saturation

def test_saturated_start_torque_is_the_motor_limit_and_acceleration_the_closed_form() -> None:
    model = _plant("L363")
    t_max = model.rig.servo.max_torque_nm
    n = model.rig.gearbox.ratio
    out = simulate(model, np.full(50, model.rig.output.v_max_v))
    flagged = np.flatnonzero(out.torque_saturated)
    assert flagged.size >= 1 and flagged[0] == 0
    # The error only shrinks, so a flagged tick's first speed-loop update is clamped.
    np.testing.assert_array_equal(out.motor_torque_nm[flagged], t_max)
    assert np.all(np.abs(out.motor_torque_nm[~out.torque_saturated]) < t_max)
    # At t = 0+ the joint spring is untwisted: the arm does not yet load the output, and
    # J_total φ̈ + Γᵀη̈ = N T, η̈ = −Γ φ̈ give φ̈ = N T / (J_total − ΓᵀΓ) exactly; the kept
    # modes carry 99.9 % of J_arm, so this is ≈ N T / (J_rotor N²).
    gamma2 = float(np.sum(model.modes.participation**2))
    assert out.joint_accel_radps2[0] == pytest.approx(n * t_max / (_j_total(model) - gamma2),
                                                      rel=1e-12)
    assert out.joint_accel_radps2[0] == pytest.approx(
        n * t_max / model.drive_inertia_output_kgm2, rel=2e-5)
    # Within 2.7 % (J_arm / J_total) of the rigid-arm value N T / (J_rotor N² + J_arm).
    rigid = n * t_max / _j_total(model)
    for accel in out.joint_accel_radps2[flagged]:
        assert rigid < accel < 1.03 * rigid


@pytest.mark.parametrize("arm_key", sorted(ARMS))
def test_mean_saturated_acceleration_over_a_mode_period_is_the_rigid_body_value(
        arm_key: str) -> None:
    """With a 0.03 N·m limit the start stays saturated for > 270 ms, longer than one damped
    mode-1 period. Over a whole period the arm's elastic momentum returns to ~0, so the mean
    joint acceleration is N T / (J_rotor N² + J_arm). Tolerance 3e-3: the period is rounded
    to whole ticks (±0.5 ms of 146 / 239 ms) and mode 1 decays 11 % / 7 % over a period."""
    model = _plant(arm_key, max_torque_nm=0.03)
    out = simulate(model, np.full(400, model.rig.output.v_max_v))
    modes = model.modes
    period = 1.0 / (modes.frequencies_hz[0] * math.sqrt(1.0 - modes.damping_ratios[0] ** 2))
    k = round(period / H_S)
    assert np.all(out.torque_saturated[: k + 1])
    np.testing.assert_array_equal(out.motor_torque_nm[: k + 1], 0.03)
    mean_accel = out.joint_speed_radps[k] / (k * H_S)
    rigid = model.rig.gearbox.ratio * 0.03 / _j_total(model)
    assert mean_accel == pytest.approx(rigid, rel=3e-3)


@pytest.mark.parametrize("t_max_nm", [0.1, 0.3])
def test_anti_windup_bounds_the_overshoot_after_a_long_saturated_start(t_max_nm: float) -> None:
    """Expected: while clamped the integrator is held (≈ 0), so the loop leaves the clamp
    at e0 = T_max / K_p with ė0 = −T_max / J = −ω_bw e0; the rigid linear PI loop (double
    pole at −ω_bw/2) then gives e(t) = e0 (1 − ω_bw t / 2) e^(−ω_bw t / 2), whose
    undershoot is e0 / e² = 0.135 T_max / K_p (1.6 and 4.8 rad/s at the motor, 0.5 % and
    1.5 % of the 314 rad/s target). Measured 1.36 and 4.40 rad/s; bound 1.2 × prediction.
    A winding integrator would instead hold K_i ∫e dt ≈ 8 N·m and 3 N·m here, many times
    T_max, and overshoot by tens of percent."""
    model = _plant("L363", max_torque_nm=t_max_nm)
    v = model.rig.output.v_max_v
    out = simulate(model, np.full(1500, v))
    n_sat = int(np.count_nonzero(out.torque_saturated))
    assert n_sat >= 20 and np.all(out.torque_saturated[:n_sat])
    kp, _ = model.speed_loop_gains
    target = v * model.rig.servo.rad_per_s_per_volt  # motor rad/s
    motor_speed = out.joint_speed_radps * model.rig.gearbox.ratio
    overshoot = float(np.max(motor_speed) - target)
    assert 0.0 < overshoot < 1.2 * math.exp(-2.0) * t_max_nm / kp
    assert overshoot < 0.02 * target


# ---------------------------------------------------------------- speed loop

@pytest.mark.parametrize("volts", [0.5, -3.7, 9.995])
def test_constant_command_gives_the_vcm_speed_with_zero_steady_state_error(volts: float) -> None:
    model = _plant("L363")
    out = simulate(model, np.full(20000, volts))
    expected = volts * model.rig.servo.rad_per_s_per_volt / model.rig.gearbox.ratio
    assert out.joint_speed_radps[-1] == pytest.approx(expected, rel=1e-9)
    # No friction, no load: the steady torque is zero and the arm is undeflected (what is
    # left after 20 s is mode-1 ringing decayed by e^(−0.8·20)).
    assert abs(out.motor_torque_nm[-1]) < 1e-7 * model.rig.servo.max_torque_nm
    assert abs(out.sensor_deflection_m[-1]) < 1e-6 * np.max(np.abs(out.sensor_deflection_m))


def _continuous_step(model: PlantModel, t_s: FloatArray) -> FloatArray:
    """Unit-step response of the speed loop tuned on the rigid load, continuous time:
    T_cl = (K_p s + K_i) / (J s² + K_p s + K_i), J = J_rotor + J_arm / N²."""
    kp, ki = model.speed_loop_gains
    n = model.rig.gearbox.ratio
    j = model.rig.servo.rotor_inertia_kgm2 + model.modes.joint_inertia_kgm2 / n**2
    _, y = scipy.signal.step(scipy.signal.lti([kp, ki], [j, kp, ki]), T=t_s)
    return np.asarray(y)


def _digital_pi_on_rotor(model: PlantModel, n_ticks: int) -> FloatArray:
    """Independent reference: the drive's PI at the speed-loop rate, torque held between
    updates, acting on the rotor alone (J_rotor; gains tuned for J_rotor + J_arm/N²).
    Over tens of ms the elastic arm (mode 1 at 7 Hz, far below 50 Hz) barely loads the
    drive, so this is what the full plant must follow. Unit speed reference."""
    kp, ki = model.speed_loop_gains
    j = model.rig.servo.rotor_inertia_kgm2
    sub = model.rig.servo_substeps
    h = H_S / sub
    speed = integ = 0.0
    out = np.empty(n_ticks)
    for k in range(n_ticks):
        out[k] = speed
        for _ in range(sub):
            error = 1.0 - speed
            torque = kp * error + integ
            integ += ki * h * error
            speed += torque * h / j
    return out


def test_default_tuning_is_a_critically_damped_pi_loop() -> None:
    """K_p = J ω_bw, K_i = K_p ω_bw / 4 ⇒ J s² + K_p s + K_i = J (s + ω_bw/2)²."""
    model = _plant("L363")
    kp, ki = model.speed_loop_gains
    n = model.rig.gearbox.ratio
    j = model.rig.servo.rotor_inertia_kgm2 + model.modes.joint_inertia_kgm2 / n**2
    w_bw = 2 * np.pi * model.rig.servo.speed_loop_bandwidth_hz
    roots = np.roots([j, kp, ki])
    np.testing.assert_allclose(roots, [-w_bw / 2, -w_bw / 2], rtol=1e-6)


@pytest.mark.parametrize("bandwidth_hz", [25.0, 50.0, 100.0])
def test_small_step_response_matches_the_configured_bandwidth(bandwidth_hz: float) -> None:
    """For the double pole p = ω_bw/2 with the zero at p/2 the unit step is
    y = 1 − e^(−pt)(1 − pt): 63.2 % at pt = 0.4329, i.e. t63 = 0.866/ω_bw (2.76 ms at
    50 Hz; at t = 1/ω_bw it reads 69.7 %, not 63 %, because of the PI zero), overshoot
    e^(−2) = 13.5 % at t = 4/ω_bw. The plant is a little faster (+1.8/2.6/4.4 % at most
    at 25/50/100 Hz) because the flexible arm decouples from the drive during the rise
    (rotor only, 2.7 % less inertia) and the 4 kHz loop adds a small delay. Against the
    digital PI on the rotor alone it agrees up to the overshoot peak (t ≤ 4/ω_bw) to
    3.7e-3 / 1.0e-3 / 3.4e-4 at 25 / 50 / 100 Hz (the arm loads the drive more the closer
    the bandwidth comes to its 7 Hz mode); 5e-3 asserted."""
    model = _plant("L363", bandwidth_hz=bandwidth_hz)
    volts = 0.5
    n_ticks = 60
    out = simulate(model, np.full(n_ticks, volts))
    assert not out.torque_saturated.any()
    y = out.joint_speed_radps * _volts_per_joint_radps(model) / volts
    t = np.arange(n_ticks) * H_S
    y_cont = _continuous_step(model, t)
    assert np.max(np.abs(y - y_cont)) < 0.05
    w_bw = 2 * np.pi * bandwidth_hz
    rise = t <= 4.0 / w_bw
    np.testing.assert_allclose(y[rise], _digital_pi_on_rotor(model, n_ticks)[rise], rtol=0.0,
                               atol=5e-3)
    u63 = scipy.optimize.brentq(lambda u: math.exp(-u) * (1 - u) - math.exp(-1.0), 0.1, 1.0)
    t63_expected = 2.0 * u63 / w_bw
    k = int(np.flatnonzero(y >= 1 - math.exp(-1.0))[0])
    t63 = t[k - 1] + (1 - math.exp(-1.0) - y[k - 1]) / (y[k] - y[k - 1]) * H_S
    assert t63 == pytest.approx(t63_expected, rel=0.12)  # linear interpolation on 1 ms ticks
    assert np.max(y) == pytest.approx(1 + math.exp(-2.0), abs=0.02)


# ---------------------------------------------------------------- rest, signs, frames

def test_at_rest_every_output_is_exactly_zero_but_gravity() -> None:
    out = simulate(_plant("L500"), np.zeros(300))
    for f in dataclasses.fields(PlantOutputs):
        value = getattr(out, f.name)
        if f.name == "sensor_specific_force_mps2":
            np.testing.assert_array_equal(value[:, :2], 0.0)
            np.testing.assert_array_equal(value[:, 2], STANDARD_GRAVITY_MPS2)
        elif f.name == "torque_saturated":
            assert not value.any()
        else:
            np.testing.assert_array_equal(value, 0.0, err_msg=f.name)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_sign_conventions_and_axes_during_a_ramp(sign: float) -> None:
    """Positive command → positive speed → positive bending specific force while
    accelerating; the arm lags (deflection against the motion); y = x_s φ̇² toward the
    joint whatever the direction; z reads +1 g."""
    model = _plant("L363")
    ramp = sign * np.linspace(0.0, 8.0, 1500)
    out = simulate(model, ramp)
    moving = slice(50, None)
    assert np.all(sign * out.joint_speed_radps[moving] > 0.0)
    assert np.all(sign * out.joint_angle_rad[moving] > 0.0)
    assert np.all(sign * out.motor_torque_nm[moving] > 0.0)
    assert np.all(sign * out.gearbox_torque_nm[moving] > 0.0)
    bending = out.sensor_bending_accel_mps2
    assert np.all(sign * bending[moving] > 0.0)
    assert np.all(sign * out.sensor_deflection_m[moving] < 0.0)
    assert np.all(sign * (out.arm_root_angle_rad - out.joint_angle_rad)[moving] < 0.0)
    xs = model.modes.sensor_position_m
    np.testing.assert_array_equal(out.sensor_specific_force_mps2[:, 1],
                                  xs * out.joint_speed_radps**2)
    np.testing.assert_array_equal(out.sensor_specific_force_mps2[:, 2], STANDARD_GRAVITY_MPS2)
    np.testing.assert_allclose(bending, xs * out.joint_accel_radps2
                               + out.sensor_elastic_accel_mps2, rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize("arm_key", sorted(ARMS))
def test_the_joint_comes_to_rest_at_the_area_of_the_command(arm_key: str) -> None:
    """No friction and no load: once at rest the loop's error integral is zero, so the
    joint angle is the area of the held (staircase) command, h·Σ V_k · VCM/N. This checks
    the command scaling, gear ratio and time base end to end. Tolerance 1e-5: mode-1
    ringing left 8 s after the motion still moves the output a little (measured
    6e-8 / 4e-6 relative)."""
    rng = np.random.default_rng(7)
    command = np.concatenate([np.linspace(0.0, 8.0, 300), np.full(200, 8.0),
                              np.linspace(8.0, -3.0, 500), rng.uniform(-2.0, 2.0, 100),
                              np.zeros(8000)])
    model = _plant(arm_key)
    out = simulate(model, command)
    area_rad = H_S * float(np.sum(command)) / _volts_per_joint_radps(model)
    assert out.joint_angle_rad[-1] == pytest.approx(area_rad, rel=1e-5)


def test_tip_acceleration_does_not_jump_when_the_drive_does() -> None:
    """At a torque step the output's φ̈ jumps but the sensor, far out on a flexible arm,
    cannot: x_s φ̈ + Σ Φ_s,i η̈_i with η̈ = −Γ φ̈ vanishes for a complete modal basis
    (Σ Φ_s,i Γ_i = x_s). With 3 modes it is 0.25 % of x_s φ̈ (L363)."""
    model = _plant("L363")
    out = simulate(model, np.full(3, model.rig.output.v_max_v))
    rigid = model.modes.sensor_position_m * out.joint_accel_radps2[0]
    assert abs(out.sensor_bending_accel_mps2[0]) < 5e-3 * rigid
    assert abs(out.sensor_elastic_accel_mps2[0] + rigid) < 5e-3 * rigid


# ---------------------------------------------------------------- quasi-static limit

@pytest.mark.parametrize("arm_key", sorted(ARMS))
def test_constant_acceleration_loads_the_arm_like_the_fe_static_solution(arm_key: str) -> None:
    """A long command ramp (rate r V/s, the acceleration blended in over ~1 s so as not to
    excite mode 1) gives a constant joint acceleration a = r·VCM/N: the PI loop is of
    type 2 for a speed ramp, so the speed follows it with no steady error. Then the arm
    deflects statically under its distributed inertial load −M r a; solved here from
    the FE stiffness with the joint spring (not from the modal model):
    K u = −M r a, gearbox torque −K_m u_root = J_arm a (moment balance, exact), sensor
    deflection u_v(sensor). Tolerances: 3 kept modes miss 0.055 / 0.059 % of the root
    torque (1 mode would miss 0.9 / 1.1 %) and 1e-6 / 2e-5 of the sensor deflection
    (measured, L363 / L500; the L500 figure is mode-1 ringing not yet decayed).

    Note the joint acceleration output at the ticks is a right-hand limit: the staircase
    command steps the speed reference every tick, so φ̈(t_k+) sits ~13 % above the mean
    acceleration. The mean comes from the speed, and the state-based outputs (torque
    through the gearbox, deflection) do not have this tick ripple."""
    model = _plant(arm_key)
    modes = model.modes
    n = 12000
    t = np.arange(n) * H_S
    rate_vps = 0.75
    # A raised-cosine rise of the acceleration over (k + ½) mode-1 periods leaves no
    # mode-1 ringing on an ideal drive (its jerk's transform vanishes at ω1).
    period = 1.0 / modes.frequencies_hz[0]
    blend_s = (round(1.0 / period - 0.5) + 0.5) * period
    command = rate_vps * np.where(
        t < blend_s, 0.5 * (t - blend_s / np.pi * np.sin(np.pi * t / blend_s)), t - blend_s / 2)
    out = simulate(model, command)
    a_mean = rate_vps / _volts_per_joint_radps(model)
    k = n - 1
    assert (out.joint_speed_radps[k] - out.joint_speed_radps[k - 1]) / H_S == pytest.approx(
        a_mean, rel=1e-6)
    fe = in_plane_fe(ARMS[arm_key].geometry, n_elements=model.n_elements,
                     stiffness_scale=modes.stiffness_scale)
    stiffness = fe.with_root_spring(modes.joint_stiffness_nm_per_rad)
    u = np.linalg.solve(stiffness, -fe.mass @ fe.rigid_rotation() * a_mean)
    assert -modes.joint_stiffness_nm_per_rad * u[0] == pytest.approx(
        modes.joint_inertia_kgm2 * a_mean, rel=1e-9)  # the FE solution itself balances
    assert out.gearbox_torque_nm[k] == pytest.approx(modes.joint_inertia_kgm2 * a_mean,
                                                     rel=1e-3)
    assert out.sensor_deflection_m[k] == pytest.approx(u[fe.v_dof(fe.sensor_node)], rel=1e-4)
    # Type-2 tracking: the speed lags the held command by less than one tick of the ramp
    # (measured 0.40 a·h; a P-only loop would lag by a/ω_bw = 3.2 a·h more).
    lag = out.joint_speed_radps[k] - command[k] / _volts_per_joint_radps(model)
    assert 0.0 < -lag < a_mean * H_S
    # The tick value of φ̈ is the right-hand limit, above the mean (see the docstring).
    assert out.joint_accel_radps2[k] > 1.05 * a_mean


# ---------------------------------------------------------------- free ringing

@pytest.mark.parametrize("arm_key", sorted(ARMS))
def test_residual_ringing_has_the_mode1_damped_frequency_and_decay(arm_key: str) -> None:
    """After a trapezoid, the elastic sensor acceleration is one damped sinusoid (the
    higher modes have ζ ≥ 0.12 and are gone within 0.3 s). Its frequency is the model's
    mode-1 damped frequency ω1 √(1 − ζ1²) to < 0.25 % (measured −0.08 % / −0.07 %: the
    speed-controlled drive is not a perfectly held output) and its decay rate ζ1 ω1 from
    α, β plus the small damping the speed loop adds (measured +2.2 % / +1.8 %; < 5 %)."""
    model = _plant(arm_key)
    modes = model.modes
    w1 = float(modes.omega_rad_s[0])
    zeta1 = float(modes.damping_ratios[0])
    wd = w1 * math.sqrt(1.0 - zeta1**2)
    t = np.arange(4000) * H_S
    t_a = 0.2
    command = 3.0 * np.clip(np.minimum(t / t_a, (3 * t_a - t) / t_a), 0.0, 1.0)
    out = simulate(model, command)
    sel = t >= 3 * t_a + 0.3
    ts, ys = t[sel], out.sensor_elastic_accel_mps2[sel]

    def ringing(tt: FloatArray, a: float, b: float, sigma: float, omega: float) -> FloatArray:
        return np.exp(-sigma * (tt - 1.0)) * (a * np.cos(omega * tt) + b * np.sin(omega * tt))

    p, _ = scipy.optimize.curve_fit(ringing, ts, ys, p0=[float(np.max(np.abs(ys))), 0.0,
                                                         zeta1 * w1, wd])
    assert np.sqrt(np.mean((ys - ringing(ts, *p)) ** 2)) < 1e-6 * np.std(ys)
    assert abs(p[3] / wd - 1.0) < 2.5e-3
    assert 1.0 < p[2] / (zeta1 * w1) < 1.05
    # Zero crossings, model-free, agree with the fit.
    idx = np.flatnonzero(np.sign(ys[:-1]) != np.sign(ys[1:]))
    crossings = ts[idx] - ys[idx] * H_S / (ys[idx + 1] - ys[idx])
    assert math.pi / np.mean(np.diff(crossings)) == pytest.approx(p[3], rel=2e-4)


# ---------------------------------------------------------------- modal truncation

TRUNCATION_TRIALS = ("L363-M1-rz1-z0.1-rc0", "L363-M3-rz2-z0.7",
                     "L500-M1-rz1-z0.1-rc0", "L500-M3-rz1-z0.9")
"""Each arm's reference and its best trial of the default sweep (RMS ≈ 6.4 / 0.12 and
6.9 / 0.13 m/s²)."""


@functools.cache
def _trial_rms(trial_id: str, n_modes: int) -> float:
    trial = next(tr for tr in paper_doe(arms=[trial_id[:4]]) if tr.trial_id == trial_id)
    sweep = SweepSettings(n_modes=n_modes)
    run = run_trial(trial, plant=sweep.build_plant(paper_arm(trial.arm_key)), settings=sweep)
    assert run.residual is not None, run.rig_check
    return run.residual.rms_mps2


@pytest.mark.parametrize("trial_id", TRUNCATION_TRIALS)
def test_residual_rms_converges_with_the_number_of_modes(trial_id: str) -> None:
    """The residual is mode 1 seen through the 30 Hz filter: modes ≥ 2 (46–82 Hz, ζ ≥ 0.12)
    are filtered and damped out. Measured against n = 6: n = 1 is off by up to 1.2e-3
    (L500 best), n = 2…4 by ≤ 4e-7 on the references and ≤ 4e-5 on the best trials (the
    12-bit G-Link quantisation, LSB 0.048 m/s², makes the last digits jitter)."""
    rms = {n: _trial_rms(trial_id, n) for n in (1, 2, 3, 4, 6)}
    ref = rms[6]
    assert abs(rms[1] / ref - 1.0) < 3e-3
    for n in (2, 3, 4):
        assert abs(rms[n] / ref - 1.0) < 3e-4, (n, rms)


def test_a_plant_built_from_a_stiffness_scale_is_the_calibrated_one() -> None:
    """The calibration's own factor gives the calibrated plant's modes; the two ways of
    setting the stiffness exclude each other; coupled_mode_1 lies within 0.5 % of the
    calibration target (the drive moves it, SPEC §8)."""
    geometry, rig = ARMS["L363"].geometry, Rig()
    calibrated = PlantModel.build(geometry, rig=rig, calibrate_f1_hz=6.3)
    scale = calibrate_stiffness_scale(geometry, target_f1_hz=6.3,
                                      joint_stiffness_nm_per_rad=rig.gearbox.stiffness_nm_per_rad)
    scaled = PlantModel.build(geometry, rig=rig, stiffness_scale=scale)
    np.testing.assert_array_equal(scaled.modes.frequencies_hz, calibrated.modes.frequencies_hz)
    assert scaled.modes.stiffness_scale == scale and scaled.calibrated_to_f1_hz is None
    with pytest.raises(PlantInputError, match="not both"):
        PlantModel.build(geometry, rig=rig, calibrate_f1_hz=6.3, stiffness_scale=scale)
    f_n, zeta = coupled_mode_1(calibrated)
    assert f_n == pytest.approx(6.3, rel=0.005) and 0.0 < zeta < 0.1
