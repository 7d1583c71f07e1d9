"""Running the comparison of one arm (issue 12 item 5): best designs, robustness, shortest moves.

Order of work, per arm (docs/COMPARE.md has the definitions):

1. the reference and the sensor floor on the nominal plant (the arm's calibrated plant);
2. when OPT10 is compared, M3's candidates first: its best cell's peak command caps OPT10's
   peak speed (mbc_profiles.core.compare.CAPPED_FAMILIES);
3. every family's candidates, all run side by side on the nominal plant and on plant f1 ×
   (1 ± :data:`RECOMMEND_HALF_WIDTH`) (full batch chain, run_trials): a family's **best**
   design is its candidate of lowest nominal RMS, its **recommended** design the candidate of
   highest worst-case reduction over those three plants (the one to run when the arm's f1 is
   known to ±10 %; often the best one too);
4. the sensitivity curve of each best and recommended design over plant f1 ×
   :data:`F1_SCALES` (mbc_profiles.core.robustness), its worst cases over ±10 % and ±20 %
   and its band widths at 98 % and 99.5 %;
5. the shortest moves (mbc_profiles.core.shortest) of the families in
   :data:`SHORTEST_FAMILIES` for a 98 % bound, nominal and worst over ±10 %.

Nothing here raises for a design: infeasible candidates and failed optimisations are reasons.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from mbc_plant.core.arm_model import ArmModel
from mbc_profiles.core.compare import (
    CANDIDATES,
    CAPPED_FAMILIES,
    Candidate,
    CompareContext,
    check_families,
    design_plant_zeta,
    family_candidates,
    optimised_candidate,
    optimised_design,
    peak_command_v,
    volts_to_joint_speed,
)
from mbc_profiles.core.doe import Trial, make_trial
from mbc_profiles.core.evaluate import (
    ArmTask,
    arm_task,
    compare_settings,
    plant_for,
    plant_reference_rms,
    reason_of,
    reduction_percent,
    rms_of,
    run_trials,
)
from mbc_profiles.core.families import family_spec, shaped_design
from mbc_profiles.core.robustness import (
    Band,
    SensitivityCurve,
    sensitivity_curves,
)
from mbc_profiles.core.sensor_floor import DEFAULT_FLOOR_SEEDS, SensorFloor, sensor_floor
from mbc_profiles.core.shapers import zvd
from mbc_profiles.core.shortest import ResidualBound, ShortestMove, shortest_move
from mbc_profiles.core.task import TaskDefinition
from mbc_profiles.core.trial import SweepSettings, TrialRun

F1_SCALES: tuple[float, ...] = tuple(round(0.8 + 0.02 * i, 10) for i in range(21))
"""Plant f1 / nominal plant f1 of the comparison's curves: 0.80 … 1.20 in 2 % steps (the
worst cases are read on these points, the band edges interpolated between them)."""
RECOMMEND_HALF_WIDTH = 0.10
WORST_CASE_HALF_WIDTHS: tuple[float, ...] = (0.10, 0.20)
BAND_THRESHOLDS_PERCENT: tuple[float, ...] = (98.0, 99.5)
SHORTEST_FAMILIES: tuple[str, ...] = ("OPT10", "ZVD")
SHORTEST_BOUNDS: tuple[tuple[str, float], ...] = (("nominal", 0.0), ("worst10", 0.10))
SHORTEST_REDUCTION_PERCENT = 98.0
NOMINAL_DESIGN_HALF_WIDTH = 0.02
"""The optimised shortest move for a nominal bound is designed minimax over design f1 ± 2 %:
the nominal optimum is tuned to the design f1 alone, and the plant's f1 differs from it
(0.16 % / 0.34 % on the paper's arms), where that optimum already loses ~0.5 %."""


@dataclass(frozen=True)
class DesignResult:
    """One design (a family's best or recommended) and what it does."""

    trial: Trial
    run: TrialRun
    reduction_percent: float
    worst_recommend_percent: float
    """Worst reduction over the nominal plant and plant f1 × (1 ± RECOMMEND_HALF_WIDTH)."""
    curve: SensitivityCurve
    within_noise: bool
    note: str = ""

    def worst_case_percent(self, half_width: float) -> float | None:
        return self.curve.worst_case(half_width).reduction_percent

    def band(self, threshold_percent: float) -> Band | None:
        return self.curve.band(threshold_percent)


@dataclass(frozen=True)
class FamilyResult:
    family: str
    title: str
    candidates: int
    feasible: int
    best: DesignResult | None
    recommended: DesignResult | None
    reasons: tuple[str, ...]
    """Why candidates were infeasible (the distinct reasons), or why the family has none."""


@dataclass(frozen=True)
class ArmComparison:
    task: ArmTask
    settings: SweepSettings
    reference_mps2: float
    floor: SensorFloor
    m3_peak_command_v: float | None
    families: tuple[FamilyResult, ...]
    shortest: tuple[ShortestMove, ...]


@dataclass
class _Scored:
    candidate: Candidate
    trial: Trial
    run: TrialRun
    rms: float
    worst: float


def _score(candidates: Sequence[Candidate], *, task: ArmTask, settings: SweepSettings
           ) -> tuple[list[_Scored], list[str]]:
    """Every candidate on the nominal plant and at plant f1 × (1 ± RECOMMEND_HALF_WIDTH)."""
    trials = [c.trial for c in candidates if c.trial is not None]
    reasons = [c.reason for c in candidates if c.trial is None]
    per_plant: list[tuple[list[TrialRun], float]] = []
    for scale in (1.0, 1.0 - RECOMMEND_HALF_WIDTH, 1.0 + RECOMMEND_HALF_WIDTH):
        f1 = task.plant_f1_hz * scale
        runs = run_trials(trials, plant=plant_for(task.arm, settings=settings, f1_hz=f1),
                          settings=settings)
        per_plant.append((runs, plant_reference_rms(task, settings=settings, f1_hz=f1)))
    scored: list[_Scored] = []
    with_trial = [c for c in candidates if c.trial is not None]
    for i, (cand, trial) in enumerate(zip(with_trial, trials, strict=True)):
        nominal = per_plant[0][0][i]
        rms = rms_of(nominal)
        if rms is None:
            reasons.append(reason_of(nominal))
            continue
        worst = math.inf
        for runs, ref in per_plant:
            r = rms_of(runs[i])
            worst = min(worst, -math.inf if r is None else reduction_percent(r, ref))
        scored.append(_Scored(cand, trial, nominal, rms, worst))
    return scored, reasons


def _chosen(family: str, candidates: Sequence[Candidate], *, task: ArmTask,
            settings: SweepSettings) -> tuple[_Scored | None, _Scored | None, int, list[str]]:
    scored, reasons = _score(candidates, task=task, settings=settings)
    if not scored:
        return None, None, 0, reasons
    best = min(scored, key=lambda s: s.rms)
    recommended = max(scored, key=lambda s: s.worst)
    return best, recommended, len(scored), reasons


def compare_arm(arm: ArmModel, task_definition: TaskDefinition, *, settings: SweepSettings,
                families: Sequence[str] | None = None,
                f1_scales: Sequence[float] = F1_SCALES, shortest: bool = True,
                floor_seeds: Sequence[int] = DEFAULT_FLOOR_SEEDS,
                progress: Callable[[str], None] | None = None) -> ArmComparison:
    """The comparison of one arm and task (module docstring)."""
    names = check_families(tuple(CANDIDATES) if families is None else tuple(families))
    say = progress if progress is not None else (lambda _text: None)
    settings = compare_settings(arm, task_definition, settings)
    task = arm_task(arm, task_definition, settings=settings)
    reference = plant_reference_rms(task, settings=settings, f1_hz=task.plant_f1_hz)
    floor = sensor_floor(task, settings=settings, seeds=floor_seeds)
    ctx = CompareContext(settings=settings)
    m3_peak: float | None = None
    if any(n in CAPPED_FAMILIES for n in names):
        m3_best, _, _, _ = _chosen("M3", family_candidates("M3", task, ctx), task=task,
                                   settings=settings)
        if m3_best is not None:
            m3_peak = peak_command_v(m3_best.trial.profile, settings)
            ctx = dataclasses.replace(ctx, omega_cap_radps=volts_to_joint_speed(m3_peak,
                                                                                settings))
    chosen: list[tuple[str, int, _Scored | None, _Scored | None, int, list[str]]] = []
    for name in names:
        say(f"{arm.key}: {name} candidates")
        cands = family_candidates(name, task, ctx)
        best, rec, feasible, reasons = _chosen(name, cands, task=task, settings=settings)
        chosen.append((name, len(cands), best, rec, feasible, reasons))
    designs: dict[str, _Scored] = {}
    for _, _, best, rec, _, _ in chosen:
        for s in (best, rec):
            if s is not None:
                designs[s.trial.trial_id] = s
    say(f"{arm.key}: robustness curves of {len(designs)} designs")
    curves = dict(zip(designs, sensitivity_curves([s.trial for s in designs.values()],
                                                  task=task, settings=settings,
                                                  f1_scales=f1_scales), strict=True))

    def result(s: _Scored | None) -> DesignResult | None:
        if s is None:
            return None
        return DesignResult(trial=s.trial, run=s.run,
                            reduction_percent=reduction_percent(s.rms, reference),
                            worst_recommend_percent=s.worst, curve=curves[s.trial.trial_id],
                            within_noise=floor.within_noise(s.rms), note=s.candidate.note)

    results = tuple(FamilyResult(
        family=name, title=family_spec(name).title, candidates=n_cands, feasible=feasible,
        best=result(best), recommended=result(rec),
        reasons=tuple(dict.fromkeys(reasons)) or (() if best else ("no candidate",)))
        for name, n_cands, best, rec, feasible, reasons in chosen)
    moves: list[ShortestMove] = []
    if shortest:
        free = dataclasses.replace(ctx, omega_cap_radps=None)
        zeta = design_plant_zeta(task, settings)
        for name in SHORTEST_FAMILIES:
            if name not in names:
                continue
            for tag, hw in SHORTEST_BOUNDS:
                say(f"{arm.key}: shortest {name} move, {tag}")
                moves.append(shortest_move(
                    shortest_design(name, free, zeta, hw), label=f"{arm.key}-{name}-{tag}",
                    task=task, bound=ResidualBound.worst_over(SHORTEST_REDUCTION_PERCENT, hw),
                    settings=settings, t_low_s=0.3 * task.t_m_s, t_high_s=task.t_m_s))
    return ArmComparison(task=task, settings=settings, reference_mps2=reference, floor=floor,
                         m3_peak_command_v=m3_peak, families=results, shortest=tuple(moves))


def shortest_design(name: str, ctx: CompareContext, zeta: float, half_width: float
                    ) -> Callable[[ArmTask], Trial]:
    """The family's design per t_m for the shortest-move search (a bound over ±hw)."""
    solved: dict[float, tuple[float, ...]] = {}

    def optimised(task: ArmTask) -> Trial:
        """Warm-started from the usable weights of the nearest t_m solved so far (the weights
        are the shape, independent of t_m), else, or if that gives nothing usable, from the
        flat profile. The problem is convex (the largest of convex quadratics under linear
        constraints), so both starts reach the same optimum; the warm one in fewer SLSQP
        iterations (docs/COMPARE.md, wall time)."""
        hw = max(half_width, NOMINAL_DESIGN_HALF_WIDTH)
        design = None
        if solved:
            nearest = min(solved, key=lambda t: abs(t - task.t_m_s))
            warm = optimised_design(task, ctx, hw, initial_weights=solved[nearest])
            design = warm if warm.usable else None
        if design is None:
            design = optimised_design(task, ctx, hw)
        cand = optimised_candidate(name, design, task)
        if cand.trial is None:
            raise ValueError(cand.reason)
        solved[task.t_m_s] = design.weights
        return cand.trial

    def zvd_best(task: ArmTask) -> Trial:
        shaper = zvd(task.design_f1_hz, zeta)
        trials = [make_trial(task.arm_key, "ZVD", {"zeta": zeta, "cruise_fraction": frac},
                             task=task.move) for frac in (0.0, 0.2, 0.4)]
        runs = run_trials(trials, plant=plant_for(task.arm, settings=ctx.settings,
                                                  f1_hz=task.design_f1_hz),
                          settings=ctx.settings)
        ok = [(rms, t) for t, r in zip(trials, runs, strict=True)
              if (rms := rms_of(r)) is not None]
        if not ok:
            reason = shaped_design(shaper, task.move, cruise_fraction=0.0).feasibility.reason
            raise ValueError(reason or reason_of(runs[0]))
        return min(ok, key=lambda x: x[0])[1]

    return {"OPT10": optimised, "ZVD": zvd_best}[name]
