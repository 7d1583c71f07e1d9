"""Optimised profiles (SPEC §7): a cubic B-spline in ω whose weights minimise the residual.

**The parametrisation.** ω(t) = Σ c_i B_i(t) on [0, t_m], cubic B-splines (de Boor's basis,
scipy.interpolate.BSpline) on the clamped knot vector 0,0,0,0, t_m/(N+1), …, N t_m/(N+1),
t_m,t_m,t_m,t_m: N uniform interior knots, N + 4 coefficients, ω ∈ C² inside. With clamped
knots ω(0) = c_0 and α(0) = 3 (c_1 − c_0) / h (h the knot spacing), likewise at t_m, so
**rest at both ends** (ω = α = 0 at 0 and t_m) is c_0 = c_1 = c_{N+2} = c_{N+3} = 0: those
four are fixed and the N inner ones are the design's weights. The **area** is linear in them,
∫ω = Σ c_i (t_{i+4} − t_i) / 4 = θ_m.

**The problem.** With the plant's linear part (mbc_profiles.core.linear_response) the
residual window of the weights c is Y c, so RMS² = cᵀ Q c on each plant considered:

* nominal: minimise cᵀ Q c on the design plant (mode 1 at the design f1): a convex QP;
* minimax over a band of plant f1 (and optionally damping): minimise s subject to
  cᵀ Q_j c / RMS_ref,j² ≤ s at every plant j of the band (the epigraph form; each constraint
  convex), i.e. the worst reduction over the band is maximised;

both subject to the area, 0 ≤ ω ≤ ω_cap and |α| ≤ α_max on a grid of
:data:`CONSTRAINT_GRID_POINTS` instants (linear inequalities in c; ω ≥ 0: the joint never
reverses), ω_cap the smaller of the requested peak-speed cap and the rig's (±10 V command,
motor speed), α_max the rig's torque limits (mbc_profiles.core.command). Solved with SLSQP
(scipy.optimize.minimize) from the flat profile (all inner weights equal, area θ_m), with
analytic gradients. The exact peaks of the result (roots of α and of the jerk) are what the
rig check sees; a grid-constrained optimum can overshoot the cap between grid points by a
hair, and then the design is infeasible with that reason. A solver that does not converge
returns the design with its message as the reason (never raises).

Costs are normalised by each plant's reference RMS (reduction = 100 (1 − √s) %), so the
objective is of order 1e-6…1; SLSQP's ftol is set accordingly (:data:`SLSQP_FTOL`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import BSpline, PPoly
from scipy.optimize import OptimizeResult, minimize

from mbc_plant.core.plant import PlantModel
from mbc_plant.core.rig import Rig
from mbc_profiles.core.command import (
    command_volts,
    max_joint_alpha_radps2,
    max_joint_speed_radps,
    trial_tick_count,
)
from mbc_profiles.core.evaluate import ArmTask, plant_for, plant_reference_rms
from mbc_profiles.core.linear_response import FloatArray, LinearResidual, linear_residual
from mbc_profiles.core.profiles import FEASIBLE, Feasibility, ProfileArgumentError
from mbc_profiles.core.trial import SweepSettings

DEGREE = 3
CONSTRAINT_GRID_POINTS = 400
SLSQP_FTOL = 1e-14
SLSQP_MAX_ITER = 500
SLSQP_LINE_SEARCH_STALL = 8
MIN_INTERIOR_KNOTS = 1
MAX_INTERIOR_KNOTS = 60


class OptimisedProfileError(ProfileArgumentError):
    """An argument of the optimised profile is outside its range."""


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


@dataclass(frozen=True)
class RigBounds:
    """The bounds the optimiser enforces: peak speed and peak |α|."""

    omega_cap_radps: float
    alpha_max_radps2: float


@dataclass(frozen=True)
class OptimisedDesign:
    """The optimiser's result: the profile, what it predicts and how it got there."""

    profile: BSplineProfile
    predicted_ratio: tuple[float, ...]
    """RMS / RMS_ref of the linear model on each plant of the objective."""
    success: bool
    message: str
    iterations: int

    @property
    def predicted_worst_reduction_percent(self) -> float:
        return 100.0 * (1.0 - max(self.predicted_ratio))


def basis_volts(knots: FloatArray, *, n_ticks: int, rig: Rig) -> FloatArray:
    """(n_ticks, N): each inner basis function's ideal speed command (V) at the ticks,
    as command_batch samples ω (ω(t_k) held over the period)."""
    t = np.arange(n_ticks) / rig.control_rate_hz
    return np.asarray(command_volts(basis_matrix(knots, t), rig=rig), dtype=np.float64)


def _initial(areas: FloatArray, t_m_s: float) -> FloatArray:
    return np.full(areas.size, t_m_s / float(areas.sum()))


def _slsqp(fun: Callable[[FloatArray], float], x0: FloatArray,
           jac: Callable[[FloatArray], FloatArray],
           constraints: list[dict[str, object]]) -> OptimizeResult:
    """SLSQP, restarted once from its own end point when its line search stalls (status 8,
    "positive directional derivative", a rounding failure near an optimum it has reached)."""
    options = {"ftol": SLSQP_FTOL, "maxiter": SLSQP_MAX_ITER}
    result = minimize(fun, x0, jac=jac, method="SLSQP", constraints=constraints,
                      options=options)
    if not result.success and result.status == SLSQP_LINE_SEARCH_STALL:
        again = minimize(fun, result.x, jac=jac, method="SLSQP", constraints=constraints,
                         options=options)
        again.nit += result.nit
        result = again
    return result


def optimise_bspline(*, theta_m_rad: float, t_m_s: float, n_interior: int,
                     models: Sequence[LinearResidual], reference_rms_mps2: Sequence[float],
                     bounds: RigBounds) -> OptimisedDesign:
    """Minimise the worst RMS / RMS_ref over ``models`` (one model: the nominal problem).

    Each model must be :func:`~mbc_profiles.core.linear_response.linear_residual` of
    :func:`basis_volts` for these knots; the weights are solved in units of the mean speed
    θ_m / t_m (so the flat profile is all ones)."""
    if not models or len(models) != len(reference_rms_mps2):
        raise OptimisedProfileError("give one reference RMS per linear model, at least one")
    if not (math.isfinite(theta_m_rad) and theta_m_rad > 0.0):
        raise OptimisedProfileError(f"theta_m_rad = {theta_m_rad!r}; give an angle > 0 rad")
    knots = clamped_knots(t_m_s, n_interior)
    areas = basis_areas(knots)[free_slice(knots)]
    w_mean = theta_m_rad / t_m_s
    grams = [m.gram() * (w_mean / ref) ** 2 for m, ref in zip(models, reference_rms_mps2,
                                                               strict=True)]
    grid = np.linspace(0.0, t_m_s, CONSTRAINT_GRID_POINTS, endpoint=False)
    b_omega = basis_matrix(knots, grid)
    b_alpha = basis_matrix(knots, grid, nu=1)
    cap = bounds.omega_cap_radps / w_mean
    a_max = bounds.alpha_max_radps2 / w_mean
    n = areas.size
    nominal = len(grams) == 1

    def split(z: FloatArray) -> FloatArray:
        return z if nominal else z[:n]

    linear_rows = np.vstack([-b_omega, b_omega, -b_alpha, b_alpha])
    linear_rhs = np.concatenate([np.full(len(grid), cap), np.zeros(len(grid)),
                                 np.full(2 * len(grid), a_max)])

    def pad(rows: FloatArray) -> FloatArray:
        return rows if nominal else np.hstack([rows, np.zeros((rows.shape[0], 1))])

    constraints: list[dict[str, object]] = [
        {"type": "eq", "fun": lambda z: np.array([areas @ split(z) / t_m_s - 1.0]),
         "jac": lambda z: pad((areas / t_m_s)[None, :])},
        {"type": "ineq", "fun": lambda z: linear_rhs + linear_rows @ split(z),
         "jac": lambda z: pad(linear_rows)},
    ]
    x0 = _initial(areas, t_m_s)
    if nominal:
        q = grams[0]
        result = _slsqp(lambda x: float(x @ q @ x), x0, lambda x: 2.0 * q @ x, constraints)
        x = result.x
    else:
        stack = np.stack(grams)

        def band(z: FloatArray) -> FloatArray:
            x = z[:n]
            return np.asarray(z[n] - np.einsum("i,jik,k->j", x, stack, x), dtype=np.float64)

        def band_jac(z: FloatArray) -> FloatArray:
            x = z[:n]
            return np.hstack([-2.0 * stack @ x, np.ones((len(grams), 1))])

        constraints.append({"type": "ineq", "fun": band, "jac": band_jac})
        s0 = float(max(x0 @ g @ x0 for g in grams))
        objective = np.zeros(n + 1)
        objective[n] = 1.0
        result = _slsqp(lambda z: float(z[n]), np.append(x0, s0), lambda z: objective,
                        constraints)
        x = result.x[:n]
    ratios = tuple(float(math.sqrt(max(float(x @ g @ x), 0.0))) for g in grams)
    reasons: tuple[str, ...] = ()
    if not result.success:
        reasons = (f"optimiser did not converge: {result.message} "
                   f"(SLSQP status {result.status} after {result.nit} iterations); try "
                   "fewer interior knots, a looser peak-speed cap or a longer t_m",)
    coefficients = full_coefficients(knots, x * w_mean)
    profile = BSplineProfile(theta_m_rad=theta_m_rad, knots=tuple(float(k) for k in knots),
                             coefficients=tuple(float(c) for c in coefficients),
                             feasibility=Feasibility(reasons))
    return OptimisedDesign(profile=profile, predicted_ratio=ratios, success=bool(result.success),
                           message=str(result.message), iterations=int(result.nit))


RIG_MARGIN = 1e-3
"""Relative margin under the rig's (and the requested) speed and |α| limits: the grid
constraints can be exceeded between grid points by far less than this."""


@dataclass(frozen=True)
class PlantBand:
    """The plants a design is optimised over: mode 1 at centre × (1 + offset), damping
    scaled by each factor (every combination). The default is the nominal problem."""

    f1_offsets: tuple[float, ...] = (0.0,)
    damping_scales: tuple[float, ...] = (1.0,)

    def __post_init__(self) -> None:
        if not self.f1_offsets or not self.damping_scales:
            raise OptimisedProfileError("a plant band needs at least one f1 offset and one "
                                        "damping scale")
        for offset in self.f1_offsets:
            if not (math.isfinite(offset) and -0.5 < offset < 1.0):
                raise OptimisedProfileError(
                    f"f1 offset {offset!r} is outside (-0.5, 1): the arm cannot be designed "
                    "for a band that wide")

    @classmethod
    def symmetric(cls, half_width: float, *, n_points: int = 5,
                  damping_scales: tuple[float, ...] = (1.0,)) -> PlantBand:
        """f1 offsets evenly over ±half_width (n_points, the ends included)."""
        if half_width == 0.0:
            return cls(damping_scales=damping_scales)
        if n_points < 2:
            raise OptimisedProfileError(f"n_points = {n_points!r}: a band needs ≥ 2 points")
        return cls(f1_offsets=tuple(float(x) for x in np.linspace(-half_width, half_width,
                                                                  n_points)),
                   damping_scales=damping_scales)

    @property
    def half_width(self) -> float:
        return max(abs(x) for x in self.f1_offsets)


def rig_bounds(*, plant: PlantModel, rig: Rig, omega_cap_radps: float | None = None
               ) -> RigBounds:
    """The rig's limits (and an optional lower speed cap), less :data:`RIG_MARGIN`."""
    speed = max_joint_speed_radps(rig=rig)
    if omega_cap_radps is not None:
        if not (math.isfinite(omega_cap_radps) and omega_cap_radps > 0.0):
            raise OptimisedProfileError(f"omega_cap_radps = {omega_cap_radps!r}; give a "
                                        "peak-speed cap > 0 rad/s")
        speed = min(speed, omega_cap_radps)
    alpha = max_joint_alpha_radps2(j_load_kgm2=plant.modes.joint_inertia_kgm2, rig=rig)
    return RigBounds(omega_cap_radps=speed * (1.0 - RIG_MARGIN),
                     alpha_max_radps2=alpha * (1.0 - RIG_MARGIN))


def design_optimised(task: ArmTask, *, settings: SweepSettings, n_interior: int = 12,
                     band: PlantBand | None = None, omega_cap_radps: float | None = None
                     ) -> OptimisedDesign:
    """The task's optimised B-spline: nominal (band None: the plant at the design f1) or
    minimax over the band around the design f1. Each band plant's reference is the arm's
    reference run on that plant (so the objective is the worst reduction)."""
    plants_band = band if band is not None else PlantBand()
    knots = clamped_knots(task.t_m_s, n_interior)
    n_ticks = trial_tick_count(t_m_s=task.t_m_s, t_r_s=settings.t_r_s,
                               control_rate_hz=settings.rig.control_rate_hz)
    volts = basis_volts(knots, n_ticks=n_ticks, rig=settings.rig)
    models: list[LinearResidual] = []
    references: list[float] = []
    for offset in plants_band.f1_offsets:
        for damping in plants_band.damping_scales:
            plant = plant_for(task.arm_key, settings=settings,
                              f1_hz=task.design_f1_hz * (1.0 + offset), damping_scale=damping)
            models.append(linear_residual(volts, t_m_s=task.t_m_s, plant=plant,
                                          settings=settings))
            references.append(plant_reference_rms(
                task, settings=settings, f1_hz=task.design_f1_hz * (1.0 + offset),
                damping_scale=damping))
    nominal_plant = plant_for(task.arm_key, settings=settings, f1_hz=task.design_f1_hz)
    return optimise_bspline(theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s,
                            n_interior=n_interior, models=models,
                            reference_rms_mps2=references,
                            bounds=rig_bounds(plant=nominal_plant, rig=settings.rig,
                                              omega_cap_radps=omega_cap_radps))
