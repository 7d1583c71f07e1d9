"""The report of a graph sweep, live and rebuilt from its real bags alone (issue 5)."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from mbc_daq.report import render_report_from_bags
from mbc_profiles.sweep.report import write_sweep_report
from tests.graph._support import EngineRuns

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_report_rebuilt_from_graph_bags_has_identical_tables(engine_runs: EngineRuns,
                                                             tmp_path: Path) -> None:
    # As `ros2 run mbc_profiles sweep` leaves it: bags, summary.json, then the report. The
    # rebuild takes every measured figure from the bags; summary.json only adds the rows of
    # trials that have no bag (infeasible) and the sweep's settings.
    (engine_runs.out_dir / "summary.json").write_text(engine_runs.graph.to_json())
    live = write_sweep_report(engine_runs.graph, engine_runs.out_dir, stream=io.StringIO())
    assert not live.warnings, live.warnings  # every time history came from a real bag
    assert live.html.is_file() and live.figures
    rebuilt = render_report_from_bags(engine_runs.out_dir, output_dir=tmp_path)
    live_tables = {p.name: p.read_bytes() for p in live.tables}
    rebuilt_tables = {p.name: p.read_bytes() for p in rebuilt.tables}
    assert sorted(live_tables) == sorted(rebuilt_tables)
    for name, content in live_tables.items():
        assert rebuilt_tables[name] == content, f"{name} differs when rebuilt from bags"
    page = rebuilt.html.read_text(encoding="utf-8")
    for trial in engine_runs.graph.trials:
        if trial.bag is not None:
            assert f"{trial.trial_id}/" in page  # a link to each trial's bag
