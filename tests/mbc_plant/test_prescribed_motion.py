"""SPEC §5 closed form: a constant deceleration −D of duration T leaves A·|2 sin(ωT/2)|.

A single undamped mode η̈ + ω²η = −Γ φ̈, driven from rest (or from any steady
speed, which is the same for the elastic part) by φ̈ = −D over [t0, t0 + T],
has η̈ = Γ D cos(ω (t − t0)) during the deceleration and, after it, a free
oscillation of amplitude Γ D |2 sin(ωT/2)|. At the sensor this is
A·|2 sin(ωT/2)| with A = Γ Φ_s D, the jump of the elastic acceleration when the
deceleration starts: r_z = 1 (T = π/ω) doubles it, r_z = 2 (T = 2π/ω) cancels it.

Checked twice: on the ideal drive (ArmModes.prescribed_motion_response, exact
ZOH), to rounding; and through the whole DrivePlant (speed command → digital PI
→ motor → gearbox → arm), where the deceleration reaches the arm through the
closed speed loop, so the r_z = 1 residual is 2A·|T_cl(jω)| (T_cl the loop's
reference-to-speed transfer function) and r_z = 2 cancels only up to the small
frequency shift of the coupled drive–arm mode.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest
import scipy.optimize
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mbc_plant.core.modal import ArmModes
from mbc_plant.core.plant import PlantModel, simulate
from mbc_plant.core.rig import ArmGeometry
from tests.paper import ARMS

FloatArray = np.ndarray

CONTROL_PERIOD_S = 1.0e-3

# Mode-1 targets whose half period is a whole number of 1 ms control ticks, so the
# full plant's r_z = 1 and r_z = 2 decelerations are exact: 73 ms (6.849 Hz, next to
# the experiment's 6.850 Hz) and 119 ms (4.202 Hz, next to 4.187 Hz).
HALF_PERIOD_TICKS = {"L363": 73, "L500": 119}


def _undamped(arm_key: str) -> ArmGeometry:
    return dataclasses.replace(ARMS[arm_key].geometry, rayleigh_alpha_per_s=0.0,
                               rayleigh_beta_s=0.0)


@functools.cache
def _undamped_plant(arm_key: str, *, whole_tick_half_period: bool) -> PlantModel:
    """Single undamped mode on the default rig, mode 1 calibrated (to a whole-tick half
    period for the full-plant tests, to the experiment otherwise)."""
    f1 = (1.0 / (2.0 * HALF_PERIOD_TICKS[arm_key] * CONTROL_PERIOD_S)
          if whole_tick_half_period else ARMS[arm_key].plant_f1_hz)
    return PlantModel.build(_undamped(arm_key), calibrate_f1_hz=f1, n_modes=1)


def _sinusoid_amplitude(t_s: FloatArray, y: FloatArray, omega_rad_s: float) -> tuple[float, float]:
    """Least-squares a·cos(ωt) + b·sin(ωt) fit: (amplitude, worst misfit)."""
    basis = np.column_stack([np.cos(omega_rad_s * t_s), np.sin(omega_rad_s * t_s)])
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return float(np.hypot(*coef)), float(np.max(np.abs(y - basis @ coef)))


def _damped_sinusoid(t_s: FloatArray, y: FloatArray, *, omega0_rad_s: float,
                     t_ref_s: float) -> tuple[float, float, float, float]:
    """Fit exp(−σ (t − t_ref))·(a cos ωt + b sin ωt): (amplitude at t_ref, σ, ω, rms misfit)."""
    def model(t: FloatArray, a: float, b: float, sigma: float, omega: float) -> FloatArray:
        return np.exp(-sigma * (t - t_ref_s)) * (a * np.cos(omega * t) + b * np.sin(omega * t))

    amp0 = float(np.max(np.abs(y)))
    p, _ = scipy.optimize.curve_fit(model, t_s, y, p0=[amp0, 0.0, 0.0, omega0_rad_s])
    misfit = float(np.sqrt(np.mean((y - model(t_s, *p)) ** 2)))
    return float(np.hypot(p[0], p[1])), float(p[2]), float(p[3]), misfit


def _ideal_residual(modes: ArmModes, *, r_z: float, decel_radps2: float, steps: int
                    ) -> tuple[float, float, FloatArray, FloatArray, float]:
    """Run the ideal drive: rest, decel of T = r_z π/ω in `steps` ZOH steps, 2+ periods free.

    Returns (A, fitted residual amplitude, elastic accel, time, dt)."""
    omega = float(modes.omega_rad_s[0])
    t_decel = r_z * math.pi / omega
    dt = t_decel / steps
    pre = 5
    post = math.ceil(2.5 * 2.0 * math.pi / omega / dt)
    accel = np.concatenate([np.zeros(pre), np.full(steps, -decel_radps2), np.zeros(post)])
    total, elastic = modes.prescribed_motion_response(accel, dt_s=dt)
    np.testing.assert_array_equal(total, modes.sensor_position_m * accel + elastic)
    t = np.arange(accel.size) * dt
    jump = float(modes.participation[0] * modes.sensor_shape[0] * decel_radps2)
    after = slice(pre + steps, None)
    amp, misfit = _sinusoid_amplitude(t[after], elastic[after], omega)
    assert misfit < 1e-9 * jump, "after the pulse the undamped mode must be one pure sinusoid"
    return jump, amp, elastic, t, dt


@pytest.mark.parametrize("arm_key", sorted(ARMS))
@pytest.mark.parametrize(("r_z", "factor"), [(1.0, 2.0), (2.0, 0.0), (3.0, 2.0), (4.0, 0.0),
                                             (0.5, math.sqrt(2.0)), (1.5, math.sqrt(2.0))])
def test_ideal_drive_residual_is_a_times_2_sin_half_omega_t(arm_key: str, r_z: float,
                                                            factor: float) -> None:
    modes = _undamped_plant(arm_key, whole_tick_half_period=False).modes
    assert modes.n_modes == 1 and modes.damping_ratios[0] == 0.0
    decel = 12.5
    jump, amp, elastic, t, _ = _ideal_residual(modes, r_z=r_z, decel_radps2=decel, steps=64)
    assert jump > 0.0  # a deceleration throws the arm forward: positive elastic jump
    # Before the deceleration nothing moves; at its first step the jump is exactly A.
    np.testing.assert_array_equal(elastic[:5], 0.0)
    assert elastic[5] == pytest.approx(jump, rel=1e-12)
    # During it η̈ = Γ D cos(ω (t − t0)).
    during = slice(5, 5 + 64)
    np.testing.assert_allclose(elastic[during],
                               jump * np.cos(modes.omega_rad_s[0] * (t[during] - t[5])),
                               rtol=0.0, atol=1e-9 * jump)
    assert amp == pytest.approx(factor * jump, abs=1e-9 * jump)


@settings(max_examples=25, deadline=None)
@given(r_z=st.floats(min_value=0.05, max_value=5.0),
       steps=st.integers(min_value=3, max_value=150),
       decel=st.floats(min_value=0.01, max_value=500.0),
       arm_key=st.sampled_from(sorted(ARMS)))
def test_ideal_drive_residual_matches_closed_form_for_any_duration(
        r_z: float, steps: int, decel: float, arm_key: str) -> None:
    # The residual is read by fitting a·cos ωt + b·sin ωt to samples dt = (r_z / steps) half
    # periods apart; at r_z / steps = 1 every sample falls on a peak of cos, the sin column
    # vanishes and b is not identified (r_z = 5, steps = 5 read 0.6544 for 0.6539). The
    # closed form holds for any blocking; the fit needs ≥ 8 samples a period to read it.
    assume(steps >= 4.0 * r_z)
    modes = _undamped_plant(arm_key, whole_tick_half_period=False).modes
    jump, amp, _, _, _ = _ideal_residual(modes, r_z=r_z, decel_radps2=decel, steps=steps)
    expected = jump * abs(2.0 * math.sin(r_z * math.pi / 2.0))  # ωT/2 = r_z π / 2
    assert amp == pytest.approx(expected, abs=1e-9 * jump)


def _full_plant_decel(model: PlantModel, *, ticks: int, v0_v: float, lead_ticks: int = 50,
                      tail_ticks: int = 2500) -> tuple[FloatArray, FloatArray, float, int]:
    """Joint decelerated by a linear command ramp 0 → −v0 over `ticks`, from rest.

    The plant is linear (no saturation here), so the elastic response equals that of
    a deceleration from +v0 to standstill (see the superposition test).
    Returns (time, elastic accel, A, index of the last decel tick)."""
    command = np.concatenate([np.zeros(lead_ticks), -v0_v * np.arange(1, ticks + 1) / ticks,
                              np.full(tail_ticks, -v0_v)])
    out = simulate(model, command)
    assert not out.torque_saturated.any()
    servo = model.rig.servo
    decel = v0_v * servo.rad_per_s_per_volt / model.rig.gearbox.ratio / (ticks * CONTROL_PERIOD_S)
    jump = float(model.modes.participation[0] * model.modes.sensor_shape[0] * decel)
    t = np.arange(command.size) * CONTROL_PERIOD_S
    return t, out.sensor_elastic_accel_mps2, jump, lead_ticks + ticks


def _closed_loop_gain(model: PlantModel, omega_rad_s: float) -> float:
    """|T_cl(jω)| of the PI speed loop on the rigid load it is tuned for (continuous time):
    T_cl = (K_p s + K_i) / (J s² + K_p s + K_i), J = J_rotor + J_arm / N²."""
    kp, ki = model.speed_loop_gains
    n = model.rig.gearbox.ratio
    j_motor = model.rig.servo.rotor_inertia_kgm2 + model.modes.joint_inertia_kgm2 / n**2
    s = 1j * omega_rad_s
    return float(abs((kp * s + ki) / (j_motor * s * s + kp * s + ki)))


@pytest.mark.parametrize("arm_key", sorted(ARMS))
def test_full_plant_rz2_cancels_and_rz1_doubles_through_the_speed_loop(arm_key: str) -> None:
    """Through the real drive chain. Expected, and why:

    * the residual of a linear mode is proportional to the Fourier transform of the joint
      acceleration at ω; the commanded (staircase) pulse reaches the joint through the
      closed speed loop, which multiplies that transform by T_cl(jω). With the default
      tuning (50 Hz, PI zero at 12.5 Hz: a double closed-loop pole at −ω_bw/2 and a zero
      at −ω_bw/4) |T_cl| = 1.061 at 6.85 Hz and 1.026 at 4.2 Hz, so r_z = 1 leaves
      2A·|T_cl| (6 % / 2.6 % above the ideal drive's 2A), measured 0.3 % below it;
      the 1 kHz staircase itself changes the transform by (ωh)²/24 < 1e-4;
    * r_z = 2 would cancel exactly if the arm's mode stayed at ω1 (output held); on the
      speed-controlled drive the coupled mode sits 0.07–0.08 % lower, so the design is off
      by that much and |sin(π ω'/ω)| ≈ 0.22–0.25 % remains (measured 0.24–0.29 %); < 1 %
      asserted (the brief's 5 % is far looser than the physics needs).
    """
    model = _undamped_plant(arm_key, whole_tick_half_period=True)
    omega = float(model.modes.omega_rad_s[0])
    half = HALF_PERIOD_TICKS[arm_key]
    assert math.pi / omega == pytest.approx(half * CONTROL_PERIOD_S, rel=1e-9)
    amplitude = {}
    for r_z in (1, 2):
        t, elastic, jump, end = _full_plant_decel(model, ticks=r_z * half, v0_v=5.0)
        start = end + 100  # the loop's own transients (poles near −140 and −190 s⁻¹) are gone
        amp_ref, sigma, omega_fit, misfit = _damped_sinusoid(
            t[start:], elastic[start:], omega0_rad_s=omega, t_ref_s=t[end])
        assert misfit < 1e-6 * jump
        # The drive adds a little damping to the undamped arm (collocated speed feedback)
        # and lowers the coupled frequency slightly.
        assert 0.0 < sigma < 0.05
        assert abs(omega_fit / omega - 1.0) < 2e-3
        amplitude[r_z] = amp_ref / jump
    gain = _closed_loop_gain(model, omega)
    assert 1.0 < gain < 1.08
    assert amplitude[1] == pytest.approx(2.0 * gain, rel=0.01)
    assert amplitude[2] / amplitude[1] < 0.01


def test_deceleration_from_steady_speed_equals_the_one_from_rest() -> None:
    """Superposition: (ramp up, hold, ramp down) − (ramp up, hold) is the from-rest
    deceleration response, shifted: the steady speed does not change the elastic part."""
    model = _undamped_plant("L363", whole_tick_half_period=True)
    half = HALF_PERIOD_TICKS["L363"]
    v0 = 5.0
    up = v0 * np.arange(1, 401) / 400
    hold = np.full(600, v0)
    down = v0 - v0 * np.arange(1, half + 1) / half
    tail = 1500
    moving = simulate(model, np.concatenate([up, hold, np.full(half + tail, v0)]))
    stopping = simulate(model, np.concatenate([up, hold, down, np.zeros(tail)]))
    from_rest = simulate(model, np.concatenate(
        [np.zeros(1000), -v0 * np.arange(1, half + 1) / half, np.full(tail, -v0)]))
    np.testing.assert_array_equal(stopping.sensor_elastic_accel_mps2[:1000],
                                  moving.sensor_elastic_accel_mps2[:1000])
    diff = stopping.sensor_elastic_accel_mps2 - moving.sensor_elastic_accel_mps2
    scale = float(np.max(np.abs(from_rest.sensor_elastic_accel_mps2)))
    np.testing.assert_allclose(diff, from_rest.sensor_elastic_accel_mps2, rtol=0.0,
                               atol=1e-9 * scale)
