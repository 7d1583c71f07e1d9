"""Trajectories of one's own (mbc_profiles.core.trajectory): the controller's interpolation, the
command's area (exact cell averages), the checks and their reasons."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from mbc_plant.core.rig import Rig
from mbc_profiles.core.command import check_rig_limits, command_batch
from mbc_profiles.core.profiles import modification_3
from mbc_profiles.core.trajectory import (
    THETA_TOL_RAD,
    SampleKind,
    TrajectoryError,
    TrajectorySamples,
    angle_interpolant,
    position_samples,
    speed_samples,
    trajectory_profile,
)

F_C = 1000.0
THETA_M = math.pi / 3
M3 = modification_3(theta_m_rad=THETA_M, t_m_s=1.0, f1_hz=6.839, r_z=1.0, zeta=0.1)


def _controller_cubic(p0: float, v0: float, p1: float, v1: float, T: float,
                      s: np.ndarray) -> np.ndarray:
    """joint_trajectory_controller's cubic segment (trajectory.cpp), transcribed."""
    c2 = (-3.0 * p0 + 3.0 * p1 - 2.0 * v0 * T - v1 * T) / T**2
    c3 = (2.0 * p0 - 2.0 * p1 + v0 * T + v1 * T) / T**3
    return p0 + v0 * s + c2 * s**2 + c3 * s**3


def _controller_quintic(p0: float, v0: float, a0: float, p1: float, v1: float, a1: float,
                        T: float, s: np.ndarray) -> np.ndarray:
    """joint_trajectory_controller's quintic segment (trajectory.cpp), transcribed."""
    c3 = (-20 * p0 + 20 * p1 - 3 * a0 * T**2 + a1 * T**2 - 12 * v0 * T - 8 * v1 * T) / (2 * T**3)
    c4 = (30 * p0 - 30 * p1 + 3 * a0 * T**2 - 2 * a1 * T**2 + 16 * v0 * T + 14 * v1 * T) / (
        2 * T**4)
    c5 = (-12 * p0 + 12 * p1 - a0 * T**2 + a1 * T**2 - 6 * v0 * T - 6 * v1 * T) / (2 * T**5)
    return p0 + v0 * s + 0.5 * a0 * s**2 + c3 * s**3 + c4 * s**4 + c5 * s**5


def test_interpolation_is_the_controllers_linear_cubic_and_quintic() -> None:
    t = np.array([0.0, 0.3, 0.7, 1.1])
    p = np.array([0.2, 0.5, 0.4, 1.0])
    v = np.array([0.0, 1.5, -0.5, 0.0])
    a = np.array([0.0, -3.0, 4.0, 0.0])
    lin = angle_interpolant(position_samples(t, p))
    cub = angle_interpolant(position_samples(t, p, velocities=v))
    qui = angle_interpolant(position_samples(t, p, velocities=v, accelerations=a))
    for i in range(3):
        T = t[i + 1] - t[i]
        s = np.linspace(0.0, T, 17)
        x = t[i] + s
        np.testing.assert_allclose(lin(x) + p[0], p[i] + (p[i + 1] - p[i]) / T * s,
                                   rtol=0, atol=1e-13)
        np.testing.assert_allclose(cub(x) + p[0], _controller_cubic(
            p[i], v[i], p[i + 1], v[i + 1], T, s), rtol=0, atol=1e-12)
        np.testing.assert_allclose(qui(x) + p[0], _controller_quintic(
            p[i], v[i], a[i], p[i + 1], v[i + 1], a[i + 1], T, s), rtol=0, atol=1e-12)


def _smooth_samples(data: st.DataObject) -> TrajectorySamples:
    """Random smooth moves from rest to rest: quintic, cubic or speed samples."""
    n = data.draw(st.integers(3, 12))
    steps = data.draw(st.lists(st.floats(0.01, 0.4), min_size=n - 1, max_size=n - 1))
    t = np.concatenate(([0.0], np.cumsum(steps)))
    p = np.concatenate(([0.0], np.cumsum(data.draw(st.lists(
        st.floats(-1.0, 1.0), min_size=n - 1, max_size=n - 1)))))
    v = np.array(data.draw(st.lists(st.floats(-3.0, 3.0), min_size=n, max_size=n)))
    v[0] = v[-1] = 0.0
    kind = data.draw(st.sampled_from(list(SampleKind)))
    if kind is SampleKind.SPEEDS:
        return speed_samples(t, v)
    if kind is SampleKind.POSITIONS:
        return position_samples(t, p)
    acc = np.array(data.draw(st.lists(st.floats(-10.0, 10.0), min_size=n, max_size=n)))
    acc[0] = acc[-1] = 0.0
    return position_samples(t, p, velocities=v, accelerations=(
        acc if kind is SampleKind.POSITIONS_VELOCITIES_ACCELERATIONS else None))


@given(st.data())
def test_command_area_is_the_trajectorys_angle(data: st.DataObject) -> None:
    samples = _smooth_samples(data)
    rate = data.draw(st.sampled_from([100.0, 617.0, 1000.0]))
    theta_end = float(angle_interpolant(samples)(samples.t_end_s))
    profile = trajectory_profile(samples, control_rate_hz=rate, theta_m_rad=theta_end)
    # the command samples the profile at the ticks k / f_c, exactly as command.py does
    ticks = np.arange(round((profile.t_m_s + 1.0) * rate) + 1) / rate
    area = math.fsum(profile.omega_radps(ticks)) / rate
    assert abs(area - theta_end) <= 1e-9
    np.testing.assert_allclose(profile.theta_rad(ticks[1:]),
                               np.cumsum(profile.omega_radps(ticks))[:-1] / rate, atol=1e-9)


@given(st.data())
def test_rig_command_of_a_move_to_theta_m_has_area_theta_m(data: st.DataObject) -> None:
    samples = _smooth_samples(data)
    end = float(angle_interpolant(samples)(samples.t_end_s))
    # Scaling a move of almost no angle up to θ_m overflows the floats (a draw of 4e-181 rad
    # did); such a move is no test of the command's area.
    assume(abs(end) >= 1e-3)
    scale = THETA_M / end
    scaled = TrajectorySamples(kind=samples.kind, t_s=samples.t_s, values=tuple(
        tuple(x * scale for x in row) for row in samples.values))
    profile = trajectory_profile(scaled, control_rate_hz=F_C, theta_m_rad=THETA_M,
                                 theta_tol_rad=1e-9)
    if not profile.feasible:  # a random move may not rest within 1 % at its ends: not this test
        return
    command = command_batch(profile, rig=Rig(), t_r_s=0.5)
    assert abs(math.fsum(command.omega_radps) / F_C - THETA_M) <= 1e-9


def test_design_sampled_on_the_ticks_gives_its_exact_cell_averages() -> None:
    t = np.arange(1001) / F_C
    profile = trajectory_profile(position_samples(t, M3.theta_rad(t)), control_rate_hz=F_C,
                                 theta_m_rad=THETA_M, t_m_s=1.0)
    assert profile.feasible
    cells = np.asarray(profile.cells_radps)
    k = np.arange(cells.size)
    # on a cell inside a ramp the average is the speed at its middle
    mid = M3.omega_radps((k + 0.5) / F_C)
    ramp = (k + 1) / F_C <= M3.t_a_s
    np.testing.assert_allclose(cells[ramp], mid[ramp], rtol=0, atol=1e-9)
    assert profile.omega_max_radps == pytest.approx(M3.omega_max_radps, rel=1e-12)
    assert profile.peak_abs_alpha_radps2 == pytest.approx(M3.peak_abs_alpha_radps2, rel=1e-9)
    # between ticks the command holds the cell's value
    assert profile.omega_radps(0.1005) == cells[100]
    assert profile.omega_radps(-0.5) == 0.0 and profile.omega_radps(2.0) == 0.0


def test_cubic_waypoints_at_the_breakpoints_reproduce_the_design() -> None:
    """A trapezoid's θ is quadratic between breakpoints: the cubic Hermite is exact."""
    tb = np.array([0.0, M3.t_a_s, M3.t_a_s + M3.t_c_s, M3.t_m_s])
    velocities = [0.0, M3.omega_max_radps, M3.omega_max_radps, 0.0]
    profile = trajectory_profile(position_samples(tb, M3.theta_rad(tb), velocities=velocities),
                                 control_rate_hz=F_C, theta_m_rad=THETA_M)
    t = np.linspace(0.0, 1.0, 997)
    np.testing.assert_allclose(profile.theta_rad(t), M3.theta_rad(t), rtol=0, atol=1e-12)
    speeds = trajectory_profile(speed_samples(tb, velocities), control_rate_hz=F_C,
                                theta_m_rad=THETA_M)
    np.testing.assert_allclose(speeds.theta_rad(t), M3.theta_rad(t), rtol=0, atol=1e-12)


@pytest.mark.parametrize(("t", "message"), [
    ([0.0], "1 sample(s); a trajectory needs at least 2"),
    ([0.0, 0.5, 0.5, 1.0], "t_s is not strictly increasing: t_s[2] = 0.5 ≤ t_s[1] = 0.5"),
    ([0.0, 0.6, 0.4, 1.0], "t_s[2] = 0.4 ≤ t_s[1] = 0.6"),
    ([0.0, 0.5, math.nan, 1.0], "t_s[2] = nan is not a finite number"),
    ([0.1, 0.5, 0.7, 1.0], "t_s[0] = 0.1; the move starts at t = 0 s"),
])
def test_bad_time_column_names_the_sample(t: list[float], message: str) -> None:
    with pytest.raises(TrajectoryError, match=re.escape(message)):
        position_samples(t, np.zeros(len(t)), source="f.csv")


def test_bad_value_names_the_column_and_sample() -> None:
    with pytest.raises(TrajectoryError, match=r"f.csv: velocities\[1\] = inf"):
        position_samples([0.0, 1.0], [0.0, 1.0], velocities=[0.0, math.inf], source="f.csv")
    with pytest.raises(TrajectoryError, match="velocities has 1 values for 2 samples"):
        position_samples([0.0, 1.0], [0.0, 1.0], velocities=[0.0])
    with pytest.raises(TrajectoryError, match="accelerations without velocities"):
        position_samples([0.0, 1.0], [0.0, 1.0], accelerations=[0.0, 0.0])


def _m3_samples(scale: float = 1.0, n: int = 1001) -> TrajectorySamples:
    t = np.arange(n) / F_C
    return position_samples(t, scale * M3.theta_rad(t), source="m3.csv")


def test_five_degrees_short_of_theta_m_is_infeasible_with_the_figures() -> None:
    profile = trajectory_profile(_m3_samples(55.0 / 60.0), control_rate_hz=F_C,
                                 theta_m_rad=THETA_M, t_m_s=1.0)
    assert profile.feasibility.reasons == (
        "m3.csv ends at θ = 0.959931 rad (55°), 5° short of the task's θ_m = 1.0472 rad (60°; "
        "tolerance 1e-06 rad): scale the positions (or speeds) so the move ends at θ_m, or set "
        "the task's θ_m to the trajectory's angle",)
    off = trajectory_profile(_m3_samples(1.0 + 0.5 * THETA_TOL_RAD / THETA_M),
                             control_rate_hz=F_C, theta_m_rad=THETA_M)
    assert off.feasible  # within the stated tolerance


def test_a_truncated_trajectory_does_not_end_at_rest() -> None:
    profile = trajectory_profile(_m3_samples(n=800), control_rate_hz=F_C, t_m_s=1.0)
    assert not profile.feasible
    assert profile.feasibility.reasons[0].startswith(
        "m3.csv does not end at rest: ω = 0.8627 rad/s at its last sample t = 0.799 s, more "
        "than 1 % of its peak |ω| 1.826 rad/s")


def test_moving_at_the_start_and_lasting_too_long_are_reasons() -> None:
    t = np.arange(1001) / F_C
    moving = trajectory_profile(position_samples(t, M3.theta_rad(t + 0.2) - M3.theta_rad(0.2),
                                                 source="s.csv"),
                                control_rate_hz=F_C)
    assert any(r.startswith("s.csv does not start at rest: ω(0) = ")
               for r in moving.feasibility.reasons)
    long = trajectory_profile(_m3_samples(), control_rate_hz=F_C, t_m_s=0.8)
    assert any("lasts 1 s, longer than the task's t_m = 0.8 s" in r
               for r in long.feasibility.reasons)


def test_beyond_ten_volts_is_refused_by_the_rig_check() -> None:
    """VCM 3000 r/min at 10 V through a 1:100 gear is 3.14 rad/s of joint speed."""
    t = np.arange(1001) / F_C
    fast = trajectory_profile(position_samples(t, 3.0 * M3.theta_rad(t)), control_rate_hz=F_C,
                              theta_m_rad=3.0 * THETA_M)
    assert fast.feasible
    check = check_rig_limits(fast, j_load_kgm2=0.01, rig=Rig())
    assert check.peak_command_v == pytest.approx(3.0 * M3.omega_max_radps * 100 / (
        3000 * 2 * math.pi / 60) * 10, rel=1e-9)
    assert any(r.startswith(f"peak command {check.peak_command_v:.4g} V exceeds +9.995 V")
               for r in check.feasibility.reasons)


def test_samples_round_trip_through_plain_data() -> None:
    samples = position_samples([0.0, 0.5, 1.0], [0.0, 0.5, 1.0], velocities=[0.0, 1.0, 0.0],
                               source="x.yaml")
    assert TrajectorySamples.from_dict(samples.to_dict()) == samples
    speeds = speed_samples([0.0, 1.0], [0.0, 0.0])
    assert TrajectorySamples.from_dict(speeds.to_dict()) == speeds
