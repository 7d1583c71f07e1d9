"""mbc_profiles.sweep.plan: a pool hands its trials out longest first (most ticks, then
design order), and an infeasible trial has nothing to hand out."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from mbc_plant.arm_files import paper_arm
from mbc_profiles.core.doe import DoeGrid
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.sweep.plan import PlannedTrial, longest_first, plan_trial
from mbc_profiles.sweep.request import SweepRequest


def _planned() -> list[PlannedTrial]:
    grid = DoeGrid(m1_r_z=(1.0,), m1_zeta=(0.1,), m1_r_c=(0.0,), m2_r_n=(0.5, 1.5),
                   m3_r_z=(2.0, 3.0), m3_zeta=(0.9,))
    request = SweepRequest(arms=("L363", "L500"), grids=(("L363", grid), ("L500", grid)),
                           settings=SweepSettings(t_r_s=0.5))
    plants = {arm: request.settings.build_plant(paper_arm(arm)) for arm in request.arms}
    return [plan_trial(t, arm=request.arm(t.arm_key), task=request.task(t.arm_key),
                       plant=plants[t.arm_key], settings=request.settings, sweep_id="s",
                       trial_index=i, output_dir=Path("out"), progress_every=50)
            for i, t in enumerate(request.trials())]


def test_longest_first_orders_by_ticks_then_design_position() -> None:
    """The L500 trials (longer motion) go first, each arm's in design order."""
    planned = _planned()
    feasible = [p for p in planned if p.job is not None]
    order = sorted(feasible, key=longest_first)
    ticks = [p.job.descriptor.n_ticks for p in order if p.job is not None]
    assert ticks == sorted(ticks, reverse=True) and len(set(ticks)) > 1
    for a, b in itertools.pairwise(order):
        assert a.job is not None and b.job is not None
        if a.job.descriptor.n_ticks == b.job.descriptor.n_ticks:
            assert a.index < b.index


def test_an_infeasible_trial_is_not_dispatched() -> None:
    infeasible = next(p for p in _planned() if p.job is None)
    with pytest.raises(ValueError, match=f"trial {infeasible.trial.trial_id} is infeasible"):
        longest_first(infeasible)
