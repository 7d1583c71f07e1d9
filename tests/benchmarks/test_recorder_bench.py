"""The recorder figure (benchmarks/recorder.py) replays a graph trial's bag through the
analyzer's recorder into a bag holding the same messages in the same order.

Not timed: a tiny run that checks what the figure replays and reports, never how fast.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks import recorder
from benchmarks._common import BenchmarkError
from benchmarks.batch import subset_request
from mbc_daq.analyzer_node import LAYOUT
from mbc_profiles.sweep.graph import run_graph_sweep


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The default design's first trial through the graph."""
    out = tmp_path_factory.mktemp("recorder")
    run_graph_sweep(subset_request(1), sweep_id="test-recorder", output_dir=out)
    return out


@pytest.mark.ros
def test_the_replay_is_the_graph_arrival_of_every_message_and_writes_them_back(
        sweep_dir: Path) -> None:
    [bag] = [p for p in sweep_dir.iterdir() if p.is_dir()]
    messages = recorder.read_bag(bag)
    arrival = recorder.graph_arrival(messages, 190)
    # every message once, each topic in its own order; ticks in runs of 190, reports one a call
    per_topic: dict[str, list[bytes]] = {}
    for topic, run in arrival:
        per_topic.setdefault(topic, []).extend(run)
        assert run
        if topic in LAYOUT.ticks:
            assert len(run) <= 190
        if topic in (LAYOUT.progress, LAYOUT.status):
            assert len(run) == 1
    expected: dict[str, list[bytes]] = {}
    for topic, _, data in messages:
        if topic != LAYOUT.descriptor:
            expected.setdefault(topic, []).append(data)
    assert per_topic == expected
    res = recorder.run(bag=sweep_dir, repetitions=1, run_ticks=57)
    assert res["same_messages"] and res["messages"] == len(messages) and res["ticks"] == 4001
    assert 0.0 < res["cpu_us_per_tick_min"] <= res["cpu_us_per_tick_median"]
    assert "recorder calls" in recorder.render(res)


def test_a_directory_without_a_bag_is_refused(tmp_path: Path) -> None:
    with pytest.raises(BenchmarkError, match=r"^no bag in "):
        recorder.run(bag=tmp_path, repetitions=1)
