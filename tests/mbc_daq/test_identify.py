"""`ros2 run mbc_daq identify` (mbc_daq.identify, mbc_daq.offline.bag_identify,
mbc_daq.identify_arm) on bags the graph really writes.

Two short graph sweeps, once per session: twins whose plant is off — L363 at 6.85 Hz − 10 %,
L500 at its 4.2 Hz + 7 % (through SweepSettings.plant_f1_hz), and L363D, the shipped L363
arm file with its Rayleigh α and β doubled (ζ1 0.0187 → ≈ 0.037) — and L363 at its own plant
with 10 × the G-Link's noise. The truth is each plant's coupled mode-1 pole
(mbc_plant.core.plant.coupled_mode_1, the eigenvalue of its one-tick map), which the
estimators never see; the doubled-damping truth is built from the geometry directly
(dataclasses.replace), not from the arm file the graph ran.
"""

from __future__ import annotations

import dataclasses
import io
import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mbc_daq.core.glink import GLinkConfig
from mbc_daq.identify import EXIT_BAG_PROBLEM, EXIT_OK, EXIT_USAGE, main
from mbc_daq.offline.imu import read_imu_series
from mbc_plant import rig_topics as rt
from mbc_plant.arm_files import load_arm_file, paper_arm, read_arm_mapping, shipped_arm_files
from mbc_plant.core.arm_model import ArmModel
from mbc_plant.core.definition_io import definition_yaml
from mbc_plant.core.plant import PlantModel, coupled_mode_1
from mbc_profiles.core.doe import DoeGrid
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.paper_design import paper_task
from mbc_profiles.sweep.request import SweepRequest
from mbc_profiles.sweep_batch import main as sweep_batch_main
from tests.mbc_daq._offline import EPOCH_NS, Signal, write_bag
from tests.paper import arm_case

OFF = {"L363": 0.90, "L500": 1.07}
"""Plant f1 of each arm's twin relative to the arm's calibrated 6.85 / 4.2 Hz."""
DAMPED = "L363D"
"""The L363 arm file with twice its Rayleigh α and β, under its own name."""
GRID = DoeGrid(m1_r_z=(1.0,), m1_zeta=(0.1,), m1_r_c=(0.0,), m2_r_n=(3.0,), m3_r_z=(2.0,),
               m3_zeta=(0.3,))
"""Two trials per arm: a reference-like ring (≈ 20 m/s²) and a small one (≈ 1 m/s²)."""
NOISY_MG = 15.0
"""10 × the G-Link's default 1.5 mg."""


@dataclass(frozen=True)
class GraphRun:
    root: Path
    settings: SweepSettings
    arms: tuple[ArmModel, ...]

    def truth(self, arm: ArmModel) -> tuple[float, float]:
        """The coupled mode-1 pole of the arm's plant in this sweep; for L363D built from
        the shipped geometry with α, β doubled (not from the file the graph read)."""
        if arm.key != DAMPED:
            return coupled_mode_1(self.settings.build_plant(arm))
        g = paper_arm("L363").geometry
        geometry = dataclasses.replace(g, rayleigh_alpha_per_s=2 * g.rayleigh_alpha_per_s,
                                       rayleigh_beta_s=2 * g.rayleigh_beta_s)
        return coupled_mode_1(PlantModel.build(
            geometry, rig=self.settings.rig, calibrate_f1_hz=arm_case("L363").plant_f1_hz,
            n_modes=self.settings.n_modes, n_elements=self.settings.n_elements))


def damped_arm_file(path: Path) -> Path:
    """The shipped L363 arm file, named L363D, with twice its Rayleigh α and β."""
    mapping = read_arm_mapping(shipped_arm_files()["L363"])
    damping = mapping["damping"]
    mapping.update(name=DAMPED, damping={k: 2 * v for k, v in damping.items()})
    path.write_text(definition_yaml(mapping), encoding="utf-8")
    return path


def _run(out: Path, *, arms: tuple[ArmModel, ...], settings: SweepSettings) -> GraphRun:
    from mbc_profiles.sweep.graph import run_graph_sweep
    from mbc_profiles.sweep.options import GraphSweepOptions

    tasks = tuple(dataclasses.replace(paper_task(a.key.removesuffix("D")), arm=a.key)
                  for a in arms)
    request = SweepRequest(arms=tuple(a.key for a in arms), families=("M1", "M3"),
                           grids=tuple((a.key, GRID) for a in arms), settings=settings,
                           arm_models=arms, tasks=tasks)
    summary = run_graph_sweep(request, GraphSweepOptions(trial_timeout_s=30.0),
                              sweep_id="identify-test", output_dir=out)
    assert all(r.status == "ok" for r in summary.trials), summary.trials
    return GraphRun(root=out, settings=settings, arms=arms)


@pytest.fixture(scope="session")
def off_twins(tmp_path_factory: pytest.TempPathFactory) -> GraphRun:
    settings = SweepSettings(plant_f1_hz=tuple((a, arm_case(a).plant_f1_hz * k)
                                               for a, k in OFF.items()))
    damped = load_arm_file(damped_arm_file(tmp_path_factory.mktemp("arms") / "L363D.yaml"))
    return _run(tmp_path_factory.mktemp("identify-off"),
                arms=(paper_arm("L363"), paper_arm("L500"), damped), settings=settings)


@pytest.fixture(scope="session")
def noisy_twin(tmp_path_factory: pytest.TempPathFactory) -> GraphRun:
    settings = SweepSettings(glink=dataclasses.replace(GLinkConfig(), noise_rms_mg=NOISY_MG))
    return _run(tmp_path_factory.mktemp("identify-noisy"), arms=(paper_arm("L363"),),
                settings=settings)


def run_cli(*args: str | Path) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = main([str(a) for a in args], stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def run_json(tmp: Path, *args: str | Path) -> tuple[int, dict[str, Any]]:
    path = tmp / "identify.json"
    path.unlink(missing_ok=True)
    code, _, err = run_cli(*args, "--json", path)
    assert path.exists(), err
    return code, json.loads(path.read_text())


def _inside(value: float, ci: list[float]) -> bool:
    return bool(ci[0] <= value <= ci[1])


def _check_recovery(doc: dict[str, Any], run: GraphRun, *, f_rel: float, zeta_rel: float
                    ) -> None:
    by_arm = {a["arm"]: a for a in doc["arms"]}
    assert sorted(by_arm) == sorted(a.key for a in run.arms)
    for model in run.arms:
        arm = model.key
        f_true, zeta_true = run.truth(model)
        entry = by_arm[arm]
        assert entry["plant_f1_hz"] == [run.settings.plant_target_hz(model)]
        assert entry["design_f1_hz"] == [arm_case(arm.removesuffix("D")).design_f1_hz]
        assert len(entry["trials"]) == 2
        for trial in entry["trials"]:
            assert trial["excluded"] is None, trial
            ones = [e for e in trial["estimates"] if e["mode"] == 1]
            assert sorted(e["estimator"] for e in ones) == ["psd", "time-fit"]
            for e in ones:
                assert e["f_hz"] == pytest.approx(f_true, rel=f_rel), (arm, trial["trial_id"], e)
                assert e["zeta"] == pytest.approx(zeta_true, rel=zeta_rel), (arm, e)
        combined = [c for c in entry["combined"] if c["mode"] == 1]
        assert sorted(c["estimator"] for c in combined) == ["psd", "time-fit"]
        for c in combined:
            where = (arm, c, f_true, zeta_true)
            assert c["f_hz"]["value"] == pytest.approx(f_true, rel=f_rel), where
            assert c["zeta"]["value"] == pytest.approx(zeta_true, rel=zeta_rel), where
            assert _inside(f_true, c["f_hz"]["ci"]), where
            assert _inside(zeta_true, c["zeta"]["ci"]), where
            assert len(c["trial_ids"]) == 2


@pytest.mark.ros  # the fixtures run graph sweeps (private ROS contexts)
def test_twins_with_plant_f1_off_are_identified_at_their_poles(off_twins: GraphRun,
                                                               tmp_path: Path) -> None:
    """−10 % (L363), +7 % (L500) and doubled damping (L363D, graph-written bags of its arm
    file): within 0.5 % (f1) and 15 % (ζ), truth inside every combined interval; a figure is
    drawn; one process and two give the same document."""
    figure = tmp_path / "id.png"
    code, doc = run_json(tmp_path, off_twins.root, "--jobs", "2", "--figure", figure)
    assert code == EXIT_OK
    assert doc["version"] == 2 and doc["tool"] == "mbc_daq.identify" and not doc["problems"]
    assert doc["arm_written"] is None
    _check_recovery(doc, off_twins, f_rel=0.005, zeta_rel=0.15)
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, again = run_json(tmp_path, off_twins.root, "--jobs", "1")
    assert again == doc


@pytest.mark.ros  # the fixtures run graph sweeps (private ROS contexts)
def test_ten_times_the_noise_is_still_identified(noisy_twin: GraphRun, tmp_path: Path) -> None:
    code, doc = run_json(tmp_path, noisy_twin.root, "--jobs", "1")
    assert code == EXIT_OK
    _check_recovery(doc, noisy_twin, f_rel=0.02, zeta_rel=0.40)


@pytest.mark.ros  # the fixtures run graph sweeps (private ROS contexts)
def test_the_text_table_lists_every_trial_and_the_combination(off_twins: GraphRun) -> None:
    code, out, _ = run_cli(off_twins.root, "--jobs", "1")
    assert code == EXIT_OK
    assert "6 bags, 6 identified, 0 with problems" in out
    for trial in ("L363-M1-rz1-z0.1-rc0", "L363-M3-rz2-z0.3", "L500-M1-rz1-z0.1-rc0",
                  "L363D-M3-rz2-z0.3"):
        assert f"  {trial} " in out
    assert out.count("mode 1 time-fit: f = ") == 3 and out.count("mode 1      psd: f = ") == 3
    assert " ± " in out
    assert "L363: design f1 6.839 Hz; plant f1 6.165 Hz (descriptor)" in out


@pytest.mark.ros  # the fixtures run graph sweeps (private ROS contexts)
def test_a_foreign_bag_is_identified_as_analyze_reads_it(off_twins: GraphRun,
                                                         tmp_path: Path) -> None:
    """The graph bag's G-Link samples rewritten as another tool records them: wall-clock
    stamps, one Imu topic under another name, no descriptor. With --topic, --t-m and the
    recording's start, identify finds the graph bag's very estimates."""
    graph_bag = off_twins.root / "L363-M1-rz1-z0.1-rc0"
    series = read_imu_series(graph_bag, topic=rt.GLINK_IMU)
    foreign = write_bag(tmp_path / "rig.bag", Signal(t_s=np.zeros(len(series)),
                                                     accel=series.accel_mps2),
                        topic="/imu", stamps_ns=EPOCH_NS + series.stamps_ns)
    start = f"{EPOCH_NS // 10**9}.{EPOCH_NS % 10**9:09d}"
    code, doc = run_json(tmp_path, foreign, "--topic", "/imu", "--t-m", "1.0", "--t-start",
                         start)
    assert code == EXIT_OK
    (arm,) = doc["arms"]
    assert arm["arm"] is None and arm["design_f1_hz"] == [] and arm["plant_f1_hz"] == []
    (trial,) = arm["trials"]
    assert trial["trial_id"] == "rig.bag" and trial["topic"] == "/imu"
    _, want = run_json(tmp_path, graph_bag)
    (want_trial,) = want["arms"][0]["trials"]
    assert trial["estimates"] == want_trial["estimates"]
    assert trial["rms_mps2"] == want_trial["rms_mps2"]
    code, _, err = run_cli(foreign, "--topic", "/imu")
    assert code == EXIT_BAG_PROBLEM and "give it with --t-m" in err
    code, _, err = run_cli(foreign, "--topic", "/imu", "--t-m", "1.0", "--t-start", start,
                           "--write-arm", tmp_path / "arm.yaml")
    assert code == EXIT_USAGE and "give the arm as --arm-file" in err


@pytest.mark.ros  # the fixtures run graph sweeps (private ROS contexts)
def test_bad_input_exits_2_with_what_to_change(off_twins: GraphRun, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(off_twins.root, "--figure", tmp_path / "id.jpg")
    assert code == EXIT_USAGE and "give a name ending in .png" in err
    for bad in (["--confidence", "1.5"], ["--max-modes", "0"], ["--min-snr-db", "x"]):
        with pytest.raises(SystemExit) as exc:
            run_cli(off_twins.root, *bad)
        assert exc.value.code == EXIT_USAGE
        assert bad[0].lstrip("-").replace("-", "_") in capsys.readouterr().err
    twice = tmp_path / "two-sweeps"
    for name in ("a", "b"):
        shutil.copytree(off_twins.root / "L363-M3-rz2-z0.3", twice / name / "L363-M3-rz2-z0.3")
    code, _, err = run_cli(twice)
    assert code == EXIT_USAGE and "L363-M3-rz2-z0.3" in err and "more than one bag" in err
    code, _, err = run_cli(tmp_path / "nothing-here")
    assert code == EXIT_BAG_PROBLEM and "does not exist" in err
    code, _, err = run_cli(off_twins.root, "--write-arm", tmp_path / "arm.txt")
    assert code == EXIT_USAGE and "give a name ending in .yaml" in err
    code, _, err = run_cli(off_twins.root, "--arm", "L363")
    assert code == EXIT_USAGE and "--arm chooses the base of --write-arm" in err
    written = tmp_path / "arm.yaml"
    code, _, err = run_cli(off_twins.root, "--jobs", "1", "--write-arm", written)
    assert code == EXIT_USAGE and "holds bags of 3 arms (L363, L500, L363D)" in err
    code, _, err = run_cli(off_twins.root, "--jobs", "1", "--write-arm", written, "--arm", "L9")
    assert code == EXIT_USAGE and "--arm L9: no bags of that arm" in err
    assert not written.exists()


SMALL_TASK = """task_file_version: 1
arm: {arm}
theta_m_deg: 60
t_m_s: 1.0
t_r_s: 3.0
design_f1_hz: 6.839
families:
  M1: {{r_z: [1], zeta: [0.1], r_c: [0]}}
  M2: {{r_n: [2]}}
"""
"""A two-trial task of the L363 move for any arm name (the reference and one M2 design)."""


@pytest.mark.ros  # the fixtures run graph sweeps (private ROS contexts)
def test_the_identified_arm_is_written_and_a_sweep_takes_it(off_twins: GraphRun,
                                                            tmp_path: Path) -> None:
    """--write-arm --arm L363D, based on the bags' own arm definition: the file loads with
    the strict reader; its plant's coupled pole is the identified combination (to 1e-8),
    so its calibration target lies within 0.5 % of the truth's 6.85 Hz and its α, β within
    15 % of twice the shipped ones (their ratio kept); every other field is the bags' arm;
    sweep_batch runs it."""
    path = tmp_path / "identified.yaml"
    code, doc = run_json(tmp_path, off_twins.root, "--jobs", "1", "--arm", DAMPED,
                         "--write-arm", path)
    assert code == EXIT_OK
    w = doc["arm_written"]
    arm = load_arm_file(path)
    assert arm.key == DAMPED and w["file"] == str(path) and w["arm"] == DAMPED
    (entry,) = [a for a in doc["arms"] if a["arm"] == DAMPED]
    (combined,) = [c for c in entry["combined"]
                   if c["mode"] == 1 and c["estimator"] == w["estimator"]]
    assert (w["f_n_hz"], w["zeta"]) == (combined["f_hz"]["value"], combined["zeta"]["value"])
    f, z = coupled_mode_1(PlantModel.build(arm.geometry, rig=arm.rig(),
                                           calibrate_f1_hz=arm.calibrate_f1_hz,
                                           n_modes=arm.n_modes, n_elements=arm.n_elements))
    assert f == pytest.approx(w["f_n_hz"], rel=1e-8) and z == pytest.approx(w["zeta"], rel=1e-8)
    shipped = paper_arm("L363").geometry
    assert arm.calibrate_f1_hz == pytest.approx(6.85, rel=0.005)
    g = arm.geometry
    assert g.rayleigh_alpha_per_s == pytest.approx(2 * shipped.rayleigh_alpha_per_s, rel=0.15)
    assert g.rayleigh_alpha_per_s / g.rayleigh_beta_s == pytest.approx(
        shipped.rayleigh_alpha_per_s / shipped.rayleigh_beta_s, rel=1e-12)
    ran = off_twins.arms[2]
    assert dataclasses.replace(arm, calibrate_f1_hz=ran.calibrate_f1_hz,
                               geometry=ran.geometry) == ran
    task = tmp_path / "task.yaml"
    task.write_text(SMALL_TASK.format(arm=DAMPED), encoding="utf-8")
    out = tmp_path / "batch"
    assert sweep_batch_main(["--arm-file", str(path), "--task-file", str(task), "--no-report",
                             "--output-dir", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [t["trial_id"] for t in summary["trials"]] == ["L363D-M1-rz1-z0.1-rc0",
                                                           "L363D-M2-rn2"]
    assert all(t["rms_mps2"] > 0.0 for t in summary["trials"])


@pytest.mark.ros  # the fixtures run graph sweeps (private ROS contexts)
def test_an_arm_file_is_the_base_of_the_identified_arm(off_twins: GraphRun,
                                                       tmp_path: Path) -> None:
    """L363's bags (plant f1 6.85 Hz − 10 %) on the shipped L363 file as the base: the
    written target lies within 0.5 % of the twin's 6.165 Hz, its own material name kept."""
    path = tmp_path / "L363-identified.yaml"
    base = shipped_arm_files()["L363"]
    code, doc = run_json(tmp_path, off_twins.root, "--jobs", "1", "--arm", "L363",
                         "--arm-file", base, "--write-arm", path)
    assert code == EXIT_OK and doc["arm_written"]["base"] == str(base)
    arm = load_arm_file(path)
    assert arm.calibrate_f1_hz == pytest.approx(6.85 * OFF["L363"], rel=0.005)
    assert "epoxy_glass" in path.read_text() and path.read_text().startswith("# Identified arm")
