"""Fixtures of the graph tests: a ROS domain per test, and the small sweep run once."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from mbc_plant.arm_files import paper_arm
from tests.graph._support import SWEEP_ID, EngineRuns, small_request


@pytest.fixture
def graph_domain_id() -> Iterator[int]:
    """A ROS domain id no other test (or test run) uses while this test runs."""
    from tests.ros_harness import claim_domain_id

    claim = claim_domain_id()
    try:
        yield claim.domain_id
    finally:
        claim.release()


@pytest.fixture
def public_domain_id() -> Iterator[int]:
    """As graph_domain_id, and no other process ran a ROS node on it when it was claimed: for
    the tests whose graph is public (nodes in separate processes must discover each other,
    so a user's live nodes on the domain would join in). The probe costs a few seconds."""
    from tests.ros_harness import claim_empty_domain_id

    claim = claim_empty_domain_id()
    try:
        yield claim.domain_id
    finally:
        claim.release()


@pytest.fixture(scope="session")
def engine_runs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[EngineRuns]:
    """The small sweep through the in-process graph and through the batch engine, once."""
    from mbc_profiles.core.trial import run_trial
    from mbc_profiles.sweep.batch import run_batch_sweep
    from mbc_profiles.sweep.graph import run_graph_sweep
    from mbc_profiles.sweep.options import GraphSweepOptions

    request = small_request()
    out_dir = tmp_path_factory.mktemp("graph-sweep")
    start = time.monotonic()
    # a private graph: no domain to claim
    graph = run_graph_sweep(request, GraphSweepOptions(trial_timeout_s=20.0),
                            sweep_id=SWEEP_ID, output_dir=out_dir)
    wall_s = time.monotonic() - start
    batch = run_batch_sweep(request, sweep_id=SWEEP_ID)
    settings = request.settings
    plants = {arm: settings.build_plant(paper_arm(arm)) for arm in request.arms}
    runs = {t.trial_id: run_trial(t, plant=plants[t.arm_key], settings=settings)
            for t in request.trials()}
    yield EngineRuns(request=request, graph=graph, batch=batch, batch_runs=runs,
                     out_dir=Path(out_dir), wall_s=wall_s)
