"""The comparison of issue 12: every family's best design for one arm and task, side by side.

Families and their candidates (each a MotionProfile for the task's θ_m and t_m; designed for
the task's design f1 and, for the shapers, the design plant's mode-1 damping ratio ζ1):

* M1, M2, M3: the paper's grid (mbc_profiles.core.doe.arm_trials, the same trial ids and so
  the same noise seeds as a sweep);
* ZV, ZVD, MZV, EI, EI2, EI3: the shaper ∗ a symmetric trapezoid of t_m − shaper duration,
  its cruise a fraction :data:`BASE_CRUISE_FRACTIONS` of that (0 = triangle);
* SCURVE: the 7-segment S-curve with jerk time 1/f1 (its window's gain is zero at f1),
  symmetric, cruise fractions as the shapers';
* POLY (4-5-6-7) and CYCLOIDAL: one design each;
* OPT: the optimised B-spline, nominal; OPT10 / OPT20: minimax over plant f1 ± 10 % / ± 20 %
  (mbc_profiles.core.optimised), their peak speed capped at M3's best cell's (issue 12's
  "at a peak command no higher than Modification-3's best cell").

A family's **best design** is its candidate of lowest residual RMS on the nominal plant (full
chain); an infeasible candidate is kept with its reason, a family with no feasible candidate
reports why. The registry :data:`FAMILY_BUILDERS` maps a family name to its candidates.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from mbc_profiles.core.command import command_volts
from mbc_profiles.core.doe import DoeGrid, arm_trials, format_number, paper_grid
from mbc_profiles.core.evaluate import ArmTask, plant_for
from mbc_profiles.core.motion import MotionProfile
from mbc_profiles.core.optimised import PlantBand, design_optimised
from mbc_profiles.core.profiles import Family, ProfileDesign, trapezoid
from mbc_profiles.core.shapers import SHAPERS, ShapedProfile, ShaperArgumentError
from mbc_profiles.core.smooth_profiles import CycloidalProfile, PolynomialProfile, s_curve
from mbc_profiles.core.trial import SweepSettings

BASE_CRUISE_FRACTIONS: tuple[float, ...] = (0.0, 0.2, 0.4, 0.6)
DEFAULT_N_INTERIOR = 20
BAND_STEP = 0.025
"""Largest spacing of the minimax band's plants (f1 offsets): the residual between two
sampled plants rose to 96 % at ±20 % with 10 % spacing (5 points), not with 2.5 %."""


class CompareError(ValueError):
    """An unknown family or an option outside its range."""


@dataclass(frozen=True)
class Candidate:
    family: str
    label: str
    """Unique within the comparison: also the trial id, so the noise seed."""
    profile: MotionProfile | None
    reason: str = ""
    """Why there is no profile (a design error turned into a reason)."""


@dataclass(frozen=True)
class CompareContext:
    """What the builders need beyond the task."""

    settings: SweepSettings
    omega_cap_radps: float | None = None
    """Peak-speed cap of the optimised families (None: the rig's)."""
    n_interior: int = DEFAULT_N_INTERIOR
    grid: DoeGrid | None = None


def design_plant_zeta(task: ArmTask, settings: SweepSettings) -> float:
    """ζ1 of the plant the designs are made for (mode 1 at the design f1)."""
    plant = plant_for(task.arm_key, settings=settings, f1_hz=task.design_f1_hz)
    return float(plant.modes.damping_ratios[0])


def paper_candidates(family: Family) -> Callable[[ArmTask, CompareContext], list[Candidate]]:
    def build(task: ArmTask, ctx: CompareContext) -> list[Candidate]:
        grid = ctx.grid if ctx.grid is not None else paper_grid(task.arm_key)
        return [Candidate(family.value, t.trial_id, t.design)
                for t in arm_trials(task.arm_key, grid=grid, f1_hz=task.design_f1_hz)
                if t.family is family]
    return build


def symmetric_trapezoid(theta_m_rad: float, t_m_s: float,
                        cruise_fraction: float) -> ProfileDesign:
    t_c = cruise_fraction * t_m_s
    ramp = 0.5 * (t_m_s - t_c)
    return trapezoid(theta_m_rad=theta_m_rad, t_a_s=ramp, t_c_s=t_c, t_d_s=ramp)


def shaped_design(name: str, task: ArmTask, *, zeta: float,
                  cruise_fraction: float) -> ShapedProfile:
    """The shaper (design f1, ζ) ∗ a symmetric trapezoid filling the rest of t_m."""
    shaper = SHAPERS[name](task.design_f1_hz, zeta)
    base_t = task.t_m_s - shaper.duration_s
    if base_t <= 0.0:
        raise ShaperArgumentError(f"{name}: the shaper lasts {shaper.duration_s:.4g} s, not "
                                  f"less than t_m = {task.t_m_s:.4g} s; lengthen t_m")
    return ShapedProfile(base=symmetric_trapezoid(task.theta_m_rad, base_t, cruise_fraction),
                         shaper=shaper)


def shaper_candidates(name: str) -> Callable[[ArmTask, CompareContext], list[Candidate]]:
    def build(task: ArmTask, ctx: CompareContext) -> list[Candidate]:
        zeta = design_plant_zeta(task, ctx.settings)
        out: list[Candidate] = []
        for frac in BASE_CRUISE_FRACTIONS:
            label = f"{task.arm_key}-{name}-c{format_number(frac)}"
            try:
                out.append(Candidate(name, label, shaped_design(name, task, zeta=zeta,
                                                                cruise_fraction=frac)))
            except ValueError as exc:
                out.append(Candidate(name, label, None, str(exc)))
        return out
    return build


def scurve_candidates(task: ArmTask, ctx: CompareContext) -> list[Candidate]:
    out: list[Candidate] = []
    for frac in BASE_CRUISE_FRACTIONS:
        label = f"{task.arm_key}-SCURVE-c{format_number(frac)}"
        try:
            out.append(Candidate("SCURVE", label, s_curve(
                theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s, t_j_s=1.0 / task.design_f1_hz,
                accel_fraction=0.5, cruise_fraction=frac)))
        except ValueError as exc:
            out.append(Candidate("SCURVE", label, None, str(exc)))
    return out


def smooth_candidates(task: ArmTask, ctx: CompareContext) -> list[Candidate]:
    return [Candidate("POLY", f"{task.arm_key}-POLY",
                      PolynomialProfile(theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s))]


def cycloidal_candidates(task: ArmTask, ctx: CompareContext) -> list[Candidate]:
    return [Candidate("CYCLOIDAL", f"{task.arm_key}-CYCLOIDAL",
                      CycloidalProfile(theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s))]


def band_points(half_width: float) -> int:
    """Points over ±half_width spaced at most BAND_STEP apart, the ends and 0 included."""
    return 2 * math.ceil(half_width / BAND_STEP - 1e-9) + 1


def optimised_design(task: ArmTask, ctx: CompareContext, half_width: float) -> MotionProfile:
    """The optimised family's design (nominal for half_width 0, else minimax over ±hw)."""
    band = PlantBand.symmetric(half_width, n_points=band_points(half_width))
    return design_optimised(task, settings=ctx.settings, n_interior=ctx.n_interior, band=band,
                            omega_cap_radps=ctx.omega_cap_radps).profile


def optimised_candidates(name: str, half_width: float
                         ) -> Callable[[ArmTask, CompareContext], list[Candidate]]:
    def build(task: ArmTask, ctx: CompareContext) -> list[Candidate]:
        label = f"{task.arm_key}-{name}-n{ctx.n_interior}"
        try:
            return [Candidate(name, label, optimised_design(task, ctx, half_width))]
        except ValueError as exc:
            return [Candidate(name, label, None, str(exc))]
    return build


FAMILY_BUILDERS: dict[str, Callable[[ArmTask, CompareContext], list[Candidate]]] = {
    "M1": paper_candidates(Family.M1),
    "M2": paper_candidates(Family.M2),
    "M3": paper_candidates(Family.M3),
    **{name: shaper_candidates(name) for name in SHAPERS},
    "SCURVE": scurve_candidates,
    "POLY": smooth_candidates,
    "CYCLOIDAL": cycloidal_candidates,
    "OPT": optimised_candidates("OPT", 0.0),
    "OPT10": optimised_candidates("OPT10", 0.10),
    "OPT20": optimised_candidates("OPT20", 0.20),
}
"""Family name → its candidates for a task (module docstring)."""


def family_candidates(name: str, task: ArmTask, ctx: CompareContext) -> list[Candidate]:
    try:
        builder = FAMILY_BUILDERS[name]
    except KeyError:
        raise CompareError(f"unknown family {name!r}; known: "
                           f"{', '.join(FAMILY_BUILDERS)}") from None
    return builder(task, ctx)


def peak_command_v(profile: MotionProfile, settings: SweepSettings) -> float:
    """|peak command| of a profile, V (ω_max through the rig's gear and VCM)."""
    return abs(float(command_volts(profile.omega_max_radps, rig=settings.rig)))


def volts_to_joint_speed(volts: float, settings: SweepSettings) -> float:
    """The joint speed whose command is ``volts`` (the inverse of command_volts)."""
    if not (math.isfinite(volts) and volts > 0.0):
        raise CompareError(f"peak command {volts!r} V must be > 0")
    return volts / float(command_volts(1.0, rig=settings.rig))
