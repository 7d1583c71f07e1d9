"""The B-spline speed profile (SPEC §7): ω(t) = Σ c_i B_i(t), rest at both ends, area θ_m.

Cubic B-splines (de Boor's basis, scipy.interpolate.BSpline) on the clamped knot vector
0,0,0,0, t_m/(N+1), …, N t_m/(N+1), t_m,t_m,t_m,t_m: N uniform interior knots, N + 4
coefficients, ω ∈ C² inside. With clamped knots ω(0) = c_0 and α(0) = 3 (c_1 − c_0) / h (h the
knot spacing), likewise at t_m, so **rest at both ends** (ω = α = 0 at 0 and t_m) is
c_0 = c_1 = c_{N+2} = c_{N+3} = 0: those four are fixed and the N inner ones are the
profile's weights. The **area** is linear in them, ∫ω = Σ c_i (t_{i+4} − t_i) / 4.

:func:`weights_profile` is the family's definition from its parameters (the registry's OPT
families, mbc_profiles.core.families): N weights w, the shape only; the coefficients are
w scaled so that the area is θ_m exactly, c = w θ_m / Σ w_i a_i. So the weights of a design
made for one task rebuild it exactly for that task (the descriptor carries them), and the same
weights give the same shape for any θ_m and t_m. The optimiser (mbc_profiles.core.optimised)
finds the weights.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import BSpline, PPoly

from mbc_profiles.core.profiles import FEASIBLE, Feasibility, FloatArray, ProfileArgumentError

DEGREE = 3
MIN_INTERIOR_KNOTS = 1
MAX_INTERIOR_KNOTS = 60


class OptimisedProfileError(ProfileArgumentError):
    """An argument of the B-spline (optimised) profile is outside its range."""


def clamped_knots(t_m_s: float, n_interior: int) -> FloatArray:
    """0 ×4, N uniform interior knots, t_m ×4."""
    if not (math.isfinite(t_m_s) and t_m_s > 0.0):
        raise OptimisedProfileError(f"t_m_s = {t_m_s!r}; give a motion time > 0 s")
    if isinstance(n_interior, bool) or not (MIN_INTERIOR_KNOTS <= n_interior
                                            <= MAX_INTERIOR_KNOTS):
        raise OptimisedProfileError(f"n_interior = {n_interior!r} is outside "
                                    f"[{MIN_INTERIOR_KNOTS}, {MAX_INTERIOR_KNOTS}]")
    inner = np.linspace(0.0, t_m_s, n_interior + 2)[1:-1]
    return np.concatenate([np.zeros(DEGREE + 1), inner, np.full(DEGREE + 1, t_m_s)])


def basis_areas(knots: FloatArray) -> FloatArray:
    """∫ B_i = (t_{i+4} − t_i) / 4 for every coefficient i."""
    n = knots.size - DEGREE - 1
    return np.asarray((knots[DEGREE + 1: DEGREE + 1 + n] - knots[:n]) / (DEGREE + 1),
                      dtype=np.float64)


def free_slice(knots: FloatArray) -> slice:
    """The inner coefficients (two at each end are fixed at 0: rest at both ends)."""
    return slice(2, knots.size - DEGREE - 1 - 2)


def full_coefficients(knots: FloatArray, inner: ArrayLike) -> FloatArray:
    c = np.zeros(knots.size - DEGREE - 1)
    c[free_slice(knots)] = np.asarray(inner, dtype=np.float64)
    return c


def basis_matrix(knots: FloatArray, t_s: ArrayLike, *, nu: int = 0) -> FloatArray:
    """(len(t), N): the inner basis functions' nu-th derivative at t, 0 outside [0, t_m)."""
    t = np.asarray(t_s, dtype=np.float64)
    t_m = float(knots[-1])
    inside = (t >= 0.0) & (t < t_m)
    out = np.zeros((t.size, knots.size - DEGREE - 1 - 4))
    if inside.any():
        design = BSpline.design_matrix(t[inside], knots, DEGREE).toarray()
        if nu:
            n = knots.size - DEGREE - 1
            design = np.column_stack([
                BSpline(knots, np.eye(n)[i], DEGREE).derivative(nu)(t[inside])
                for i in range(n)])
        out[inside] = design[:, free_slice(knots)]
    return out


@dataclass(frozen=True)
class BSplineProfile:
    """ω(t) = Σ c_i B_i(t) on [0, t_m), rest outside: a MotionProfile."""

    theta_m_rad: float
    knots: tuple[float, ...]
    coefficients: tuple[float, ...]
    feasibility: Feasibility = FEASIBLE

    @property
    def t_m_s(self) -> float:
        return self.knots[-1]

    @property
    def feasible(self) -> bool:
        return self.feasibility.feasible

    @property
    def n_interior(self) -> int:
        return len(self.knots) - 2 * (DEGREE + 1)

    def _spline(self) -> BSpline:
        return BSpline(np.asarray(self.knots), np.asarray(self.coefficients), DEGREE,
                       extrapolate=False)

    def _evaluate(self, spline: BSpline, t_s: ArrayLike) -> FloatArray:
        t = np.asarray(t_s, dtype=np.float64)
        if np.isnan(t).any():
            raise OptimisedProfileError("t_s contains NaN; give finite times (±inf allowed)")
        inside = (t >= 0.0) & (t < self.t_m_s)
        out = np.zeros_like(t)
        out[inside] = spline(t[inside])
        return out

    def omega_radps(self, t_s: ArrayLike) -> FloatArray:
        return self._evaluate(self._spline(), t_s)

    def alpha_radps2(self, t_s: ArrayLike) -> FloatArray:
        return self._evaluate(self._spline().derivative(), t_s)

    def theta_rad(self, t_s: ArrayLike) -> FloatArray:
        """∫₀ᵗ ω; θ_m from t_m on (the area is θ_m by construction, to rounding)."""
        t = np.asarray(t_s, dtype=np.float64)
        theta = self._evaluate(self._spline().antiderivative(), t)
        return np.asarray(np.where(t >= self.t_m_s, self.theta_m_rad, theta),
                          dtype=np.float64)

    def _extremes(self, nu: int) -> float:
        """Largest |d^nu ω / dt^nu| over [0, t_m]: at the knots or where its derivative
        vanishes (roots of a piecewise polynomial, exact)."""
        spline = self._spline()
        f = spline.derivative(nu) if nu else spline
        roots = PPoly.from_spline(f.derivative()).roots(extrapolate=False)
        t = np.concatenate([np.asarray(self.knots), roots[np.isfinite(roots)]])
        t = np.clip(t, 0.0, self.t_m_s)
        values = np.nan_to_num(f(t))
        return float(values[np.argmax(np.abs(values))])

    @property
    def omega_max_radps(self) -> float:
        return self._extremes(0)

    @property
    def peak_abs_alpha_radps2(self) -> float:
        return abs(self._extremes(1))


def weights_profile(*, theta_m_rad: float, t_m_s: float, weights: Sequence[float]
                    ) -> BSplineProfile:
    """The profile of N inner weights on N uniform interior knots over t_m, scaled to area
    θ_m (module docstring). Weights whose area is not positive give an infeasible profile
    with that reason (ω ≡ 0), not an error."""
    if not math.isfinite(theta_m_rad):
        raise OptimisedProfileError(f"theta_m_rad = {theta_m_rad!r}; give a finite angle")
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 1 or not np.all(np.isfinite(w)):
        raise OptimisedProfileError(f"weights = {weights!r}: give N finite numbers")
    knots = clamped_knots(t_m_s, int(w.size))
    # The shape does not depend on the weights' scale; normalising first keeps θ_m / area
    # finite for weights of any size (subnormal weights overflowed it to inf, then NaN).
    largest = float(np.max(np.abs(w))) if w.size else 0.0
    if largest > 0.0:
        w = w / largest
    area = float(basis_areas(knots)[free_slice(knots)] @ w)
    feasibility = FEASIBLE
    if not area > 0.0:
        feasibility = Feasibility((f"the weights' area Σ w_i a_i = {area:.6g} s is not > 0: "
                                   "no positive scale gives the move its angle",))
        inner = np.zeros_like(w)
    else:
        inner = w * (theta_m_rad / area)
    return BSplineProfile(theta_m_rad=float(theta_m_rad),
                          knots=tuple(float(k) for k in knots),
                          coefficients=tuple(float(c) for c in full_coefficients(knots, inner)),
                          feasibility=feasibility)
