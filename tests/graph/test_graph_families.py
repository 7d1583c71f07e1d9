"""Issue 12 families through the graph: a shaped and an optimised design (a B-spline of given
weights, the OPT family) and the no-motion trial, run as explicit designs of a sweep on the
nominal plant and on a plant variant of f1 × 0.9, equal the batch engine record for record;
the OPT trial's bag is named by its short digest id while its descriptor carries the 16
weights exactly."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest

from mbc_daq.bag import read_bag_metadata
from mbc_daq.offline.descriptor import DESCRIPTOR_KEY
from mbc_plant.trial_descriptor import TrialDescriptor
from mbc_profiles.core.doe import make_trial
from mbc_profiles.core.families import OPT_WEIGHTS, weight_names
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.sweep.batch import run_batch_sweep
from mbc_profiles.sweep.graph import run_graph_sweep
from mbc_profiles.sweep.options import GraphSweepOptions
from mbc_profiles.sweep.request import SweepRequest, with_plant_variants

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_shaped_and_optimised_designs_through_the_graph_equal_batch(tmp_path: Path) -> None:
    base = SweepRequest(arms=("L363",), families=("REST",), reference=("none",),
                        settings=SweepSettings(t_r_s=0.3))
    move = base.move_task("L363")
    bump = [math.sin(math.pi * (i + 0.5) / OPT_WEIGHTS) ** 2 + 0.1 for i in range(OPT_WEIGHTS)]
    designs = (make_trial("L363", "ZVD", {"zeta": 0.0183, "cruise_fraction": 0.2}, task=move),
               make_trial("L363", "OPT10", dict(zip(weight_names(OPT_WEIGHTS), bump,
                                                    strict=True)), task=move))
    request = with_plant_variants(dataclasses.replace(base, designs=designs),
                                  f1_scales=(1.0, 0.9))
    graph = run_graph_sweep(request, GraphSweepOptions(trial_timeout_s=20.0), sweep_id="g",
                            output_dir=tmp_path)
    batch = run_batch_sweep(request, sweep_id="g")
    assert [t.trial_id for t in graph.trials] == [
        f"{arm}{t}" for arm in ("L363", "L363_f90")
        for t in ("-REST", *(d.trial_id[len("L363"):] for d in designs))]
    assert all(t.status == "ok" for t in graph.trials)
    assert graph.arms == batch.arms  # the L363_f90 variant's plant built from its descriptor
    nominal_f1 = graph.arms[0].plant_f1_hz
    assert nominal_f1 is not None
    assert graph.arms[1].plant_f1_hz == pytest.approx(0.9 * nominal_f1, rel=1e-6)
    for g, b in zip(graph.trials, batch.trials, strict=True):
        assert dataclasses.replace(g, bag=None) == b
    opt = graph.trials[2]
    assert opt.bag is not None and len(Path(opt.bag).name.encode()) < 64
    custom = read_bag_metadata(Path(opt.bag)).custom_data
    descriptor = TrialDescriptor.from_json(custom[DESCRIPTOR_KEY])
    assert [descriptor.params[n] for n in weight_names(OPT_WEIGHTS)] == bump
    assert json.loads(json.dumps(opt.params)) == dict(zip(weight_names(OPT_WEIGHTS), bump,
                                                          strict=True))
