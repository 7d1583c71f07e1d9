"""The RUCKIG family (mbc_profiles.core.ruckig_profile): ruckig's jerk-limited move of the
task's t_m — area, rest, limits, ruckig's own evaluation, the S-curve it equals, and the
reason when the limits cannot make t_m."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ruckig import InputParameter, Ruckig, Trajectory
from scipy import integrate

from mbc_profiles.core.families import MoveTask, build_profile, parse_trial_id, trial_id
from mbc_profiles.core.ruckig_profile import (
    JerkLimits,
    RuckigProfile,
    RuckigProfileError,
    ruckig_profile,
    time_optimal_duration_s,
)
from mbc_profiles.core.smooth_profiles import s_curve

TAG = "RUCKIG"

thetas = st.floats(0.1, 3.0).flatmap(lambda x: st.sampled_from([x, -x]))
durations = st.floats(0.3, 3.0)
# Ratios no lower than (1.5, 8, 100), whose fastest move takes 0.959 t_m: always feasible.
speed_ratios, accel_ratios, jerk_ratios = st.floats(1.5, 4.0), st.floats(8.0, 30.0), \
    st.floats(100.0, 2000.0)


def _params(v: float, a: float, j: float) -> dict[str, float]:
    return {"speed_ratio": v, "accel_ratio": a, "jerk_ratio": j}


def _build(theta_m: float, t_m: float, v: float, a: float, j: float) -> RuckigProfile:
    profile = build_profile(TAG, _params(v, a, j), MoveTask(theta_m_rad=theta_m, t_m_s=t_m,
                                                            design_f1_hz=None))
    assert isinstance(profile, RuckigProfile), profile.feasibility.reason
    return profile


def _area(profile: RuckigProfile) -> float:
    """∫ω over each phase by 8-point Gauss–Legendre: exact for the quadratic pieces."""
    knots = np.concatenate([[0.0], np.cumsum(profile.durations_s)])
    return math.fsum(integrate.fixed_quad(profile.omega_radps, lo, hi, n=8)[0]
                     for lo, hi in itertools.pairwise(knots) if hi > lo)


@settings(max_examples=40, deadline=None)
@given(theta_m=thetas, t_m=durations, v=speed_ratios, a=accel_ratios, j=jerk_ratios)
def test_the_move_has_area_theta_m_rests_outside_and_keeps_its_limits(
        theta_m: float, t_m: float, v: float, a: float, j: float) -> None:
    profile = _build(theta_m, t_m, v, a, j)
    assert sum(profile.durations_s) == pytest.approx(t_m, rel=1e-9)
    assert _area(profile) == pytest.approx(theta_m, rel=1e-9)
    edges = np.array([-np.inf, -1.0, 0.0, t_m, t_m + 1.0, np.inf])
    assert profile.theta_rad(edges) == pytest.approx([0, 0, 0, theta_m, theta_m, theta_m],
                                                     rel=1e-9, abs=1e-12)
    assert np.all(profile.omega_radps(edges) == 0.0)
    assert np.all(profile.alpha_radps2(edges) == 0.0)
    assert abs(profile.omega_radps(np.array([1e-9 * t_m, t_m * (1 - 1e-9)]))).max() < 1e-6
    scale = abs(theta_m)
    t = np.linspace(0.0, t_m, 4001)
    omega, alpha = profile.omega_radps(t), profile.alpha_radps2(t)
    assert np.abs(omega).max() <= v * scale / t_m * (1 + 1e-9)
    assert np.abs(alpha).max() <= a * scale / t_m**2 * (1 + 1e-9)
    assert np.abs(profile.jerk_radps3(t)).max() <= j * scale / t_m**3 * (1 + 1e-9)
    assert np.abs(omega).max() <= abs(profile.omega_max_radps) * (1 + 1e-12)
    assert np.abs(omega).max() == pytest.approx(abs(profile.omega_max_radps), rel=1e-4)
    assert math.copysign(1.0, profile.omega_max_radps) == math.copysign(1.0, theta_m)
    assert np.abs(alpha).max() <= profile.peak_abs_alpha_radps2 * (1 + 1e-12)
    assert np.abs(alpha).max() == pytest.approx(profile.peak_abs_alpha_radps2, rel=1e-2)


@settings(max_examples=20, deadline=None)
@given(theta_m=thetas, t_m=durations, v=speed_ratios, a=accel_ratios, j=jerk_ratios,
       fractions=st.lists(st.floats(0.0, 1.0), min_size=16, max_size=16))
def test_the_move_is_ruckigs_own_trajectory_at_any_time(
        theta_m: float, t_m: float, v: float, a: float, j: float,
        fractions: list[float]) -> None:
    profile = _build(theta_m, t_m, v, a, j)
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [theta_m], [0.0], [0.0]
    scale = abs(theta_m)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v * scale / t_m], \
        [a * scale / t_m**2], [j * scale / t_m**3]
    inp.minimum_duration = t_m
    trajectory = Trajectory(1)
    Ruckig(1).calculate(inp, trajectory)
    times = np.array(fractions) * t_m * (1 - 1e-12)
    reference = np.array([[s[0] for s in trajectory.at_time(float(t))] for t in times])
    assert profile.theta_rad(times) == pytest.approx(reference[:, 0], rel=1e-9, abs=1e-12)
    assert profile.omega_radps(times) == pytest.approx(reference[:, 1], rel=1e-9, abs=1e-9)
    assert profile.alpha_radps2(times) == pytest.approx(reference[:, 2], rel=1e-9, abs=1e-7)


@settings(max_examples=30, deadline=None)
@given(theta_m=st.floats(0.1, 3.0), omega=st.floats(0.2, 5.0), t_j=st.floats(0.02, 0.3),
       ramp_over_jerk=st.floats(1.0, 4.0), cruise=st.floats(0.01, 1.0))
def test_with_every_limit_reached_it_is_the_seven_segment_s_curve(
        theta_m: float, omega: float, t_j: float, ramp_over_jerk: float, cruise: float) -> None:
    # The time-optimal 7-segment move: jerk time t_j = a/j, base ramps v/a, cruise the rest;
    # its duration θ_m/v + v/a + a/j is the task's t_m, so RUCKIG's limits are reached.
    t_ramp = ramp_over_jerk * t_j
    theta_m = omega * (t_ramp + t_j + cruise)  # reach v, cruise for `cruise`, stop
    accel, jerk = omega / t_ramp, omega / t_ramp / t_j
    t_m = theta_m / omega + t_ramp + t_j
    t_base = t_m - t_j
    expected = s_curve(theta_m_rad=theta_m, t_m_s=t_m, t_j_s=t_j, accel_fraction=0.5,
                       cruise_fraction=(t_base - 2 * t_ramp) / t_base)
    profile = _build(theta_m, t_m, omega * t_m / theta_m, accel * t_m**2 / theta_m,
                     jerk * t_m**3 / theta_m)
    times = np.linspace(-0.1, t_m + 0.1, 513)
    assert profile.theta_rad(times) == pytest.approx(expected.theta_rad(times), rel=1e-9,
                                                     abs=1e-9 * theta_m)
    assert profile.omega_radps(times) == pytest.approx(expected.omega_radps(times), rel=1e-8,
                                                       abs=1e-8 * omega)
    assert profile.omega_max_radps == pytest.approx(omega, rel=1e-9)
    assert profile.peak_abs_alpha_radps2 == pytest.approx(accel, rel=1e-9)


def test_limits_too_low_for_t_m_are_infeasible_naming_the_reached_limits() -> None:
    # θ_m = 1, t_m = 1, limits (1.5, 6, 60): fastest θ/v + v/a + a/j = 2/3 + 1/4 + 1/10 s.
    task = MoveTask(theta_m_rad=1.0, t_m_s=1.0, design_f1_hz=None)
    profile = build_profile(TAG, _params(1.5, 6.0, 60.0), task)
    assert not profile.feasible
    reason = profile.feasibility.reason
    assert "1.01667 s, more than t_m = 1 s" in reason
    assert "speed_ratio 1.5" in reason
    for limit in ("speed (max_speed = 1.5", "acceleration (max_accel = 6",
                  "jerk (max_jerk = 60"):
        assert limit in reason
    # Jerk alone (limits 10, 10, 1): bang-bang jerk, T = (32 θ_m / j)^(1/3) = 3.1748 s.
    only_jerk = build_profile(TAG, _params(10.0, 10.0, 1.0), task).feasibility.reason
    assert "takes 3.1748 s" in only_jerk and "jerk (max_jerk = 1 " in only_jerk
    assert "speed" not in only_jerk.split("limit of")[1]


@settings(max_examples=20, deadline=None)
@given(theta_m=thetas, v=speed_ratios, a=accel_ratios, j=jerk_ratios,
       shorter=st.floats(0.01, 0.9))
def test_a_t_m_shorter_than_the_fastest_move_is_a_reason_never_an_error(
        theta_m: float, v: float, a: float, j: float, shorter: float) -> None:
    scale = abs(theta_m)
    limits = JerkLimits(max_speed_radps=v * scale, max_accel_radps2=a * scale,
                        max_jerk_radps3=j * scale)
    fastest = time_optimal_duration_s(theta_m, limits)  # in the units where t_m = 1 s
    t_m = shorter * fastest
    # The same limits in the task's scales of t_m: ratio · |θ_m| / t_mⁿ.
    profile = build_profile(TAG, _params(v * t_m, a * t_m**2, j * t_m**3),
                            MoveTask(theta_m_rad=theta_m, t_m_s=t_m, design_f1_hz=None))
    assert not profile.feasible
    assert "lengthen t_m" in profile.feasibility.reason
    with pytest.raises(RuckigProfileError, match="raise those or lengthen t_m"):
        ruckig_profile(theta_m_rad=theta_m, t_m_s=t_m, limits=limits)


@pytest.mark.parametrize(("params", "message"), [
    (_params(0.0, 8.0, 100.0), "speed_ratio = 0.0; give ratios > 0"),
    (_params(2.0, -1.0, 100.0), "accel_ratio = -1.0"),
])
def test_non_positive_ratios_are_infeasible_by_name(params: dict[str, float],
                                                    message: str) -> None:
    profile = build_profile(TAG, params, MoveTask(theta_m_rad=1.0, t_m_s=1.0,
                                                  design_f1_hz=None))
    assert message in profile.feasibility.reason


def test_no_move_and_bad_limits_are_refused_by_name() -> None:
    with pytest.raises(RuckigProfileError, match=r"theta_m_rad = 0\.0"):
        ruckig_profile(theta_m_rad=0.0, t_m_s=1.0, limits=JerkLimits(
            max_speed_radps=1.0, max_accel_radps2=1.0, max_jerk_radps3=1.0))
    with pytest.raises(RuckigProfileError, match="max_jerk_radps3 = inf"):
        JerkLimits(max_speed_radps=1.0, max_accel_radps2=1.0, max_jerk_radps3=math.inf)


def test_the_trial_id_names_the_three_ratios() -> None:
    params = _params(2.0, 8.0, 100.0)
    assert trial_id("L363", TAG, params) == "L363-RUCKIG-v2-a8-j100"
    assert parse_trial_id("L363-RUCKIG-v2-a8-j100") == ("L363", TAG, params)
