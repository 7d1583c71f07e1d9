"""Faults in the graph (issue 7 item 4): plant, glink and analyzer as separate processes; the
plant is killed (SIGKILL) mid-trial. The trial fails naming the plant, the sweep does not hang,
and ``on_failure`` decides whether it goes on (the rest fail: no plant) or stops (the rest
missing). A plant restarted between sweeps rejoins at the next trial."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from rclpy.context import Context
from rclpy.node import Node

from mbc_daq.core.results import STATUS_FAILED, STATUS_OK, SweepSummary, load_summary
from mbc_plant import rig_topics as rt
from mbc_plant.sim_time import cdr_stamp_ns
from mbc_profiles.sweep.graph import run_graph_sweep
from mbc_profiles.sweep.options import GraphSweepOptions
from mbc_profiles.sweep.request import SweepRequest
from mbc_profiles.sweep.runner import DEFAULT_SETTLE_S
from tests.graph._support import REPO, NodeProcesses, node_env, small_request, wait_until
from tests.ros_harness import init_context

pytestmark = [pytest.mark.ros, pytest.mark.slow]

TIMEOUT_S = 10.0
"""Trial timeout of the fault sweeps. Under CI load the server's view of the ROS graph can lose
a healthy node for a few seconds (seen once at 3 s: "glink not found in the ROS graph" before
the killed trial), so the timeout leaves room for discovery; the assertions do not depend on it."""
DISCOVERY_S = 30.0
ALL_NODES = {rt.PLANT, rt.GLINK, rt.ANALYZER}


def _request() -> SweepRequest:
    """Two short feasible trials on L363 (M1 and M2, t_r 0.5 s)."""
    return small_request(arms=("L363",), families=("M1", "M2"))


def _wait_for_nodes(context: Context, names: set[str]) -> None:
    probe = Node("fault_probe", context=context)
    try:
        wait_until(lambda: names <= set(probe.get_node_names()), timeout_s=DISCOVERY_S,
                   what=f"{sorted(names)} in the ROS graph")
    finally:
        probe.destroy_node()


class KillMidTrial:
    """SIGKILL a node once `after` /mbc/joint_states messages of the first trial started after
    arm() were seen (the server is ticking: mid-trial), watched from its own context and
    thread. Messages before that trial's tick 0 (a backlog of an earlier trial, which this
    slower watcher may still be working through) do not count."""

    def __init__(self, nodes: NodeProcesses, name: str, *, domain_id: int,
                 after: int = 50) -> None:
        from rclpy.executors import SingleThreadedExecutor

        self.seen = 0
        self.armed = False
        self._trial_started = False
        self.killed_at_seen: int | None = None
        self.killed_at_s: float | None = None
        """time.monotonic() of the kill."""
        self._nodes, self._name, self._after = nodes, name, after
        self._context = init_context(domain_id)
        self._node = Node("fault_killer", context=self._context)
        spec = rt.topic_spec(rt.JOINT_STATES)
        self._sub = self._node.create_subscription(spec.msg_type, rt.JOINT_STATES,
                                                   self._on_message, spec.qos(), raw=True)
        wait_until(lambda: self._sub.get_publisher_count() >= 1, timeout_s=DISCOVERY_S,
                   what="the killer's subscription matched to the plant")
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def arm(self) -> None:
        self.seen = 0
        self._trial_started = False
        self.armed = True

    def _on_message(self, data: bytes) -> None:
        if not self.armed:
            return
        if not self._trial_started:
            if cdr_stamp_ns(data) != 0:
                return
            self._trial_started = True
        self.seen += 1
        if self.seen >= self._after and self.killed_at_seen is None:
            self._nodes.procs[self._name].kill()
            self.killed_at_s = time.monotonic()
            self.killed_at_seen = self.seen

    def _spin(self) -> None:
        while not self._stop.is_set() and self._context.ok():
            self._executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._executor.shutdown(timeout_sec=1.0)
        self._node.destroy_node()
        self._context.try_shutdown()


def _sweep(context: Context, out_dir: Path, *, on_failure: str) -> tuple[SweepSummary, float]:
    start = time.monotonic()
    options = GraphSweepOptions(external_nodes=True, trial_timeout_s=TIMEOUT_S,
                                on_failure=on_failure)
    summary = run_graph_sweep(_request(), options, sweep_id=f"graph-test-faults-{on_failure}",
                              output_dir=out_dir, context=context)
    return summary, time.monotonic() - start


def _assert_plant_failed(summary: SweepSummary, trial_id: str, *, mid_trial: bool) -> None:
    """Failed by the timeout, the reason naming the plant: mid-trial as the silent producer,
    before the next trial as missing from the graph / not ready."""
    record = summary.trial(trial_id)
    assert record.status == STATUS_FAILED, record
    reason = record.reason or ""
    assert f"timed out after {TIMEOUT_S:g} s" in reason, reason
    if mid_trial:
        assert "plant went silent" in reason, reason
    else:
        assert "plant" in reason and "ready" in reason, reason


def _assert_runs(context: Context, out_dir: Path) -> None:
    """The two trials succeed on the current processes (a long timeout: discovery of a new
    process can take seconds)."""
    start = time.monotonic()
    ok = run_graph_sweep(_request(), GraphSweepOptions(external_nodes=True,
                                                       trial_timeout_s=DISCOVERY_S),
                         sweep_id="graph-test-faults-ok", output_dir=out_dir, context=context)
    print(f"{out_dir.name} sweep: {time.monotonic() - start:.2f} s")
    assert [t.status for t in ok.trials] == [STATUS_OK, STATUS_OK], [t.reason for t in ok.trials]
    assert ok.complete


def _warm_up_then_kill_the_plant(context: Context, nodes: NodeProcesses, domain_id: int, *,
                                 warm_up: Path, out: Path,
                                 on_failure: str) -> tuple[SweepSummary, float]:
    """A healthy sweep first (every endpoint discovered and matched, asserted), then a sweep
    during whose first trial the plant is SIGKILLed; that sweep's summary and the seconds
    from the kill to its end (what the failures cost, without the sweep's start: composing
    and matching against the external nodes takes seconds of its own on a loaded machine)."""
    killer = KillMidTrial(nodes, rt.PLANT, domain_id=domain_id)
    try:
        _assert_runs(context, warm_up)
        killer.arm()
        summary, elapsed = _sweep(context, out, on_failure=on_failure)
        ended = time.monotonic()
    finally:
        killer.close()
    assert killer.killed_at_seen is not None and killer.killed_at_s is not None, killer.seen
    print(f"sweep {elapsed:.2f} s, {ended - killer.killed_at_s:.2f} s of it after the kill")
    return summary, ended - killer.killed_at_s


def test_plant_killed_mid_trial_fails_it_and_a_restarted_plant_rejoins(
        public_domain_id: int, tmp_path: Path) -> None:
    first, second = (t.trial_id for t in _request().trials())

    def bound_s(n_failed: int) -> float:
        """No hang: from the kill on, each failed trial costs its timeout and the settle,
        plus the second trial's start and slack for a loaded machine."""
        return n_failed * (TIMEOUT_S + DEFAULT_SETTLE_S) + 8.0

    nodes = NodeProcesses(public_domain_id, log_dir=tmp_path)
    restarted: list[NodeProcesses] = []
    context = init_context(public_domain_id)
    try:
        _wait_for_nodes(context, ALL_NODES)

        # on_failure = continue: the killed trial fails naming the plant as the silent
        # producer, the next one fails too (no plant)
        out = tmp_path / "continue"
        summary, elapsed = _warm_up_then_kill_the_plant(
            context, nodes, public_domain_id, warm_up=tmp_path / "warm-up", out=out,
            on_failure="continue")
        print(f"continue sweep: {elapsed:.2f} s; reasons "
              f"{[t.reason for t in summary.trials]}")
        assert nodes.alive() == {rt.PLANT: False, rt.GLINK: True, rt.ANALYZER: True}
        _assert_plant_failed(summary, first, mid_trial=True)
        _assert_plant_failed(summary, second, mid_trial=False)
        assert summary.complete and not summary.missing_trials
        assert elapsed < bound_s(2)
        assert not (out / first / "metadata.yaml").exists()  # the bag is not made to look done

        # restart the plant: it rejoins at the next trial, and the sweep succeeds
        (tmp_path / "restart").mkdir()
        restarted.append(NodeProcesses(public_domain_id, log_dir=tmp_path / "restart",
                                       names=(rt.PLANT,)))
        _wait_for_nodes(context, ALL_NODES)
        # on_failure = stop: the killed trial fails, the sweep stops, the rest is missing
        out = tmp_path / "stop"
        stopped, elapsed = _warm_up_then_kill_the_plant(
            context, restarted[0], public_domain_id, warm_up=tmp_path / "rejoin", out=out,
            on_failure="stop")
        print(f"stop sweep: {elapsed:.2f} s; reason {stopped.trials[0].reason}")
        assert [t.trial_id for t in stopped.trials] == [first]
        _assert_plant_failed(stopped, first, mid_trial=True)
        assert list(stopped.missing_trials) == [second] and not stopped.complete
        assert stopped.extra["stopped_on_failure"] == first
        assert not (out / second).exists()
        assert elapsed < bound_s(1)
    finally:
        context.try_shutdown()
        for extra in restarted:
            extra.close()
        nodes.close()
    assert not any(nodes.alive().values())
    assert not any(v for extra in restarted for v in extra.alive().values())


def _sweep_cli(domain_id: int, *params: str) -> subprocess.CompletedProcess[str]:
    args = [sys.executable, "-m", "mbc_profiles.sweep_graph", "--ros-args"]
    for param in params:
        args += ["-p", param]
    return subprocess.run(args, env=node_env(domain_id), cwd=REPO, capture_output=True,
                          text=True, timeout=60.0, check=False)


def test_cli_on_failure_stop_exits_1_with_the_rest_missing(graph_domain_id: int,
                                                            tmp_path: Path) -> None:
    """No plant, glink or analyzer on the domain: the first trial times out naming them, and
    with on_failure:=stop the sweep ends there (exit 1, not 130), the rest missing."""
    out = tmp_path / "stop"
    done = _sweep_cli(graph_domain_id, "arms:=L363", "families:=M2", "m2_r_n:=[1.0, 1.5]",
                      "t_r_s:=0.5", "reference:=none",
                      "external_nodes:=true", "trial_timeout_s:=0.5", "on_failure:=stop",
                      f"output_dir:={out}")
    assert done.returncode == 1, (done.stdout, done.stderr)
    summary = load_summary(out / "summary.json")
    [trial] = summary.trials
    assert trial.trial_id == "L363-M2-rn1" and trial.status == STATUS_FAILED
    assert "timed out after 0.5 s" in trial.reason, trial.reason
    assert "plant" in trial.reason and "not found in the ROS graph" in trial.reason, \
        trial.reason
    assert summary.missing_trials == ("L363-M2-rn1.5",) and summary.complete is False
    assert summary.extra["stopped_on_failure"] == "L363-M2-rn1"
    assert "stopped after trial L363-M2-rn1 failed (on_failure = stop)" in done.stderr


def test_cli_rejects_an_unknown_on_failure(graph_domain_id: int, tmp_path: Path) -> None:
    out = tmp_path / "bad"
    done = _sweep_cli(graph_domain_id, "on_failure:=halt", f"output_dir:={out}")
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert "on_failure = 'halt' is not one of continue, stop" in done.stderr
    assert not out.exists()


