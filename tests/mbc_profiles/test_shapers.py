"""Input shapers (mbc_profiles.core.shapers): each against what it promises.

Independent checks, not the curve-fit numbers themselves: the residual vibration formula of
Singer & Seering evaluated at the design mode (zero for ZV/ZVD/MZV, the tolerance V with a
flat top for EI), the undamped amplitudes printed in the literature (ZV ½ ½; ZVD ¼ ½ ¼; EI
(1+V)/4, (1−V)/2, (1+V)/4), the published 5 % insensitivity widths (ZV ≈ 0.06, ZVD ≈ 0.29,
EI ≈ 0.40 of the design frequency), and the convolution's area and continuity.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import integrate

from mbc_profiles.core.profiles import trapezoid
from mbc_profiles.core.shapers import (
    SHAPERS,
    ShapedProfile,
    Shaper,
    ShaperArgumentError,
    ei,
    mzv,
    residual_vibration,
    residual_vibration_curve,
    three_hump_ei,
    two_hump_ei,
    zv,
    zvd,
)

F_HZ = 6.85
ZERO_VIBRATION = (zv, zvd, mzv)
# The damping each formula accepts (its docstring's range), for the property tests.
MAX_ZETA = {"ZV": 0.99, "ZVD": 0.99, "MZV": 0.99, "EI": 0.39, "EI2": 0.29, "EI3": 0.19}


def insensitivity_width(shaper: Shaper, *, limit: float) -> float:
    """Width, as a fraction of the design frequency, of the band around it where V ≤ limit."""
    ratios = np.linspace(0.2, 1.8, 16001)
    v = residual_vibration_curve(shaper, shaper.f_hz * ratios, zeta=shaper.zeta)
    centre = int(np.argmin(np.abs(ratios - 1.0)))
    assert v[centre] <= limit, f"{shaper.name}: V at the design frequency {v[centre]} > {limit}"
    low = centre
    while low > 0 and v[low - 1] <= limit:
        low -= 1
    high = centre
    while high < len(ratios) - 1 and v[high + 1] <= limit:
        high += 1
    return float(ratios[high] - ratios[low])


@given(zeta=st.floats(0.0, 0.6), f_hz=st.floats(0.5, 50.0),
       formula=st.sampled_from(ZERO_VIBRATION))
def test_zv_zvd_mzv_leave_no_vibration_of_their_design_mode(zeta: float, f_hz: float,
                                                            formula: object) -> None:
    shaper = formula(f_hz, zeta)  # type: ignore[operator]
    assert residual_vibration(shaper, f_hz=f_hz, zeta=zeta) < 1e-12


@given(zeta=st.floats(0.0, 0.6), f_hz=st.floats(0.5, 50.0))
def test_zvd_is_flat_at_its_design_frequency(zeta: float, f_hz: float) -> None:
    shaper = zvd(f_hz, zeta)
    step = 1e-4 * f_hz
    slope = (residual_vibration(shaper, f_hz=f_hz + step, zeta=zeta)
             - residual_vibration(shaper, f_hz=f_hz - step, zeta=zeta)) / (2 * step)
    # ZV's slope there is of order 1/f; ZVD's vanishes (V ∝ (Δf)² to first order).
    assert abs(slope) * f_hz < 1e-3


@given(name=st.sampled_from(sorted(SHAPERS)), f_hz=st.floats(0.5, 50.0),
       zeta_fraction=st.floats(0.0, 1.0))
def test_every_shaper_is_positive_sums_to_one_and_starts_at_zero(
        name: str, f_hz: float, zeta_fraction: float) -> None:
    shaper = SHAPERS[name](f_hz, zeta_fraction * MAX_ZETA[name])
    assert math.isclose(math.fsum(shaper.amplitudes), 1.0, rel_tol=1e-12)
    assert min(shaper.amplitudes) > 0.0
    assert shaper.times_s[0] == 0.0
    assert all(b > a for a, b in zip(shaper.times_s, shaper.times_s[1:], strict=False))


def test_undamped_amplitudes_and_times_are_the_published_ones() -> None:
    period = 1.0 / F_HZ
    assert zv(F_HZ, 0.0).amplitudes == (0.5, 0.5)
    assert zv(F_HZ, 0.0).times_s == pytest.approx((0.0, period / 2), rel=1e-15)
    assert zvd(F_HZ, 0.0).amplitudes == (0.25, 0.5, 0.25)
    assert zvd(F_HZ, 0.0).times_s == pytest.approx((0.0, period / 2, period), rel=1e-15)
    v = 0.05
    # Undamped EI in closed form (Singhose et al. 1994); the fit reproduces it to 7e-4.
    shaper = ei(F_HZ, 0.0, tolerance=v)
    assert shaper.amplitudes == pytest.approx(((1 + v) / 4, (1 - v) / 2, (1 + v) / 4), abs=1e-3)
    assert shaper.times_s == pytest.approx((0.0, period / 2, period), abs=3e-4 * period)
    assert mzv(F_HZ, 0.0).times_s == pytest.approx((0.0, 0.375 * period, 0.75 * period))


def test_damped_zv_is_the_textbook_pair() -> None:
    zeta = 0.1
    k = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    shaper = zv(F_HZ, zeta)
    assert shaper.amplitudes == pytest.approx((1 / (1 + k), k / (1 + k)), rel=1e-15)
    assert shaper.duration_s == pytest.approx(0.5 / (F_HZ * math.sqrt(1 - zeta**2)), rel=1e-15)


@pytest.mark.parametrize("zeta", [0.0, 0.02, 0.1, 0.2])
def test_ei_holds_its_tolerance_at_the_design_mode_with_a_flat_top(zeta: float) -> None:
    v = 0.05
    shaper = ei(F_HZ, zeta, tolerance=v)
    assert residual_vibration(shaper, f_hz=F_HZ, zeta=zeta) == pytest.approx(v, abs=0.002)
    step = 0.01 * F_HZ
    for offset in (-step, step):
        assert residual_vibration(shaper, f_hz=F_HZ + offset, zeta=zeta) < v + 0.002


def test_insensitivity_widths_are_the_published_ones_and_grow_hump_by_hump() -> None:
    zeta = 0.02
    limit = 0.05 * 1.02  # the EI fits sit on V = 5 % to within 2 % of it
    widths = {name: insensitivity_width(SHAPERS[name](F_HZ, zeta), limit=limit)
              for name in ("ZV", "MZV", "ZVD", "EI", "EI2", "EI3")}
    assert widths["ZV"] == pytest.approx(0.06, abs=0.01)
    assert widths["ZVD"] == pytest.approx(0.29, abs=0.02)
    assert widths["EI"] == pytest.approx(0.40, abs=0.02)
    ordered = [widths[name] for name in ("ZV", "MZV", "ZVD", "EI", "EI2", "EI3")]
    assert ordered == sorted(ordered)
    assert len(set(ordered)) == len(ordered)


@pytest.mark.parametrize(("call", "message"), [
    (lambda: zv(0.0, 0.1), "f_hz = 0.0; give a frequency > 0 Hz"),
    (lambda: zvd(F_HZ, 1.0), "zeta = 1.0 is outside [0, 1)"),
    (lambda: mzv(F_HZ, -0.1), "zeta = -0.1 is outside [0, 1)"),
    (lambda: ei(F_HZ, 0.4), "EI: damping ratio zeta = 0.4 is outside [0, 0.4)"),
    (lambda: ei(F_HZ, 0.1, tolerance=0.0), "EI: tolerance = 0.0 is outside (0, 0.2]"),
    (lambda: two_hump_ei(F_HZ, 0.3), "zeta = 0.3 is outside [0, 0.3)"),
    (lambda: three_hump_ei(F_HZ, math.nan), "zeta = nan is outside [0, 0.2)"),
])
def test_arguments_outside_their_range_are_refused_by_name(call: object, message: str) -> None:
    with pytest.raises(ShaperArgumentError, match=message.replace("(", r"\(").replace(
            ")", r"\)").replace("[", r"\[").replace("]", r"\]")):
        call()  # type: ignore[operator]


@given(name=st.sampled_from(sorted(SHAPERS)), zeta_fraction=st.floats(0.0, 1.0),
       accel_fraction=st.floats(0.05, 0.95), cruise_fraction=st.floats(0.0, 0.8),
       t_base=st.floats(0.02, 2.0))
def test_a_shaped_trapezoid_keeps_its_area_ends_on_time_and_is_continuous(
        name: str, zeta_fraction: float, accel_fraction: float, cruise_fraction: float,
        t_base: float) -> None:
    theta_m = math.pi / 3
    shaper = SHAPERS[name](F_HZ, zeta_fraction * MAX_ZETA[name])
    t_m = t_base + shaper.duration_s
    t_c = cruise_fraction * t_base
    t_a = accel_fraction * (t_base - t_c)
    base = trapezoid(theta_m_rad=theta_m, t_a_s=t_a, t_c_s=t_c, t_d_s=t_base - t_c - t_a)
    shaped = ShapedProfile(base=base, shaper=shaper)
    assert shaped.t_m_s == pytest.approx(t_m, rel=1e-12)
    at_rest = shaped.theta_rad(np.array([shaped.t_m_s, t_m + 1.0]))
    assert at_rest == pytest.approx([theta_m, theta_m], rel=1e-12)
    # ω is piecewise linear with these breakpoints, so the trapezoid rule on them is exact.
    knots = np.unique([delay + b for delay in shaper.times_s
                       for b in (0.0, t_a, t_a + t_c, t_base)])
    area = integrate.trapezoid(shaped.omega_radps(knots), knots)
    assert area == pytest.approx(theta_m, rel=1e-12)
    t = np.linspace(-0.1, t_m + 0.1, 4001)
    omega = shaped.omega_radps(t)
    assert omega.min() >= 0.0
    # Continuous: no jump larger than the steepest slope × step allows. |α| ≤ Σ A_i |α_base|
    # ≤ the base's peak (the amplitudes sum to 1); a grid can miss a short steep segment.
    assert np.max(np.abs(np.diff(omega))) <= base.peak_abs_alpha_radps2 * (
        t[1] - t[0]) * (1 + 1e-9) + 1e-12


@given(name=st.sampled_from(sorted(SHAPERS)), zeta_fraction=st.floats(0.0, 1.0),
       accel_fraction=st.floats(0.05, 0.95), cruise_fraction=st.floats(0.0, 0.8))
def test_a_shaped_trapezoids_peaks_bound_and_meet_a_dense_evaluation(
        name: str, zeta_fraction: float, accel_fraction: float, cruise_fraction: float) -> None:
    shaper = SHAPERS[name](F_HZ, zeta_fraction * MAX_ZETA[name])
    t_base = 0.6
    t_c = cruise_fraction * t_base
    t_a = accel_fraction * (t_base - t_c)
    base = trapezoid(theta_m_rad=1.0, t_a_s=t_a, t_c_s=t_c, t_d_s=t_base - t_c - t_a)
    shaped = ShapedProfile(base=base, shaper=shaper)
    t = np.linspace(0.0, shaped.t_m_s, 20001)
    dense_omega = shaped.omega_radps(t)
    dense_alpha = shaped.alpha_radps2(t)
    assert shaped.feasible and shaped.feasibility == base.feasibility
    # The breakpoints hold the true extremes: a dense grid never exceeds them and comes
    # within one grid step's change of them.
    assert np.abs(dense_omega).max() <= abs(shaped.omega_max_radps) * (1 + 1e-12)
    step_change = base.peak_abs_alpha_radps2 * (t[1] - t[0])
    assert np.abs(dense_omega).max() >= abs(shaped.omega_max_radps) - step_change
    assert np.abs(dense_alpha).max() <= shaped.peak_abs_alpha_radps2 * (1 + 1e-12)
    assert shaped.omega_max_radps <= base.omega_max_radps * (1 + 1e-12)
