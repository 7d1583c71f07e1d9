"""Motion profiles of SPEC §3: Modification-1/-2/-3 and a plain trapezoid/triangle.

The joint moves from 0 to θ_m in t_m with a trapezoidal (t_c > 0) or triangular
(t_c = 0) velocity profile: acceleration for t_a, constant speed ω_max for t_c,
deceleration for t_d, then rest. The three Modifications only differ in how they
choose t_a, t_c, t_d from a design frequency f1 and their parameters; ω_max is
always θ_m / (0.5 (t_a + t_d) + t_c), so the area under ω(t) is exactly θ_m.

A design is an immutable :class:`ProfileDesign`. A parameter set whose durations
are impossible (t_a ≤ 0, t_d ≤ 0 or t_c < 0) is *not* an error: the design is
returned with ``feasibility.feasible == False`` and a reason a person can act on,
so that a sweep reports it and carries on. Arguments that make no sense at all
(NaN, t_m ≤ 0, f1 ≤ 0, ζ ∉ (0, 1)) raise :class:`ProfileArgumentError`.

Time conventions of the closed forms (``omega_radps``, ``theta_rad``,
``alpha_radps2``), with t1 = t_a, t2 = t_a + t_c:

* segments are half-open and right-continuous: [0, t1), [t1, t2), [t2, t_m), and
  rest on t < 0 and t ≥ t_m (ω = α = 0; θ = 0 before the start, θ = θ_m after);
* the deceleration segment is written ω = ω_max (t_m − t) / t_d. That is SPEC's
  ω_max (1 − (t − t_a − t_c) / t_d) with t_a + t_c + t_d = t_m substituted, so
  that ω vanishes at t_m exactly (SPEC's erratum: the paper prints t_a where t_d
  belongs). θ on that segment is θ_m − ω_max (t_m − t)² / (2 t_d), so θ(t_m) = θ_m
  to the last bit and θ is continuous at every breakpoint up to rounding;
* α is piecewise constant and takes the value of the segment that *starts* at
  a breakpoint: α(0) = ω_max / t_a, α(t1) = 0 if t_c > 0 (else −ω_max / t_d),
  α(t2) = −ω_max / t_d, α(t_m) = 0. This matches the segments of ω and a
  zero-order hold sampled at the breakpoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray: TypeAlias = NDArray[np.float64]


class ProfileArgumentError(ValueError):
    """An argument of a profile design is outside its meaningful range."""


class InfeasibleProfileError(ValueError):
    """A profile was evaluated although its design is infeasible."""


class Family(StrEnum):
    """Profile family; the value is the tag used in trial ids."""

    M1 = "M1"
    M2 = "M2"
    M3 = "M3"
    TRAPEZOID = "TRAP"
    TRAJECTORY = "trajectory"
    """A joint trajectory of one's own (:mod:`mbc_profiles.core.trajectory`)."""


@dataclass(frozen=True)
class Feasibility:
    """Whether a design can be run, and if not, every reason why (empty when feasible)."""

    reasons: tuple[str, ...] = ()

    @property
    def feasible(self) -> bool:
        return not self.reasons

    @property
    def reason(self) -> str:
        """All reasons in one line ('' when feasible)."""
        return "; ".join(self.reasons)

    def plus(self, *reasons: str) -> Feasibility:
        """This feasibility with further reasons appended."""
        return Feasibility(self.reasons + tuple(reasons))


FEASIBLE = Feasibility()


@dataclass(frozen=True)
class M1Params:
    """Modification-1: t_d = r_z π / w_d, t_c = r_c t_n, t_a = t_m − t_c − t_d."""

    r_z: float
    zeta: float
    r_c: float


@dataclass(frozen=True)
class M2Params:
    """Modification-2: t_d = t_m / 2 − r_n t_n, t_c = t_m − 2 t_d, t_a = t_d."""

    r_n: float


@dataclass(frozen=True)
class M3Params:
    """Modification-3: t_d = t_m / 2 − r_z π / w_d, t_c = t_m − 2 t_d, t_a = t_d."""

    r_z: float
    zeta: float


@dataclass(frozen=True)
class TrapezoidParams:
    """Plain trapezoid (triangle when t_c = 0) with the three durations given."""

    t_a_s: float
    t_c_s: float
    t_d_s: float


ProfileParams: TypeAlias = M1Params | M2Params | M3Params | TrapezoidParams

_FAMILY_OF: dict[type, Family] = {
    M1Params: Family.M1,
    M2Params: Family.M2,
    M3Params: Family.M3,
    TrapezoidParams: Family.TRAPEZOID,
}


def _fmt(x: float) -> str:
    """Short, readable figure for reasons (4 significant digits, no '-0')."""
    return f"{x + 0.0:.4g}"


def _finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ProfileArgumentError(f"{name} = {value!r} must be a finite number")
    return v


def _positive(name: str, value: float) -> float:
    v = _finite(name, value)
    if v <= 0.0:
        raise ProfileArgumentError(f"{name} = {value!r} is outside the allowed range (0, inf)")
    return v


def _zeta(value: float) -> float:
    v = _finite("zeta", value)
    if not 0.0 < v < 1.0:
        raise ProfileArgumentError(f"zeta = {value!r} is outside the allowed range (0, 1)")
    return v


def half_period_s(f1_hz: float) -> float:
    """t_n = 1 / (2 f1): half the period of the design mode."""
    return 1.0 / (2.0 * _positive("f1_hz", f1_hz))


def damped_rad_per_s(f1_hz: float, zeta: float) -> float:
    """w_d = 2π f1 √(1 − ζ²): the damped design frequency of Modification-1 and -3."""
    return 2.0 * math.pi * _positive("f1_hz", f1_hz) * math.sqrt(1.0 - _zeta(zeta) ** 2)


@dataclass(frozen=True)
class ProfileDesign:
    """One velocity profile: its family, parameters, task and derived durations.

    Build it with :func:`modification_1`, :func:`modification_2`,
    :func:`modification_3`, :func:`trapezoid` or :func:`design_profile`.
    ``omega_max_radps`` is NaN when the durations leave no positive area to put
    θ_m under (then the design is infeasible anyway). ``f1_hz`` is the design
    frequency (None for a plain trapezoid, which has none).
    """

    family: Family
    params: ProfileParams
    theta_m_rad: float
    t_m_s: float
    f1_hz: float | None
    t_a_s: float
    t_c_s: float
    t_d_s: float
    omega_max_radps: float
    feasibility: Feasibility = FEASIBLE

    def __post_init__(self) -> None:
        if _FAMILY_OF.get(type(self.params)) is not self.family:
            raise ProfileArgumentError(
                f"params of type {type(self.params).__name__} do not belong to family "
                f"{self.family.value}")

    @property
    def feasible(self) -> bool:
        return self.feasibility.feasible

    @property
    def accel_radps2(self) -> float:
        """Joint acceleration on [0, t_a): ω_max / t_a."""
        return self.omega_max_radps / self.t_a_s if self.t_a_s > 0.0 else math.nan

    @property
    def decel_radps2(self) -> float:
        """Joint acceleration on [t_a + t_c, t_m): −ω_max / t_d (negative for θ_m > 0)."""
        return -self.omega_max_radps / self.t_d_s if self.t_d_s > 0.0 else math.nan

    @property
    def peak_abs_alpha_radps2(self) -> float:
        """Largest |α| of the profile."""
        return max(abs(self.accel_radps2), abs(self.decel_radps2))

    def _require_feasible(self) -> None:
        if not self.feasible:
            raise InfeasibleProfileError(
                f"cannot evaluate an infeasible {self.family.value} profile: "
                f"{self.feasibility.reason}")

    def _segments(self, t_s: ArrayLike) -> tuple[FloatArray, list[NDArray[np.bool_]]]:
        self._require_feasible()
        t = np.asarray(t_s, dtype=np.float64)
        if np.isnan(t).any():
            raise ProfileArgumentError("t_s contains NaN; give finite times (±inf are allowed)")
        t1 = self.t_a_s
        t2 = self.t_a_s + self.t_c_s
        accel = (t >= 0.0) & (t < t1)
        cruise = (t >= t1) & (t < t2)
        decel = (t >= t2) & (t < self.t_m_s)
        return t, [accel, cruise, decel]

    def omega_radps(self, t_s: ArrayLike) -> FloatArray:
        """Joint speed ω(t), rad/s (vectorised; 0 before 0 and from t_m on)."""
        t, (accel, cruise, decel) = self._segments(t_s)
        w = self.omega_max_radps
        out = np.select(
            [accel, cruise, decel],
            [w * t / self.t_a_s, np.full_like(t, w), w * (self.t_m_s - t) / self.t_d_s],
            default=0.0,
        )
        return np.asarray(out, dtype=np.float64)

    def theta_rad(self, t_s: ArrayLike) -> FloatArray:
        """Joint angle θ(t) = ∫₀ᵗ ω, rad: 0 before 0, θ_m exactly from t_m on."""
        t, (accel, cruise, decel) = self._segments(t_s)
        w = self.omega_max_radps
        rest_value = np.where(t >= self.t_m_s, self.theta_m_rad, 0.0)
        out = np.select(
            [accel, cruise, decel],
            [
                0.5 * w * t * t / self.t_a_s,
                w * (0.5 * self.t_a_s + (t - self.t_a_s)),
                self.theta_m_rad - 0.5 * w * (self.t_m_s - t) ** 2 / self.t_d_s,
            ],
            default=rest_value,
        )
        return np.asarray(out, dtype=np.float64)

    def alpha_radps2(self, t_s: ArrayLike) -> FloatArray:
        """Joint acceleration α(t), rad/s², right-continuous at the breakpoints."""
        t, (accel, cruise, decel) = self._segments(t_s)
        out = np.select(
            [accel, cruise, decel],
            [np.full_like(t, self.accel_radps2), np.zeros_like(t),
             np.full_like(t, self.decel_radps2)],
            default=0.0,
        )
        return np.asarray(out, dtype=np.float64)


@dataclass(frozen=True)
class TrapezoidDerived:
    """A move made from one trapezoid (shaped, jerk-filtered): its angle and feasibility are
    the base's, and its segments start where the base's do, shifted."""

    base: ProfileDesign

    @property
    def theta_m_rad(self) -> float:
        return self.base.theta_m_rad

    @property
    def feasibility(self) -> Feasibility:
        return self.base.feasibility

    @property
    def feasible(self) -> bool:
        return self.base.feasible

    def _base_breakpoints(self) -> FloatArray:
        """Where a segment of the base's ω starts: 0, t_a, t_a + t_c, t_m."""
        b = self.base
        return np.array([0.0, b.t_a_s, b.t_a_s + b.t_c_s, b.t_m_s])


def _omega_max(theta_m_rad: float, t_a_s: float, t_c_s: float, t_d_s: float) -> float:
    """ω_max = θ_m / (0.5 (t_a + t_d) + t_c); NaN when that denominator is not positive."""
    denominator = 0.5 * (t_a_s + t_d_s) + t_c_s
    return theta_m_rad / denominator if denominator > 0.0 else math.nan


def _duration_reasons(t_a_s: float, t_c_s: float, t_d_s: float, *, why_a: str, why_c: str,
                      why_d: str) -> tuple[str, ...]:
    reasons: list[str] = []
    if t_a_s <= 0.0:
        reasons.append(f"t_a = {_fmt(t_a_s)} s ≤ 0: {why_a}")
    if t_c_s < 0.0:
        reasons.append(f"t_c = {_fmt(t_c_s)} s < 0: {why_c}")
    if t_d_s <= 0.0:
        reasons.append(f"t_d = {_fmt(t_d_s)} s ≤ 0: {why_d}")
    return tuple(reasons)


def _task(theta_m_rad: float, t_m_s: float) -> tuple[float, float]:
    return _finite("theta_m_rad", theta_m_rad), _positive("t_m_s", t_m_s)


def modification_1(*, theta_m_rad: float, t_m_s: float, f1_hz: float, r_z: float, zeta: float,
                   r_c: float) -> ProfileDesign:
    """Modification-1: deceleration lasting r_z half-periods of the damped design mode."""
    theta_m, t_m = _task(theta_m_rad, t_m_s)
    r_z, r_c = _finite("r_z", r_z), _finite("r_c", r_c)
    w_d = damped_rad_per_s(f1_hz, zeta)
    t_n = half_period_s(f1_hz)
    t_d = r_z * math.pi / w_d
    t_c = r_c * t_n
    t_a = t_m - t_c - t_d
    reasons = _duration_reasons(
        t_a, t_c, t_d,
        why_a=(f"t_d + t_c = {_fmt(t_d)} + {_fmt(t_c)} s exceeds t_m = {_fmt(t_m)} s; "
               "lower r_z or r_c, or lengthen t_m"),
        why_c=f"r_c = {_fmt(r_c)} must be ≥ 0",
        why_d=f"r_z = {_fmt(r_z)} must be > 0",
    )
    return ProfileDesign(
        family=Family.M1, params=M1Params(r_z=r_z, zeta=float(zeta), r_c=r_c),
        theta_m_rad=theta_m, t_m_s=t_m, f1_hz=float(f1_hz), t_a_s=t_a, t_c_s=t_c, t_d_s=t_d,
        omega_max_radps=_omega_max(theta_m, t_a, t_c, t_d), feasibility=Feasibility(reasons))


def _symmetric(family: Family, params: M2Params | M3Params, *, theta_m: float, t_m: float,
               f1_hz: float, t_d: float, why_d: str, why_c: str) -> ProfileDesign:
    """Modification-2/-3 share t_a = t_d and t_c = t_m − 2 t_d."""
    t_c = t_m - 2.0 * t_d
    t_a = t_d
    reasons: list[str] = []
    if t_c < 0.0:
        reasons.append(f"t_c = {_fmt(t_c)} s < 0: {why_c}")
    if t_d <= 0.0:  # t_a = t_d, so this is also t_a ≤ 0: one reason, not two
        reasons.append(f"t_a = t_d = {_fmt(t_d)} s ≤ 0: {why_d}")
    return ProfileDesign(
        family=family, params=params, theta_m_rad=theta_m, t_m_s=t_m, f1_hz=float(f1_hz),
        t_a_s=t_a, t_c_s=t_c, t_d_s=t_d, omega_max_radps=_omega_max(theta_m, t_a, t_c, t_d),
        feasibility=Feasibility(tuple(reasons)))


def modification_2(*, theta_m_rad: float, t_m_s: float, f1_hz: float,
                   r_n: float) -> ProfileDesign:
    """Modification-2: symmetric ramps shortened by r_n design half-periods each."""
    theta_m, t_m = _task(theta_m_rad, t_m_s)
    r_n = _finite("r_n", r_n)
    t_n = half_period_s(f1_hz)
    shift = r_n * t_n
    t_d = 0.5 * t_m - shift
    r_n_limit = 0.5 * t_m / t_n
    return _symmetric(
        Family.M2, M2Params(r_n=r_n), theta_m=theta_m, t_m=t_m, f1_hz=f1_hz, t_d=t_d,
        why_d=(f"r_n t_n = {_fmt(shift)} s reaches t_m/2 = {_fmt(0.5 * t_m)} s; "
               f"r_n must be < t_m / (2 t_n) = {r_n_limit:.5g}; lower r_n or lengthen t_m"),
        why_c=f"r_n = {_fmt(r_n)} must be ≥ 0 (t_d would exceed t_m/2)",
    )


def modification_3(*, theta_m_rad: float, t_m_s: float, f1_hz: float, r_z: float,
                   zeta: float) -> ProfileDesign:
    """Modification-3: symmetric ramps, each shortened by t_1m = r_z π / w_d."""
    theta_m, t_m = _task(theta_m_rad, t_m_s)
    r_z = _finite("r_z", r_z)
    w_d = damped_rad_per_s(f1_hz, zeta)
    t_1m = r_z * math.pi / w_d
    t_d = 0.5 * t_m - t_1m
    return _symmetric(
        Family.M3, M3Params(r_z=r_z, zeta=float(zeta)), theta_m=theta_m, t_m=t_m, f1_hz=f1_hz,
        t_d=t_d,
        why_d=(f"t_1m = r_z π / w_d = {_fmt(t_1m)} s reaches t_m/2 = {_fmt(0.5 * t_m)} s; "
               "lower r_z or ζ, or lengthen t_m"),
        why_c=f"r_z = {_fmt(r_z)} must be ≥ 0 (t_d would exceed t_m/2)",
    )


def trapezoid(*, theta_m_rad: float, t_a_s: float, t_c_s: float,
              t_d_s: float) -> ProfileDesign:
    """Plain trapezoid (triangle when t_c = 0): t_m = t_a + t_c + t_d."""
    theta_m = _finite("theta_m_rad", theta_m_rad)
    t_a, t_c, t_d = _finite("t_a_s", t_a_s), _finite("t_c_s", t_c_s), _finite("t_d_s", t_d_s)
    t_m = t_a + t_c + t_d
    reasons = _duration_reasons(
        t_a, t_c, t_d, why_a="give a positive acceleration time",
        why_c="give a non-negative constant-speed time (0 for a triangle)",
        why_d="give a positive deceleration time")
    return ProfileDesign(
        family=Family.TRAPEZOID, params=TrapezoidParams(t_a_s=t_a, t_c_s=t_c, t_d_s=t_d),
        theta_m_rad=theta_m, t_m_s=t_m, f1_hz=None, t_a_s=t_a, t_c_s=t_c, t_d_s=t_d,
        omega_max_radps=_omega_max(theta_m, t_a, t_c, t_d), feasibility=Feasibility(reasons))


def design_profile(params: ProfileParams, *, theta_m_rad: float, t_m_s: float | None = None,
                   f1_hz: float | None = None) -> ProfileDesign:
    """Design from a parameter value: the one entry point sweeps use.

    t_m_s and f1_hz are required for the Modifications; a trapezoid takes its
    durations from its parameters, so t_m_s, if given, must equal their sum.
    """
    if isinstance(params, TrapezoidParams):
        design = trapezoid(theta_m_rad=theta_m_rad, t_a_s=params.t_a_s, t_c_s=params.t_c_s,
                           t_d_s=params.t_d_s)
        if t_m_s is not None and not math.isclose(t_m_s, design.t_m_s, rel_tol=1e-12):
            raise ProfileArgumentError(
                f"t_m_s = {t_m_s!r} contradicts t_a + t_c + t_d = {design.t_m_s!r} s of the "
                "trapezoid; omit t_m_s")
        return design
    if t_m_s is None or f1_hz is None:
        raise ProfileArgumentError(
            f"{_FAMILY_OF[type(params)].value} needs both t_m_s and f1_hz")
    if isinstance(params, M1Params):
        return modification_1(theta_m_rad=theta_m_rad, t_m_s=t_m_s, f1_hz=f1_hz,
                              r_z=params.r_z, zeta=params.zeta, r_c=params.r_c)
    if isinstance(params, M2Params):
        return modification_2(theta_m_rad=theta_m_rad, t_m_s=t_m_s, f1_hz=f1_hz,
                              r_n=params.r_n)
    return modification_3(theta_m_rad=theta_m_rad, t_m_s=t_m_s, f1_hz=f1_hz, r_z=params.r_z,
                          zeta=params.zeta)
