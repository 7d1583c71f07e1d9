"""myRIO command: voltage mapping, 12-bit quantisation, rig limits, a slice of the trial = its
ticks evaluated alone."""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mbc_plant.core.rig import AnalogOutput, Rig, ServoDrive
from mbc_profiles.core.command import (
    CommandBlock,
    CommandError,
    check_rig_limits,
    code_to_volts,
    command_batch,
    command_volts,
    motor_speed_radps,
    motor_speed_to_volts,
    quantise_volts,
    trial_tick_count,
    volts_to_code,
)
from mbc_profiles.core.command import _block as block_evaluated_alone
from mbc_profiles.core.profiles import (
    InfeasibleProfileError,
    ProfileDesign,
    modification_1,
    modification_2,
    trapezoid,
)
from mbc_profiles.paper_design import paper_doe
from tests.paper import ARMS

LSB_V = 20.0 / 4096.0  # 0.0048828125 V, exact in binary


def _reference(arm_key: str = "L363") -> ProfileDesign:
    arm = ARMS[arm_key]
    return modification_1(theta_m_rad=arm.theta_m_rad, t_m_s=arm.t_m_s, f1_hz=arm.design_f1_hz,
                          r_z=1.0, zeta=0.1, r_c=0.0)


# --------------------------------------------------------------------------- voltage mapping


def test_one_rad_per_s_at_the_joint_by_hand() -> None:
    # 1 rad/s × 100 = 100 rad/s at the motor = 100 · 60 / 2π = 954.9297 r/min
    # → 954.9297 / 3000 · 10 V = 3.183099 V
    assert float(motor_speed_radps(1.0)) == 100.0
    assert float(command_volts(1.0)) == pytest.approx(3.183099, rel=1e-6)
    # (3.183099 + 10) / 0.0048828125 = 2699.899 → code 2700 → −10 + 2700 · LSB = 3.18359375 V
    code, volts = quantise_volts(command_volts(1.0))
    assert int(code) == 2700 and float(volts) == 3.18359375


def test_voltage_mapping_follows_vcm_and_full_scale() -> None:
    # VCM = 4500 r/min: 954.9297 / 4500 · 10 = 2.122066 V; full scale 5 V at 3000: 1.591549 V
    assert float(command_volts(1.0, rig=Rig(servo=ServoDrive(vcm_rpm=4500.0)))) == pytest.approx(
        2.122066, rel=1e-6)
    assert float(motor_speed_to_volts(100.0, servo=ServoDrive(vc_full_scale_v=5.0))) == (
        pytest.approx(1.591549, rel=1e-6))
    # linear and odd in ω
    w = np.array([-2.0, -0.5, 0.0, 0.5, 2.0])
    np.testing.assert_allclose(command_volts(w), 3.183098861837907 * w, rtol=1e-15)


def test_quantisation_codes_clamp_and_lsb() -> None:
    out = AnalogOutput()
    assert out.lsb_v == LSB_V and out.v_max_v == 9.9951171875
    v = [-12.0, -10.0, -10.0 + LSB_V, 0.0, 9.9951171875, 9.998, 10.0, 11.3]
    codes, volts = quantise_volts(v)
    np.testing.assert_array_equal(codes, [0, 0, 1, 2048, 4095, 4095, 4095, 4095])
    np.testing.assert_array_equal(volts, [-10.0, -10.0, -10.0 + LSB_V, 0.0, 9.9951171875,
                                          9.9951171875, 9.9951171875, 9.9951171875])
    assert codes.dtype == np.int64
    # ties go to the even code: +½ LSB → 2048.5 → 2048; +1½ LSB → 2049.5 → 2050;
    # −½ LSB → 2047.5 → 2048; a hair above ½ LSB → 2049
    np.testing.assert_array_equal(
        volts_to_code([0.5 * LSB_V, 1.5 * LSB_V, -0.5 * LSB_V, 0.5 * LSB_V * (1 + 1e-9)]),
        [2048, 2050, 2048, 2049])
    # other word lengths: 8 bits, LSB = 20 / 256 = 0.078125 V; 1 V → 140.8 → 141 → 1.015625 V
    code8, volts8 = quantise_volts(1.0, output=AnalogOutput(bits=8))
    assert int(code8) == 141 and float(volts8) == 1.015625
    with pytest.raises(CommandError, match="finite"):
        volts_to_code([0.0, math.nan])
    with pytest.raises(CommandError, match="range"):
        code_to_volts(np.array([4096]))
    with pytest.raises(CommandError, match="integer"):
        code_to_volts(np.array([1.0]))


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-10.0, max_value=9.9951171875))
def test_quantisation_error_is_at_most_half_an_lsb(v: float) -> None:
    code, written = quantise_volts(v)
    assert abs(float(written) - v) <= 0.5 * LSB_V
    assert 0 <= int(code) <= 4095
    again_code, again_volts = quantise_volts(written)  # idempotent on output voltages
    assert int(again_code) == int(code) and float(again_volts) == float(written)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(min_value=-15.0, max_value=15.0), min_size=2, max_size=50))
def test_quantisation_is_monotone(values: list[float]) -> None:
    v = np.sort(np.array(values))
    codes = volts_to_code(v)
    assert np.all(np.diff(codes) >= 0)


# --------------------------------------------------------------------------- rig limits


def test_reference_trial_figures_by_hand() -> None:
    # ω_max = 2.094395 rad/s → 209.4395 rad/s motor = 2000 r/min → 2000/3000 · 10 = 6.666667 V
    # |α|_pk = 28.50354 rad/s²; J_load = 0.015 kg·m²:
    # motor torque = (0.26e-4 · 100 + 0.015 / 100) · 28.50354 = 0.00275 · 28.50354 = 0.07838474 N·m
    # gearbox torque = 0.015 · 28.50354 = 0.4275531 N·m
    check = check_rig_limits(_reference(), j_load_kgm2=0.015)
    assert check.feasible and check.feasibility.reason == ""
    assert check.peak_command_v == pytest.approx(6.666667, rel=1e-6)
    assert check.peak_motor_speed_rpm == pytest.approx(2000.0, rel=1e-12)
    assert check.peak_abs_alpha_radps2 == pytest.approx(28.50354, rel=1e-6)
    assert check.peak_motor_torque_nm == pytest.approx(0.07838474, rel=1e-6)
    assert check.peak_gearbox_torque_nm == pytest.approx(0.4275531, rel=1e-6)


def test_command_beyond_output_range_is_infeasible_with_the_figure() -> None:
    # θ_m = 3.55, t_a = t_d = 0.5, t_c = 0.5: ω_max = 3.55 rad/s → 3.55 · 3.183099 = 11.3 V
    d = trapezoid(theta_m_rad=3.55, t_a_s=0.5, t_c_s=0.5, t_d_s=0.5)
    check = check_rig_limits(d, j_load_kgm2=0.015)
    assert not check.feasible
    assert check.feasibility.reasons == (
        "peak command 11.3 V exceeds +9.995 V (the myRIO output range); "
        "lengthen t_m or raise VCM",)
    neg = check_rig_limits(trapezoid(theta_m_rad=-3.55, t_a_s=0.5, t_c_s=0.5, t_d_s=0.5),
                           j_load_kgm2=0.015)
    assert neg.feasibility.reason.startswith("peak command -11.3 V is below -10 V")
    # 3.14 rad/s → 9.994931 V: inside (+9.995 V is the top code); 3.1401 rad/s → 9.995249 V: out
    assert check_rig_limits(trapezoid(theta_m_rad=3.14, t_a_s=0.5, t_c_s=0.5, t_d_s=0.5),
                            j_load_kgm2=0.015).feasible
    assert not check_rig_limits(trapezoid(theta_m_rad=3.1401, t_a_s=0.5, t_c_s=0.5, t_d_s=0.5),
                                j_load_kgm2=0.015).feasible


def test_servo_full_scale_below_output_range_binds() -> None:
    # VC full scale 5 V: 1.591549 V per rad/s; ω_max = 3.3 → 5.252 V > +5 V
    rig = Rig(servo=ServoDrive(vc_full_scale_v=5.0))
    d = trapezoid(theta_m_rad=3.3, t_a_s=0.5, t_c_s=0.5, t_d_s=0.5)
    check = check_rig_limits(d, j_load_kgm2=0.015, rig=rig)
    assert check.feasibility.reason.startswith(
        "peak command 5.252 V exceeds +5 V (the servo full scale VC (= VCM))")


def test_motor_torque_limit() -> None:
    # θ_m = 0.1, t_a = t_d = 1 ms, t_c = 0.1 s: ω_max = 0.1 / 0.101 = 0.990099 rad/s,
    # |α| = 990.099 rad/s²; motor = (0.0026 + 0.015/100) · 990.099 = 2.722772 N·m > 1.9 N·m;
    # gearbox = 0.015 · 990.099 = 14.85 N·m < 108 N·m
    d = trapezoid(theta_m_rad=0.1, t_a_s=0.001, t_c_s=0.1, t_d_s=0.001)
    check = check_rig_limits(d, j_load_kgm2=0.015)
    assert check.peak_motor_torque_nm == pytest.approx(2.722772, rel=1e-6)
    assert check.feasibility.reasons == (
        "peak motor torque 2.723 N·m exceeds the motor's 1.9 N·m ((J_rotor N + J_load / N) |α| "
        "with |α| = 990.1 rad/s²); lengthen t_a / t_d",)
    # with 3 ms ramps: |α| = 0.1 / 0.103 / 0.003 = 323.6 rad/s² → 0.89 N·m: fine
    assert check_rig_limits(trapezoid(theta_m_rad=0.1, t_a_s=0.003, t_c_s=0.1, t_d_s=0.003),
                            j_load_kgm2=0.015).feasible


def test_gearbox_torque_limit_and_dynamic_factor() -> None:
    # θ_m = 1, t_a = t_d = 10 ms, t_c = 0.99 s: ω_max = 1 rad/s, |α| = 100 rad/s²
    # J_load = 1.2: gearbox = 120 N·m > 108; motor = (0.0026 + 0.012) · 100 = 1.46 N·m < 1.9
    d = trapezoid(theta_m_rad=1.0, t_a_s=0.01, t_c_s=0.99, t_d_s=0.01)
    check = check_rig_limits(d, j_load_kgm2=1.2)
    assert check.peak_motor_torque_nm == pytest.approx(1.46, rel=1e-12)
    assert check.feasibility.reasons == (
        "peak gearbox output torque 120 N·m exceeds the gearbox's 108 N·m (J_load |α| with "
        "|α| = 100 rad/s²); lengthen t_a / t_d",)
    assert check_rig_limits(d, j_load_kgm2=1.0).feasible  # 100 N·m
    doubled = check_rig_limits(d, j_load_kgm2=0.6, dynamic_load_factor=2.0)
    assert doubled.peak_gearbox_torque_nm == pytest.approx(120.0, rel=1e-12)
    assert not doubled.feasible and doubled.j_load_kgm2 == 0.6


def test_motor_speed_limit_is_checked_too() -> None:
    # VCM ≤ max speed is enforced by ServoDrive, so with a valid drive the voltage limit binds
    # first; force a drive whose max speed is below VCM to exercise the speed check on its own.
    servo = ServoDrive()
    object.__setattr__(servo, "max_speed_rpm", 1500.0)
    check = check_rig_limits(_reference(), j_load_kgm2=0.015, rig=Rig(servo=servo))
    assert check.feasibility.reasons == (
        "peak motor speed 2000 r/min exceeds the motor's 1500 r/min",)


def test_rig_check_keeps_duration_reasons_and_validates_arguments() -> None:
    bad = modification_2(theta_m_rad=1.3, t_m_s=1.5, f1_hz=4.173, r_n=8.0)
    check = check_rig_limits(bad, j_load_kgm2=0.015)
    assert check.feasibility == bad.feasibility and math.isnan(check.peak_command_v)
    with pytest.raises(CommandError, match="j_load_kgm2"):
        check_rig_limits(_reference(), j_load_kgm2=-1.0)
    with pytest.raises(CommandError, match="dynamic_load_factor"):
        check_rig_limits(_reference(), j_load_kgm2=0.0, dynamic_load_factor=0.5)


# --------------------------------------------------------------------------- the trial's command


def test_batch_trial_ticks_and_zero_order_hold() -> None:
    d = _reference()
    batch = command_batch(d)
    # round((1 + 3) · 1000) + 1 = 4001 ticks (the last at t_m + t_r = 4 s), t_k = k / 1000
    assert len(batch) == 4001 == trial_tick_count(t_m_s=1.0, t_r_s=3.0, control_rate_hz=1000.0)
    np.testing.assert_array_equal(batch.tick, np.arange(4001))
    assert batch.t_s[-1] == 4.0
    assert batch.t_s[1234] == 1.234 and batch.t_s[-2] == 3.999
    # every tick time is the double nearest to k / f_c (k · 0.001 misses 564 of these)
    assert all(t == float(Fraction(k, 1000)) for k, t in enumerate(batch.t_s.tolist()))
    # the command of tick k is the quantised voltage of ω(t_k)
    codes, volts = quantise_volts(command_volts(d.omega_radps(batch.t_s)))
    np.testing.assert_array_equal(batch.dac_code, codes)
    np.testing.assert_array_equal(batch.volts_v, volts)
    np.testing.assert_array_equal(batch.omega_radps, d.omega_radps(batch.t_s))
    np.testing.assert_array_equal(batch.theta_rad, d.theta_rad(batch.t_s))
    # rest after t_m: code 2048 = 0 V exactly, θ = θ_m exactly; at rest before the ramp starts
    assert np.all(batch.dac_code[1000:] == 2048) and np.all(batch.volts_v[1000:] == 0.0)
    assert np.all(batch.theta_rad[1000:] == d.theta_m_rad)
    assert batch.dac_code[0] == 2048
    # peak: ω_max at t = t_a = 0.9265 s → tick 926 is on the ramp, just below
    assert int(np.argmax(batch.volts_v)) == 926
    assert batch.volts_v.max() == pytest.approx(6.666667, abs=0.5 * LSB_V + 0.01)


def test_l500_tick_count_and_control_rate() -> None:
    assert len(command_batch(_reference("L500"))) == 4501  # (1.5 + 3) · 1000 + 1
    slow = Rig(control_rate_hz=500.0)
    b = command_batch(_reference(), rig=slow, t_r_s=0.5)
    assert len(b) == 751 and b.t_s[1] == 0.002  # (1 + 0.5) · 500 + 1


_DEFAULT_FEASIBLE = [t for t in paper_doe() if t.profile.feasible]


@pytest.mark.parametrize("family", sorted({t.family for t in _DEFAULT_FEASIBLE}))
def test_a_slice_of_the_trial_is_bit_for_bit_the_block_evaluated_alone(family: str) -> None:
    """The server publishes slices of the trial evaluated once; it evaluated each block on
    its own before (and the bags hold those values): the same bits for every trial of each
    family of the default design, in blocks of random sizes (numpy's SIMD loops and their
    scalar tails must agree wherever a block starts)."""
    rng = np.random.default_rng(sum(map(ord, family)))
    rig = Rig()
    for trial in (t for t in _DEFAULT_FEASIBLE if t.family == family):
        whole = command_batch(trial.profile, rig=rig)
        k0 = 0
        while k0 < len(whole):
            k1 = min(len(whole), k0 + int(rng.integers(1, 400)))
            alone = block_evaluated_alone(trial.profile, rig, k0, k1)
            for f in dataclasses.fields(CommandBlock):
                x, y = getattr(whole, f.name)[k0:k1], getattr(alone, f.name)
                assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), (trial.trial_id,
                                                                           f.name, k0)
            k0 = k1


def test_bad_arguments() -> None:
    with pytest.raises(CommandError, match="t_r_s"):
        command_batch(_reference(), t_r_s=-0.1)
    with pytest.raises(InfeasibleProfileError):
        command_batch(modification_2(theta_m_rad=1.3, t_m_s=1.5, f1_hz=4.173, r_n=8.0))
