"""Optimised profiles (SPEC §7): a cubic B-spline in ω whose weights minimise the residual.

**The parametrisation** is mbc_profiles.core.bspline's: ω(t) = Σ c_i B_i(t), cubic, N
uniform interior knots, rest at both ends by construction, the N inner coefficients the
weights, the area linear in them.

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

import dataclasses
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import OptimizeResult, minimize

from mbc_plant.core.arm_model import ArmModel
from mbc_plant.core.plant import PlantModel
from mbc_plant.core.rig import Rig
from mbc_profiles.core.bspline import (
    BSplineProfile,
    OptimisedProfileError,
    basis_areas,
    basis_matrix,
    clamped_knots,
    free_slice,
    weights_profile,
)
from mbc_profiles.core.command import (
    command_volts,
    max_joint_alpha_radps2,
    max_joint_speed_radps,
    trial_tick_count,
)
from mbc_profiles.core.evaluate import ArmTask, plant_for, plant_reference_rms
from mbc_profiles.core.linear_response import FloatArray, LinearResidual, linear_residual
from mbc_profiles.core.profiles import Feasibility
from mbc_profiles.core.trial import SweepSettings

CONSTRAINT_GRID_POINTS = 400
SLSQP_FTOL = 1e-14
SLSQP_MAX_ITER = 500
SLSQP_LINE_SEARCH_STALL = 8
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
    weights: tuple[float, ...]
    """The inner weights in units of the mean speed θ_m / t_m (the OPT families' w1 … wN)."""
    success: bool
    """SLSQP converged (status 0)."""
    usable: bool
    """Converged, or stopped by a line-search stall (status 8) at a point that meets every
    constraint to :data:`STALL_CONSTRAINT_TOL`: a design to judge on the full chain like any
    other (docs/COMPARE.md, the L500 shortest move). Otherwise the profile is infeasible
    with the solver's message as its reason."""
    message: str
    status: int
    """SLSQP's exit mode (0: converged; 8: positive directional derivative in the line
    search; scipy.optimize's table for the others)."""
    iterations: int
    constraint_violation: float
    """Largest violation of the area (relative) and of the speed/|α| rows (in units of the
    mean speed θ_m / t_m and its rate) at the returned weights."""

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


STALL_CONSTRAINT_TOL = 1e-9


def constraint_violation(x: FloatArray, *, areas: FloatArray, t_m_s: float, rows: FloatArray,
                         rhs: FloatArray) -> float:
    """max(|area / θ_m − 1|, the linear rows' worst excess) at the weights x (units of the
    mean speed): 0 when every constraint holds."""
    area = abs(float(areas @ x) / t_m_s - 1.0)
    excess = float(np.max(-(rhs + rows @ x), initial=0.0))
    return max(area, excess)


def optimise_bspline(*, theta_m_rad: float, t_m_s: float, n_interior: int,
                     models: Sequence[LinearResidual], reference_rms_mps2: Sequence[float],
                     bounds: RigBounds, initial_weights: Sequence[float] | None = None
                     ) -> OptimisedDesign:
    """Minimise the worst RMS / RMS_ref over ``models`` (one model: the nominal problem).

    Each model must be :func:`~mbc_profiles.core.linear_response.linear_residual` of
    :func:`basis_volts` for these knots; the weights are solved in units of the mean speed
    θ_m / t_m (so the flat profile is all ones), started from ``initial_weights`` (default:
    the flat profile) scaled to the area."""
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
    if initial_weights is not None:
        start = np.asarray(initial_weights, dtype=np.float64)
        if start.shape != x0.shape or not np.all(np.isfinite(start)) or \
                not float(areas @ start) > 0.0:
            raise OptimisedProfileError(f"initial_weights: give {n} finite weights of positive "
                                        "area")
        x0 = start * (t_m_s / float(areas @ start))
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
    violation = constraint_violation(x, areas=areas, t_m_s=t_m_s, rows=linear_rows,
                                     rhs=linear_rhs)
    usable = bool(result.success) or (result.status == SLSQP_LINE_SEARCH_STALL
                                      and violation <= STALL_CONSTRAINT_TOL)
    reasons: tuple[str, ...] = ()
    if not usable:
        reasons = (f"optimiser did not converge: {result.message} "
                   f"(SLSQP status {result.status} after {result.nit} iterations, constraint "
                   f"violation {violation:.2g}); try fewer interior knots, a looser peak-speed "
                   "cap or a longer t_m",)
    weights = tuple(float(v) for v in x)
    profile = weights_profile(theta_m_rad=theta_m_rad, t_m_s=t_m_s, weights=weights)
    if reasons:
        profile = dataclasses.replace(profile, feasibility=Feasibility(reasons))
    return OptimisedDesign(profile=profile, predicted_ratio=ratios, weights=weights,
                           success=bool(result.success), usable=usable,
                           message=str(result.message), status=int(result.status),
                           iterations=int(result.nit), constraint_violation=violation)


RIG_MARGIN = 1e-3
"""Relative margin under the rig's (and the requested) speed and |α| limits: the grid
constraints can be exceeded between grid points by far less than this."""


OFFSET_DIGITS = 12
"""A band's offsets are rounded to this many decimals, so that the same plant of two bands
(−0.1 of ±0.1 and of ±0.2) is the same cached plant and basis model, not two 1e-17 apart."""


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
        return cls(f1_offsets=tuple(round(float(x), OFFSET_DIGITS)
                                    for x in np.linspace(-half_width, half_width, n_points)),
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


@functools.lru_cache(maxsize=256)
def basis_model(arm: ArmModel, *, settings: SweepSettings, t_m_s: float, n_interior: int,
                f1_hz: float, damping_scale: float = 1.0) -> LinearResidual:
    """The linear residual model of the N basis commands on one plant (cached: the plants of
    a band are shared by every design over it)."""
    knots = clamped_knots(t_m_s, n_interior)
    n_ticks = trial_tick_count(t_m_s=t_m_s, t_r_s=settings.t_r_s,
                               control_rate_hz=settings.rig.control_rate_hz)
    volts = basis_volts(knots, n_ticks=n_ticks, rig=settings.rig)
    plant = plant_for(arm, settings=settings, f1_hz=f1_hz, damping_scale=damping_scale)
    return linear_residual(volts, t_m_s=t_m_s, plant=plant, settings=settings)


def design_optimised(task: ArmTask, *, settings: SweepSettings, n_interior: int = 12,
                     band: PlantBand | None = None, omega_cap_radps: float | None = None,
                     initial_weights: Sequence[float] | None = None) -> OptimisedDesign:
    """The task's optimised B-spline: nominal (band None: the plant at the design f1) or
    minimax over the band around the design f1. Each band plant's reference is the arm's
    reference run on that plant (so the objective is the worst reduction)."""
    plants_band = band if band is not None else PlantBand()
    models: list[LinearResidual] = []
    references: list[float] = []
    for offset in plants_band.f1_offsets:
        for damping in plants_band.damping_scales:
            f1 = task.design_f1_hz * (1.0 + offset)
            models.append(basis_model(task.arm, settings=settings, t_m_s=task.t_m_s,
                                      n_interior=n_interior, f1_hz=f1, damping_scale=damping))
            references.append(plant_reference_rms(task, settings=settings, f1_hz=f1,
                                                  damping_scale=damping))
    nominal_plant = plant_for(task.arm, settings=settings, f1_hz=task.design_f1_hz)
    return optimise_bspline(theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s,
                            n_interior=n_interior, models=models,
                            reference_rms_mps2=references,
                            bounds=rig_bounds(plant=nominal_plant, rig=settings.rig,
                                              omega_cap_radps=omega_cap_radps),
                            initial_weights=initial_weights)
