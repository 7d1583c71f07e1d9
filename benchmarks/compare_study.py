"""Issue 12's figures to beat, one command each (a study, not a timed test).

    .venv/bin/python -m benchmarks.compare_study peak --arm L363
    .venv/bin/python -m benchmarks.compare_study robust --arm L363
    .venv/bin/python -m benchmarks.compare_study shortest --arm L363
    .venv/bin/python -m benchmarks.compare_study knots --arm L363

* ``peak``: Modification-3's best cell (the task's grid, nominal plant) sets a peak-command
  cap; OPT10 (the B-spline minimax over design f1 ± 10 %) under that cap must reach ≥ 99.5 %
  nominal and ≥ 98 % worst over plant f1 ± 10 %.
* ``robust``: OPT20 (minimax over ± 20 %, rig limits only) must stay ≥ 99.5 % over plant
  f1 ± 20 %.
* ``shortest``: the shortest t_m at which the optimised family reaches 98 % on the nominal
  plant within the rig's limits (mbc_profiles.core.compare_run.shortest_design, the search of
  mbc_profiles.core.shortest), target ≤ 0.45 s (L363) and ≤ 0.55 s (L500); every check's
  t_m, reduction and reason is printed.
* ``knots``: the optimiser's predicted worst reduction (linear model, design plants) and its
  time against the number of interior knots N, nominal / ±10 % under M3's cap / ±20 %: the
  measurement behind the registered families' N (mbc_profiles.core.families.OPT_WEIGHTS).

Robustness is read on plant f1 × 0.80 … 1.20 in 1 % steps (full batch chain, each plant
against its own reference); every figure prints what it got, the target and PASS/MISS, and
``--json`` prints the same as one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from typing import Any

from mbc_plant.arm_files import paper_arm
from mbc_profiles.core.compare import (
    CompareContext,
    band_points,
    family_candidates,
    optimised_candidate,
    optimised_design,
    peak_command_v,
    volts_to_joint_speed,
)
from mbc_profiles.core.compare_run import _chosen, design_plant_zeta, shortest_design
from mbc_profiles.core.evaluate import ArmTask, arm_task, compare_settings
from mbc_profiles.core.optimised import PlantBand, design_optimised
from mbc_profiles.core.robustness import DEFAULT_F1_SCALES, sensitivity_curve
from mbc_profiles.core.shortest import ResidualBound, shortest_move
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.task_files import paper_tasks

SHORTEST_TARGET_S = {"L363": 0.45, "L500": 0.55}
KNOTS = (8, 12, 16, 20)


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def _task(arm: str) -> tuple[ArmTask, SweepSettings]:
    model, definition = paper_arm(arm), paper_tasks()[arm]
    settings = compare_settings(model, definition, SweepSettings())
    return arm_task(model, definition, settings=settings), settings


def _m3_cap(task: ArmTask, settings: SweepSettings) -> tuple[str, float, float]:
    best, _, _, _ = _chosen("M3", family_candidates("M3", task, CompareContext(
        settings=settings)), task=task, settings=settings)
    assert best is not None
    return best.trial.trial_id, peak_command_v(best.trial.profile, settings), best.rms


def figure_peak(arm: str) -> dict[str, Any]:
    task, settings = _task(arm)
    m3_id, cap_v, _ = _m3_cap(task, settings)
    capped = CompareContext(settings=settings,
                            omega_cap_radps=volts_to_joint_speed(cap_v, settings))
    design = optimised_design(task, capped, 0.10)
    cand = optimised_candidate("OPT10", design, task)
    if cand.trial is None:
        return {"figure": "peak", "arm": arm, "reason": cand.reason, "verdict": "MISS"}
    curve = sensitivity_curve(cand.trial, task=task, settings=settings,
                              f1_scales=DEFAULT_F1_SCALES)
    nominal = curve.nominal().reduction_percent
    worst = curve.worst_case(0.10).reduction_percent
    peak = peak_command_v(cand.trial.profile, settings)
    ok = (nominal is not None and worst is not None and nominal >= 99.5 and worst >= 98.0
          and peak <= cap_v)
    return {"figure": "peak", "arm": arm, "m3_best_cell": m3_id, "m3_peak_command_v": cap_v,
            "m3_nominal_reduction_percent": sensitivity_curve(
                next(c.trial for c in family_candidates("M3", task, capped)
                     if c.trial is not None and c.trial.trial_id == m3_id),
                task=task, settings=settings, f1_scales=(1.0,)).nominal().reduction_percent,
            "design": f"OPT10 (cap {cap_v:.4f} V)", "note": cand.note,
            "peak_command_v": peak, "nominal_reduction_percent": nominal,
            "worst_10_percent": worst,
            "target": "nominal >= 99.5 %, worst over +-10 % >= 98 %, peak <= M3's",
            "verdict": _verdict(ok)}


def figure_robust(arm: str) -> dict[str, Any]:
    task, settings = _task(arm)
    cand = optimised_candidate("OPT20", optimised_design(
        task, CompareContext(settings=settings), 0.20), task)
    if cand.trial is None:
        return {"figure": "robust", "arm": arm, "reason": cand.reason, "verdict": "MISS"}
    curve = sensitivity_curve(cand.trial, task=task, settings=settings,
                              f1_scales=DEFAULT_F1_SCALES)
    worst_point = curve.worst_case(0.20)
    worst = worst_point.reduction_percent
    ok = worst is not None and worst >= 99.5
    return {"figure": "robust", "arm": arm, "design": "OPT20", "note": cand.note,
            "peak_command_v": peak_command_v(cand.trial.profile, settings),
            "nominal_reduction_percent": curve.nominal().reduction_percent,
            "worst_20_percent": worst, "worst_at_f1_scale": worst_point.f1_scale,
            "target": "worst over +-20 % >= 99.5 %", "verdict": _verdict(ok)}


def figure_shortest(arm: str) -> dict[str, Any]:
    task, settings = _task(arm)
    ctx = CompareContext(settings=settings)
    result = shortest_move(shortest_design("OPT10", ctx, design_plant_zeta(task, settings), 0.0),
                           label=f"{arm}-STUDY-SHORT", task=task,
                           bound=ResidualBound(reduction_percent=98.0), settings=settings,
                           t_low_s=0.3 * task.t_m_s, t_high_s=task.t_m_s)
    target = SHORTEST_TARGET_S[arm]
    found = result.t_m_s
    final = next((c for c in reversed(result.checks) if c.t_m_s == found), None)
    return {"figure": "shortest", "arm": arm, "design": "OPT minimax +-2 % (OPT10 family)",
            "t_m_s": found, "tol_s": result.tol_s,
            "reduction_percent_at_t_m": None if final is None else final.worst_reduction_percent,
            "peak_command_v": None if result.design is None else peak_command_v(
                result.design.profile, settings),
            "non_monotone_s": list(result.non_monotone_s),
            "checks": [[round(c.t_m_s, 5), c.meets, c.worst_reduction_percent, c.reason]
                       for c in result.checks],
            "target": f"98 % nominal at t_m <= {target} s",
            "verdict": _verdict(found is not None and found <= target)}


def figure_knots(arm: str) -> dict[str, Any]:
    task, settings = _task(arm)
    _, cap_v, _ = _m3_cap(task, settings)
    cap = volts_to_joint_speed(cap_v, settings)
    rows: list[list[Any]] = []
    for label, hw, omega_cap in (("nominal", 0.0, None), ("minimax10 under M3 cap", 0.10, cap),
                                 ("minimax20", 0.20, None)):
        for n in KNOTS:
            start = time.perf_counter()
            d = design_optimised(task, settings=settings, n_interior=n,
                                 band=PlantBand.symmetric(hw, n_points=band_points(hw)),
                                 omega_cap_radps=omega_cap)
            rows.append([label, n, round(d.predicted_worst_reduction_percent, 3), d.status,
                         d.iterations, round(time.perf_counter() - start, 2)])
    return {"figure": "knots", "arm": arm,
            "columns": ["problem", "N", "predicted worst %", "SLSQP status", "iterations",
                        "s"], "rows": rows}


FIGURES = {"peak": figure_peak, "robust": figure_robust, "shortest": figure_shortest,
           "knots": figure_knots}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.compare_study",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("figure", choices=sorted(FIGURES))
    parser.add_argument("--arm", choices=sorted(SHORTEST_TARGET_S), default="L363")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    out = FIGURES[args.figure](args.arm)
    out["wall_s"] = round(time.perf_counter() - start, 2)
    if args.json:
        print(json.dumps(out))
    else:
        for key, value in out.items():
            if isinstance(value, list) and value and isinstance(value[0], list):
                print(f"{key}:")
                for row in value:
                    print("  ", row)
            else:
                print(f"{key}: {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
