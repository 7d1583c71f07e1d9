"""Running the comparison of one arm (issue 12 item 5): best designs, robustness, shortest moves.

Order of work, per arm: the reference and the sensor floor on the nominal plant; M3 first
(its best cell's peak command caps the optimised families, mbc_profiles.core.compare); then
every family's candidates on the nominal plant (full batch chain, lowest RMS = the family's
best); for each best design the sensitivity curve over plant f1 × :data:`F1_SCALES`
(mbc_profiles.core.robustness), its worst cases over ±10 % and ±20 % and its band widths at
98 % and 99.5 %; then the shortest moves (mbc_profiles.core.shortest) of the families in
:data:`SHORTEST_FAMILIES` for a 98 % bound, nominal and worst over ±10 %.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from mbc_profiles.core.compare import (
    DEFAULT_N_INTERIOR,
    FAMILY_BUILDERS,
    Candidate,
    CompareContext,
    CompareError,
    design_plant_zeta,
    family_candidates,
    optimised_design,
    peak_command_v,
    shaped_design,
    volts_to_joint_speed,
)
from mbc_profiles.core.evaluate import (
    ArmTask,
    Evaluation,
    arm_task,
    evaluate_motion,
    plant_for,
    plant_reference_rms,
    reduction_percent,
)
from mbc_profiles.core.motion import MotionProfile
from mbc_profiles.core.robustness import (
    DEFAULT_F1_SCALES,
    Band,
    SensitivityCurve,
    sensitivity_curve,
)
from mbc_profiles.core.sensor_floor import SensorFloor, sensor_floor
from mbc_profiles.core.shortest import ResidualBound, ShortestMove, shortest_move
from mbc_profiles.core.trial import SweepSettings

F1_SCALES = DEFAULT_F1_SCALES
WORST_CASE_HALF_WIDTHS: tuple[float, ...] = (0.10, 0.20)
BAND_THRESHOLDS_PERCENT: tuple[float, ...] = (98.0, 99.5)
SHORTEST_FAMILIES: tuple[str, ...] = ("OPT10", "ZVD")
SHORTEST_BOUNDS: tuple[tuple[str, float], ...] = (("nominal", 0.0), ("worst10", 0.10))
SHORTEST_REDUCTION_PERCENT = 98.0


@dataclass(frozen=True)
class FamilyResult:
    family: str
    candidates: int
    best: Candidate | None
    evaluation: Evaluation | None
    reduction_percent: float | None
    curve: SensitivityCurve | None
    worst_cases: tuple[tuple[float, float | None], ...]
    """(half width, worst reduction over it)."""
    bands: tuple[tuple[float, Band | None], ...]
    """(threshold %, band)."""
    reasons: tuple[str, ...]
    """Why candidates were infeasible (the distinct reasons), or why the family has none."""
    within_noise: bool


@dataclass(frozen=True)
class ArmComparison:
    task: ArmTask
    reference_mps2: float
    floor: SensorFloor
    m3_peak_command_v: float | None
    families: tuple[FamilyResult, ...]
    shortest: tuple[ShortestMove, ...]


def _best(candidates: Sequence[Candidate], *, task: ArmTask, settings: SweepSettings
          ) -> tuple[Candidate | None, Evaluation | None, tuple[str, ...]]:
    plant = plant_for(task.arm_key, settings=settings, f1_hz=task.plant_f1_hz)
    best: tuple[Candidate, Evaluation] | None = None
    reasons: list[str] = []
    for cand in candidates:
        if cand.profile is None:
            reasons.append(cand.reason)
            continue
        ev = evaluate_motion(cand.profile, trial_id=cand.label, plant=plant, settings=settings)
        if ev.rms_mps2 is None:
            reasons.append(ev.reason)
            continue
        if best is None or ev.rms_mps2 < (best[1].rms_mps2 or math.inf):
            best = (cand, ev)
    distinct = tuple(dict.fromkeys(reasons))
    return (None, None, distinct) if best is None else (best[0], best[1], distinct)


def family_result(name: str, *, task: ArmTask, ctx: CompareContext, reference: float,
                  floor: SensorFloor, f1_scales: Sequence[float]) -> FamilyResult:
    try:
        candidates = family_candidates(name, task, ctx)
    except CompareError:
        raise
    except ValueError as exc:  # a family that cannot be designed for this task: a reason
        return FamilyResult(name, 0, None, None, None, None, (), (), (str(exc),), False)
    best, ev, reasons = _best(candidates, task=task, settings=ctx.settings)
    if best is None or ev is None or best.profile is None or ev.rms_mps2 is None:
        return FamilyResult(name, len(candidates), None, None, None, None, (), (),
                            reasons or ("no candidate",), False)
    curve = sensitivity_curve(best.profile, label=best.label, task=task,
                              settings=ctx.settings, f1_scales=f1_scales)
    worst = tuple((hw, curve.worst_case(hw).reduction_percent)
                  for hw in WORST_CASE_HALF_WIDTHS)
    bands = tuple((thr, curve.band(thr)) for thr in BAND_THRESHOLDS_PERCENT)
    return FamilyResult(name, len(candidates), best, ev, reduction_percent(ev.rms_mps2, reference),
                        curve, worst, bands, reasons, floor.within_noise(ev.rms_mps2))


NOMINAL_DESIGN_HALF_WIDTH = 0.02
"""The optimised shortest move for a nominal bound is designed minimax over design f1 ± 2 %:
the nominal optimum is tuned to the design f1 alone, and the plant's f1 differs from it
(0.16 % / 0.34 % on the paper's arms), where that optimum already loses ~0.5 %."""


def shortest_design(name: str, ctx: CompareContext, zeta: float, half_width: float
                    ) -> Callable[[ArmTask], MotionProfile]:
    """The family's best design per t_m for the shortest-move search (a bound over ±hw)."""
    def optimised(task: ArmTask) -> MotionProfile:
        return optimised_design(task, ctx, max(half_width, NOMINAL_DESIGN_HALF_WIDTH))

    def zvd(task: ArmTask) -> MotionProfile:
        plant = plant_for(task.arm_key, settings=ctx.settings, f1_hz=task.design_f1_hz)
        best: tuple[float, MotionProfile] | None = None
        for frac in (0.0, 0.2, 0.4):
            profile = shaped_design("ZVD", task, zeta=zeta, cruise_fraction=frac)
            ev = evaluate_motion(profile, trial_id="ZVD-pick", plant=plant, settings=ctx.settings)
            if ev.rms_mps2 is not None and (best is None or ev.rms_mps2 < best[0]):
                best = (ev.rms_mps2, profile)
        if best is None:
            return shaped_design("ZVD", task, zeta=zeta, cruise_fraction=0.4)
        return best[1]

    return {"OPT10": optimised, "ZVD": zvd}[name]


def compare_arm(arm_key: str, *, settings: SweepSettings, families: Sequence[str] | None = None,
                f1_scales: Sequence[float] = F1_SCALES, n_interior: int = DEFAULT_N_INTERIOR,
                shortest: bool = True, floor_seeds: Sequence[int] = (0, 1, 2, 3, 4)
                ) -> ArmComparison:
    names = tuple(FAMILY_BUILDERS) if families is None else tuple(families)
    unknown = [n for n in names if n not in FAMILY_BUILDERS]
    if unknown:
        raise CompareError(f"unknown families {', '.join(unknown)}; known: "
                           f"{', '.join(FAMILY_BUILDERS)}")
    task = arm_task(arm_key, settings=settings)
    reference = plant_reference_rms(task, settings=settings, f1_hz=task.plant_f1_hz)
    floor = sensor_floor(task, settings=settings, seeds=floor_seeds)
    ctx = CompareContext(settings=settings, n_interior=n_interior)
    m3 = family_result("M3", task=task, ctx=ctx, reference=reference, floor=floor,
                       f1_scales=f1_scales)
    m3_peak = (None if m3.best is None or m3.best.profile is None
               else peak_command_v(m3.best.profile, settings))
    if m3_peak is not None:
        ctx = dataclasses.replace(ctx, omega_cap_radps=volts_to_joint_speed(m3_peak, settings))
    results = [m3 if n == "M3" else family_result(n, task=task, ctx=ctx, reference=reference,
                                                  floor=floor, f1_scales=f1_scales)
               for n in names]
    moves: list[ShortestMove] = []
    if shortest:
        free = dataclasses.replace(ctx, omega_cap_radps=None)
        zeta = design_plant_zeta(task, settings)
        for name in SHORTEST_FAMILIES:
            if name not in names:
                continue
            for tag, hw in SHORTEST_BOUNDS:
                moves.append(shortest_move(
                    shortest_design(name, free, zeta, hw), label=f"{arm_key}-{name}-short-{tag}",
                    task=task, bound=ResidualBound.worst_over(SHORTEST_REDUCTION_PERCENT, hw),
                    settings=settings, t_low_s=0.3 * task.t_m_s, t_high_s=task.t_m_s))
    return ArmComparison(task=task, reference_mps2=reference, floor=floor,
                         m3_peak_command_v=m3_peak, families=tuple(results),
                         shortest=tuple(moves))
