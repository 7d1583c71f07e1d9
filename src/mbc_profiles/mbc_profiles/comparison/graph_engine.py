"""`compare --engine graph`: the comparison's designs through the node graph, with bags.

The designs are chosen as in batch (mbc_profiles.core.compare_run: the candidates, the
optimiser and its linear models need the whole-array engine); then every family's best and
recommended design of an arm, its reference candidates and the no-motion trial REST run as
one graph sweep (:func:`designs_request`: a :class:`~mbc_profiles.sweep.request.SweepRequest`
of explicit designs, run by :func:`~mbc_profiles.sweep.graph.run_graph_sweep`, the sweep's own
machinery: descriptors, the four nodes, one bag per trial under
``<output-dir>/graph/<arm>/<trial_id>/``). Each design's ``graph`` entry in summary.json holds
its graph record's figures and whether they equal the batch figures bit for bit
(``equals_batch``: the same objects, plant and noise seed, so they must). The robustness
curves, worst cases, bands and shortest moves stay the batch engine's (they would need
hundreds of graph trials: each plant of the curve is a trial per design).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mbc_daq.core.analysis import REST_FAMILY
from mbc_daq.core.results import SweepSummary, TrialRecord
from mbc_profiles.core.compare_run import ArmComparison
from mbc_profiles.core.doe import Trial
from mbc_profiles.sweep.graph import run_graph_sweep
from mbc_profiles.sweep.options import GraphSweepOptions
from mbc_profiles.sweep.request import SweepRequest, settings_for_arms

GRAPH_DIR = "graph"


def compared_designs(comparison: ArmComparison) -> tuple[Trial, ...]:
    """Every family's best and recommended design (each once, in family order)."""
    out: dict[str, Trial] = {}
    for f in comparison.families:
        for d in (f.best, f.recommended):
            if d is not None:
                out.setdefault(d.trial.trial_id, d.trial)
    return tuple(out.values())


def designs_request(comparison: ArmComparison) -> SweepRequest:
    """The graph sweep of an arm's compared designs (module docstring): the designs, REST and
    the reference candidates (added by the sweep's ``auto`` reference rule)."""
    task = comparison.task
    return SweepRequest(
        arms=(task.arm_key,), families=(REST_FAMILY,), designs=compared_designs(comparison),
        settings=settings_for_arms((task.arm,), base=comparison.settings),
        arm_models=(task.arm,), tasks=(task.definition,),
        design_f1_hz=((task.arm_key, task.design_f1_hz),))


def run_designs_on_graph(comparison: ArmComparison, *, output_dir: Path, sweep_id: str,
                         jobs: int = 1) -> SweepSummary:
    """The graph sweep of :func:`designs_request`, bags under output_dir/graph/<arm>/."""
    return run_graph_sweep(designs_request(comparison), GraphSweepOptions(jobs=jobs),
                           sweep_id=sweep_id,
                           output_dir=output_dir / GRAPH_DIR / comparison.task.arm_key)


def _graph_entry(record: TrialRecord, batch_rms: float | None) -> dict[str, Any]:
    return {"bag": record.bag, "status": record.status, "rms_mps2": record.rms_mps2,
            "reduction_percent": record.reduction_pct,
            "peak_motor_torque_nm": record.peak_motor_torque_nm,
            "saturation_count": record.saturation_count,
            "equals_batch": record.rms_mps2 is not None and record.rms_mps2 == batch_rms}


def attach_graph_results(arm_json: dict[str, Any], graph: SweepSummary) -> int:
    """Add each design's ``graph`` entry and the arm's ``graph_sweep`` to the arm's JSON (in
    place); returns how many designs differ from the batch figures (0 expected)."""
    records = {t.trial_id: t for t in graph.trials}
    differ = 0
    for family in arm_json["families"]:
        for role in ("best", "recommended"):
            design = family[role]
            if design is None:
                continue
            entry = _graph_entry(records[design["trial_id"]], design["rms_mps2"])
            design["graph"] = entry
            differ += not entry["equals_batch"]
    floor = next((t for t in graph.trials if t.family == REST_FAMILY), None)
    ref = graph.arms[0]
    arm_json["graph_sweep"] = {
        "sweep_id": graph.sweep_id, "trials": len(graph.trials),
        "reference_trial_id": ref.reference_trial_id,
        "reference_rms_mps2": ref.reference_rms_mps2,
        "floor_trial_id": None if floor is None else floor.trial_id,
        "floor_rms_mps2": None if floor is None else floor.rms_mps2,
        "wall_time_s": graph.extra.get("wall_time_s")}
    return differ


def graph_differences(arms: Sequence[dict[str, Any]]) -> list[str]:
    """Ids of designs whose graph figures differ from the batch's."""
    return [d["trial_id"] for a in arms for f in a["families"] for role in ("best",
            "recommended") if (d := f[role]) is not None and "graph" in d
            and not d["graph"]["equals_batch"]]


__all__ = ["GRAPH_DIR", "attach_graph_results", "compared_designs", "designs_request",
           "graph_differences", "run_designs_on_graph"]
