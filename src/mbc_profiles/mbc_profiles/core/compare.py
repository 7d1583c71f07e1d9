"""The comparison of issue 12: every family's candidate designs for one arm and task.

The profiles are the registered families (mbc_profiles.core.families: the one registry;
every candidate is a :class:`~mbc_profiles.core.doe.Trial` made by
:func:`~mbc_profiles.core.doe.make_trial`, so its id, record and descriptor are a sweep's).
What this module adds is *which* parameters each family is tried with, per task
(:data:`CANDIDATES`, family tag → its candidates), designed for the task's design f1 and, for
the shapers, the design plant's mode-1 damping ratio ζ1:

* M1, M2, M3: the task's grid (mbc_profiles.core.doe.grid_trials, the same trial ids and so
  the same noise seeds as a sweep);
* ZV, ZVD, MZV, EI (V = 5 %), EI2, EI3: the shaper ∗ a symmetric trapezoid of t_m − the
  shaper's duration, its cruise a fraction :data:`BASE_CRUISE_FRACTIONS` of that (0 = triangle);
* SCURVE: jerk time 1/f1 and 2/f1 (the window's gain is zero at f1), symmetric, cruise
  fractions as the shapers';
* RUCKIG: ruckig's jerk-limited move of t_m for the limits :data:`RUCKIG_LIMITS` (speed,
  acceleration and jerk as multiples of θ_m/t_m, θ_m/t_m², θ_m/t_m³);
* POLY (4-5-6-7) and CYCLOIDAL: one design each;
* OPT: the optimised B-spline, nominal; OPT10 / OPT20: minimax over plant f1 ± 10 % / ± 20 %
  (mbc_profiles.core.optimised), OPT10's peak speed capped at M3's best cell's when the
  context says so (:data:`CAPPED_FAMILIES`), the others within the rig's limits. A
  solver that does not converge is a candidate without a trial, with SLSQP's message and
  status as its reason.

A candidate that cannot be designed is kept with its reason (an infeasible trial, or no
trial when not even its parameters exist), never raised.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from mbc_profiles.core.command import command_volts
from mbc_profiles.core.doe import Trial, grid_trials, make_trial
from mbc_profiles.core.evaluate import ArmTask, plant_for
from mbc_profiles.core.families import OPT_WEIGHTS, weight_names
from mbc_profiles.core.motion import MotionProfile
from mbc_profiles.core.optimised import OptimisedDesign, PlantBand, design_optimised
from mbc_profiles.core.profiles import Family
from mbc_profiles.core.shapers import DEFAULT_EI_TOLERANCE, SHAPERS
from mbc_profiles.core.trial import SweepSettings

BASE_CRUISE_FRACTIONS: tuple[float, ...] = (0.0, 0.2, 0.4, 0.6)
SCURVE_JERK_PERIODS: tuple[float, ...] = (1.0, 2.0)
RUCKIG_LIMITS: tuple[tuple[float, float, float], ...] = (
    (2.0, 6.0, 60.0), (2.0, 8.0, 100.0), (2.0, 10.0, 300.0))
"""(speed_ratio, accel_ratio, jerk_ratio) of the compared RUCKIG moves: peak acceleration 6,
8, 10 θ_m/t_m² (the triangle's is 4) with jerk times a/j = t_m/10, t_m/12.5, t_m/30; the
speed limit 2 θ_m/t_m (the triangle's peak) does not bind once t_m is stretched."""
BAND_STEP = 0.025
"""Largest spacing of the minimax band's plants (f1 offsets): the residual between two
sampled plants rose to 96 % at ±20 % with 10 % spacing (5 points), not with 2.5 %."""
OPT_HALF_WIDTHS: dict[str, float] = {"OPT": 0.0, "OPT10": 0.10, "OPT20": 0.20}
"""The band each OPT family is optimised over (plant f1 / design f1 − 1)."""
CAPPED_FAMILIES: tuple[str, ...] = ("OPT10",)
"""The OPT families held to the context's peak-speed cap (M3's best cell's peak: issue 12's
"at a peak command no higher than Modification-3's best cell"); the others to the rig's
limits only (OPT20 is the issue's robust design, "within the rig's limits")."""


class CompareError(ValueError):
    """An unknown family or an option outside its range."""


@dataclass(frozen=True)
class Candidate:
    family: str
    trial: Trial | None
    reason: str = ""
    """Why there is no trial (a design that could not be made)."""
    note: str = ""
    """How it was made (the optimiser's iterations), for the report."""

    @property
    def label(self) -> str:
        return self.trial.trial_id if self.trial is not None else f"{self.family} (none)"


@dataclass(frozen=True)
class CompareContext:
    """What the candidate makers need beyond the task."""

    settings: SweepSettings
    omega_cap_radps: float | None = None
    """Peak-speed cap of the optimised families (None: the rig's)."""


def design_plant_zeta(task: ArmTask, settings: SweepSettings) -> float:
    """ζ1 of the plant the designs are made for (mode 1 at the design f1)."""
    plant = plant_for(task.arm, settings=settings, f1_hz=task.design_f1_hz)
    return float(plant.modes.damping_ratios[0])


def _trial(task: ArmTask, family: str, params: Mapping[str, float]) -> Candidate:
    return Candidate(family, make_trial(task.arm_key, family, params, task=task.move))


def paper_candidates(family: Family) -> CandidateMaker:
    def build(task: ArmTask, ctx: CompareContext) -> list[Candidate]:
        return [Candidate(family.value, t) for t in grid_trials(
            task.arm_key, task=task.move, grid=task.definition.grid, families=(family.value,))]
    return build


def shaper_candidates(name: str) -> CandidateMaker:
    def build(task: ArmTask, ctx: CompareContext) -> list[Candidate]:
        zeta = design_plant_zeta(task, ctx.settings)
        extra = {"tolerance": DEFAULT_EI_TOLERANCE} if name == "EI" else {}
        return [_trial(task, name, {"zeta": zeta, **extra, "cruise_fraction": frac})
                for frac in BASE_CRUISE_FRACTIONS]
    return build


def scurve_candidates(task: ArmTask, ctx: CompareContext) -> list[Candidate]:
    return [_trial(task, "SCURVE", {"jerk_periods": k, "cruise_fraction": frac})
            for k in SCURVE_JERK_PERIODS for frac in BASE_CRUISE_FRACTIONS]


def ruckig_candidates(task: ArmTask, ctx: CompareContext) -> list[Candidate]:
    return [_trial(task, "RUCKIG", {"speed_ratio": v, "accel_ratio": a, "jerk_ratio": j})
            for v, a, j in RUCKIG_LIMITS]


def band_points(half_width: float) -> int:
    """Points over ±half_width spaced at most BAND_STEP apart, the ends and 0 included."""
    return 2 * math.ceil(half_width / BAND_STEP - 1e-9) + 1


def optimised_design(task: ArmTask, ctx: CompareContext, half_width: float, *,
                     initial_weights: tuple[float, ...] | None = None,
                     capped: bool = True) -> OptimisedDesign:
    """The optimiser's result for the OPT families (nominal for half_width 0, else minimax
    over design f1 × (1 ± hw)), :data:`OPT_WEIGHTS` weights, under the context's cap if
    ``capped``."""
    band = PlantBand.symmetric(half_width, n_points=band_points(half_width))
    return design_optimised(task, settings=ctx.settings, n_interior=OPT_WEIGHTS, band=band,
                            omega_cap_radps=ctx.omega_cap_radps if capped else None,
                            initial_weights=initial_weights)


def optimised_candidate(name: str, design: OptimisedDesign, task: ArmTask) -> Candidate:
    """The OPT family's trial of a design's weights; a non-converged design is a reason."""
    if not design.usable:
        return Candidate(name, None, design.profile.feasibility.reason)
    params = dict(zip(weight_names(OPT_WEIGHTS), design.weights, strict=True))
    made = _trial(task, name, params)
    worst = design.predicted_worst_reduction_percent
    how = "converged" if design.success else f"stopped ({design.message}, status " \
        f"{design.status}; constraints met to {design.constraint_violation:.1g})"
    return Candidate(name, made.trial, note=f"SLSQP {how} after {design.iterations} "
                                            f"iterations, predicted worst {worst:.3f} %")


def optimised_candidates(name: str) -> CandidateMaker:
    def build(task: ArmTask, ctx: CompareContext) -> list[Candidate]:
        try:
            design = optimised_design(task, ctx, OPT_HALF_WIDTHS[name],
                                      capped=name in CAPPED_FAMILIES)
        except ValueError as exc:  # a band the arm cannot be designed for, …: a reason
            return [Candidate(name, None, str(exc))]
        return [optimised_candidate(name, design, task)]
    return build


CandidateMaker = Callable[[ArmTask, CompareContext], list[Candidate]]

CANDIDATES: dict[str, CandidateMaker] = {
    Family.M1.value: paper_candidates(Family.M1),
    Family.M2.value: paper_candidates(Family.M2),
    Family.M3.value: paper_candidates(Family.M3),
    **{name: shaper_candidates(name) for name in SHAPERS},
    "SCURVE": scurve_candidates,
    "RUCKIG": ruckig_candidates,
    "POLY": lambda task, ctx: [_trial(task, "POLY", {})],
    "CYCLOIDAL": lambda task, ctx: [_trial(task, "CYCLOIDAL", {})],
    **{name: optimised_candidates(name) for name in OPT_HALF_WIDTHS},
}
"""Registered family tag → its candidates for a task (module docstring); every key is a
family of mbc_profiles.core.families.FAMILIES (tests/mbc_profiles/test_compare.py)."""


def check_families(names: tuple[str, ...]) -> tuple[str, ...]:
    """The names if each is a compared family; the error lists the known ones."""
    unknown = [n for n in names if n not in CANDIDATES]
    if unknown or not names:
        raise CompareError(f"unknown families {', '.join(unknown) or '(none given)'}; known: "
                           f"{', '.join(CANDIDATES)}")
    return names


def family_candidates(name: str, task: ArmTask, ctx: CompareContext) -> list[Candidate]:
    check_families((name,))
    return CANDIDATES[name](task, ctx)


def peak_command_v(profile: MotionProfile, settings: SweepSettings) -> float:
    """|peak command| of a profile, V (ω_max through the rig's gear and VCM)."""
    return abs(float(command_volts(profile.omega_max_radps, rig=settings.rig)))


def volts_to_joint_speed(volts: float, settings: SweepSettings) -> float:
    """The joint speed whose command is ``volts`` (the inverse of command_volts)."""
    if not (math.isfinite(volts) and volts > 0.0):
        raise CompareError(f"peak command {volts!r} V must be > 0")
    return volts / float(command_volts(1.0, rig=settings.rig))
