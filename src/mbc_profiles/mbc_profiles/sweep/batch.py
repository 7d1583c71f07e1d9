"""The batch engine: every trial of a request through the numeric cores, whole arrays at once."""

from __future__ import annotations

import traceback
from collections.abc import Callable

from mbc_plant.core.plant import PlantModel
from mbc_profiles.core.doe import Trial
from mbc_profiles.core.results import SweepSummary, TrialRecord, profile_params, summarise
from mbc_profiles.core.trial import run_trial
from mbc_profiles.sweep.output import software_versions
from mbc_profiles.sweep.request import SweepRequest

ProgressCallback = Callable[[int, int, Trial], None]


def run_batch_sweep(request: SweepRequest, *, sweep_id: str,
                    progress: ProgressCallback | None = None) -> SweepSummary:
    """Run every trial; a trial that raises is recorded as failed and the sweep goes on."""
    settings = request.settings
    trials = request.trials()
    plants: dict[str, PlantModel] = {key: settings.build_plant(key) for key in request.arms}
    records: list[TrialRecord] = []
    for i, trial in enumerate(trials):
        if progress is not None:
            progress(i, len(trials), trial)
        try:
            run = run_trial(trial, plant=plants[trial.arm_key], settings=settings)
            records.append(TrialRecord.from_run(run))
        except Exception as error:  # one trial's failure must not end the sweep
            last = traceback.extract_tb(error.__traceback__)[-1]
            records.append(TrialRecord.failed(
                trial.trial_id, arm=trial.arm_key, family=trial.family.value,
                params=profile_params(trial.design.params),
                reason=f"{type(error).__name__}: {error} (at {last.filename}:{last.lineno})"))
    if progress is not None and trials:
        progress(len(trials), len(trials), trials[-1])
    return summarise(records, settings=settings, plants=plants,
                     design_f1_hz={a: request.design_f1(a) for a in request.arms},
                     sweep_id=sweep_id, engine="batch", software=software_versions())


__all__ = ["run_batch_sweep"]
