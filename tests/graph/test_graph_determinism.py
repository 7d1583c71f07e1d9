"""Determinism (SPEC §4 decision 2): the same trial twice gives identical RMS and bags; the
real-time mode changes the pacing only."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from mbc_daq.core.results import STATUS_OK
from mbc_plant.arm_files import paper_arm
from mbc_profiles.core.trial import run_trial
from mbc_profiles.sweep.graph import run_graph_sweep
from mbc_profiles.sweep.options import GraphSweepOptions
from tests.graph._support import (
    REFERENCE_TRIAL,
    SWEEP_ID,
    EngineRuns,
    assert_same_recording,
    reference_request,
    small_request,
)

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_same_trial_twice_records_identical_bags(engine_runs: EngineRuns, graph_domain_id: int,
                                                 tmp_path: Path) -> None:
    summary = run_graph_sweep(reference_request(), GraphSweepOptions(
        observe_domain=graph_domain_id, trial_timeout_s=20.0), sweep_id=SWEEP_ID,
        output_dir=tmp_path)
    [again] = summary.trials
    first = engine_runs.graph.trial(REFERENCE_TRIAL)
    assert again.status == STATUS_OK, again.reason
    assert again.rms_mps2 == first.rms_mps2
    assert again.bag is not None and first.bag is not None and again.bag != first.bag
    assert_same_recording(first.bag, again.bag)


def test_real_time_mode_paces_ticks_and_changes_nothing_else(graph_domain_id: int,
                                                             tmp_path: Path) -> None:
    request = small_request(arms=("L363",), families=("M1",), t_r_s=0.05)
    [trial] = request.trials()
    start = time.monotonic()
    summary = run_graph_sweep(request, GraphSweepOptions(
        observe_domain=graph_domain_id, real_time=True, trial_timeout_s=20.0),
        sweep_id=SWEEP_ID, output_dir=tmp_path)
    wall_s = time.monotonic() - start
    [record] = summary.trials
    assert record.status == STATUS_OK, record.reason
    simulated_s = trial.profile.t_m_s + 0.05
    assert summary.extra["simulated_time_s"] == pytest.approx(simulated_s)
    assert wall_s >= simulated_s  # paced by the wall clock at the control period
    settings = request.settings
    batch = run_trial(trial, plant=settings.build_plant(paper_arm("L363")), settings=settings)
    assert batch.residual is not None
    assert record.rms_mps2 == batch.residual.rms_mps2
