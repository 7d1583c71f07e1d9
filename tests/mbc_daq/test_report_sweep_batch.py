"""The batch sweep writes its report: where it says, with histories re-run in batch.

(The report lives in mbc_daq; the hook that gives it the batch engine's histories lives in
mbc_profiles.sweep.report, so this test imports both.)
"""

from __future__ import annotations

import io
import re
from contextlib import redirect_stdout
from pathlib import Path

import pytest

from mbc_daq.core.results import load_summary
from mbc_profiles import sweep_batch
from mbc_profiles.core.doe import DoeGrid
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.sweep.batch import run_batch_sweep
from mbc_profiles.sweep.report import BatchHistories, write_sweep_report
from mbc_profiles.sweep.request import SweepRequest


def small_request() -> SweepRequest:
    grid = DoeGrid(m1_r_z=(1.0, 2.0), m1_zeta=(0.1,), m1_r_c=(0.0,), m2_r_n=(0.5, 1.0),
                   m3_r_z=(2.0, 3.0), m3_zeta=(0.9,))
    return SweepRequest(arms=("L363",), grids=(("L363", grid),),
                        settings=SweepSettings(t_r_s=1.0))


def test_sweep_report_uses_batch_reruns_identical_to_the_sweep(tmp_path: Path) -> None:
    request = small_request()
    summary = run_batch_sweep(request, sweep_id="hook-test")
    out = io.StringIO()
    histories = BatchHistories(request)
    files = write_sweep_report(summary, tmp_path, histories=histories, stream=out)
    assert out.getvalue().splitlines() == [
        f"report: {tmp_path / 'report.html'} ({len(files.tables)} tables in tables/, "
        f"{len(files.figures)} figures in figures/)"]
    assert not files.warnings
    names = {p.name for p in files.figures}
    best = {family: min((t for t in summary.trials if t.family == family and t.comparable),
                        key=lambda t: t.rms_mps2 or 0.0).trial_id
            for family in ("M1", "M2", "M3")}
    reference = "L363-M1-rz1-z0.1-rc0"
    assert summary.arms[0].reference_trial_id == reference
    # per family RMS + reduction; a history per plotted trial; voltage, overlay, spectrum
    assert len(files.figures) == 3 * 2 + len({reference, *best.values()}) + 3
    assert {"L363-overlay.png", "L363-spectrum.png", "L363-command-voltage.png"} <= names
    for trial_id in (reference, *best.values()):
        # the re-run's residual metrics are the sweep's too
        metrics = histories(trial_id).residual().metrics
        assert metrics is not None
        assert metrics == summary.trial(trial_id).residual_metrics
    for trial_id in (reference, *best.values()):
        assert f"L363-history-{trial_id}.png" in names
        # The re-run is the sweep's run: the same RMS, bit for bit.
        assert histories(trial_id).residual().rms_mps2 == summary.trial(trial_id).rms_mps2
    page = files.html.read_text(encoding="utf-8")
    assert "This sweep recorded no bags (the batch engine" in page
    with pytest.raises(ValueError, match="infeasible"):
        histories("L363-M3-rz3-z0.9")
    with pytest.raises(KeyError, match="not in this sweep"):
        histories("L500-M2-rn0")



def test_sweep_report_takes_the_summary_as_load_summary_reads_it(tmp_path: Path) -> None:
    """What a user has after a sweep is summary.json: load_summary of it and a str path give
    the same report as the SweepSummary the sweep held."""
    request = small_request()
    summary = run_batch_sweep(request, sweep_id="hook-test")
    live = write_sweep_report(summary, tmp_path / "live", histories=BatchHistories(request),
                              stream=io.StringIO())
    path = tmp_path / "summary.json"
    path.write_text(summary.to_json(), encoding="utf-8")
    loaded = load_summary(path)
    assert loaded == summary
    out = io.StringIO()
    again = write_sweep_report(loaded, str(tmp_path / "loaded"),
                               histories=BatchHistories(request), stream=out)
    assert out.getvalue().startswith(f"report: {tmp_path / 'loaded' / 'report.html'} ")
    assert {p.name: p.read_bytes() for p in again.tables} == \
        {p.name: p.read_bytes() for p in live.tables}
    assert [p.name for p in again.figures] == [p.name for p in live.figures]
    with pytest.raises(TypeError, match=r"summary must be a SweepSummary \(load_summary\(path\) "
                                        r"reads a summary\.json\), not PosixPath"):
        write_sweep_report(path, tmp_path / "bad")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"sweep_dir must be a path .*, not NoneType"):
        write_sweep_report(loaded, None)  # type: ignore[arg-type]
    assert not (tmp_path / "bad").exists()

def test_sweep_batch_prints_where_the_report_is(tmp_path: Path) -> None:
    out = io.StringIO()
    with redirect_stdout(out):
        code = sweep_batch.main(["--arms", "L363", "--families", "M2", "--t-r", "0.5",
                                 "--reference", "none",
                                 "--output-dir", str(tmp_path / "sweep")])
    assert code == 0
    text = out.getvalue()
    match = re.search(r"^report: (.+report\.html) \(5 tables in tables/, \d+ figures in "
                      r"figures/\)$", text, flags=re.M)
    assert match is not None, text
    assert Path(match.group(1)) == tmp_path / "sweep" / "report.html"
    assert Path(match.group(1)).is_file()
    assert (tmp_path / "sweep" / "tables" / "L363-M2.csv").is_file()
    assert text.index("results:") < text.index("report:")  # the headline comes first


def test_sweep_batch_no_report(tmp_path: Path) -> None:
    out = io.StringIO()
    with redirect_stdout(out):
        code = sweep_batch.main(["--arms", "L363", "--families", "M2", "--t-r", "0.5",
                                 "--reference", "none",
                                 "--no-report", "--output-dir", str(tmp_path)])
    assert code == 0 and "report:" not in out.getvalue()
    assert (tmp_path / "summary.json").is_file() and not (tmp_path / "report.html").exists()
