"""The twin calibrated to tables of measured results (mbc_profiles.core.calibration,
mbc_profiles.core.results_table, `ros2 run mbc_profiles calibrate`).

The tables are the batch engine's (mbc_profiles.sweep.batch.run_batch_sweep: the plant stepped
tick by tick, torque limits and all) at a hidden plant f1; the fit's model reaches the plant
through its impulse response, so recovering the hidden value is not the model agreeing with
itself. Scans are short (9 values over 5–8 Hz) to keep the tests fast; the CLI's default is 25.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mbc_plant.arm_files import load_arm_file, paper_arm
from mbc_profiles.calibrate import calibration_target, main
from mbc_profiles.core.calibration import (
    CalibrationError,
    FitOptions,
    LinearTwin,
    calibrate,
    time_scaled_command,
)
from mbc_profiles.core.doe import DoeGrid, grid_trials, paper_r_n
from mbc_profiles.core.recommendation import recommend
from mbc_profiles.core.results_table import (
    RMS,
    ResultsTableError,
    parse_results_table,
    table_csv,
)
from mbc_profiles.core.trial import SweepSettings, run_trial
from mbc_profiles.paper_design import move_task, paper_task
from mbc_profiles.sweep.batch import run_batch_sweep
from mbc_profiles.sweep.request import SweepRequest
from mbc_profiles.sweep_batch import main as sweep_batch_main
from mbc_profiles.task_files import load_task_file

TARGET = calibration_target(arm="L363")
IDS = [t.trial_id for t in TARGET.trials]
FAST = FitOptions(low=5.0, high=8.0, scan_points=9)
"""Hidden values lie in 5.5–7.5 Hz; 0.375 Hz between scan values (the objective's features
are ≈ 1 / t_m = 1 Hz wide)."""


def engine_table(hidden_f1_hz: float, grid: DoeGrid, *, families: tuple[str, ...]
                 ) -> dict[str, Any]:
    request = SweepRequest(arms=("L363",), families=families, grids=(("L363", grid),),
                           settings=SweepSettings(plant_f1_hz=(("L363", hidden_f1_hz),)))
    summary = run_batch_sweep(request, sweep_id="calibration-test")
    return {r.trial_id: r for r in summary.trials}


M2_GRID = DoeGrid(m1_r_z=(1.0,), m1_zeta=(0.1,), m1_r_c=(0.0, 2.0), m2_r_n=paper_r_n(3.0),
                  m3_r_z=(2.0,), m3_zeta=(0.3,))
"""Every Modification-2 trial of L363, the two reference candidates, one M3 trial."""


@pytest.fixture(scope="module")
def at_5_8() -> dict[str, Any]:
    return engine_table(5.8, M2_GRID, families=("M1", "M2", "M3"))


def _fit(rows: dict[str, float], *, quantity: str = "reduction_pct",
         options: FitOptions = FAST) -> Any:
    table = parse_results_table(table_csv(rows, quantity=quantity), source="table.csv",
                                known_ids=IDS)
    return calibrate(table, TARGET, options=options)


def test_the_linear_model_is_the_batch_engine() -> None:
    """Residual RMS by the impulse response equals the engine's stepped plant (3 families)."""
    ids = ["L363-M1-rz2-z0.3-rc2", "L363-M2-rn1.5", "L363-M3-rz3-z0.5"]
    twin = LinearTwin(TARGET, ids)
    kappa = TARGET.stiffness_scale(6.2)
    rms = twin.rms(stiffness_scale=kappa)
    plant = TARGET.build_plant(kappa)
    by_id = {t.trial_id: t for t in TARGET.trials}
    for tid in ids:
        run = run_trial(by_id[tid], plant=plant, settings=TARGET.settings)
        assert run.residual is not None
        assert rms[tid] == pytest.approx(run.residual.rms_mps2, rel=1e-9), tid
    assert TARGET.mode_1_hz(kappa) == pytest.approx(6.2, rel=1e-9)  # the calibration root


@settings(max_examples=25, deadline=None)
@given(scale=st.floats(0.8, 1.25), seed=st.integers(0, 2**16))
def test_a_time_scaled_command_moves_the_same_angle_over_s_times_the_time(
        scale: float, seed: int) -> None:
    """Cell averages of ω(t/s)/s: the same area (angle), zero after tick ⌈s·n_motion⌉, the
    command itself at s = 1, and a constant command stays constant (÷ s) where it runs."""
    rng = np.random.default_rng(seed)
    n_motion, n = 300, 500
    v = np.zeros(n)
    v[:n_motion] = rng.uniform(0.0, 5.0, n_motion)
    out = time_scaled_command(v, scale=scale, n_ticks=n + 200)
    assert out.sum() == pytest.approx(v.sum(), rel=1e-12)
    assert np.all(out[math.ceil(scale * n_motion) + 1:] == 0.0)
    np.testing.assert_allclose(time_scaled_command(v, scale=1.0, n_ticks=n), v, rtol=0.0,
                               atol=1e-11)  # the running sum's rounding
    flat = time_scaled_command(np.full(n, 2.0), scale=scale, n_ticks=n)
    np.testing.assert_allclose(flat[: int(n * min(scale, 1.0)) - 1], 2.0 / scale, rtol=1e-12)


def test_a_hidden_f1_is_recovered_from_the_modification_2_rows_alone(
        at_5_8: dict[str, Any]) -> None:
    rows = {tid: r.reduction_pct for tid, r in at_5_8.items() if "-M2-" in tid}
    assert len(rows) == 7
    c = _fit(rows, options=FitOptions(low=5.0, high=8.0, scan_points=9, engine_check=True))
    assert c.best == pytest.approx(5.8, rel=0.01)
    assert c.interval[0] is not None and c.interval[1] is not None
    assert c.interval[0] <= 5.8 <= c.interval[1], c.interval
    assert c.after.spearman_rho == pytest.approx(1.0) and c.after.mean_abs_error < 0.1
    assert c.before.value == pytest.approx(6.85, rel=1e-9)
    assert c.before.spearman_rho < 0.0  # 15 % off: the ranking of r_n is inverted
    assert c.before.mean_abs_error > 5.0 and not c.unexplained
    assert c.engine_check_max_diff is not None and c.engine_check_max_diff < 1e-6


def test_a_hidden_f1_is_recovered_from_the_modification_1_rows_alone() -> None:
    """The 27 M1 rows with r_c = 0 (every r_z and ζ; the r_c = 2 reference candidate is run
    by the model too, as the sweep's reference rule needs it)."""
    table = engine_table(7.3, DoeGrid(m1_r_c=(0.0, 2.0), m2_r_n=(0.0,), m3_r_z=(1.0,),
                                      m3_zeta=(0.1,)), families=("M1",))
    rows = {tid: r.reduction_pct for tid, r in table.items()
            if r.reduction_pct is not None and tid.endswith("-rc0")}
    assert len(rows) == 27
    c = _fit(rows, options=FitOptions(low=5.0, high=8.0, scan_points=9, engine_check=False))
    assert c.best == pytest.approx(7.3, rel=0.01)
    assert c.interval[0] is not None and c.interval[1] is not None
    assert c.interval[0] <= 7.3 <= c.interval[1], c.interval
    assert c.after.mean_abs_error < c.before.mean_abs_error / 10.0


def test_rms_tables_and_the_time_scale_option(at_5_8: dict[str, Any]) -> None:
    """A table of RMS values (no reference needed) gives the same f1; the time-scale fit of
    the reduction table finds the motion's f1 · t_m shift: s ≈ 5.8 / 6.85 (the servo's
    dynamics do not scale, so only to 1 %)."""
    rms = {tid: r.rms_mps2 for tid, r in at_5_8.items() if "-M2-" in tid}
    c = _fit(rms, quantity=RMS, options=FitOptions(low=5.0, high=8.0, scan_points=9,
                                                   engine_check=False))
    assert c.best == pytest.approx(5.8, rel=0.01) and c.residual_unit.startswith("%")
    reductions = {tid: r.reduction_pct for tid, r in at_5_8.items() if "-M2-" in tid}
    s = _fit(reductions, options=FitOptions(parameter="time-scale", low=0.75, high=1.1,
                                            scan_points=9))
    assert s.best == pytest.approx(5.8 / 6.85, rel=0.01)
    assert s.engine_check_max_diff is None and s.before.value == 1.0


def _cli(*args: str | Path) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = main([str(a) for a in args], stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def test_the_cli_lists_what_no_value_explains(at_5_8: dict[str, Any], tmp_path: Path) -> None:
    """The M2 rows plus an M3 row whose value no plant f1 gives (−40 %), a row without a value
    and an extra column: the M3 row is unexplained, outside the model's bound, and listed."""
    lines = ["trial_id,family,reduction_pct"]
    lines += [f"{tid},M2,{r.reduction_pct!r}" for tid, r in at_5_8.items() if "-M2-" in tid]
    lines += ["L363-M3-rz2-z0.3,M3,-40", "L363-M1-rz3-z0.9-rc2,M1,"]
    csv_path = tmp_path / "measured.csv"
    csv_path.write_text("\n".join(lines) + "\n")
    json_path = tmp_path / "cal.json"
    code, out, err = _cli("--results", csv_path, "--arm", "L363", "--low", "5", "--high", "8",
                          "--scan-points", "9", "--no-engine-check", "--json", json_path)
    assert code == 0, err
    doc = json.loads(json_path.read_text())
    assert doc["version"] == 2 and doc["tool"] == "mbc_profiles.calibrate"
    assert doc["written"] == {} and doc["recommendation"]["candidates"] == 87
    assert doc["parameter"] == "plant-f1" and doc["unit"] == "Hz"
    assert doc["quantity"] == "reduction_pct" and len(doc["trials"]) == 8
    (bad,) = doc["unexplained"]
    assert bad["trial_id"] == "L363-M3-rz2-z0.3" and bad["outside_bound"]
    assert bad["bound"][0] > -40.0 and bad["bound"][0] <= bad["model"] <= bad["bound"][1]
    assert doc["unused"] == [{"trial_id": "L363-M1-rz3-z0.9-rc2",
                              "reason": "line 10: no reduction_pct value"}]
    assert len(doc["scan"]) == 9 and doc["evaluations"] >= 9
    assert "L363-M3-rz2-z0.3: measured -40, model" in out and "outside it" in out


@settings(max_examples=30, deadline=None)
@given(rows=st.dictionaries(st.sampled_from(IDS), st.floats(-1e6, 1e6, allow_nan=False),
                            min_size=4, max_size=30),
       quantity=st.sampled_from(["reduction_pct", RMS]))
def test_a_table_reads_back_what_was_written(rows: dict[str, float], quantity: str) -> None:
    if quantity == RMS:
        rows = {tid: abs(v) for tid, v in rows.items()}
    table = parse_results_table(table_csv(rows, quantity=quantity), source="t.csv",
                                known_ids=IDS)
    assert table.quantity == quantity and not table.skipped
    assert {r.trial_id: r.value for r in table.rows} == rows
    assert [r.line for r in table.rows] == list(range(2, len(rows) + 2))


@pytest.mark.parametrize(("text", "message"), [
    ("trial_id,rms\nL363-M2-rn0,1\n", "no column 'reduction_pct' or 'rms_mps2'"),
    ("id,reduction_pct\nL363-M2-rn0,1\n", "line 1: no column 'trial_id'"),
    ("trial_id,reduction_pct\nL363-M2-rn0,1\nL363-M9-rn1,2\nL500-M2-rn0,3\n",
     "2 trial id(s) not in the design: 'L363-M9-rn1' (line 3), 'L500-M2-rn0' (line 4)"),
    ("trial_id,reduction_pct\nL363-M2-rn0,1\nL363-M2-rn0,2\n",
     "line 3: trial_id 'L363-M2-rn0' repeats line 2"),
    ("trial_id,reduction_pct\nL363-M2-rn0,1\nL363-M2-rn1,ninety\n",
     "line 3, column reduction_pct: 'ninety' is not a finite number"),
    ("trial_id,rms_mps2\nL363-M2-rn0,nan\n", "line 2, column rms_mps2: 'nan' is not a finite"),
    ("trial_id,reduction_pct\nL363-M2-rn0,1\nL363-M2-rn1,2\nL363-M2-rn2,\nL363-M2-rn3,4\n",
     "3 usable row(s) with a reduction_pct value; at least 4 are needed"),
    ("trial_id,family,reduction_pct\nL363-M2-rn0,M2\n", "line 2: 2 cells; column "
     "'reduction_pct' is missing"),
    ("", "the file is empty"),
])
def test_an_unusable_table_is_refused_naming_the_row_and_column(
        text: str, message: str, tmp_path: Path) -> None:
    with pytest.raises(ResultsTableError) as exc:
        parse_results_table(text, source="t.csv", known_ids=IDS)
    assert message in str(exc.value) and str(exc.value).startswith("t.csv: ")
    path = tmp_path / "t.csv"
    path.write_text(text)
    code, out, err = _cli("--results", path, "--arm", "L363")
    assert code == 2 and message in err and not out


def test_bad_options_exit_2() -> None:
    with pytest.raises(CalibrationError, match=r"low = 7\.0 must be < high = 6\.0"):
        FitOptions(low=7.0, high=6.0)
    with pytest.raises(CalibrationError, match="known: plant-f1, time-scale"):
        FitOptions(parameter="stiffness")
    for bad in (["--scan-points", "2"], ["--fit", "zeta"]):
        with pytest.raises(SystemExit) as exc:
            _cli("--results", "x.csv", "--arm", "L363", *bad)
        assert exc.value.code == 2
    code, _, err = _cli("--results", "x.csv", "--arm", "L999")
    assert code == 2 and "unknown arm 'L999'; known: L363, L500" in err
    code, _, err = _cli("--results", "x.csv")
    assert code == 2 and "give --arm (a shipped arm) or --arm-file" in err
    code, _, err = _cli("--results", "/nonexistent.csv", "--arm", "L363")
    assert code == 2 and "/nonexistent.csv: cannot be read" in err


SMALL_TASK = """task_file_version: 1
arm: L363
theta_m_deg: 60
t_m_s: 1.0
t_r_s: 3.0
design_f1_hz: 6.839
families:
  M1: {r_z: [1], zeta: [0.1], r_c: [0, 2]}
  M2: {r_n: [1, 2.5]}
"""
"""The reference candidates of L363 and two Modification-2 designs (a small sweep)."""


def _m2_csv(at_5_8: dict[str, Any], tmp_path: Path) -> Path:
    path = tmp_path / "m2.csv"
    path.write_text(table_csv({tid: r.reduction_pct for tid, r in at_5_8.items()
                               if "-M2-" in tid}, quantity="reduction_pct"))
    return path


def test_the_calibrated_arm_file_reproduces_the_table_in_a_sweep(at_5_8: dict[str, Any],
                                                                 tmp_path: Path) -> None:
    """--write-arm: the shipped L363 file with the fitted f1 as its mode-1 target (nothing
    else changed) loads with the strict reader; sweep_batch on it gives the hidden 5.8 Hz
    table's reductions (the engine at the hidden f1) to 0.05 points; calibrate takes it as
    --arm-file, and the twin as it is then agrees already (before = the written f1)."""
    arm_path = tmp_path / "L363-calibrated.yaml"
    json_path = tmp_path / "cal.json"
    code, out, err = _cli("--results", _m2_csv(at_5_8, tmp_path), "--arm", "L363", "--low", "5",
                          "--high", "8", "--scan-points", "9", "--no-engine-check",
                          "--write-arm", arm_path, "--json", json_path)
    assert code == 0, err
    doc = json.loads(json_path.read_text())
    assert doc["version"] == 2 and doc["written"] == {"arm": str(arm_path)}
    assert f"calibrated arm file: {arm_path}" in out
    arm = load_arm_file(arm_path)
    assert arm.calibrate_f1_hz == doc["best"] == pytest.approx(5.8, rel=0.01)
    assert dataclasses.replace(arm, calibrate_f1_hz=6.85) == paper_arm("L363")
    task_path = tmp_path / "task.yaml"
    task_path.write_text(SMALL_TASK)
    batch = tmp_path / "batch"
    assert sweep_batch_main(["--arm-file", str(arm_path), "--task-file", str(task_path),
                             "--no-report", "--output-dir", str(batch)]) == 0
    summary = json.loads((batch / "summary.json").read_text())
    for trial in summary["trials"]:
        assert trial["reduction_pct"] == pytest.approx(
            at_5_8[trial["trial_id"]].reduction_pct, abs=0.05), trial["trial_id"]
    again = calibrate(parse_results_table(_m2_csv(at_5_8, tmp_path).read_text(), source="m2",
                                          known_ids=IDS),
                      calibration_target(arm_file=arm_path),
                      options=FitOptions(low=5.5, high=6.1, scan_points=5, engine_check=False))
    assert again.before.value == pytest.approx(doc["best"], rel=1e-9)
    assert again.before.mean_abs_error < 0.1 and again.before.spearman_rho == pytest.approx(1.0)


def test_the_recommendation_is_the_best_worst_case_design(at_5_8: dict[str, Any]) -> None:
    """Every design of the task run at the fit's best value and interval ends; the
    recommended one is its family's best and has the largest worst case; the batch engine
    (stepped plant at the fitted f1) gives its reduction; the sensor floor is ≈ 0.004 m/s²
    (SPEC §7)."""
    c = _fit({tid: r.reduction_pct for tid, r in at_5_8.items() if "-M2-" in tid},
             options=dataclasses.replace(FAST, engine_check=False))
    r = recommend(TARGET, c)
    assert r.values == (c.interval[0], c.best, c.interval[1])
    assert r.candidates + len(r.infeasible) == len(TARGET.trials) == 88
    assert [s.family for s in r.best_per_family] == ["M1", "M2", "M3"]
    rec = r.recommended
    assert rec in r.best_per_family
    assert rec.worst_reduction_pct == max(s.worst_reduction_pct for s in r.best_per_family)
    assert rec.worst_reduction_pct <= rec.reduction_pct and rec.rms_mps2 <= rec.max_rms_mps2
    plant = TARGET.build_plant(TARGET.stiffness_scale(c.best))
    by_id = {t.trial_id: t for t in TARGET.trials}
    rms = {tid: run_trial(by_id[tid], plant=plant, settings=TARGET.settings).residual
           for tid in (rec.trial_id, "L363-M1-rz1-z0.1-rc0", "L363-M1-rz1-z0.1-rc2")}
    ref = max(v.rms_mps2 for tid, v in rms.items() if v is not None and tid != rec.trial_id)
    engine = rms[rec.trial_id]
    assert engine is not None
    assert 100.0 * (ref - engine.rms_mps2) / ref == pytest.approx(rec.reduction_pct, abs=1e-6)
    assert 0.003 < r.floor_rms_mps2 < 0.006


def test_a_time_scale_fit_writes_the_task_the_rig_executed(at_5_8: dict[str, Any],
                                                           tmp_path: Path) -> None:
    """--fit time-scale --write-task: t_m · s against f1 / s; every design of the written task
    is the shipped one's motion run s times slower, ω'(s t) = ω(t) / s (same trial ids)."""
    task_path = tmp_path / "L363-task.yaml"
    json_path = tmp_path / "cal.json"
    code, _, err = _cli("--results", _m2_csv(at_5_8, tmp_path), "--arm", "L363", "--fit",
                        "time-scale", "--low", "0.75", "--high", "1.1", "--scan-points", "9",
                        "--write-task", task_path, "--json", json_path)
    assert code == 0, err
    s = json.loads(json_path.read_text())["best"]
    task = load_task_file(task_path)
    shipped = paper_task("L363")
    assert task.t_m_s == pytest.approx(s * shipped.t_m_s, rel=1e-12)
    assert task.design_f1_hz == pytest.approx(6.839 / s, rel=1e-12)
    assert task.grid == shipped.grid and task.theta_m_deg == shipped.theta_m_deg
    old = {t.trial_id: t for t in TARGET.trials}
    new = {t.trial_id: t for t in grid_trials("L363", task=move_task(task), grid=task.grid,
                                              families=task.families)}
    assert new.keys() == old.keys()
    t = np.linspace(0.0, shipped.t_m_s, 401)
    for tid in ("L363-M1-rz2-z0.3-rc2", "L363-M2-rn1.5", "L363-M3-rz1-z0.5"):
        np.testing.assert_allclose(new[tid].profile.omega_radps(s * t),
                                   old[tid].profile.omega_radps(t) / s, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(("args", "message"), [
    (["--write-task", "t.yaml"], "--write-task: a plant-f1 fit changes the arm, not the task; "
                                 "give --write-arm"),
    (["--fit", "time-scale", "--write-arm", "a.yaml"],
     "--write-arm: a time-scale fit changes the task, not the arm; give --write-task"),
    (["--write-arm", "a.txt"], "--write-arm a.txt: an arm or task file is YAML"),
])
def test_a_file_the_fit_does_not_change_is_refused(args: list[str], message: str,
                                                   tmp_path: Path) -> None:
    code, out, err = _cli("--results", tmp_path / "never-read.csv", "--arm", "L363", *args)
    assert code == 2 and message in err and not out
    assert not any(tmp_path.iterdir())
