"""A sweep's graph is private: foreign nodes on its domain neither reach it nor are reached.

Two foreign nodes (tests/graph/_foreign_rig.py) on the caller's domain — which is also the
domain the sweep's worker processes initialise on — publish junk on every rig topic and listen
to every rig topic. They must see each other (the control: discovery works on that domain),
and never see a node of the sweep or a message from it; the sweep's results must equal the
batch engine's (the junk never reached it). With the opt-in ``observe_domain`` the same
foreign node does see the sweep, which shows the test can tell the difference.
"""

from __future__ import annotations

import dataclasses
import json
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import pytest

from mbc_daq.core.results import load_summary
from mbc_plant import rig_topics as rt
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.paper_design import paper_grid
from mbc_profiles.sweep.batch import run_batch_sweep
from mbc_profiles.sweep.request import SweepRequest
from tests.graph._support import REPO, node_env

pytestmark = [pytest.mark.ros, pytest.mark.slow]

FOREIGN_RIG = REPO / "tests" / "graph" / "_foreign_rig.py"
SWEEP_NODES = {rt.SERVER, rt.PLANT, rt.GLINK, rt.ANALYZER, rt.SWEEP}
M2_R_N = (0.5, 1.0)
T_R_S = 0.3


class ForeignRigs:
    """Foreign nodes as processes on one domain; ``stop()`` returns each one's report."""

    def __init__(self, domain_id: int, count: int, *, listen_only: bool = False) -> None:
        self.procs: list[subprocess.Popen[str]] = []
        self.lines: list[list[str]] = []
        for number in range(1, count + 1):
            proc = subprocess.Popen(
                [sys.executable, str(FOREIGN_RIG), f"foreign_{number}", str(number),
                 *(["listen"] if listen_only else [])],
                env=node_env(domain_id), cwd=REPO, stdout=subprocess.PIPE, text=True)
            lines: list[str] = []
            threading.Thread(target=self._read, args=(proc, lines), daemon=True).start()
            self.procs.append(proc)
            self.lines.append(lines)

    @staticmethod
    def _read(proc: subprocess.Popen[str], lines: list[str]) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line.strip())

    def wait_ready(self, *, timeout_s: float = 30.0) -> None:
        """Until every foreign node has its node, subscriptions and publishers."""
        deadline = time.monotonic() + timeout_s
        while not all("ready" in lines for lines in self.lines):
            if time.monotonic() > deadline:
                pytest.fail(f"the foreign nodes never came up: {self.lines}")
            time.sleep(0.05)

    def wait_for_peers(self, *, timeout_s: float = 30.0) -> None:
        """Until every foreign node has had a message from another (discovery works)."""
        deadline = time.monotonic() + timeout_s
        while not all(any(line.startswith("peer ") for line in lines) for lines in self.lines):
            if time.monotonic() > deadline:
                pytest.fail(f"the foreign nodes never heard each other: {self.lines}")
            time.sleep(0.05)

    def stop(self) -> list[dict[str, Any]]:
        reports = []
        for proc in self.procs:
            proc.send_signal(signal.SIGTERM)
        for proc, lines in zip(self.procs, self.lines, strict=True):
            proc.wait(timeout=20)
            deadline = time.monotonic() + 5.0
            while not (lines and lines[-1].startswith("{")) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert lines and lines[-1].startswith("{"), f"no report: {lines}"
            reports.append(json.loads(lines[-1]))
        return reports

    def __enter__(self) -> ForeignRigs:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 traceback: TracebackType | None) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)


@pytest.fixture
def foreign_pair(public_domain_id: int) -> Iterator[ForeignRigs]:
    with ForeignRigs(public_domain_id, 2) as rigs:
        rigs.wait_for_peers()
        yield rigs


def _sweep(domain_id: int, out: Path, *params: str) -> subprocess.CompletedProcess[str]:
    """The CLI sweep on the caller's domain ``domain_id`` (ROS_DOMAIN_ID)."""
    args = [sys.executable, "-m", "mbc_profiles.sweep_graph", "--ros-args"]
    for param in ("arms:=L363", "families:=M2", f"m2_r_n:={list(M2_R_N)}",
                  f"t_r_s:={T_R_S}", f"output_dir:={out}", "report:=false", *params):
        args += ["-p", param]
    return subprocess.run(args, env=node_env(domain_id), cwd=REPO, capture_output=True,
                          text=True, timeout=300, check=False)


def _batch_rms() -> dict[str, float | None]:
    request = SweepRequest(arms=("L363",), families=("M2",),
                           grids=(("L363", dataclasses.replace(paper_grid("L363"),
                                                               m2_r_n=M2_R_N)),),
                           settings=SweepSettings(t_r_s=T_R_S))
    return {t.trial_id: t.rms_mps2 for t in run_batch_sweep(request, sweep_id="batch").trials}


def _assert_never_crossed(reports: Sequence[dict[str, Any]]) -> None:
    for report in reports:
        assert report["from_sweep"] == {}, report  # no message of the sweep reached it
        assert report["strangers"] == [], report  # no node of the sweep was ever discovered
        # the control: the other foreign node's junk arrived on every rig topic
        assert set(report["from_peer"]) == {t.name for t in rt.RIG_TOPICS}, report


@pytest.mark.parametrize("jobs", [1, 2])
def test_foreign_nodes_on_the_sweeps_domain_never_exchange_a_message_with_it(
        jobs: int, public_domain_id: int, foreign_pair: ForeignRigs, tmp_path: Path) -> None:
    done = _sweep(public_domain_id, tmp_path / "sweep", f"jobs:={jobs}")
    reports = foreign_pair.stop()
    assert done.returncode == 0, done.stderr
    _assert_never_crossed(reports)
    summary = load_summary(tmp_path / "sweep" / "summary.json")
    assert {t.trial_id: t.rms_mps2 for t in summary.trials} == _batch_rms()
    assert "PUBLIC graph" not in done.stderr


def test_observe_domain_opts_in_to_a_public_graph_the_foreign_node_sees(
        public_domain_id: int, tmp_path: Path) -> None:
    """The opt-in is real: a listening foreign node discovers the sweep's nodes and gets its
    messages, mbc/speed_command included (the stated risk). Paced in real time, so the sweep
    lives longer than discovery takes here (up to ~3 s)."""
    with ForeignRigs(public_domain_id, 1, listen_only=True) as rigs:
        rigs.wait_ready()  # so it sees the sweep from its start
        done = _sweep(public_domain_id, tmp_path / "sweep", f"observe_domain:={public_domain_id}",
                      "t_r_s:=2.0", "real_time:=true")
        [report] = rigs.stop()
    assert f"PUBLIC graph on ROS domain {public_domain_id}" in done.stderr, done.stderr
    assert done.returncode == 0, done.stderr
    assert set(report["strangers"]) >= SWEEP_NODES, report
    assert report["from_sweep"].get(rt.SPEED_COMMAND, 0) > 0, report


def test_a_public_test_graph_never_takes_a_domain_with_foreign_nodes(
        public_domain_id: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """The harness probes a domain before a public test graph uses it: the foreign node is
    found, its domain released, and the next one claimed."""
    from tests import ros_harness

    with ForeignRigs(public_domain_id, 1) as rigs:
        rigs.wait_ready()
        assert ros_harness.nodes_on_domain(public_domain_id) == ["/foreign_1"]
        real_claim = ros_harness.claim_domain_id
        offered: list[int] = []

        def claim_occupied_first() -> ros_harness.DomainClaim:
            # public_domain_id's own lock is held by the fixture: pretend to hand it out
            claim = (ros_harness.DomainClaim(domain_id=public_domain_id,
                                             lock_path=Path("/nonexistent"), _fd=None)
                     if not offered else real_claim())
            offered.append(claim.domain_id)
            return claim

        monkeypatch.setattr(ros_harness, "claim_domain_id", claim_occupied_first)
        claim = ros_harness.claim_empty_domain_id()
        try:
            assert offered[0] == public_domain_id and claim.domain_id == offered[-1]
            assert claim.domain_id != public_domain_id and claim.held
        finally:
            claim.release()
