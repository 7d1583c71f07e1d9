"""Smooth point-to-point profiles of SPEC §7: 4-5-6-7 polynomial, cycloidal, 7-segment S-curve.

All move the joint from rest at 0 to rest at θ_m in t_m, with τ = t / t_m on [0, 1) and rest
outside (ω = α = 0; θ = 0 before 0, θ_m from t_m on), the same conventions as
:mod:`mbc_profiles.core.profiles`:

* **4-5-6-7 polynomial** (the lowest-order polynomial with zero ω, α and jerk at both ends):
  θ = θ_m (35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷); peak ω = 35/16 · θ_m / t_m at τ = ½.
* **Cycloidal**: θ = θ_m (τ − sin(2πτ) / 2π), ω = θ_m / t_m (1 − cos 2πτ); peak ω = 2 θ_m / t_m.
* **7-segment S-curve** (jerk-limited): a trapezoid (t_a, t_c, t_d) of duration t_m − t_j
  averaged over a sliding window of t_j, ω(t) = (θ_b(t) − θ_b(t − t_j)) / t_j. With
  t_j ≤ min(t_a, t_d) that is the textbook seven segments: jerk ±ω_max / (t_a t_j) for t_j,
  constant acceleration for t_a − t_j, cruise for t_c + ... (see :class:`SCurveProfile`).
  The window is a moving-average filter whose gain vanishes at f = k / t_j, so t_j = k / f1
  removes a lightly damped mode at f1 the way a shaper does; the jerk time is free or set so.

Every profile's θ, ω, α (and the S-curve's jerk) are closed forms, vectorised over t.
Arguments that make no sense (non-finite θ_m, t_m ≤ 0, jerk time outside (0, t_m)) raise
:class:`SmoothProfileError` naming the argument; a trapezoid base that is itself infeasible
(as the Modifications' are, with a reason) makes the S-curve infeasible with that reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mbc_profiles.core.profiles import (
    FEASIBLE,
    Feasibility,
    FloatArray,
    ProfileArgumentError,
    ProfileDesign,
    TrapezoidDerived,
    trapezoid,
)

POLYNOMIAL_PEAK_SPEED_FACTOR = 35.0 / 16.0
CYCLOIDAL_PEAK_SPEED_FACTOR = 2.0


class SmoothProfileError(ProfileArgumentError):
    """An argument of a smooth profile is outside its meaningful range."""


def _task(theta_m_rad: float, t_m_s: float) -> None:
    if not math.isfinite(theta_m_rad):
        raise SmoothProfileError(f"theta_m_rad = {theta_m_rad!r}; give a finite angle")
    if not (math.isfinite(t_m_s) and t_m_s > 0.0):
        raise SmoothProfileError(f"t_m_s = {t_m_s!r}; give a motion time > 0 s")


def _phase(t_s: ArrayLike, t_m_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """τ = t / t_m clipped to [0, 1], and the masks of motion and of the rest after it."""
    t = np.asarray(t_s, dtype=np.float64)
    if np.isnan(t).any():
        raise SmoothProfileError("t_s contains NaN; give finite times (±inf are allowed)")
    moving = ((t >= 0.0) & (t < t_m_s)).astype(np.float64)
    after = (t >= t_m_s).astype(np.float64)
    return np.clip(t / t_m_s, 0.0, 1.0), moving, after


@dataclass(frozen=True)
class _ShapeOfPhase:
    """A move whose shape depends on τ = t / t_m only: its task (always feasible)."""

    theta_m_rad: float
    t_m_s: float
    feasibility: Feasibility = FEASIBLE

    def __post_init__(self) -> None:
        _task(self.theta_m_rad, self.t_m_s)

    @property
    def feasible(self) -> bool:
        return self.feasibility.feasible


@dataclass(frozen=True)
class PolynomialProfile(_ShapeOfPhase):
    """4-5-6-7 polynomial: zero speed, acceleration and jerk at both ends."""

    @property
    def omega_max_radps(self) -> float:
        return POLYNOMIAL_PEAK_SPEED_FACTOR * self.theta_m_rad / self.t_m_s

    @property
    def peak_abs_alpha_radps2(self) -> float:
        """|α| peaks at τ = ½ ∓ √5/10, where τ(1 − τ) = 1/5: 420 · (1/5)² · √5/5 θ_m / t_m²."""
        return abs(self.theta_m_rad) / self.t_m_s**2 * 420.0 / 25.0 * math.sqrt(5.0) / 5.0

    def theta_rad(self, t_s: ArrayLike) -> FloatArray:
        tau, moving, after = _phase(t_s, self.t_m_s)
        s = tau**4 * (35.0 - tau * (84.0 - tau * (70.0 - 20.0 * tau)))
        return np.asarray(self.theta_m_rad * (s * moving + after), dtype=np.float64)

    def omega_radps(self, t_s: ArrayLike) -> FloatArray:
        tau, moving, _ = _phase(t_s, self.t_m_s)
        ds = 140.0 * tau**3 * (1.0 - tau) ** 3
        return np.asarray(self.theta_m_rad / self.t_m_s * ds * moving, dtype=np.float64)

    def alpha_radps2(self, t_s: ArrayLike) -> FloatArray:
        tau, moving, _ = _phase(t_s, self.t_m_s)
        return np.asarray(self.theta_m_rad / self.t_m_s**2 * _polynomial_alpha(tau) * moving,
                          dtype=np.float64)


def _polynomial_alpha(tau: FloatArray) -> FloatArray:
    """s''(τ) of the 4-5-6-7 polynomial: 420 τ² (1 − τ)² (1 − 2τ)."""
    return np.asarray(420.0 * tau**2 * (1.0 - tau) ** 2 * (1.0 - 2.0 * tau), dtype=np.float64)


@dataclass(frozen=True)
class CycloidalProfile(_ShapeOfPhase):
    """Cycloidal: ω = θ_m / t_m (1 − cos 2πτ), α = 2π θ_m / t_m² sin 2πτ."""

    @property
    def omega_max_radps(self) -> float:
        return CYCLOIDAL_PEAK_SPEED_FACTOR * self.theta_m_rad / self.t_m_s

    @property
    def peak_abs_alpha_radps2(self) -> float:
        return 2.0 * math.pi * abs(self.theta_m_rad) / self.t_m_s**2

    def theta_rad(self, t_s: ArrayLike) -> FloatArray:
        tau, moving, after = _phase(t_s, self.t_m_s)
        s = tau - np.sin(2.0 * math.pi * tau) / (2.0 * math.pi)
        return np.asarray(self.theta_m_rad * (s * moving + after), dtype=np.float64)

    def omega_radps(self, t_s: ArrayLike) -> FloatArray:
        tau, moving, _ = _phase(t_s, self.t_m_s)
        return np.asarray(self.theta_m_rad / self.t_m_s * (1.0 - np.cos(2.0 * math.pi * tau))
                          * moving, dtype=np.float64)

    def alpha_radps2(self, t_s: ArrayLike) -> FloatArray:
        tau, moving, _ = _phase(t_s, self.t_m_s)
        return np.asarray(2.0 * math.pi * self.theta_m_rad / self.t_m_s**2
                          * np.sin(2.0 * math.pi * tau) * moving, dtype=np.float64)


def _trapezoid_angle_integral(base: ProfileDesign, t_s: FloatArray) -> FloatArray:
    """Φ(t) = ∫₀ᵗ θ_b: the integral of a trapezoid's angle, piecewise cubic, closed form."""
    w, t_a, t_c, t_d = base.omega_max_radps, base.t_a_s, base.t_c_s, base.t_d_s
    t1, t2, t_m = t_a, t_a + t_c, base.t_m_s
    theta1 = 0.5 * w * t_a
    theta2 = theta1 + w * t_c
    phi1 = w * t_a * t_a / 6.0
    phi2 = phi1 + theta1 * t_c + 0.5 * w * t_c * t_c
    phi_m = phi2 + theta2 * t_d + 0.5 * w * t_d * t_d - w * t_d * t_d / 6.0
    u1, u2, u3 = t_s - t1, t_s - t2, t_s - t_m
    out = np.select(
        [t_s < 0.0, t_s < t1, t_s < t2, t_s < t_m],
        [np.zeros_like(t_s), w * t_s**3 / (6.0 * t_a), phi1 + theta1 * u1 + 0.5 * w * u1 * u1,
         phi2 + theta2 * u2 + 0.5 * w * u2 * u2 - w * u2**3 / (6.0 * t_d)],
        default=phi_m + base.theta_m_rad * u3)
    return np.asarray(out, dtype=np.float64)


@dataclass(frozen=True)
class SCurveProfile(TrapezoidDerived):
    """Jerk-limited S-curve: a trapezoid of duration t_m − t_j averaged over a window t_j.

    With t_j ≤ min(t_a, t_d) of the base the profile has seven segments: jerk
    +ω_max/(t_a t_j) for t_j, constant acceleration ω_max/t_a for t_a − t_j, jerk back to 0
    for t_j, cruise at ω_max for t_c − t_j (when t_c ≥ t_j), and the mirror with t_d.
    Build it with :func:`s_curve`.
    """

    t_j_s: float

    @property
    def t_m_s(self) -> float:
        return self.base.t_m_s + self.t_j_s

    def _breakpoints(self) -> FloatArray:
        """Where a segment of ω starts: the base's breakpoints and the same t_j later."""
        own = self._base_breakpoints()
        return np.concatenate([own, own + self.t_j_s])

    @property
    def omega_max_radps(self) -> float:
        """Peak speed: ω_max of the base when the window fits in its plateau (t_c ≥ t_j),
        lower otherwise. α is continuous and piecewise linear, so ω peaks at a breakpoint or
        where α crosses zero between the base's ramps, t* = (t_a t_b + t_d t_j)/(t_a + t_d)."""
        b = self.base
        crossing = (b.t_a_s * b.t_m_s + b.t_d_s * self.t_j_s) / (b.t_a_s + b.t_d_s)
        candidates = np.append(self._breakpoints(), crossing)
        omega = self.omega_radps(candidates)
        return float(omega[np.argmax(np.abs(omega))])

    @property
    def peak_abs_alpha_radps2(self) -> float:
        """α is continuous and piecewise linear: its extremes are at the breakpoints."""
        return float(np.max(np.abs(self.alpha_radps2(self._breakpoints()))))

    def _window(self, values_at: FloatArray, values_before: FloatArray) -> FloatArray:
        return np.asarray((values_at - values_before) / self.t_j_s, dtype=np.float64)

    def theta_rad(self, t_s: ArrayLike) -> FloatArray:
        t = np.asarray(t_s, dtype=np.float64)
        theta = self._window(_trapezoid_angle_integral(self.base, t),
                             _trapezoid_angle_integral(self.base, t - self.t_j_s))
        # From t_m on the two integrals are on the same line: θ_m, exactly.
        return np.asarray(np.where(t >= self.t_m_s, self.theta_m_rad, theta), dtype=np.float64)

    def omega_radps(self, t_s: ArrayLike) -> FloatArray:
        t = np.asarray(t_s, dtype=np.float64)
        omega = self._window(self.base.theta_rad(t), self.base.theta_rad(t - self.t_j_s))
        return np.asarray(np.where(t >= self.t_m_s, 0.0, omega), dtype=np.float64)

    def alpha_radps2(self, t_s: ArrayLike) -> FloatArray:
        t = np.asarray(t_s, dtype=np.float64)
        return self._window(self.base.omega_radps(t), self.base.omega_radps(t - self.t_j_s))

    def jerk_radps3(self, t_s: ArrayLike) -> FloatArray:
        t = np.asarray(t_s, dtype=np.float64)
        return self._window(self.base.alpha_radps2(t), self.base.alpha_radps2(t - self.t_j_s))


def s_curve(*, theta_m_rad: float, t_m_s: float, t_j_s: float, accel_fraction: float,
            cruise_fraction: float) -> SCurveProfile:
    """An S-curve of t_m with jerk time t_j; the base trapezoid's t_c is cruise_fraction of
    t_m − t_j, and t_a is accel_fraction of what remains (t_d the rest).

    For t_j = k / f1 (k = 1, 2, …) the window's gain is zero at f1 (see the module doc).
    """
    _task(theta_m_rad, t_m_s)
    if not (math.isfinite(t_j_s) and 0.0 < t_j_s < t_m_s):
        raise SmoothProfileError(
            f"t_j_s = {t_j_s!r} is outside (0, t_m_s = {t_m_s!r}): the jerk time must leave "
            "time for the move")
    for name, value in (("accel_fraction", accel_fraction), ("cruise_fraction", cruise_fraction)):
        if not (math.isfinite(value) and 0.0 <= value < 1.0):
            raise SmoothProfileError(f"{name} = {value!r} is outside [0, 1)")
    t_base = t_m_s - t_j_s
    t_c = cruise_fraction * t_base
    t_a = accel_fraction * (t_base - t_c)
    base = trapezoid(theta_m_rad=theta_m_rad, t_a_s=t_a, t_c_s=t_c, t_d_s=t_base - t_c - t_a)
    return SCurveProfile(base=base, t_j_s=t_j_s)
