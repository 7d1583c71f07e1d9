"""The benchmark suite runs end to end with tiny sizes and writes every figure (issue 6).

Not a timed test: it checks that `make bench` works and what it writes, never how fast.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks._common import BenchmarkError
from benchmarks.run import TOP_KEYS, median_run, paired_ratios

ROOT = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_median_run_is_a_whole_run_at_the_median() -> None:
    runs = [{"us": 3.0, "cpu": 30.0}, {"us": 1.0, "cpu": 10.0}, {"us": 2.0, "cpu": 20.0}]
    assert median_run(runs, "us") == {"us": 2.0, "cpu": 20.0}
    assert median_run(runs[:2], "us") == {"us": 1.0, "cpu": 10.0}  # the lower middle one
    assert median_run(runs[:1], "us") is runs[0]


def test_each_run_is_divided_by_the_lower_floor_of_its_own_pair() -> None:
    graphs = [{"us": 70.0}, {"us": 90.0}, {"us": 60.0}]
    floors = [{"single": 50.0, "events": 100.0}, {"single": 75.0, "events": 60.0},
              {"single": 48.0, "events": 120.0, "drain": 1.0}]  # drain is not rclpy's
    assert paired_ratios(graphs, floors, key="us") == [1.4, 1.5, 1.25]
    with pytest.raises(BenchmarkError, match="one pair per run"):
        paired_ratios(graphs, floors[:2], key="us")
    with pytest.raises(BenchmarkError):
        paired_ratios([], [], key="us")


def test_the_suite_writes_every_figure(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "benchmarks.run", "--graph-trials", "1", "--batch-trials", "2",
         "--floor-ticks", "300", "--rt-seconds", "0.3", "--bag-writer-repetitions", "1",
         "--bag-writer-messages", "300", "--spread-repetitions", "2", "--jobs-repetitions", "2",
         "--floor-repetitions", "2", "--output-dir", str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True, timeout=240, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    latest = json.loads((tmp_path / "latest.json").read_text())
    stamped = [p for p in tmp_path.glob("*.json") if p.name != "latest.json"]
    assert len(stamped) == 1 and json.loads(stamped[0].read_text()) == latest
    assert set(TOP_KEYS) <= set(latest)
    assert set(latest["batch"]) >= {"wall_s", "simulated_s", "sim_s_per_wall_s", "trials"}
    assert latest["batch"]["trials"] == 2
    # Two feasible trials of L363 (t_m 1 s + t_r 3 s each, plus the closing tick).
    assert latest["batch"]["simulated_s"] == pytest.approx(8.0, abs=0.01)
    assert set(latest["graph"]) >= {"wall_s", "us_per_tick", "real_time_factor",
                                    "peak_rss_mb", "executor", "ticks"}
    assert latest["graph"]["ok_trials"] == 1 and latest["graph"]["failed_trials"] == []
    assert latest["graph"]["peak_rss_mb"] > 10.0
    for kind in ("drain", "events", "single"):
        floor = latest["floor"][kind]
        assert floor["ticks"] == 300 and floor["us_per_tick"] > 0.0
        # of two runs the floor is the lower middle one: the spread's min
        floor_spread = latest["floor_spread"][kind]
        assert floor_spread["repetitions"] == 2
        assert floor["us_per_tick"] == floor_spread["us_per_tick"]["min"] \
            <= floor_spread["us_per_tick"]["median"] <= floor_spread["us_per_tick"]["max"]
        # 617 samples per 1000 ticks: sample j needs tick floor(j·1000/617) + 1 ≤ 299.
        assert floor["samples"] == 185
        rt = latest["realtime"][kind]
        assert {"error_median_ms", "error_p99_ms", "error_max_ms"} <= set(rt)
        assert rt["error_median_ms"] <= rt["error_p99_ms"] <= rt["error_max_ms"]
    jobs = latest["graph_jobs"]
    assert jobs["jobs"] == 2 and jobs["ok_trials"] == 1 and jobs["failed_trials"] == []
    assert jobs["peak_pss_tree_sampled_mb"] > 10.0
    for kind in ("drain", "events", "single"):
        assert latest["graph_executors"][kind]["executor"] == kind
        assert latest["graph_executors"][kind]["ok_trials"] == 1
        assert latest["floor"][kind]["typed_us_per_tick"] > 0.0
    assert latest["graph"]["cpu_us_per_tick"] > 0.0
    assert set(latest["ratios"]) >= {"graph_over_floor", "floor_single_over_events",
                                     "graph_over_batch_per_tick", "graph_over_floor_cpu",
                                     "graph_over_floor_typed", "graph_jobs_speedup",
                                     "graph_single_over_events"}
    assert latest["graph"]["executor"] == "drain"  # the sweep's default
    assert latest["ratios"]["graph_over_floor"] == pytest.approx(
        latest["graph"]["us_per_tick"] / latest["floor"]["drain"]["us_per_tick"])
    # the spread: the graph figure (1 trial, the quick subset here) and one more run of it
    spread = latest["graph_spread"]
    assert (spread["trials"], spread["repetitions"]) == (1, 2)
    assert spread["us_per_tick_runs"][0] == latest["graph"]["us_per_tick"]
    runs = sorted(spread["us_per_tick_runs"])
    assert (spread["us_per_tick"]["min"], spread["us_per_tick"]["max"]) == (runs[0], runs[-1])
    assert spread["us_per_tick"]["median"] == pytest.approx(sum(runs) / 2)
    lowest = min(latest["floor"][k]["us_per_tick"] for k in ("events", "single"))
    assert latest["ratios"]["lowest_floor_us_per_tick"] == lowest
    assert latest["floor"][latest["ratios"]["lowest_floor_executor"]]["us_per_tick"] == lowest
    assert latest["ratios"]["graph_median_over_lowest_floor"] == pytest.approx(
        spread["us_per_tick"]["median"] / lowest)
    # the trials' span: the graph composed first (setup), the trial inside the call's wall
    graph = latest["graph"]
    assert 0.0 < graph["setup_s"] < graph["wall_s"]
    assert 0.0 < graph["trials_us_per_tick"] < graph["us_per_tick"]
    assert graph["trials_us_per_tick"] == pytest.approx(
        graph["us_per_tick"] - graph["setup_s"] / graph["ticks"] * 1e6, rel=0.05)
    assert spread["trials_us_per_tick_runs"][0] == graph["trials_us_per_tick"]
    assert latest["ratios"]["graph_trials_median_over_lowest_floor"] == pytest.approx(
        spread["trials_us_per_tick"]["median"] / lowest)
    # each spread run paired with the raw floors run right after it (rclpy's two)
    paired = latest["graph_paired"]
    assert paired["repetitions"] == 2 and len(paired["floors_us_per_tick_runs"]) == 2
    for k, pair in enumerate(paired["floors_us_per_tick_runs"]):
        assert set(pair) == {"events", "single"} and min(pair.values()) > 0.0
        for key, ratios in (("us_per_tick", "over_lowest_runs"),
                            ("trials_us_per_tick", "trials_over_lowest_runs")):
            assert paired[ratios][k] == pytest.approx(
                spread[f"{key}_runs"][k] / min(pair.values()))
    assert latest["ratios"]["graph_trials_paired_median_over_lowest_floor"] == \
        paired["trials_over_lowest"]["median"] == pytest.approx(
            sum(paired["trials_over_lowest_runs"]) / 2)
    assert latest["graph_jobs"]["trials_us_per_tick"] is None  # workers compose concurrently
    jobs_spread = latest["graph_jobs_spread"]  # the jobs=2 figure and one more run of it
    assert (jobs_spread["trials"], jobs_spread["repetitions"]) == (1, 2)
    assert jobs_spread["wall_s_runs"][0] == jobs["wall_s"]
    walls = sorted(jobs_spread["wall_s_runs"])
    assert (jobs_spread["wall_s"]["min"], jobs_spread["wall_s"]["max"]) == (walls[0], walls[-1])
    analyze = latest["analyze"]  # the one bag graph_jobs recorded, analysed three ways
    assert analyze["bags"] == 1 and analyze["jobs"] >= 1
    for key in ("wall_s", "cpu_s", "jobs1_wall_s", "jobs1_cpu_s", "report_wall_s",
                "report_cpu_s"):
        assert analyze[key] > 0.0, key
    identify = latest["identify"]  # the same bag, identified with default and one job
    assert identify["bags"] == 1 and identify["jobs"] >= 1
    for key in ("wall_s", "cpu_s", "jobs1_wall_s", "jobs1_cpu_s"):
        assert identify[key] > 0.0, key
    bags = latest["bag_writer"]  # the first 300 messages of the bag graph_jobs recorded
    assert (bags["messages"], bags["repetitions"], bags["same_messages"]) == (300, 1, True)
    assert latest["ratios"]["mcap_ros2_over_rig_encode_write"] == bags["encode_write_ratio"] \
        == pytest.approx(bags["mcap_ros2_encode_write"]["us_per_message"]
                         / bags["rig_encode_write"]["us_per_message"])
    assert latest["ratios"]["mcap_over_rig_write"] == bags["write_ratio"] > 0.0
    # Subset runs never claim the full-design targets.
    assert latest["targets"]["batch_full_le_2s"] is None
    assert latest["targets"]["graph_full_le_60s"] is None
    assert latest["targets"]["graph_full_le_45s"] is None
    assert latest["targets"]["analyze_full_le_20s"] is None
    assert latest["targets"]["analyze_report_full_le_40s"] is None
    assert latest["targets"]["identify_full_le_20s"] is None
    for line in ("batch ", "graph ", "jobs 2", "analyze 1 bags", "identify 1 bags",
                 "bag     300 messages",
                 "executor single", "graph   spread: first 1 trials × 2",
                 "jobs 2 spread: 1 trials × 2",
                 "median / lowest floor", "over the trials' span",
                 "floor   events",
                 "floor   single", "typed messages", "rt 1kHz events", "ratios ", "SUBSET"):
        assert line in done.stdout, done.stdout
