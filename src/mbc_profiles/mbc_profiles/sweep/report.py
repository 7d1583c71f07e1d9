"""A sweep's report, written when the sweep ends: both engines call :func:`write_sweep_report`.

The renderer lives in mbc_daq (``ros2 run mbc_daq analyze --report`` must rebuild it from
bags alone, and mbc_daq must not import this package); this module gives it what only the
profile package has: for the batch engine, which records no bags, a history source that
re-runs a trial in batch (:func:`batch_histories`: the same
objects and the same per-trial noise seed, so the re-run is bit-identical to the sweep's run).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from typing import TextIO

from mbc_daq.core.results import SweepSummary
from mbc_daq.report import HistorySource, ReportFiles, TrialHistory, render_report, summary_paths
from mbc_plant.core.plant import PlantModel
from mbc_profiles.core.trial import run_trial, trial_glink_config
from mbc_profiles.sweep.request import SweepRequest


class BatchHistories:
    """HistorySource of the batch engine: re-runs one trial of a request on demand."""

    def __init__(self, request: SweepRequest, *,
                 plants: Mapping[str, PlantModel] | None = None) -> None:
        self._request = request
        self._trials = {t.trial_id: t for t in request.trials()}
        self._plants: dict[str, PlantModel] = dict(plants or {})

    def _plant(self, arm_key: str) -> PlantModel:
        if arm_key not in self._plants:
            self._plants[arm_key] = self._request.settings.build_plant(
                self._request.arm(arm_key))
        return self._plants[arm_key]

    def __call__(self, trial_id: str) -> TrialHistory:
        trial = self._trials.get(trial_id)
        if trial is None:
            raise KeyError(f"trial {trial_id!r} is not in this sweep's request")
        settings = self._request.settings
        run = run_trial(trial, plant=self._plant(trial.arm_key), settings=settings)
        if run.command is None or run.plant is None or run.samples is None:
            raise ValueError(f"trial {trial_id} is infeasible ({run.rig_check.feasibility.reason}"
                             "): it has no time history")
        config = trial_glink_config(settings, trial_id)
        return TrialHistory(
            trial_id=trial_id, t_m_s=trial.profile.t_m_s, t_r_s=settings.t_r_s,
            accel_t_s=run.samples.t_true_s, accel_mps2=run.samples.accel_mps2[:, 0],
            sample_rate_hz=config.sample_rate_hz, command_t_s=run.command.t_s,
            command_v=run.command.volts_v, reference_t_s=run.command.t_s,
            reference_speed_radps=run.command.omega_radps, joint_t_s=run.command.t_s,
            joint_speed_radps=run.plant.joint_speed_radps, joint_angle_t_s=run.command.t_s,
            joint_angle_rad=run.plant.joint_angle_rad, cutoff_hz=settings.cutoff_hz,
            filter_order=settings.filter_order, source="batch re-run of the trial")


def batch_histories(request: SweepRequest, *,
                    plants: Mapping[str, PlantModel] | None = None) -> HistorySource:
    """The batch engine's history source (plants are built on first use unless given)."""
    return BatchHistories(request, plants=plants)


def write_sweep_report(summary: SweepSummary, sweep_dir: str | os.PathLike[str], *,
                       histories: HistorySource | None = None,
                       stream: TextIO | None = None) -> ReportFiles:
    """Write report.html, tables and figures into sweep_dir and print where they are.

    ``summary``: the sweep's :class:`SweepSummary` (the report reads it directly; a
    summary.json on disk is :func:`mbc_daq.core.results.load_summary`'s). The graph sweep
    calls it with ``histories=None``: its trials' bags (summary ``bag`` paths, relative to
    sweep_dir) give the time histories. The batch sweep passes :func:`batch_histories`.
    """
    if not isinstance(summary, SweepSummary):
        raise TypeError(f"write_sweep_report: summary must be a SweepSummary "
                        f"(load_summary(path) reads a summary.json), not "
                        f"{type(summary).__name__}")
    if not isinstance(sweep_dir, (str, os.PathLike)):
        raise TypeError(f"write_sweep_report: sweep_dir must be a path (str or os.PathLike), "
                        f"not {type(sweep_dir).__name__}")
    files = render_report(sweep_dir, summary, histories=histories)
    out = stream if stream is not None else sys.stdout
    for line in summary_paths(files):
        print(line, file=out)
    return files


__all__ = ["BatchHistories", "batch_histories", "write_sweep_report"]
