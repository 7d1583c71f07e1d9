"""``cluster`` (mbc_profiles.sweep.cluster): the graph sweep's trials on a Dask cluster give
the jobs=1 results.

A ``LocalCluster`` of two worker processes (one task thread each, nannies, the scheduler in
this process with ``allowed-failures`` 0) runs the small sweep of tests/graph/_support.py
into the same output path as a jobs=1 run (one after the other, the first moved away): the
records are equal and every bag is byte-identical. A Dask worker process killed (SIGKILL)
while it records a trial fails only that trial, the reason naming the worker's address; the
other trials give the jobs=1 records. A scheduler that would re-run a dead worker's task is
refused, and so are workers with more than one task thread. Ctrl-C of a cluster sweep (the
CLI, SIGINT) drops the running trials and their bags.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import dask
import distributed
import pytest

from mbc_daq.bag import check_bag
from mbc_daq.core.results import STATUS_FAILED, STATUS_OK, SweepSummary
from mbc_profiles.sweep.errors import ClusterError
from mbc_profiles.sweep.graph import run_graph_sweep
from mbc_profiles.sweep.options import GraphSweepOptions
from tests.graph._support import (
    REPO,
    SWEEP_ID,
    dispatch_order_sparing_references,
    node_env,
    pid_writing_under,
    small_request,
    wait_until,
)

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ALLOWED_FAILURES = "distributed.scheduler.allowed-failures"


def _local_cluster(**kwargs: object) -> distributed.LocalCluster:
    # dashboard on a free port: the clusters of this module may overlap
    return distributed.LocalCluster(processes=True, dashboard_address=":0", **kwargs)


@dataclasses.dataclass(frozen=True)
class ClusterRuns:
    address: str
    cluster: SweepSummary
    jobs1: SweepSummary
    jobs1_dir: Path
    cluster_dir: Path


@pytest.fixture(scope="module")
def cluster_runs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ClusterRuns]:
    base = tmp_path_factory.mktemp("cluster")
    out, moved = base / "sweep", base / "cluster"
    out.mkdir()
    with dask.config.set({ALLOWED_FAILURES: 0}), \
            _local_cluster(n_workers=2, threads_per_worker=1) as cluster:
        address = cluster.scheduler_address
        on_cluster = run_graph_sweep(small_request(), GraphSweepOptions(
            cluster=address, trial_timeout_s=20.0), sweep_id=SWEEP_ID, output_dir=out)
        out.rename(moved)
        jobs1 = run_graph_sweep(small_request(), GraphSweepOptions(trial_timeout_s=20.0),
                                sweep_id=SWEEP_ID, output_dir=out)
        yield ClusterRuns(address=address, cluster=on_cluster, jobs1=jobs1, jobs1_dir=out,
                          cluster_dir=moved)


def test_a_cluster_sweep_equals_jobs1_records_and_bag_bytes(cluster_runs: ClusterRuns) -> None:
    one, two = cluster_runs.jobs1, cluster_runs.cluster
    assert [t.status for t in one.trials].count(STATUS_OK) == 5
    assert dataclasses.replace(two, extra={}) == dataclasses.replace(one, extra={})
    assert two.extra["cluster"] == cluster_runs.address and "cluster" not in one.extra
    compared = 0
    for record in one.trials:
        if record.bag is None:
            assert not (cluster_runs.cluster_dir / record.trial_id).exists()
            continue
        a, b = cluster_runs.jobs1_dir / record.trial_id, cluster_runs.cluster_dir / record.trial_id
        assert sorted(p.name for p in a.iterdir()) == sorted(p.name for p in b.iterdir())
        for path in a.iterdir():
            assert path.read_bytes() == (b / path.name).read_bytes(), path
        compared += 1
    assert compared == 5


def test_a_killed_dask_worker_fails_only_its_trial(cluster_runs: ClusterRuns,
                                                   tmp_path: Path) -> None:
    request = small_request()
    victim = dispatch_order_sparing_references(request, cluster_runs.jobs1)[0]
    out = tmp_path / "sweep"
    out.mkdir()
    killed: dict[str, int] = {}
    stop = threading.Event()
    with distributed.Client(cluster_runs.address, set_as_default=False) as client:
        pids = set(client.run(os.getpid).values())

        def killer() -> None:
            while not stop.is_set() and not killed:
                pid = pid_writing_under(out / victim, pids)
                if pid is not None:
                    os.kill(pid, signal.SIGKILL)
                    killed["pid"] = pid
                time.sleep(0.01)

        thread = threading.Thread(target=killer, daemon=True)
        thread.start()
        try:
            summary = run_graph_sweep(request, GraphSweepOptions(
                cluster=cluster_runs.address, trial_timeout_s=20.0), sweep_id=SWEEP_ID,
                output_dir=out)
        finally:
            stop.set()
            thread.join(timeout=5.0)
        client.wait_for_workers(2, timeout=60.0)  # the nanny restarted the killed one
    assert killed, "no Dask worker was seen recording the first trial"
    assert summary.complete
    dead = summary.trial(victim)
    assert dead.status == STATUS_FAILED
    reason = dead.reason or ""
    assert "Dask worker tcp://127.0.0.1:" in reason and "died while running this trial" in \
        reason, reason
    assert not check_bag(out / victim).complete
    reference = {t.trial_id: t for t in cluster_runs.jobs1.trials}
    for record in summary.trials:
        if record.trial_id == victim:
            continue
        assert dataclasses.replace(record, bag=None) == \
            dataclasses.replace(reference[record.trial_id], bag=None)
        if record.bag is not None:
            assert check_bag(record.bag).complete


def test_a_scheduler_that_reruns_tasks_and_crowded_workers_are_refused(tmp_path: Path) -> None:
    options = GraphSweepOptions(trial_timeout_s=20.0)
    for allowed, threads, needle in (
            (3, 1, r"re-runs a task whose worker died \(allowed-failures = 3\)"),
            (0, 2, r"have more than one task thread; .* start every worker with --nthreads 1")):
        with dask.config.set({ALLOWED_FAILURES: allowed}), \
                _local_cluster(n_workers=1, threads_per_worker=threads) as cluster, \
                pytest.raises(ClusterError, match=needle):
            run_graph_sweep(small_request(), dataclasses.replace(
                options, cluster=cluster.scheduler_address), sweep_id=SWEEP_ID,
                output_dir=tmp_path)
    assert list(tmp_path.iterdir()) == []


CLI_TRIALS = ["L363-M2-rn0.5", "L363-M2-rn1", "L363-M2-rn1.5", "L363-M2-rn2"]


def test_cli_interrupt_of_a_cluster_sweep_drops_the_running_trials(
        cluster_runs: ClusterRuns, graph_domain_id: int, tmp_path: Path) -> None:
    """SIGINT to `sweep` with a cluster: exit 130, the finished trials kept, the running ones'
    tasks cancelled, their workers restarted and their unfinished bags removed."""
    out = tmp_path / "sweep"
    args = [sys.executable, "-m", "mbc_profiles.sweep_graph", "--ros-args"]
    for param in ("arms:=L363", "families:=M2", "m2_r_n:=[0.5, 1.0, 1.5, 2.0]", "t_r_s:=0.5",
                  "report:=false", f"cluster:={cluster_runs.address}", f"output_dir:={out}",
                  "reference:=none"):
        args += ["-p", param]
    proc = subprocess.Popen(args, env=node_env(graph_domain_id), cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        def one_done_one_running() -> bool:
            done = {r["trial_id"] for r in _rows(out)}
            running = [t for t in CLI_TRIALS if t not in done and (out / t).exists()]
            return (bool(done) and bool(running)) or proc.poll() is not None

        wait_until(one_done_one_running, timeout_s=90.0,
                   what="a finished trial in summary.json and another one running")
        assert proc.poll() is None, "the sweep ended before it could be interrupted"
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr, stderr
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    recorded = [r["trial_id"] for r in summary["trials"]]
    assert summary["complete"] is False and recorded
    assert sorted(recorded + summary["missing_trials"]) == sorted(CLI_TRIALS)
    for row in summary["trials"]:
        assert row["status"] == STATUS_OK and check_bag(row["bag"]).complete, row
    time.sleep(1.0)  # a trial still writing would recreate its directory by now
    leftovers = [p.name for p in out.iterdir() if p.is_dir() and p.name not in recorded]
    assert leftovers == [], f"unfinished bags left behind: {leftovers}"
    with distributed.Client(cluster_runs.address, set_as_default=False) as client:
        client.wait_for_workers(2, timeout=60.0)  # the restarted workers are back


def _rows(out: Path) -> list[dict[str, Any]]:
    try:
        rows: list[dict[str, Any]] = json.loads(
            (out / "summary.json").read_text(encoding="utf-8"))["trials"]
    except (FileNotFoundError, json.JSONDecodeError):
        return []
    return rows
