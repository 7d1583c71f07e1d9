"""Profile families of SPEC §3: hand-computed cases, area, continuity, feasibility edges."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import integrate

from mbc_profiles.core.profiles import (
    Family,
    InfeasibleProfileError,
    M1Params,
    M2Params,
    M3Params,
    ProfileArgumentError,
    ProfileDesign,
    TrapezoidParams,
    damped_rad_per_s,
    design_profile,
    half_period_s,
    modification_1,
    modification_2,
    modification_3,
    trapezoid,
)
from tests.paper import ARMS

L363 = ARMS["L363"]
L500 = ARMS["L500"]
REL = 1e-6  # the hand figures below are written to 7 significant digits


def _l363_m1(r_c: float) -> ProfileDesign:
    return modification_1(theta_m_rad=L363.theta_m_rad, t_m_s=L363.t_m_s, f1_hz=6.839, r_z=1.0,
                          zeta=0.1, r_c=r_c)


# --------------------------------------------------------------------------- hand cases


def test_m1_l363_reference_by_hand() -> None:
    # w_d = 2π · 6.839 · √(1 − 0.1²) = 42.97070 · 0.9949874 = 42.75531 rad/s
    # t_d = 1 · π / w_d = 0.07347842 s;  t_c = 0 · t_n = 0;  t_a = 1 − 0 − 0.07347842 = 0.9265216 s
    # ω_max = (π/3) / (0.5 · (0.9265216 + 0.07347842) + 0) = 1.047198 / 0.5 = 2.094395 rad/s
    d = _l363_m1(0.0)
    assert damped_rad_per_s(6.839, 0.1) == pytest.approx(42.75531, rel=REL)
    assert d.t_d_s == pytest.approx(0.07347842, rel=REL)
    assert d.t_c_s == 0.0
    assert d.t_a_s == pytest.approx(0.9265216, rel=REL)
    assert d.omega_max_radps == pytest.approx(2.094395, rel=REL)
    # α on the ramps: 2.094395 / 0.9265216 = 2.260493, −2.094395 / 0.07347842 = −28.50354
    assert d.accel_radps2 == pytest.approx(2.260493, rel=REL)
    assert d.decel_radps2 == pytest.approx(-28.50354, rel=REL)
    assert d.peak_abs_alpha_radps2 == pytest.approx(28.50354, rel=REL)
    assert d.family is Family.M1 and d.params == M1Params(r_z=1.0, zeta=0.1, r_c=0.0)
    assert d.f1_hz == 6.839 and d.feasible and d.feasibility.reason == ""


def test_m1_l363_with_cruise_by_hand() -> None:
    # t_n = 1 / (2 · 6.839) = 0.07311010 s;  t_c = 2 t_n = 0.1462202 s
    # t_a = 1 − 0.1462202 − 0.07347842 = 0.7803014 s
    # ω_max = 1.047198 / (0.5 · (0.7803014 + 0.07347842) + 0.1462202) = 1.047198 / 0.5731101
    #       = 1.827219 rad/s
    d = _l363_m1(2.0)
    assert half_period_s(6.839) == pytest.approx(0.07311010, rel=REL)
    assert d.t_c_s == pytest.approx(0.1462202, rel=REL)
    assert d.t_a_s == pytest.approx(0.7803014, rel=REL)
    assert d.omega_max_radps == pytest.approx(1.827219, rel=REL)


def test_m2_l500_by_hand() -> None:
    # t_n = 1 / (2 · 4.173) = 0.1198179 s;  t_d = 1.5/2 − 1.5 · 0.1198179 = 0.5702732 s = t_a
    # t_c = 1.5 − 2 · 0.5702732 = 0.3594536 s
    # ω_max = (75° = 1.308997 rad) / (0.5702732 + 0.3594536) = 1.407937 rad/s
    d = modification_2(theta_m_rad=L500.theta_m_rad, t_m_s=1.5, f1_hz=4.173, r_n=1.5)
    assert d.t_d_s == pytest.approx(0.5702732, rel=REL)
    assert d.t_a_s == d.t_d_s
    assert d.t_c_s == pytest.approx(0.3594536, rel=REL)
    assert d.omega_max_radps == pytest.approx(1.407937, rel=REL)
    assert d.family is Family.M2


def test_m2_rn0_is_the_symmetric_triangle() -> None:
    # r_n = 0: t_a = t_d = t_m / 2, t_c = 0, ω_max = 2 θ_m / t_m = 2 · 1.047198 = 2.094395 rad/s
    d = modification_2(theta_m_rad=L363.theta_m_rad, t_m_s=1.0, f1_hz=6.839, r_n=0.0)
    assert (d.t_a_s, d.t_c_s, d.t_d_s) == (0.5, 0.0, 0.5)
    assert d.omega_max_radps == pytest.approx(2.094395, rel=REL)


def test_m3_l363_by_hand() -> None:
    # t_1m = π / w_d = 0.07347842 s;  t_d = 0.5 − 0.07347842 = 0.4265216 s = t_a
    # t_c = 1 − 2 · 0.4265216 = 0.1469568 s (= 2 t_1m)
    # ω_max = 1.047198 / (0.4265216 + 0.1469568) = 1.826045 rad/s
    d = modification_3(theta_m_rad=L363.theta_m_rad, t_m_s=1.0, f1_hz=6.839, r_z=1.0, zeta=0.1)
    assert d.t_d_s == pytest.approx(0.4265216, rel=REL)
    assert d.t_a_s == d.t_d_s
    assert d.t_c_s == pytest.approx(0.1469568, rel=REL)
    assert d.omega_max_radps == pytest.approx(1.826045, rel=REL)
    assert d.family is Family.M3


def test_trapezoid_by_hand() -> None:
    # θ_m = 1, t_a = 0.2, t_c = 0.5, t_d = 0.3: ω_max = 1 / (0.25 + 0.5) = 4/3 rad/s, t_m = 1
    # θ(0.1) = ½ · (4/3) · 0.1² / 0.2 = 1/30; θ(0.45) = (4/3)(0.1 + 0.25) = 0.4666667
    # θ(0.85) = 1 − ½ (4/3) 0.15² / 0.3 = 0.95; ω(0.85) = (4/3)(0.15 / 0.3) = 2/3
    d = trapezoid(theta_m_rad=1.0, t_a_s=0.2, t_c_s=0.5, t_d_s=0.3)
    assert d.t_m_s == pytest.approx(1.0, rel=1e-15)
    assert d.omega_max_radps == pytest.approx(4.0 / 3.0, rel=1e-15)
    assert d.f1_hz is None and d.family is Family.TRAPEZOID
    theta = d.theta_rad([0.1, 0.45, 0.85])
    np.testing.assert_allclose(theta, [1.0 / 30.0, 0.4666666666666667, 0.95], rtol=1e-14)
    np.testing.assert_allclose(d.omega_radps([0.1, 0.45, 0.85]), [2.0 / 3.0, 4.0 / 3.0, 2.0 / 3.0],
                               rtol=1e-14)
    np.testing.assert_allclose(d.alpha_radps2([0.1, 0.45, 0.85]), [20.0 / 3.0, 0.0, -40.0 / 9.0],
                               rtol=1e-14)


def test_triangle_alpha_switches_at_t_a() -> None:
    d = trapezoid(theta_m_rad=1.0, t_a_s=0.25, t_c_s=0.0, t_d_s=0.75)
    # ω_max = 1 / 0.5 = 2; α = 8 on [0, 0.25), −8/3 on [0.25, 1), 0 from 1 on (right-continuous)
    np.testing.assert_allclose(d.alpha_radps2([-0.1, 0.0, 0.25, 0.999, 1.0, 5.0]),
                               [0.0, 8.0, -8.0 / 3.0, -8.0 / 3.0, 0.0, 0.0], rtol=1e-15)
    assert d.omega_radps(0.25) == pytest.approx(2.0, rel=1e-15)


# --------------------------------------------------------------------------- area, continuity

durations = st.floats(min_value=1e-3, max_value=2.0)
thetas = st.floats(min_value=-3.0, max_value=3.0).filter(lambda x: abs(x) > 1e-3)
zetas = st.floats(min_value=0.01, max_value=0.99)
f1s = st.floats(min_value=0.5, max_value=20.0)
t_ms = st.floats(min_value=0.2, max_value=3.0)


@st.composite
def feasible_designs(draw: st.DrawFn) -> ProfileDesign:
    family = draw(st.sampled_from(list(Family)))
    theta_m = draw(thetas)
    if family is Family.TRAPEZOID:
        d = trapezoid(theta_m_rad=theta_m, t_a_s=draw(durations),
                      t_c_s=draw(st.one_of(st.just(0.0), durations)), t_d_s=draw(durations))
    else:
        task = {"theta_m_rad": theta_m, "t_m_s": draw(t_ms), "f1_hz": draw(f1s)}
        if family is Family.M1:
            d = modification_1(r_z=draw(st.floats(0.1, 4.0)), zeta=draw(zetas),
                               r_c=draw(st.floats(0.0, 4.0)), **task)
        elif family is Family.M2:
            d = modification_2(r_n=draw(st.floats(0.0, 10.0)), **task)
        else:
            d = modification_3(r_z=draw(st.floats(0.0, 4.0)), zeta=draw(zetas), **task)
    assume(d.feasible and d.t_a_s > 1e-4 * d.t_m_s and d.t_d_s > 1e-4 * d.t_m_s)
    return d


def _breakpoints(d: ProfileDesign) -> list[float]:
    return [d.t_a_s, d.t_a_s + d.t_c_s]


@settings(max_examples=150, deadline=None)
@given(feasible_designs())
def test_area_is_theta_m(d: ProfileDesign) -> None:
    assert d.t_a_s + d.t_c_s + d.t_d_s == pytest.approx(d.t_m_s, rel=1e-13)
    assert d.omega_max_radps * (0.5 * (d.t_a_s + d.t_d_s) + d.t_c_s) == pytest.approx(
        d.theta_m_rad, rel=1e-13)
    # Independent reference: adaptive quadrature of ω over [0, t_m] (plus some rest after it).
    area, _ = integrate.quad(lambda t: float(d.omega_radps(t)), 0.0, d.t_m_s * 1.25,
                             points=[*_breakpoints(d), d.t_m_s], epsabs=0.0, epsrel=1e-12,
                             limit=200)
    assert area == pytest.approx(d.theta_m_rad, rel=1e-9)
    # θ ends exactly at θ_m and stays there; it starts from exactly 0.
    assert d.theta_rad(d.t_m_s) == d.theta_m_rad
    assert np.all(d.theta_rad([d.t_m_s * 1.0001, d.t_m_s + 10.0, math.inf]) == d.theta_m_rad)
    assert np.all(d.theta_rad([-1.0, 0.0]) == 0.0)
    assert np.all(d.omega_radps([-1.0, 0.0, d.t_m_s, d.t_m_s + 1.0]) == 0.0)


@settings(max_examples=80, deadline=None)
@given(feasible_designs(), st.floats(0.0, 1.0))
def test_theta_is_integral_of_omega_and_alpha_its_slope(d: ProfileDesign, u: float) -> None:
    t = u * d.t_m_s
    integral, _ = integrate.quad(lambda s: float(d.omega_radps(s)), 0.0, t,
                                 points=[b for b in _breakpoints(d) if b < t] or None,
                                 epsabs=0.0, epsrel=1e-12, limit=200)
    assert float(d.theta_rad(t)) == pytest.approx(integral, rel=1e-9,
                                                  abs=1e-12 * abs(d.theta_m_rad))
    # α against a central difference of ω away from the breakpoints.
    h = 1e-7 * d.t_m_s
    edges = [0.0, *_breakpoints(d), d.t_m_s]
    assume(min(abs(t - e) for e in edges) > 10 * h)
    slope = (float(d.omega_radps(t + h)) - float(d.omega_radps(t - h))) / (2 * h)
    assert slope == pytest.approx(float(d.alpha_radps2(t)), rel=1e-5,
                                  abs=1e-6 * d.peak_abs_alpha_radps2)


@settings(max_examples=150, deadline=None)
@given(feasible_designs())
def test_omega_and_theta_are_continuous(d: ProfileDesign) -> None:
    # A jump may only be what the slope allows over the gap, plus the rounding of the
    # breakpoints themselves (t_a + t_c + t_d equals t_m only to a few ulp of t_m).
    eps = 1e-9 * d.t_m_s
    rounding_s = 8 * np.finfo(float).eps * d.t_m_s
    w_scale = abs(d.omega_max_radps)
    for b in [0.0, *_breakpoints(d), d.t_m_s]:
        left, right = float(np.nextafter(b, -math.inf)), b
        for lo, hi in ((left, right), (b - eps, b + eps)):
            dw = abs(float(d.omega_radps(hi)) - float(d.omega_radps(lo)))
            assert dw <= d.peak_abs_alpha_radps2 * ((hi - lo) * 1.01 + rounding_s) + 1e-14 * w_scale
            dth = abs(float(d.theta_rad(hi)) - float(d.theta_rad(lo)))
            assert dth <= w_scale * ((hi - lo) * 1.01 + rounding_s) + 1e-14 * abs(d.theta_m_rad)
    # the ramps meet the plateau ω_max
    assert float(d.omega_radps(d.t_a_s)) == pytest.approx(d.omega_max_radps, rel=1e-10)
    assert float(d.omega_radps(np.nextafter(d.t_a_s, 0.0))) == pytest.approx(
        d.omega_max_radps, rel=1e-10)


def test_vectorised_shapes_and_scalar() -> None:
    d = _l363_m1(0.0)
    t = np.linspace(-0.5, 1.5, 24).reshape(4, 6)
    for f in (d.omega_radps, d.theta_rad, d.alpha_radps2):
        out = f(t)
        assert out.shape == (4, 6) and out.dtype == np.float64
        np.testing.assert_array_equal(out.ravel(), [float(f(x)) for x in t.ravel()])
        assert f(0.3).shape == ()
    with pytest.raises(ProfileArgumentError, match="t_s"):
        d.theta_rad([0.1, math.nan])


def test_designs_are_frozen_values() -> None:
    d = _l363_m1(0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.t_a_s = 0.5  # type: ignore[misc]
    assert d == _l363_m1(0.0) and hash(d) == hash(_l363_m1(0.0))
    with pytest.raises(ProfileArgumentError, match="family"):
        dataclasses.replace(d, family=Family.M2)


def test_design_profile_dispatches_to_the_families() -> None:
    task = {"theta_m_rad": 1.0, "t_m_s": 1.2, "f1_hz": 5.0}
    assert design_profile(M1Params(2.0, 0.3, 2.0), **task) == modification_1(
        r_z=2.0, zeta=0.3, r_c=2.0, **task)
    assert design_profile(M2Params(1.5), **task) == modification_2(r_n=1.5, **task)
    assert design_profile(M3Params(2.0, 0.3), **task) == modification_3(r_z=2.0, zeta=0.3, **task)
    trap = design_profile(TrapezoidParams(0.2, 0.5, 0.3), theta_m_rad=1.0)
    assert trap == trapezoid(theta_m_rad=1.0, t_a_s=0.2, t_c_s=0.5, t_d_s=0.3)
    with pytest.raises(ProfileArgumentError, match="t_m_s"):
        design_profile(TrapezoidParams(0.2, 0.5, 0.3), theta_m_rad=1.0, t_m_s=2.0)
    with pytest.raises(ProfileArgumentError, match="f1_hz"):
        design_profile(M2Params(1.5), theta_m_rad=1.0, t_m_s=1.0)


# --------------------------------------------------------------------------- feasibility edges


def test_trapezoid_edges() -> None:
    zero_a = trapezoid(theta_m_rad=1.0, t_a_s=0.0, t_c_s=0.5, t_d_s=0.5)
    assert not zero_a.feasible and zero_a.feasibility.reasons == (
        "t_a = 0 s ≤ 0: give a positive acceleration time",)
    assert trapezoid(theta_m_rad=1.0, t_a_s=1e-9, t_c_s=0.5, t_d_s=0.5).feasible
    zero_d = trapezoid(theta_m_rad=1.0, t_a_s=0.5, t_c_s=0.5, t_d_s=0.0)
    assert not zero_d.feasible and zero_d.feasibility.reason.startswith("t_d = 0 s ≤ 0")
    assert trapezoid(theta_m_rad=1.0, t_a_s=0.5, t_c_s=0.0, t_d_s=0.5).feasible  # triangle
    neg_c = trapezoid(theta_m_rad=1.0, t_a_s=0.5, t_c_s=-1e-12, t_d_s=0.5)
    assert not neg_c.feasible and neg_c.feasibility.reason.startswith("t_c = -1e-12 s < 0")
    both = trapezoid(theta_m_rad=1.0, t_a_s=-0.1, t_c_s=0.5, t_d_s=0.0)
    assert len(both.feasibility.reasons) == 2


def test_m1_exactly_at_t_a_zero() -> None:
    # f1 = 1 Hz, ζ = 0.6: √(1 − 0.36) = 0.8 exactly, w_d = 1.6π;
    # r_z = 0.8 → t_d = 0.8π / 1.6π = 0.5;
    # t_n = 0.5, r_c = 1 → t_c = 0.5; t_m = 1 → t_a = 1 − 0.5 − 0.5 = 0 exactly.
    d = modification_1(theta_m_rad=1.0, t_m_s=1.0, f1_hz=1.0, r_z=0.8, zeta=0.6, r_c=1.0)
    assert (d.t_a_s, d.t_c_s, d.t_d_s) == (0.0, 0.5, 0.5)
    assert not d.feasible
    assert d.feasibility.reasons == (
        "t_a = 0 s ≤ 0: t_d + t_c = 0.5 + 0.5 s exceeds t_m = 1 s; lower r_z or r_c, "
        "or lengthen t_m",)
    just_inside = modification_1(theta_m_rad=1.0, t_m_s=1.0, f1_hz=1.0, r_z=0.8, zeta=0.6,
                                 r_c=0.999999)
    assert just_inside.feasible and just_inside.t_a_s == pytest.approx(5e-7, rel=1e-6)
    neg_a = modification_1(theta_m_rad=1.0, t_m_s=1.0, f1_hz=1.0, r_z=0.8, zeta=0.6, r_c=1.042)
    assert neg_a.feasibility.reason.startswith("t_a = -0.021 s ≤ 0: t_d + t_c")
    neg_c = modification_1(theta_m_rad=1.0, t_m_s=1.0, f1_hz=1.0, r_z=0.8, zeta=0.6, r_c=-0.1)
    assert neg_c.feasibility.reasons == ("t_c = -0.05 s < 0: r_c = -0.1 must be ≥ 0",)
    zero_d = modification_1(theta_m_rad=1.0, t_m_s=1.0, f1_hz=1.0, r_z=0.0, zeta=0.6, r_c=0.0)
    assert zero_d.feasibility.reasons == ("t_d = 0 s ≤ 0: r_z = 0 must be > 0",)
    assert math.isnan(modification_1(theta_m_rad=1.0, t_m_s=1.0, f1_hz=1.0, r_z=0.8, zeta=0.6,
                                     r_c=-3.0).omega_max_radps)  # 0.5 (t_m + t_c) < 0: no area


def test_m2_exactly_at_t_d_zero_and_negative_t_c() -> None:
    # f1 = 1 Hz → t_n = 0.5; t_m = 2, r_n = 2 → t_d = 1 − 2 · 0.5 = 0 exactly.
    d = modification_2(theta_m_rad=1.0, t_m_s=2.0, f1_hz=1.0, r_n=2.0)
    assert (d.t_a_s, d.t_c_s, d.t_d_s) == (0.0, 2.0, 0.0)
    assert d.feasibility.reasons == (
        "t_a = t_d = 0 s ≤ 0: r_n t_n = 1 s reaches t_m/2 = 1 s; r_n must be < "
        "t_m / (2 t_n) = 2; lower r_n or lengthen t_m",)
    assert modification_2(theta_m_rad=1.0, t_m_s=2.0, f1_hz=1.0, r_n=1.999999).feasible
    # r_n = −0.5: t_d = 1.25, t_c = 2 − 2.5 = −0.5 < 0
    neg = modification_2(theta_m_rad=1.0, t_m_s=2.0, f1_hz=1.0, r_n=-0.5)
    assert neg.feasibility.reasons == (
        "t_c = -0.5 s < 0: r_n = -0.5 must be ≥ 0 (t_d would exceed t_m/2)",)


def test_m3_exactly_at_t_d_zero() -> None:
    # t_1m = 0.8π / 1.6π = 0.5 = t_m / 2 → t_d = 0 exactly (see the M1 edge above).
    d = modification_3(theta_m_rad=1.0, t_m_s=1.0, f1_hz=1.0, r_z=0.8, zeta=0.6)
    assert (d.t_a_s, d.t_c_s, d.t_d_s) == (0.0, 1.0, 0.0)
    assert d.feasibility.reason.startswith("t_a = t_d = 0 s ≤ 0: t_1m = r_z π / w_d = 0.5 s")
    assert modification_3(theta_m_rad=1.0, t_m_s=1.0, f1_hz=1.0, r_z=0.799999, zeta=0.6).feasible
    triangle = modification_3(theta_m_rad=1.0, t_m_s=1.0, f1_hz=1.0, r_z=0.0, zeta=0.6)
    assert triangle.feasible and (triangle.t_a_s, triangle.t_c_s) == (0.5, 0.0)
    neg = modification_3(theta_m_rad=1.0, t_m_s=1.0, f1_hz=1.0, r_z=-0.1, zeta=0.6)
    assert not neg.feasible and neg.feasibility.reason.startswith("t_c = -0.125 s < 0: r_z")


def test_infeasible_is_a_value_until_evaluated() -> None:
    d = modification_2(theta_m_rad=L500.theta_m_rad, t_m_s=1.5, f1_hz=4.173, r_n=8.0)
    assert not d.feasible  # built without raising …
    with pytest.raises(InfeasibleProfileError, match="t_d"):
        d.omega_radps(0.1)  # … but cannot be evaluated
    with pytest.raises(InfeasibleProfileError):
        d.theta_rad(0.1)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"theta_m_rad": math.nan}, "theta_m_rad"),
        ({"t_m_s": 0.0}, "t_m_s"),
        ({"t_m_s": -1.0}, "t_m_s"),
        ({"f1_hz": 0.0}, "f1_hz"),
        ({"f1_hz": -2.0}, "f1_hz"),
        ({"zeta": 0.0}, r"zeta = 0.0 is outside the allowed range \(0, 1\)"),
        ({"zeta": 1.0}, "zeta"),
        ({"r_z": math.inf}, "r_z"),
        ({"r_c": math.nan}, "r_c"),
    ],
)
def test_bad_arguments_raise_naming_the_parameter(kwargs: dict[str, float], name: str) -> None:
    base = {"theta_m_rad": 1.0, "t_m_s": 1.0, "f1_hz": 6.839, "r_z": 1.0, "zeta": 0.1, "r_c": 0.0}
    with pytest.raises(ProfileArgumentError, match=name):
        modification_1(**(base | kwargs))


def test_bad_arguments_other_families() -> None:
    with pytest.raises(ProfileArgumentError, match="r_n"):
        modification_2(theta_m_rad=1.0, t_m_s=1.0, f1_hz=6.839, r_n=math.nan)
    with pytest.raises(ProfileArgumentError, match="zeta"):
        modification_3(theta_m_rad=1.0, t_m_s=1.0, f1_hz=6.839, r_z=1.0, zeta=1.5)
    with pytest.raises(ProfileArgumentError, match="t_c_s"):
        trapezoid(theta_m_rad=1.0, t_a_s=0.1, t_c_s=math.inf, t_d_s=0.1)
