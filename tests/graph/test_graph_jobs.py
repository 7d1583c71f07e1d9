"""``jobs`` (mbc_profiles.sweep.pool): the graph sweep's trials in a local process pool give
the jobs=1 results.

The small sweep of tests/graph/_support.py (both arms, 5 feasible trials of ~1.5–2 k ticks
and 2 infeasible ones) runs with jobs=2 and with jobs=1 into the same output path (one after
the other, the first moved away), so the descriptors, bag paths and metadata.yaml are the
same bytes. Faults: a pool worker killed (SIGKILL) mid-trial fails that trial only, naming
the worker and the signal, and the trials stopped with the broken pool run again and give the
jobs=1 records; an interrupted jobs=2 sweep (the CLI, SIGINT) stops its workers, drops the
unfinished trials and resumes with jobs=2. (The option combinations jobs refuses:
tests/mbc_profiles/test_sweep_options.py.)
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from mbc_daq.bag import check_bag
from mbc_daq.core.results import STATUS_FAILED, STATUS_OK, SweepSummary, TrialRecord
from mbc_plant import rig_topics as rt
from mbc_profiles.sweep.graph import run_graph_sweep
from mbc_profiles.sweep.options import GraphSweepOptions
from mbc_profiles.sweep.request import SweepRequest
from tests.graph._support import (
    REFERENCE_TRIAL,
    REPO,
    SWEEP_ID,
    dispatch_order_sparing_references,
    node_env,
    pid_writing_under,
    recording,
    reference_request,
    small_request,
    wait_until,
)

pytestmark = [pytest.mark.ros, pytest.mark.slow]

EXIT_WITHIN_S = 5.0
"""Ctrl-C to exit of a jobs=2 sweep: the workers get SIGTERM, SIGKILL after 2 s."""
JOBS2 = GraphSweepOptions(jobs=2, trial_timeout_s=20.0)
JOBS1 = GraphSweepOptions(trial_timeout_s=20.0)
SPAWNED = b"--multiprocessing-fork"
"""In the command line of every process multiprocessing's spawn method starts."""


@dataclasses.dataclass(frozen=True)
class JobsRuns:
    request: SweepRequest
    jobs1: SweepSummary
    jobs2: SweepSummary
    jobs1_dir: Path
    """Bags of jobs=1, at the path both runs wrote to."""
    jobs2_dir: Path
    """Bags of jobs=2, moved here after the run."""
    jobs2_progress: list[tuple[int, int]]
    """(done, total) of every progress report of the jobs=2 run."""


@pytest.fixture(scope="module")
def jobs_runs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[JobsRuns]:
    request = small_request()
    base = tmp_path_factory.mktemp("jobs")
    out, moved = base / "sweep", base / "jobs2"
    progress: list[tuple[int, int]] = []
    # both private graphs (no domain claimed: they discover nothing)
    jobs2 = run_graph_sweep(request, JOBS2, sweep_id=SWEEP_ID, output_dir=out,
                            progress=lambda done, total, _trial: progress.append(
                                (done, total)))
    out.rename(moved)
    jobs1 = run_graph_sweep(request, JOBS1, sweep_id=SWEEP_ID, output_dir=out)
    yield JobsRuns(request=request, jobs1=jobs1, jobs2=jobs2, jobs1_dir=out, jobs2_dir=moved,
                   jobs2_progress=progress)


def _without_extra(summary: SweepSummary) -> SweepSummary:
    return dataclasses.replace(summary, extra={})


def test_jobs2_records_equal_jobs1(jobs_runs: JobsRuns) -> None:
    one, two = jobs_runs.jobs1, jobs_runs.jobs2
    assert [t.status for t in one.trials].count(STATUS_OK) == 5
    assert _without_extra(two) == _without_extra(one)  # rows in design order, every field
    assert two.to_json() != one.to_json()  # only the extra differs ...
    assert json.loads(two.to_json()) | {"extra": None} == json.loads(one.to_json()) | {
        "extra": None}
    assert two.extra["jobs"] == 2 and one.extra["jobs"] == 1
    for key in ("ticks_run", "simulated_time_s", "request"):
        assert two.extra[key] == one.extra[key], key


def test_jobs2_progress_reports_each_count_once_up_to_the_end(jobs_runs: JobsRuns) -> None:
    """One report per finished trial (never the same count twice, as a report per dispatch
    as well would give with two trials running), then the end."""
    total = len(jobs_runs.request.trials())
    done = [d for d, t in jobs_runs.jobs2_progress]
    assert {t for _, t in jobs_runs.jobs2_progress} == {total}
    assert done == sorted(set(done)) and done[-1] == total
    assert len(done) >= 5  # the 5 feasible trials' outcomes (the last one as the end)


def test_jobs2_descriptors_keep_the_global_trial_index(jobs_runs: JobsRuns) -> None:
    from rclpy.serialization import deserialize_message

    from mbc_plant.trial_descriptor import descriptor_from_status

    trials = jobs_runs.request.trials()
    for index, trial in enumerate(trials):
        bag = jobs_runs.jobs2_dir / trial.trial_id
        if not bag.exists():
            continue
        [message] = [m for m in recording(bag) if m.topic == rt.TRIAL]
        descriptor = descriptor_from_status(
            deserialize_message(message.cdr_bytes, rt.topic_spec(rt.TRIAL).msg_type))
        assert (descriptor.trial_id, descriptor.trial_index) == (trial.trial_id, index)
        assert descriptor.bag_dir == str((jobs_runs.jobs1_dir / trial.trial_id).absolute())


def test_jobs2_bags_are_byte_identical_to_jobs1_bags(jobs_runs: JobsRuns) -> None:
    """metadata.yaml and the MCAP file byte for byte: nothing in a trial's bag depends on
    which process ran it or what ran before it there (rig_cdr zeroes the CDR padding that
    rclpy's serializer leaves as leftovers of earlier messages)."""
    compared = 0
    for record in jobs_runs.jobs1.trials:
        if record.bag is None:
            assert not (jobs_runs.jobs2_dir / record.trial_id).exists()
            continue
        one, two = jobs_runs.jobs1_dir / record.trial_id, jobs_runs.jobs2_dir / record.trial_id
        assert sorted(p.name for p in one.iterdir()) == sorted(p.name for p in two.iterdir())
        assert (one / "metadata.yaml").read_bytes() == (two / "metadata.yaml").read_bytes()
        name = f"{record.trial_id}_0.mcap"
        if (one / name).read_bytes() != (two / name).read_bytes():
            a, b = recording(one), recording(two)
            assert len(a) == len(b), record.trial_id
            first = next(i for i, (ma, mb) in enumerate(zip(a, b, strict=True)) if ma != mb)
            pytest.fail(f"{record.trial_id}: message {first} differs: {a[first]} != {b[first]}")
        compared += 1
    assert compared > 0


# -- faults -------------------------------------------------------------------------------------


def _worker_pids(parent_pid: int) -> set[int]:
    """The pool workers (spawned processes) whose parent is parent_pid."""
    found: set[int] = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        if SPAWNED in argv and int(stat.rsplit(")", 1)[1].split()[1]) == parent_pid:
            found.add(int(entry.name))
    return found


def test_a_killed_worker_fails_only_its_trial(jobs_runs: JobsRuns, tmp_path: Path) -> None:
    """SIGKILL the worker recording the first trial handed out (not a reference): it fails
    naming the worker's pid and the signal; the trial the other worker was running is stopped
    with the broken pool and run again; every other trial gives the jobs=1 record and a
    complete bag.
    A trial whose directory holds a user's file fails too (not run), and the sweep goes on."""
    request = jobs_runs.request
    order = dispatch_order_sparing_references(request, jobs_runs.jobs1)
    victim, blocked = order[0], order[-1]
    out = tmp_path / "sweep"
    (out / blocked).mkdir(parents=True)
    (out / blocked / "notes.txt").write_text("mine\n", encoding="utf-8")
    killed: dict[str, int] = {}
    stop = threading.Event()

    def killer() -> None:
        while not stop.is_set() and not killed:
            pid = pid_writing_under(out / victim, _worker_pids(os.getpid()))
            if pid is not None:
                os.kill(pid, signal.SIGKILL)
                killed["pid"] = pid
            time.sleep(0.01)

    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    try:
        summary = run_graph_sweep(request, JOBS2, sweep_id=SWEEP_ID, output_dir=out)
    finally:
        stop.set()
        thread.join(timeout=5.0)
    assert killed, "no worker was seen recording the first trial"
    assert summary.complete
    dead = summary.trial(victim)
    assert dead.status == STATUS_FAILED
    assert f"(pid {killed['pid']}) died while running this trial" in (dead.reason or ""), \
        dead.reason
    assert "killed by SIGKILL (signal 9, exit code -9)" in (dead.reason or ""), dead.reason
    assert not check_bag(out / victim).complete
    mine = summary.trial(blocked)
    assert mine.status == STATUS_FAILED and "holds files other than a bag" in (mine.reason or "")
    assert (out / blocked / "notes.txt").read_text(encoding="utf-8") == "mine\n"
    reference = {t.trial_id: t for t in jobs_runs.jobs1.trials}
    for record in summary.trials:
        if record.trial_id in (victim, blocked):
            continue
        expected = reference[record.trial_id]
        assert dataclasses.replace(record, bag=None) == dataclasses.replace(expected, bag=None)
        if record.bag is not None:
            assert Path(record.bag) == out / record.trial_id and check_bag(record.bag).complete
    assert _worker_pids(os.getpid()) == set()


def test_on_failure_stop_dispatches_nothing_after_a_failure(tmp_path: Path) -> None:
    """A trial that fails before running (its directory holds a user's file) with
    on_failure=stop: nothing is started, the feasible trials are missing."""
    request = small_request(arms=("L363",))
    first = request.trials()[0].trial_id
    (tmp_path / first).mkdir()
    (tmp_path / first / "notes.txt").write_text("mine\n", encoding="utf-8")
    summary = run_graph_sweep(request, GraphSweepOptions(jobs=2, on_failure="stop"),
                              sweep_id=SWEEP_ID, output_dir=tmp_path)
    assert summary.extra["stopped_on_failure"] == first
    assert [(t.trial_id, t.status) for t in summary.trials] == [(first, STATUS_FAILED)]
    assert summary.missing_trials == ("L363-M2-rn1.5", "L363-M3-rz2-z0.9", "L363-M3-rz3-z0.9")
    assert summary.extra["ticks_run"] == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [first]


def test_single_threaded_executor_gives_the_same_record(jobs_runs: JobsRuns,
                                                        tmp_path: Path) -> None:
    summary = run_graph_sweep(reference_request(),
                              GraphSweepOptions(executor="single", trial_timeout_s=20.0),
                              sweep_id=SWEEP_ID, output_dir=tmp_path)
    [record] = summary.trials
    assert summary.extra["executor"] == "single"
    expected = jobs_runs.jobs1.trial(REFERENCE_TRIAL)
    assert dataclasses.replace(record, bag=None, reduction_pct=None, is_reference=False,
                               comparable=False, note="") == \
        dataclasses.replace(expected, bag=None, reduction_pct=None, is_reference=False,
                            comparable=False, note="")


# -- the CLI: interrupt a jobs=2 sweep, resume it with jobs=2 ------------------------------------

CLI_REQUEST = ("arms:=L363", "families:=M2", "m2_r_n:=[0.5, 1.0, 1.5, 2.0]", "t_r_s:=0.5",
               "report:=false", "jobs:=2", "reference:=none")
CLI_TRIALS = ["L363-M2-rn0.5", "L363-M2-rn1", "L363-M2-rn1.5", "L363-M2-rn2"]


def _cli(*params: str) -> list[str]:
    args = [sys.executable, "-m", "mbc_profiles.sweep_graph", "--ros-args"]
    for param in params:
        args += ["-p", param]
    return args


def _rows(out: Path) -> list[dict[str, Any]]:
    try:
        rows: list[dict[str, Any]] = json.loads(
            (out / "summary.json").read_text(encoding="utf-8"))["trials"]
    except (FileNotFoundError, json.JSONDecodeError):
        return []
    return rows


def test_cli_interrupt_then_resume_with_jobs2(graph_domain_id: int, tmp_path: Path) -> None:
    from mbc_profiles.core.trial import SweepSettings
    from mbc_profiles.paper_design import paper_grid
    from mbc_profiles.sweep.batch import run_batch_sweep

    out = tmp_path / "sweep"
    proc = subprocess.Popen(_cli(*CLI_REQUEST, f"output_dir:={out}"),
                            env=node_env(graph_domain_id), cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    workers: set[int] = set()
    try:
        def one_done_one_running() -> bool:
            workers.update(_worker_pids(proc.pid))
            done = {r["trial_id"] for r in _rows(out)}
            running = [t for t in CLI_TRIALS if t not in done and (out / t).exists()]
            return (bool(done) and bool(running)) or proc.poll() is not None

        wait_until(one_done_one_running, timeout_s=60.0,
                   what="a finished trial in summary.json and another one running")
        assert proc.poll() is None, "the sweep ended before it could be interrupted"
        assert workers, "no sweep worker seen"
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=30.0)
        exit_s = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, stderr
    assert exit_s < EXIT_WITHIN_S, f"took {exit_s:.2f} s to exit after SIGINT"
    # the workers stopped mid-trial end quietly (no "[FATAL] … publisher's context is invalid")
    assert "[FATAL]" not in stderr and "Traceback" not in stderr, stderr
    assert "context is invalid" not in stderr, stderr
    for pid in workers:
        assert not Path(f"/proc/{pid}").exists(), f"worker {pid} outlived the sweep"
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    recorded = [r["trial_id"] for r in summary["trials"]]
    assert summary["complete"] is False and recorded
    assert sorted(recorded + summary["missing_trials"]) == sorted(CLI_TRIALS)
    assert recorded == [t for t in CLI_TRIALS if t in recorded]  # design order
    for row in summary["trials"]:
        assert row["status"] == STATUS_OK and check_bag(row["bag"]).complete, row
    leftovers = [p.name for p in out.iterdir() if p.is_dir() and p.name not in recorded]
    assert leftovers == [], f"unfinished bags left behind: {leftovers}"

    done = subprocess.run(_cli(*CLI_REQUEST, f"output_dir:={out}"),
                          env=node_env(graph_domain_id), cwd=REPO, capture_output=True,
                          text=True, timeout=120.0, check=False)
    assert done.returncode == 0, done.stderr
    assert f"{len(recorded)} trial(s) verified and kept" in done.stderr
    final = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert final["complete"] and final["extra"]["trials_kept"] == len(recorded)
    assert [r["trial_id"] for r in final["trials"]] == CLI_TRIALS
    grid = dataclasses.replace(paper_grid("L363"), m2_r_n=(0.5, 1.0, 1.5, 2.0))
    batch = run_batch_sweep(SweepRequest(arms=("L363",), families=("M2",),
                                         grids=(("L363", grid),),
                                         settings=SweepSettings(t_r_s=0.5),
                                         reference=("none",)), sweep_id="b")
    for row, expected in zip(final["trials"], batch.trials, strict=True):
        assert row["bag"] == str(out / row["trial_id"]) and check_bag(row["bag"]).complete
        assert dataclasses.replace(TrialRecord.from_mapping(row), bag=None) == expected
    shutil.rmtree(out)
