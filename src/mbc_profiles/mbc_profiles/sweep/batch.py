"""The batch engine: every trial of a request through the numeric cores, whole arrays at once."""

from __future__ import annotations

import traceback
from collections.abc import Callable, Iterator, Sequence

from mbc_daq.core.results import SweepSummary, TrialRecord
from mbc_plant.core.plant import FloatArray, PlantModel, PlantOutputs, simulate
from mbc_plant.core.plant_lockstep import simulate_many
from mbc_profiles.core.doe import Trial
from mbc_profiles.core.records import record_from_run, summarise
from mbc_profiles.core.trial import TrialPlan, finish_trial, plan_trial
from mbc_profiles.sweep.output import software_versions
from mbc_profiles.sweep.request import SweepRequest, plant_variants_extra

ProgressCallback = Callable[[int, int, Trial], None]


class _ArmOutputs:
    """The plant outputs of an arm's feasible trials, in order: stepped side by side
    (simulate_many, the same bits as one by one), or, once that raises (one trial's bad
    command fails the whole group), one by one, so that a failure stays its own trial's."""

    def __init__(self, plant: PlantModel, commands_v: Sequence[FloatArray]) -> None:
        self._plant = plant
        self._together: Iterator[PlantOutputs] | None
        try:
            self._together = simulate_many(plant, commands_v)
        except Exception:  # the trials are stepped alone instead, where it raises again
            self._together = None

    def next(self, command_v: FloatArray) -> PlantOutputs:
        """Outputs of the next feasible trial, whose command is command_v."""
        if self._together is not None:
            try:
                return next(self._together)
            except Exception:  # from this trial on, alone (see the class docstring)
                self._together = None
        return simulate(self._plant, command_v)


def _failed(trial: Trial, error: Exception, *, length_mm: int) -> TrialRecord:
    last = traceback.extract_tb(error.__traceback__)[-1]
    return TrialRecord.failed(
        trial.trial_id, arm=trial.arm_key, length_mm=length_mm, family=trial.family,
        params=trial.params,
        reason=f"{type(error).__name__}: {error} (at {last.filename}:{last.lineno})")


def run_batch_sweep(request: SweepRequest, *, sweep_id: str,
                    progress: ProgressCallback | None = None) -> SweepSummary:
    """Run every trial; a trial that raises is recorded as failed and the sweep goes on.

    Arm by arm: every trial is planned (rig check, command), the plants of the feasible ones
    are stepped side by side (the per-tick Python cost is then paid once per arm, not once per
    trial: most of a sweep's time otherwise), then each trial is finished (G-Link, residual
    RMS) and recorded. Records come in the request's order.
    """
    settings = request.settings
    trials = request.trials()
    plants: dict[str, PlantModel] = {key: settings.build_plant(request.arm(key))
                                     for key in request.arms}
    by_arm: dict[str, list[int]] = {}
    for i, trial in enumerate(trials):
        by_arm.setdefault(trial.arm_key, []).append(i)
    records: dict[int, TrialRecord] = {}
    done = 0
    for arm_key, indices in by_arm.items():
        plant = plants[arm_key]
        length_mm = request.arm(arm_key).length_mm
        plans: dict[int, TrialPlan] = {}
        for i in indices:
            try:
                plans[i] = plan_trial(trials[i], plant=plant, settings=settings)
            except Exception as error:  # one trial's failure must not end the sweep
                records[i] = _failed(trials[i], error, length_mm=length_mm)
        outputs = _ArmOutputs(plant, [plan.command.volts_v for plan in plans.values()
                                      if plan.command is not None])
        for i in indices:
            if progress is not None:
                progress(done, len(trials), trials[i])
            done += 1
            plan = plans.get(i)
            if plan is None:
                continue
            try:
                run = finish_trial(plan, None if plan.command is None
                                   else outputs.next(plan.command.volts_v), settings=settings)
                records[i] = record_from_run(run, length_mm=length_mm)
            except Exception as error:  # one trial's failure must not end the sweep
                records[i] = _failed(trials[i], error, length_mm=length_mm)
    if progress is not None and trials:
        progress(len(trials), len(trials), trials[-1])
    return summarise([records[i] for i in range(len(trials))], settings=settings, plants=plants,
                     arms={a: request.arm(a) for a in request.arms},
                     tasks={a: request.move_task(a) for a in request.arms},
                     sweep_id=sweep_id, engine="batch", software=software_versions(),
                     arm_rules=request.reference_rules(),
                     added_reference_ids=request.added_reference_ids(),
                     plant_variants=plant_variants_extra(request))

__all__ = ["run_batch_sweep"]
