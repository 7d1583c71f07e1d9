"""The paper's two arms and tasks as the tests read them: the shipped files, by arm name.

A :class:`PaperArm` puts an arm's model (its arm file) beside its task (its task file) with
the few names the tests use (theta_m_rad, t_m_s, design_f1_hz, plant_f1_hz).
"""

from __future__ import annotations

from dataclasses import dataclass

from mbc_plant.arm_files import paper_arms
from mbc_plant.core.arm_model import ArmModel
from mbc_plant.core.rig import ArmGeometry
from mbc_profiles.core.task import TaskDefinition
from mbc_profiles.task_files import paper_tasks


@dataclass(frozen=True)
class PaperArm:
    model: ArmModel
    task: TaskDefinition

    @property
    def key(self) -> str:
        return self.model.key

    @property
    def geometry(self) -> ArmGeometry:
        return self.model.geometry

    @property
    def theta_m_rad(self) -> float:
        return self.task.theta_m_rad

    @property
    def t_m_s(self) -> float:
        return self.task.t_m_s

    @property
    def design_f1_hz(self) -> float:
        assert self.task.design_f1_hz is not None
        return self.task.design_f1_hz

    @property
    def plant_f1_hz(self) -> float:
        assert self.model.calibrate_f1_hz is not None
        return self.model.calibrate_f1_hz


ARMS: dict[str, PaperArm] = {key: PaperArm(model=arm, task=paper_tasks()[key])
                             for key, arm in paper_arms().items()}


def arm_case(key: str) -> PaperArm:
    return ARMS[key]
