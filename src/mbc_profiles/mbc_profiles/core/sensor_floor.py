"""The sensor floor (SPEC §7): the residual RMS of a trial without motion.

A no-motion trial commands 0 V throughout (a move of θ_m = 0: ω ≡ 0, so the plant stays at
rest and the sensor's bending axis reads 0 but for its noise and 12-bit quantisation). Its
residual RMS over the task's window, after the same 30 Hz filter, is the floor no design
can go below on this rig; it is drawn from the G-Link's noise, so it is run with several
noise seeds (the sweep seed of each; each trial's own seed derives from it and the trial
id, as for every trial).

A ranking of two designs whose RMS are both below :data:`WITHIN_NOISE_FACTOR` × the floor's
mean is *within noise*: which is better is not something this rig can tell
(:meth:`SensorFloor.within_noise`).
"""

from __future__ import annotations

import dataclasses
import statistics
from collections.abc import Sequence
from dataclasses import dataclass

from mbc_daq.core.analysis import REST_FAMILY, WITHIN_NOISE_FACTOR, within_noise
from mbc_profiles.core.doe import Trial, make_trial
from mbc_profiles.core.evaluate import ArmTask, plant_for, rms_of, run_trials
from mbc_profiles.core.families import MoveTask
from mbc_profiles.core.trial import SweepSettings

DEFAULT_FLOOR_SEEDS: tuple[int, ...] = (0, 1, 2, 3, 4)


class SensorFloorError(ValueError):
    """The floor was asked with no seeds."""


@dataclass(frozen=True)
class SensorFloor:
    arm_key: str
    seeds: tuple[int, ...]
    rms_mps2: tuple[float, ...]

    @property
    def mean_mps2(self) -> float:
        return statistics.fmean(self.rms_mps2)

    @property
    def spread_mps2(self) -> float:
        """Sample standard deviation over the seeds (0 with one seed)."""
        return statistics.stdev(self.rms_mps2) if len(self.rms_mps2) > 1 else 0.0

    @property
    def noise_limit_mps2(self) -> float:
        """Below this RMS a design is at the floor: WITHIN_NOISE_FACTOR × the mean."""
        return WITHIN_NOISE_FACTOR * self.mean_mps2

    def within_noise(self, rms_mps2: float | None) -> bool:
        return within_noise(rms_mps2, self.mean_mps2)


def rest_trial(task: ArmTask) -> Trial:
    """The no-motion trial: the REST family over the task's t_m (ω ≡ 0, the command 0 V),
    ``<arm>-REST`` as in a sweep."""
    return make_trial(task.arm_key, REST_FAMILY, {},
                      task=MoveTask(theta_m_rad=task.theta_m_rad, t_m_s=task.t_m_s,
                                    design_f1_hz=None))


def sensor_floor(task: ArmTask, *, settings: SweepSettings,
                 seeds: Sequence[int] = DEFAULT_FLOOR_SEEDS) -> SensorFloor:
    """The no-motion trial's residual RMS for each sweep seed."""
    if not seeds:
        raise SensorFloorError("give at least one noise seed for the sensor floor")
    plant = plant_for(task.arm, settings=settings, f1_hz=task.plant_f1_hz)
    values: list[float] = []
    for seed in seeds:
        seeded = dataclasses.replace(settings,
                                     glink=dataclasses.replace(settings.glink, seed=int(seed)))
        rms = rms_of(run_trials([rest_trial(task)], plant=plant, settings=seeded)[0])
        assert rms is not None  # a rest move is always feasible
        values.append(rms)
    return SensorFloor(arm_key=task.arm_key, seeds=tuple(int(s) for s in seeds),
                       rms_mps2=tuple(values))
