"""summary.json of `ros2 run mbc_profiles compare`: the one schema (docs/COMPARE.md).

:func:`comparison_to_json` turns the comparisons of one run into plain JSON data; the
report (mbc_profiles.comparison.report) is drawn from that data alone, so it can be redrawn
from a summary.json.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from mbc_plant.core.rig import Rig
from mbc_profiles.core.compare import BAND_STEP, peak_command_v
from mbc_profiles.core.compare_run import (
    BAND_THRESHOLDS_PERCENT,
    RECOMMEND_HALF_WIDTH,
    WORST_CASE_HALF_WIDTHS,
    ArmComparison,
    DesignResult,
    FamilyResult,
)
from mbc_profiles.core.evaluate import settling_time_of
from mbc_profiles.core.families import OPT_WEIGHTS
from mbc_profiles.core.robustness import Band
from mbc_profiles.core.shortest import ShortestMove
from mbc_profiles.core.trial import SweepSettings

COMPARE_SUMMARY_VERSION = 1


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def threshold_key(threshold_percent: float) -> str:
    """'98' / '99.5': the key of a band in ``bands``."""
    return f"{threshold_percent:g}"


def half_width_key(half_width: float) -> str:
    """'10' / '20': the key of a worst case in ``worst_percent`` (the band's ± in %)."""
    return f"{100.0 * half_width:g}"


def _band(band: Band | None) -> dict[str, Any] | None:
    if band is None:
        return None
    return {"low_scale": band.low_scale, "high_scale": band.high_scale, "width": band.width,
            "open_low": band.open_low, "open_high": band.open_high}


def _peak_motor_torque(d: DesignResult) -> float | None:
    plant = d.run.plant
    return None if plant is None else float(np.max(np.abs(plant.motor_torque_nm)))


def design_json(d: DesignResult | None, settings: SweepSettings) -> dict[str, Any] | None:
    if d is None:
        return None
    rms = None if d.run.residual is None else d.run.residual.rms_mps2
    return {
        "trial_id": d.trial.trial_id, "family": d.trial.family, "params": dict(d.trial.params),
        "t_m_s": d.trial.profile.t_m_s,
        "rms_mps2": rms, "reduction_percent": _num(d.reduction_percent),
        "worst_recommend_percent": _num(d.worst_recommend_percent),
        "worst_percent": {half_width_key(hw): _num(d.worst_case_percent(hw))
                          for hw in WORST_CASE_HALF_WIDTHS},
        "bands": {threshold_key(t): _band(d.band(t)) for t in BAND_THRESHOLDS_PERCENT},
        "peak_command_v": peak_command_v(d.trial.profile, settings),
        "peak_motor_torque_nm": _peak_motor_torque(d),
        "settling_time_s": _num(settling_time_of(d.run)),
        "saturation_count": d.run.saturation_count,
        "within_noise": d.within_noise, "note": d.note,
        "curve": {"f1_scale": [p.f1_scale for p in d.curve.points],
                  "plant_f1_hz": [p.plant_f1_hz for p in d.curve.points],
                  "rms_mps2": [_num(p.rms_mps2) for p in d.curve.points],
                  "reference_mps2": [p.reference_mps2 for p in d.curve.points],
                  "reduction_percent": [_num(p.reduction_percent) for p in d.curve.points]},
    }


def family_json(f: FamilyResult, settings: SweepSettings) -> dict[str, Any]:
    return {"family": f.family, "title": f.title, "candidates": f.candidates,
            "feasible": f.feasible, "reasons": list(f.reasons),
            "best": design_json(f.best, settings),
            "recommended": design_json(f.recommended, settings)}


def shortest_json(m: ShortestMove, settings: SweepSettings) -> dict[str, Any]:
    final = next((c for c in reversed(m.checks) if c.t_m_s == m.t_m_s), None)
    return {"label": m.label, "family": None if m.design is None else m.design.family,
            "reduction_percent_bound": m.bound.reduction_percent,
            "f1_offsets": list(m.bound.f1_offsets), "t_m_s": m.t_m_s, "tol_s": m.tol_s,
            "trial_id": None if m.design is None else m.design.trial_id,
            "worst_reduction_percent": None if final is None else final.worst_reduction_percent,
            "peak_command_v": None if m.design is None else peak_command_v(m.design.profile,
                                                                            settings),
            "non_monotone_s": list(m.non_monotone_s),
            "checks": [{"t_m_s": c.t_m_s, "meets": c.meets,
                        "worst_reduction_percent": c.worst_reduction_percent,
                        "reason": c.reason} for c in m.checks]}


def arm_json(c: ArmComparison) -> dict[str, Any]:
    t, s = c.task, c.settings
    return {
        "arm": t.arm_key, "length_mm": t.arm.length_mm, "theta_m_deg": t.definition.theta_m_deg,
        "t_m_s": t.t_m_s, "t_r_s": s.t_r_s, "design_f1_hz": t.design_f1_hz,
        "plant_f1_hz": t.plant_f1_hz, "reference_rms_mps2": c.reference_mps2,
        "sensor_floor": {"seeds": list(c.floor.seeds), "rms_mps2": list(c.floor.rms_mps2),
                         "mean_mps2": c.floor.mean_mps2, "spread_mps2": c.floor.spread_mps2,
                         "noise_limit_mps2": c.floor.noise_limit_mps2},
        "m3_peak_command_v": c.m3_peak_command_v,
        "families": [family_json(f, s) for f in c.families],
        "shortest": [shortest_json(m, s) for m in c.shortest],
    }


def run_settings_json(settings: SweepSettings, *, f1_scales: Sequence[float]) -> dict[str, Any]:
    rig: Rig = settings.rig
    g = settings.glink
    return {"control_rate_hz": rig.control_rate_hz, "daq_rate_hz": g.sample_rate_hz,
            "noise_rms_mg": g.noise_rms_mg, "seed": g.seed,
            "calibrate_plant": settings.calibrate_plant, "n_modes": settings.n_modes,
            "n_elements": settings.n_elements, "cutoff_hz": settings.cutoff_hz,
            "filter_order": settings.filter_order, "f1_scales": list(f1_scales),
            "recommend_half_width": RECOMMEND_HALF_WIDTH, "opt_weights": OPT_WEIGHTS,
            "band_step": BAND_STEP}


def comparison_to_json(comparisons: Sequence[ArmComparison], *, engine: str,
                       settings: SweepSettings, f1_scales: Sequence[float],
                       wall_time_s: float, software: dict[str, str]) -> dict[str, Any]:
    return {"compare_version": COMPARE_SUMMARY_VERSION, "engine": engine,
            "settings": run_settings_json(settings, f1_scales=f1_scales),
            "wall_time_s": wall_time_s, "software": software,
            "arms": [arm_json(c) for c in comparisons]}
