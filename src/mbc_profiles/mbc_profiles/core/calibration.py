"""The twin calibrated to a table of measured results (issue #13, SPEC §8).

Rankings within a family are set by the product f1 · t_m, so the twin must be calibratable
from a rig's own trial results, not only from a modal test. Given measured values y_i of
some trials (a :class:`~mbc_profiles.core.results_table.ResultsTable`: reductions in % or
residual RMS in m/s²), one parameter θ of the twin is fitted:

- ``plant-f1``: the plant's mode-1 calibration target f1 (Hz). The plant is rebuilt for each
  value through its bending-stiffness factor κ (f1 ≈ f1_nominal √(κ / κ_nominal): one
  eigen-solve per value instead of the calibration's root search); the exact f1 of κ
  (CalibrationTarget.mode_1_hz) is what is reported; or
- ``time-scale``: a factor s on the time base of the executed motion (the motion is the
  designed one run s times slower, θ_exec(t) = θ(t / s), the residual window starting at
  s · t_m), at the arm's own plant.

**The model** is the twin's batch chain: each trial's myRIO command
(mbc_profiles.core.trial.plan_trial), the plant, the G-Link with the trial's own noise seed,
the residual RMS (mbc_profiles.core.trial.residual_rms_of_trials), and reductions vs the arm's
reference by mbc_daq.core.analysis.reduction_table. The plant is linear in the command while
no torque saturates, so its sensor specific force is the command convolved with the plant's
impulse response (one plant run per θ instead of one per trial and θ; equal to the stepped
plant to ≈ 1e-13 relative). The fit's trials are then run through the batch engine itself at
the best value (``engine_check``, plant-f1 only) to confirm it. The time-scaled command is
not re-quantised to the 12-bit DAC (its values lie between codes).

**The objective** is least squares, J(θ) = Σ r_i(θ)², with r_i = y_i − m_i(θ) in points for
reductions and r_i = 100 · ln(y_i / m_i(θ)) (≈ % of the RMS) for RMS. It is minimised by a
scan over [low, high] (``scan_points`` values) and then a bounded Brent fit between the
best scan point's neighbours. No rank term enters J (it is not differentiable and would
break the interval below); the ranks are judged by Spearman's ρ instead.

**The interval** is the profile-likelihood one for Gaussian residuals of one scale σ:
{θ : (J(θ) − J_min) / σ̂² ≤ χ²₁(confidence)}, σ̂² = max(J_min / (n − 1), σ₀²), the connected
part around the best value (its ends found by Brent's root finder between scan points); an
end that lies beyond the scan range is reported as None. σ₀ (``sigma_floor``) keeps a
table the twin fits exactly from giving a zero-width interval. Scan values outside that
interval that the same test cannot exclude are listed (``also_compatible``).

**Agreement** before (at the nominal value: the arm's own plant f1, or s = 1) and after (at
the best): Spearman's ρ (scipy.stats.spearmanr) of measured against model values and the
mean absolute residual. **Unexplained trials**: those whose residual at the best value
exceeds max(3 × its robust scale (1.4826 × MAD), ``tolerance``), each with the model's
*linear bound*: the range of values the model takes for that trial over the whole scan,
and whether the measurement lies outside it (then no value of θ in the range explains it).

**What a fit changes.** A plant-f1 fit changes the arm (its calibration target: the CLI
writes the arm file); a time-scale fit changes the task: :func:`time_scaled_task` is the task
whose designs are the executed motions (t_m · s against the design f1 / s).
:func:`twin_point` puts the twin at a reported value (mbc_profiles.core.recommendation runs
every design there); :meth:`LinearTwin.floor_rms` is the sensor floor of a trial.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import brentq, minimize_scalar
from scipy.stats import chi2, spearmanr

from mbc_daq.core.analysis import ReferenceRule, TrialMeasurement, reduction_table
from mbc_plant.core.arm_model import ArmModel
from mbc_plant.core.definition_io import DefinitionError
from mbc_plant.core.modal import calibrate_stiffness_scale, in_plane_modes
from mbc_plant.core.plant import PlantModel, simulate
from mbc_plant.core.rig import ArmGeometry
from mbc_profiles.core.command import trial_tick_count
from mbc_profiles.core.doe import Trial
from mbc_profiles.core.results_table import REDUCTION, RMS, ResultsTable
from mbc_profiles.core.task import TaskDefinition, task_from_mapping
from mbc_profiles.core.trial import (
    SweepSettings,
    TrialPlan,
    plan_trial,
    residual_rms_of_trials,
    run_trial,
)

FloatArray = npt.NDArray[np.float64]

IMPULSE_V = 1e-3
"""Height of the command impulse whose response is the plant's (far below any torque limit)."""
CONFIDENCE = 0.95
DEFAULT_SCAN_POINTS = 25
XTOL = 1e-4
"""Relative tolerance of the local fit and of the interval's ends (0.01 %: far inside any
interval a table gives)."""


class CalibrationError(ValueError):
    """The calibration cannot run as asked; the message names the input and what to change."""


# -- what is calibrated: the arm and its task -------------------------------------------------

@dataclass(frozen=True)
class CalibrationTarget:
    """An arm, its task's trials (ids as the sweep writes them), the sweep settings the table
    was measured with and the task's reference rule (mbc_profiles.calibrate builds it from
    the arm and task files)."""

    arm: ArmModel
    settings: SweepSettings
    trials: tuple[Trial, ...]
    reference: ReferenceRule = field(default_factory=ReferenceRule)

    @property
    def arm_key(self) -> str:
        return self.arm.key

    @property
    def geometry(self) -> ArmGeometry:
        return self.arm.geometry

    @property
    def nominal_stiffness_scale(self) -> float:
        """The twin's own bending-stiffness factor: its calibration's, or 1 (first
        principles) for an arm without a mode-1 target."""
        target = self.settings.plant_target_hz(self.arm)
        return 1.0 if target is None else self.stiffness_scale(target)

    @property
    def nominal_f1_hz(self) -> float:
        """The twin's own plant f1: its calibration target, or its first-principles mode 1."""
        target = self.settings.plant_target_hz(self.arm)
        return self.mode_1_hz(1.0) if target is None else target

    @property
    def joint_stiffness_nm_per_rad(self) -> float:
        return self.settings.rig.gearbox.stiffness_nm_per_rad

    def stiffness_scale(self, f1_hz: float) -> float:
        """The bending-stiffness factor that puts the plant's mode 1 at f1_hz (what a plant
        calibrated to f1_hz is built with)."""
        return calibrate_stiffness_scale(self.geometry, target_f1_hz=f1_hz,
                                         joint_stiffness_nm_per_rad=self.joint_stiffness_nm_per_rad,
                                         n_elements=self.settings.n_elements)

    def mode_1_hz(self, stiffness_scale: float) -> float:
        """Mode 1 (on the joint spring, output held: the calibration's f1) at that factor."""
        modes = in_plane_modes(self.geometry, n_modes=1, n_elements=self.settings.n_elements,
                               joint_stiffness_nm_per_rad=self.joint_stiffness_nm_per_rad,
                               stiffness_scale=stiffness_scale)
        return float(modes.frequencies_hz[0])

    def build_plant(self, stiffness_scale: float) -> PlantModel:
        s = self.settings
        return PlantModel.build(self.geometry, rig=s.rig, stiffness_scale=stiffness_scale,
                                n_modes=s.n_modes, n_elements=s.n_elements)


# -- the fitted parameters ---------------------------------------------------------------------

@dataclass(frozen=True)
class Parameter:
    """A calibratable parameter: its unit, its nominal value and default scan range."""

    name: str
    unit: str
    nominal: Callable[[CalibrationTarget], float]
    default_range: Callable[[CalibrationTarget], tuple[float, float]]
    doc: str


def _f1_range(t: CalibrationTarget) -> tuple[float, float]:
    return 0.75 * t.nominal_f1_hz, 1.25 * t.nominal_f1_hz


PARAMETERS: dict[str, Parameter] = {
    "plant-f1": Parameter(name="plant-f1", unit="Hz", nominal=lambda t: t.nominal_f1_hz,
                          default_range=_f1_range,
                          doc="the plant's mode-1 calibration target"),
    "time-scale": Parameter(name="time-scale", unit="", nominal=lambda t: 1.0,
                            default_range=lambda t: (0.85, 1.15),
                            doc="the executed motion's time base (s > 1: slower)"),
}


# -- the model ---------------------------------------------------------------------------------

def time_scaled_command(volts_v: FloatArray, *, scale: float, n_ticks: int) -> FloatArray:
    """The command of the motion run ``scale`` times slower: cell averages over each control
    period of ω(t / s) / s, i.e. V'_k = Θ((k + 1)/s) − Θ(k/s) in ticks, Θ the running sum of
    V (piecewise linear, constant after the record: the arm is at rest)."""
    v = np.asarray(volts_v, dtype=np.float64)
    knots = np.concatenate([[0.0], np.cumsum(v)])
    edges = np.arange(n_ticks + 1, dtype=np.float64) / scale
    theta = np.interp(edges, np.arange(knots.size, dtype=np.float64), knots)
    return np.asarray(np.diff(theta), dtype=np.float64)


def time_scaled_task(base: Mapping[str, Any], *, scale: float, design_f1_hz: float,
                     source: str = "calibrated task") -> tuple[dict[str, Any], TaskDefinition]:
    """A task file's mapping whose designs are the base task's motions run ``scale`` times
    slower: t_m · s against the design f1 / s (every family's durations are t_m or 1 / f1
    times its parameters, so each trial moves θ(t / s): time_scaled_command's motion, then
    quantised by the sweep's DAC), and the strict reader's TaskDefinition of it.
    ``design_f1_hz``: the base task's design f1 as the sweep resolved it."""
    if not (math.isfinite(scale) and scale > 0.0):
        raise CalibrationError(f"scale = {scale!r} must be finite and > 0")
    out = copy.deepcopy(dict(base))
    out["t_m_s"] = float(base["t_m_s"]) * scale
    out["design_f1_hz"] = design_f1_hz / scale
    try:
        return out, task_from_mapping(out, source=source)
    except DefinitionError as err:
        raise CalibrationError(str(err)) from None


def impulse_response(plant: PlantModel, n_ticks: int) -> FloatArray:
    """The sensor's bending specific force (m/s² per V) after a one-tick unit command."""
    command = np.zeros(n_ticks)
    command[0] = IMPULSE_V
    out = simulate(plant, command)
    if bool(np.any(out.torque_saturated)):
        raise CalibrationError("the plant saturates on a 1 mV impulse: it is not linear")
    return np.asarray(out.sensor_specific_force_mps2[:, 0] / IMPULSE_V, dtype=np.float64)


def _convolve(commands: FloatArray, h: FloatArray) -> FloatArray:
    n = commands.shape[1]
    size = 1 << math.ceil(math.log2(2 * n))
    out = np.fft.irfft(np.fft.rfft(commands, size, axis=1) * np.fft.rfft(h, size), size, axis=1)
    return np.asarray(out[:, :n], dtype=np.float64)


class LinearTwin:
    """The twin's residual RMS of some trials as a function of plant f1 and time scale."""

    def __init__(self, target: CalibrationTarget, trial_ids: Sequence[str]) -> None:
        self.target = target
        by_id = {t.trial_id: t for t in target.trials}
        missing = [tid for tid in trial_ids if tid not in by_id]
        if missing:
            raise CalibrationError(f"trials not in {target.arm_key}'s design: "
                                   f"{', '.join(missing)}")
        plant = PlantModel.build(target.geometry, rig=target.settings.rig,
                                 n_modes=target.settings.n_modes,
                                 n_elements=target.settings.n_elements)  # only its inertia
        self.plans: dict[str, TrialPlan] = {
            tid: plan_trial(by_id[tid], plant=plant, settings=target.settings)
            for tid in dict.fromkeys(trial_ids)}
        feasible = [tid for tid, p in self.plans.items() if p.command is not None]
        self.infeasible: dict[str, str] = {
            tid: p.rig_check.feasibility.reason
            for tid, p in self.plans.items() if p.command is None}
        self.ids = tuple(feasible)
        lengths = {len(self.plans[tid].command.volts_v) for tid in feasible}  # type: ignore[union-attr]
        t_ms = {self.plans[tid].trial.profile.t_m_s for tid in feasible}
        if len(lengths) > 1 or len(t_ms) > 1:
            raise CalibrationError("the trials' motions differ in length (t_m): one arm's "
                                   "task has one t_m")
        self.t_m_s = t_ms.pop() if t_ms else 0.0
        self._volts = (np.vstack([self.plans[tid].command.volts_v  # type: ignore[union-attr]
                                  for tid in feasible]) if feasible else np.zeros((0, 0)))
        self._h: dict[float, FloatArray] = {}
        self.evaluations = 0

    def _response(self, stiffness_scale: float, n_ticks: int) -> FloatArray:
        h = self._h.get(stiffness_scale)
        if h is None or h.size < n_ticks:
            h = impulse_response(self.target.build_plant(stiffness_scale), n_ticks)
            self._h[stiffness_scale] = h
        return h[:n_ticks]

    def rms(self, *, stiffness_scale: float, time_scale: float = 1.0) -> dict[str, float]:
        """Residual RMS (m/s²) of every feasible trial for the plant with this bending-stiffness
        factor and the motion run at this time scale."""
        if not self.ids:
            return {}
        self.evaluations += 1
        settings = self.target.settings
        rate = settings.rig.control_rate_hz
        t_m = self.t_m_s * time_scale
        n = trial_tick_count(t_m_s=t_m, t_r_s=settings.t_r_s, control_rate_hz=rate)
        volts = self._volts if time_scale == 1.0 else np.vstack(
            [time_scaled_command(v, scale=time_scale, n_ticks=n) for v in self._volts])
        force = _convolve(volts, self._response(stiffness_scale, volts.shape[1]))
        rms = residual_rms_of_trials(self.ids, force, t_m_s=t_m, settings=settings)
        return {tid: float(v) for tid, v in zip(self.ids, rms, strict=True)}


    def floor_rms(self, trial_id: str, *, time_scale: float = 1.0) -> float:
        """The residual RMS of this trial's G-Link reading a plant at rest (noise and 12-bit
        quantisation only): the sensor floor of SPEC §7, with the trial's own noise seed."""
        settings = self.target.settings
        t_m = self.t_m_s * time_scale
        n = trial_tick_count(t_m_s=t_m, t_r_s=settings.t_r_s,
                             control_rate_hz=settings.rig.control_rate_hz)
        rms = residual_rms_of_trials([trial_id], np.zeros((1, n)), t_m_s=t_m, settings=settings)
        return float(rms[0])


def twin_point(target: CalibrationTarget, parameter: str, value: float) -> tuple[float, float]:
    """(bending-stiffness factor, time scale) of the twin at a reported parameter value: the
    plant calibrated to that f1 (plant-f1), or the arm's own plant with the motion run at
    that time scale (time-scale)."""
    if parameter == "plant-f1":
        return target.stiffness_scale(value), 1.0
    if parameter == "time-scale":
        return target.nominal_stiffness_scale, value
    raise CalibrationError(f"parameter = {parameter!r}; known: {', '.join(PARAMETERS)}")


def model_values(rms: Mapping[str, float], *, target: CalibrationTarget, quantity: str,
                 ids: Sequence[str]) -> dict[str, float]:
    """The model's value of each trial of ``ids`` (reduction % by reduction_table, or RMS)."""
    if quantity == RMS:
        return {tid: rms[tid] for tid in ids}
    by_id = {t.trial_id: t for t in target.trials}
    report = reduction_table(
        [TrialMeasurement(trial_id=tid, arm=target.arm_key,
                          family=by_id[tid].family, params=dict(by_id[tid].params),
                          rms_mps2=value) for tid, value in rms.items()],
        rule=target.reference)
    rows = {r.trial_id: r.reduction_pct for r in report.rows}
    missing = [tid for tid in ids if rows.get(tid) is None]
    if missing:
        ref = report.reference(target.arm_key)
        raise CalibrationError(f"no model reduction for {', '.join(missing)} "
                               f"({ref.note or 'no reference'})")
    return {tid: float(rows[tid]) for tid in ids}  # type: ignore[arg-type]


# -- the fit -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class FitOptions:
    parameter: str = "plant-f1"
    low: float | None = None
    high: float | None = None
    """The scan range; None: the parameter's default range."""
    scan_points: int = DEFAULT_SCAN_POINTS
    sigma_floor: float | None = None
    """σ₀ of the interval, in the residual's unit; None: 0.1 (points, or % of the RMS)."""
    tolerance: float | None = None
    """The least residual called unexplained; None: 2 points, or 10 % of the RMS."""
    confidence: float = CONFIDENCE
    engine_check: bool = True

    def __post_init__(self) -> None:
        if self.parameter not in PARAMETERS:
            raise CalibrationError(f"parameter = {self.parameter!r}; known: "
                                   f"{', '.join(PARAMETERS)}")
        if not 5 <= self.scan_points <= 1000:
            raise CalibrationError(f"scan_points = {self.scan_points} must be in [5, 1000]")
        for name in ("low", "high", "sigma_floor", "tolerance"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0.0):
                raise CalibrationError(f"{name} = {v!r} must be finite and > 0")
        if self.low is not None and self.high is not None and not self.low < self.high:
            raise CalibrationError(f"low = {self.low} must be < high = {self.high}")
        if not 0.0 < self.confidence < 1.0:
            raise CalibrationError(f"confidence = {self.confidence!r} must lie in (0, 1)")


@dataclass(frozen=True)
class Agreement:
    value: float
    """The parameter's value."""
    spearman_rho: float
    mean_abs_error: float
    """Mean |r_i| (points, or % of the RMS)."""
    objective: float
    model: dict[str, float]


@dataclass(frozen=True)
class Unexplained:
    trial_id: str
    measured: float
    model: float
    residual: float
    bound: tuple[float, float]
    """The model's values for this trial over the scan range (its linear bound)."""
    outside_bound: bool


@dataclass(frozen=True)
class Calibration:
    arm_key: str
    parameter: str
    unit: str
    quantity: str
    residual_unit: str
    trial_ids: tuple[str, ...]
    unused: tuple[tuple[str, str], ...]
    """(trial id, why not fitted): no value, or infeasible in the twin."""
    best: float
    interval: tuple[float | None, float | None]
    confidence: float
    sigma: float
    """σ̂ of the interval."""
    scan: tuple[tuple[float, float], ...]
    """(θ, J(θ)) of the scan."""
    also_compatible: tuple[float, ...]
    before: Agreement
    after: Agreement
    unexplained: tuple[Unexplained, ...]
    threshold: float
    """Residuals above this are unexplained."""
    engine_check_max_diff: float | None
    """Max |model − batch engine| at the best value (None: not run)."""
    evaluations: int


def residuals(y: npt.ArrayLike, m: npt.ArrayLike, quantity: str) -> FloatArray:
    """r = y − m (points) for reductions, 100 ln(y / m) (≈ % of the RMS) for RMS."""
    ya, ma = np.asarray(y, dtype=np.float64), np.asarray(m, dtype=np.float64)
    if quantity == RMS:
        return np.asarray(100.0 * np.log(ya / ma), dtype=np.float64)
    return np.asarray(ya - ma, dtype=np.float64)


def calibrate(table: ResultsTable, target: CalibrationTarget, *,
              options: FitOptions | None = None) -> Calibration:
    """Fit the parameter to the table (see the module doc)."""
    opts = options if options is not None else FitOptions()
    param = PARAMETERS[opts.parameter]
    quantity = table.quantity
    refs = [t.trial_id for t in target.trials if target.reference.matches(_like(t, target))]
    if quantity == REDUCTION and not refs:
        raise CalibrationError(f"{target.arm_key}'s design has no reference trial; give "
                               f"{RMS} instead of {REDUCTION}")
    twin = LinearTwin(target, [*table.trial_ids, *(refs if quantity == REDUCTION else [])])
    unused = list(table.skipped) + [(tid, f"infeasible in the twin: {why}")
                                    for tid, why in twin.infeasible.items()
                                    if tid in table.trial_ids]
    rows = [r for r in table.rows if r.trial_id not in twin.infeasible]
    if len(rows) < 4:
        raise CalibrationError(f"{table.source}: {len(rows)} row(s) of trials the twin can run; "
                               "at least 4 are needed")
    ids = [r.trial_id for r in rows]
    y = np.array([r.value for r in rows])
    if quantity == RMS and np.any(y <= 0.0):
        raise CalibrationError(f"{table.source}: an RMS of 0 cannot be compared on a log scale")
    nominal = param.nominal(target)
    low, high = param.default_range(target)
    low = opts.low if opts.low is not None else low
    high = opts.high if opts.high is not None else high

    kappa_nominal = target.nominal_stiffness_scale
    f1_nominal = target.nominal_f1_hz

    def kappa(theta: float) -> float:
        """plant-f1's θ is f1 ≈ f1_nominal · √(κ / κ_nominal) (f1 ∝ √κ while the joint
        spring is far stiffer than the link): one eigen-solve per value, no root finding;
        the exact f1 of κ (target.mode_1_hz) is what is reported."""
        return kappa_nominal * (theta / f1_nominal) ** 2 if opts.parameter == "plant-f1" \
            else kappa_nominal

    def model_at(theta: float) -> FloatArray:
        rms = twin.rms(stiffness_scale=kappa(theta),
                       time_scale=theta if opts.parameter == "time-scale" else 1.0)
        values = model_values(rms, target=target, quantity=quantity, ids=ids)
        return np.array([values[tid] for tid in ids])

    def report(theta: float) -> float:
        return target.mode_1_hz(kappa(theta)) if opts.parameter == "plant-f1" else theta

    cache: dict[float, FloatArray] = {}

    def model_cached(theta: float) -> FloatArray:
        key = float(theta)
        if key not in cache:
            cache[key] = model_at(key)
        return cache[key]

    def objective(theta: float) -> float:
        return float(np.sum(residuals(y, model_cached(theta), quantity) ** 2))

    grid = np.linspace(low, high, opts.scan_points)
    scan = [(float(th), objective(float(th))) for th in grid]
    k = int(np.argmin([j for _, j in scan]))
    lo_b, hi_b = float(grid[max(k - 1, 0)]), float(grid[min(k + 1, grid.size - 1)])
    local = minimize_scalar(objective, bounds=(lo_b, hi_b), method="bounded",
                            options={"xatol": XTOL * max(abs(float(grid[k])), 1e-9)})
    best, j_min = (float(local.x), float(local.fun)) if local.fun <= scan[k][1] else scan[k]
    n = len(ids)
    floor = opts.sigma_floor if opts.sigma_floor is not None else 0.1
    sigma2 = max(j_min / (n - 1), floor**2)
    crit = float(chi2.ppf(opts.confidence, 1))

    def excess(theta: float) -> float:
        return (objective(theta) - j_min) / sigma2 - crit

    def end(direction: int) -> float | None:
        """The interval's end on one side: bracketed by steps from the best value that
        double from 16 × the tolerance (intervals are narrow; the nearest excluded scan
        value bounds the search), then Brent's root of excess."""
        outside = [th for th, j in scan if (th - best) * direction > 0
                   and (j - j_min) / sigma2 > crit]
        if not outside:
            return None
        nearest = min(outside, key=lambda th: abs(th - best))
        inner, step = best, 16.0 * XTOL * abs(best)
        while abs(step) < abs(nearest - best):
            probe = best + direction * step
            if excess(probe) > 0.0:
                nearest = probe
                break
            inner, step = probe, 2.0 * step
        a, b = sorted((inner, nearest))
        return float(brentq(excess, a, b, xtol=XTOL * abs(best)))

    interval = (end(-1), end(+1))

    def inside(th: float) -> bool:
        return ((interval[0] is None or th >= interval[0])
                and (interval[1] is None or th <= interval[1]))

    also = tuple(th for th, j in scan if (j - j_min) / sigma2 <= crit and not inside(th))

    def agreement(theta: float) -> Agreement:
        m = model_cached(theta)
        r = residuals(y, m, quantity)
        rho = float(spearmanr(y, m).statistic) if np.ptp(y) > 0 and np.ptp(m) > 0 else math.nan
        return Agreement(value=report(theta), spearman_rho=rho,
                         mean_abs_error=float(np.mean(np.abs(r))),
                         objective=float(np.sum(r**2)),
                         model={tid: float(v) for tid, v in zip(ids, m, strict=True)})

    before, after = agreement(nominal), agreement(best)
    r_best = residuals(y, model_cached(best), quantity)
    robust = 1.4826 * float(np.median(np.abs(r_best - np.median(r_best))))
    tolerance = opts.tolerance if opts.tolerance is not None else (10.0 if quantity == RMS
                                                                   else 2.0)
    threshold = max(3.0 * robust, tolerance)
    models = np.vstack([model_cached(th) for th, _ in scan] + [model_cached(best)])
    unexplained = tuple(
        Unexplained(trial_id=tid, measured=float(y[i]), model=float(models[-1, i]),
                    residual=float(r_best[i]),
                    bound=(float(models[:, i].min()), float(models[:, i].max())),
                    outside_bound=bool(y[i] < models[:, i].min() or y[i] > models[:, i].max()))
        for i, tid in enumerate(ids) if abs(r_best[i]) > threshold)
    check = (_engine_check(twin, target, ids=ids, quantity=quantity,
                           stiffness_scale=kappa(best), model=model_cached(best))
             if opts.engine_check and opts.parameter == "plant-f1" else None)
    return Calibration(
        arm_key=target.arm_key, parameter=param.name, unit=param.unit, quantity=quantity,
        residual_unit="% of the RMS (100 ln ratio)" if quantity == RMS else "points",
        trial_ids=tuple(ids), unused=tuple(unused), best=report(best),
        interval=(None if interval[0] is None else report(interval[0]),
                  None if interval[1] is None else report(interval[1])),
        confidence=opts.confidence, sigma=math.sqrt(sigma2),
        scan=tuple((report(th), j) for th, j in scan),
        also_compatible=tuple(report(th) for th in also), before=before, after=after,
        unexplained=unexplained,
        threshold=threshold, engine_check_max_diff=check, evaluations=twin.evaluations)


def _like(trial: Trial, target: CalibrationTarget) -> TrialMeasurement:
    return TrialMeasurement(trial_id=trial.trial_id, arm=target.arm_key,
                            family=trial.family, params=dict(trial.params))


def _engine_check(twin: LinearTwin, target: CalibrationTarget, *, ids: Sequence[str],
                  quantity: str, stiffness_scale: float, model: FloatArray) -> float:
    """Max |linear model − batch engine| over the fitted trials, the engine stepping the plant
    of this bending-stiffness factor tick by tick (mbc_profiles.core.trial.run_trial)."""
    plant = target.build_plant(stiffness_scale)
    rms = {}
    for tid in twin.ids:
        run = run_trial(twin.plans[tid].trial, plant=plant, settings=target.settings)
        assert run.residual is not None
        rms[tid] = run.residual.rms_mps2
    engine = model_values(rms, target=target, quantity=quantity, ids=ids)
    return float(np.max(np.abs(np.array([engine[tid] for tid in ids]) - model)))


__all__ = ["PARAMETERS", "Agreement", "Calibration", "CalibrationError", "CalibrationTarget",
           "FitOptions", "LinearTwin", "Parameter", "Unexplained", "calibrate",
           "impulse_response", "model_values", "residuals",
           "time_scaled_command", "time_scaled_task", "twin_point"]
