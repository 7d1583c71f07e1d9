"""Issue 12's figures to beat, one command each (a study, not a timed test).

    .venv/bin/python -m benchmarks.compare_study peak --arm L363
    .venv/bin/python -m benchmarks.compare_study robust --arm L363
    .venv/bin/python -m benchmarks.compare_study shortest --arm L363

* ``peak``: Modification-3's best cell (paper grid, nominal plant) sets a peak-command cap;
  the optimised B-spline, minimax over design f1 ± 10 % under that cap, must reach ≥ 99.5 %
  nominal and ≥ 98 % worst over plant f1 ± 10 %.
* ``robust``: the optimised B-spline minimax over ± 20 % (rig limits only) must stay
  ≥ 99.5 % over plant f1 ± 20 %.
* ``shortest``: the shortest t_m at which the optimised family reaches 98 % on the nominal
  plant within the rig's limits (mbc_profiles.core.shortest), target ≤ 0.45 s (L363) and
  ≤ 0.55 s (L500).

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

from mbc_profiles.core.compare import (
    DEFAULT_N_INTERIOR,
    CompareContext,
    family_candidates,
    optimised_design,
    peak_command_v,
    volts_to_joint_speed,
)
from mbc_profiles.core.compare_run import NOMINAL_DESIGN_HALF_WIDTH, _best
from mbc_profiles.core.evaluate import arm_task, plant_reference_rms, reduction_percent
from mbc_profiles.core.robustness import DEFAULT_F1_SCALES, sensitivity_curve
from mbc_profiles.core.shortest import ResidualBound, shortest_move
from mbc_profiles.core.trial import SweepSettings

SHORTEST_TARGET_S = {"L363": 0.45, "L500": 0.55}


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def figure_peak(arm: str, settings: SweepSettings, n_interior: int) -> dict[str, Any]:
    task = arm_task(arm, settings=settings)
    ctx = CompareContext(settings=settings, n_interior=n_interior)
    m3, m3_eval, _ = _best(family_candidates("M3", task, ctx), task=task, settings=settings)
    assert m3 is not None and m3.profile is not None and m3_eval is not None
    cap_v = peak_command_v(m3.profile, settings)
    capped = CompareContext(settings=settings, n_interior=n_interior,
                            omega_cap_radps=volts_to_joint_speed(cap_v, settings))
    design = optimised_design(task, capped, 0.10)
    curve = sensitivity_curve(design, label=f"{arm}-STUDY-OPT10", task=task, settings=settings,
                              f1_scales=DEFAULT_F1_SCALES)
    nominal = curve.nominal().reduction_percent
    worst = curve.worst_case(0.10).reduction_percent
    ref = plant_reference_rms(task, settings=settings, f1_hz=task.plant_f1_hz)
    assert m3_eval.rms_mps2 is not None
    ok = (nominal is not None and worst is not None and nominal >= 99.5 and worst >= 98.0
          and peak_command_v(design, settings) <= cap_v)
    return {"figure": "peak", "arm": arm, "m3_best_cell": m3.label,
            "m3_reduction_percent": reduction_percent(m3_eval.rms_mps2, ref),
            "m3_peak_command_v": cap_v, "design": f"OPT10 n{n_interior} (cap {cap_v:.4f} V)",
            "peak_command_v": peak_command_v(design, settings),
            "nominal_reduction_percent": nominal, "worst_10_percent": worst,
            "target": "nominal >= 99.5 %, worst over +-10 % >= 98 %, peak <= M3's",
            "verdict": _verdict(ok)}


def figure_robust(arm: str, settings: SweepSettings, n_interior: int) -> dict[str, Any]:
    task = arm_task(arm, settings=settings)
    design = optimised_design(task, CompareContext(settings=settings, n_interior=n_interior),
                              0.20)
    curve = sensitivity_curve(design, label=f"{arm}-STUDY-OPT20", task=task, settings=settings,
                              f1_scales=DEFAULT_F1_SCALES)
    worst_point = curve.worst_case(0.20)
    worst = worst_point.reduction_percent
    ok = worst is not None and worst >= 99.5
    return {"figure": "robust", "arm": arm, "design": f"OPT20 n{n_interior}",
            "peak_command_v": peak_command_v(design, settings),
            "nominal_reduction_percent": curve.nominal().reduction_percent,
            "worst_20_percent": worst, "worst_at_f1_scale": worst_point.f1_scale,
            "target": "worst over +-20 % >= 99.5 %", "verdict": _verdict(ok)}


def figure_shortest(arm: str, settings: SweepSettings, n_interior: int) -> dict[str, Any]:
    task = arm_task(arm, settings=settings)
    ctx = CompareContext(settings=settings, n_interior=n_interior)
    result = shortest_move(lambda t: optimised_design(t, ctx, NOMINAL_DESIGN_HALF_WIDTH),
                           label=f"{arm}-STUDY-SHORT", task=task,
                           bound=ResidualBound(reduction_percent=98.0), settings=settings,
                           t_low_s=0.3 * task.t_m_s, t_high_s=task.t_m_s)
    target = SHORTEST_TARGET_S[arm]
    found = result.t_m_s
    final = next((c for c in reversed(result.checks) if c.t_m_s == found), None)
    return {"figure": "shortest", "arm": arm,
            "design": f"OPT minimax +-{NOMINAL_DESIGN_HALF_WIDTH:.0%} n{n_interior}",
            "t_m_s": found, "tol_s": result.tol_s,
            "reduction_percent_at_t_m": None if final is None else final.worst_reduction_percent,
            "peak_command_v": None if result.design is None else peak_command_v(result.design,
                                                                                 settings),
            "non_monotone_s": list(result.non_monotone_s),
            "checks": [[c.t_m_s, c.meets, c.worst_reduction_percent, c.reason]
                       for c in result.checks],
            "target": f"98 % nominal at t_m <= {target} s",
            "verdict": _verdict(found is not None and found <= target)}


FIGURES = {"peak": figure_peak, "robust": figure_robust, "shortest": figure_shortest}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.compare_study",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("figure", choices=sorted(FIGURES))
    parser.add_argument("--arm", choices=sorted(SHORTEST_TARGET_S), default="L363")
    parser.add_argument("--n-interior", type=int, default=DEFAULT_N_INTERIOR)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    out = FIGURES[args.figure](args.arm, SweepSettings(), args.n_interior)
    out["wall_s"] = round(time.perf_counter() - start, 2)
    if args.json:
        print(json.dumps(out))
    else:
        for key, value in out.items():
            if key != "checks":
                print(f"{key}: {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
