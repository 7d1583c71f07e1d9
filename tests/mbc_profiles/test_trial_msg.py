"""mbc_profiles.trial_msg: a trial as the graph's descriptor and back (issue 11).

The descriptor (mbc_plant.trial_descriptor, version 3) carries the whole trial: a family of
parameters by its params, a trajectory by its samples (profile_definition, floats exactly),
and the arm's reference rule; trial_from_descriptor rebuilds the same move through the
registry, which is what the server commands and resume checks."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mbc_daq.core.analysis import ReferenceRule, rule_from_json
from mbc_plant.arm_files import paper_arm
from mbc_plant.core.arm_model import arm_to_json
from mbc_plant.trial_descriptor import DescriptorError, TrialDescriptor
from mbc_profiles.core.doe import Trial, make_defined_trial, make_trial
from mbc_profiles.core.families import MoveTask
from mbc_profiles.core.trajectory import TrajectoryProfile, speed_samples
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.trial_msg import build_descriptor, trial_from_descriptor

TASK = MoveTask(theta_m_rad=math.radians(60.0), t_m_s=1.0, design_f1_hz=6.839)
SETTINGS = SweepSettings(t_r_s=0.5)
F_C = SETTINGS.rig.control_rate_hz


def _descriptor(trial: Trial, reference: ReferenceRule | None = None) -> TrialDescriptor:
    return build_descriptor(trial, arm=paper_arm("L363"), task=None, settings=SETTINGS,
                            sweep_id="s", trial_index=3, bag_dir=Path("/tmp/b"),
                            progress_every_ticks=50, reference=reference)


@pytest.mark.parametrize(("family", "params"), [
    ("M1", {"r_z": 2.0, "zeta": 0.30000000000000004, "r_c": 2.0}),
    ("M2", {"r_n": 1.25}), ("M3", {"r_z": 1.0, "zeta": 0.1}),
    ("TRAP", {"t_a_s": 0.3, "t_c_s": 0.1, "t_d_s": 0.45})])
def test_a_family_of_parameters_rebuilds_from_its_descriptor(family: str,
                                                             params: dict[str, float]) -> None:
    trial = make_trial("L363", family, params, task=TASK)
    desc = TrialDescriptor.from_json(_descriptor(trial).to_json())
    assert desc.profile_definition == "{}"
    rebuilt = trial_from_descriptor(desc)
    assert (rebuilt.trial_id, rebuilt.profile) == (trial.trial_id, trial.profile)


@st.composite
def speed_moves(draw: st.DrawFn) -> tuple[list[float], list[float]]:
    """ω samples at rest at both ends, arbitrary (non-round) times and speeds."""
    n = draw(st.integers(3, 12))
    steps = draw(st.lists(st.floats(0.003, 0.2), min_size=n - 1, max_size=n - 1))
    t = np.concatenate([[0.0], np.cumsum(steps)]).tolist()
    inner = draw(st.lists(st.floats(-3.0, 3.0), min_size=n - 2, max_size=n - 2))
    return t, [0.0, *inner, 0.0]


@given(move=speed_moves())
@settings(max_examples=40, deadline=None)
def test_a_trajectory_travels_in_the_descriptor_exactly(
        move: tuple[list[float], list[float]]) -> None:
    t, omega = move
    samples = speed_samples(t, omega, source="m.csv")
    trial = make_defined_trial("L363", "trajectory", samples.to_dict(), task=TASK,
                               control_rate_hz=F_C)
    desc = TrialDescriptor.from_json(_descriptor(trial).to_json())
    rebuilt = trial_from_descriptor(desc)
    assert rebuilt.trial_id == trial.trial_id and rebuilt.definition == trial.definition
    assert isinstance(rebuilt.profile, TrajectoryProfile)
    assert isinstance(trial.profile, TrajectoryProfile)
    # every sample and every commanded cell bit for bit: the command is the same
    assert rebuilt.profile.samples == samples
    assert rebuilt.profile.cells_radps == trial.profile.cells_radps
    assert rebuilt.params == trial.params == dict(desc.params)
    assert (desc.t_a_s, desc.t_c_s, desc.t_d_s) == (None, None, None)


def test_the_arms_reference_rule_travels() -> None:
    trial = make_trial("L363", "M2", {"r_n": 1.0}, task=TASK)
    for rule in (ReferenceRule(params=(("r_z", 2.0), ("zeta", 0.2))),
                 ReferenceRule(enabled=False),
                 ReferenceRule(named=("L363-M2-rn1",), strict_named=True)):
        desc = TrialDescriptor.from_json(_descriptor(trial, rule).to_json())
        assert rule_from_json(desc.reference_rule, where="d") == rule
    assert _descriptor(trial).reference_rule == "{}"  # unstated: the paper's rule


def test_each_arm_is_described_by_its_own_definition_text() -> None:
    """The definition texts are written once per arm and task object: an equal arm that
    writes other text (a ply at -0.0 degrees) still gets its own."""
    arm = paper_arm("L363")
    g = arm.geometry
    ply = g.plies[0]
    turned = dataclasses.replace(arm, geometry=dataclasses.replace(
        g, plies=(dataclasses.replace(ply, angle_deg=-ply.angle_deg), *g.plies[1:])))
    assert ply.angle_deg == 0.0 and turned == arm
    trial = make_trial("L363", "M2", {"r_n": 1.0}, task=TASK)
    texts = [build_descriptor(trial, arm=a, task=None, settings=SETTINGS, sweep_id="s",
                              trial_index=0, bag_dir=Path("/tmp/b"),
                              progress_every_ticks=50).arm_definition
             for a in (arm, turned, arm, turned)]
    assert texts == [arm_to_json(arm), arm_to_json(turned)] * 2 and texts[0] != texts[1]
    assert TrialDescriptor.from_json(_descriptor(trial).to_json()).arm_model == arm


def test_a_descriptor_that_does_not_rebuild_its_trial_is_refused() -> None:
    samples = speed_samples([0.0, 0.5, 1.0], [0.0, 2.0, 0.0], source="m.csv")
    traj = make_defined_trial("L363", "trajectory", samples.to_dict(), task=TASK,
                              control_rate_hz=F_C)
    desc = _descriptor(traj)
    other = speed_samples([0.0, 0.5, 1.0], [0.0, 2.5, 0.0], source="m.csv")
    changed = dataclasses.replace(desc, profile_definition=json.dumps(other.to_dict()))
    with pytest.raises(DescriptorError, match=f"rebuild trial L363-trajectory-"
                                              f"{other.digest[:10]}, not it"):
        trial_from_descriptor(changed)
    with pytest.raises(DescriptorError, match="definition \\(profile_definition\\) is empty"):
        trial_from_descriptor(dataclasses.replace(desc, profile_definition="{}"))
    m2 = _descriptor(make_trial("L363", "M2", {"r_n": 1.0}, task=TASK))
    with pytest.raises(DescriptorError, match="takes no definition"):
        trial_from_descriptor(dataclasses.replace(m2, profile_definition=json.dumps(
            samples.to_dict())))
    with pytest.raises(DescriptorError, match="profile_definition must be a JSON object"):
        dataclasses.replace(m2, profile_definition="[]")
