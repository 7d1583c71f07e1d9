"""`ros2 run mbc_daq identify` (mbc_daq.identify, mbc_daq.offline.bag_identify) on bags the
graph really writes.

Two short graph sweeps, once per session: twins whose plant f1 is off (L363 at 6.85 Hz − 10 %,
L500 at its 4.2 Hz + 7 %, through SweepSettings.plant_f1_hz), and L363 at its own plant with
10 × the G-Link's noise. The truth is each plant's coupled mode-1 pole
(mbc_plant.core.plant.coupled_mode_1, the eigenvalue of its one-tick map), which the
estimators never see. Doubled damping (an ArmGeometry with twice the Rayleigh α and β) cannot
be given to a graph sweep yet (arm files, issue #11): its trials run through the batch engine
(the same G-Link samples the graph records, tests/graph/test_graph_vs_batch.py) and are written
into bags with the graph's descriptor codec (tests/mbc_daq/_offline.py), then identified by the
same command; test_modal_id checks the same plant at the core level.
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
from mbc_plant.arm_files import paper_arm
from mbc_plant.core.plant import PlantModel, coupled_mode_1
from mbc_profiles.core.doe import DoeGrid
from mbc_profiles.core.trial import SweepSettings, run_trial
from mbc_profiles.paper_design import arm_trials
from mbc_profiles.sweep.request import SweepRequest
from tests.mbc_daq._offline import EPOCH_NS, Signal, descriptor, write_bag
from tests.paper import arm_case

OFF = {"L363": 0.90, "L500": 1.07}
"""Plant f1 of each arm's twin relative to the arm's calibrated 6.85 / 4.2 Hz."""
GRIDS = {  # two trials per arm: a reference-like ring (≈ 20 m/s²) and a small one (≈ 1 m/s²)
    "L363": DoeGrid(m1_r_z=(1.0,), m1_zeta=(0.1,), m1_r_c=(0.0,), m2_r_n=(3.0,),
                    m3_r_z=(2.0,), m3_zeta=(0.3,)),
    "L500": DoeGrid(m1_r_z=(1.0,), m1_zeta=(0.1,), m1_r_c=(0.0,), m2_r_n=(3.0,),
                    m3_r_z=(2.0,), m3_zeta=(0.3,)),
}
NOISY_MG = 15.0
"""10 × the G-Link's default 1.5 mg."""


@dataclass(frozen=True)
class GraphRun:
    root: Path
    settings: SweepSettings
    arms: tuple[str, ...]


def _run(out: Path, *, arms: tuple[str, ...], settings: SweepSettings) -> GraphRun:
    from mbc_profiles.sweep.graph import run_graph_sweep
    from mbc_profiles.sweep.options import GraphSweepOptions

    request = SweepRequest(arms=arms, families=("M1", "M3"),
                           grids=tuple((a, GRIDS[a]) for a in arms), settings=settings)
    summary = run_graph_sweep(request, GraphSweepOptions(trial_timeout_s=30.0),
                              sweep_id="identify-test", output_dir=out)
    assert all(r.status == "ok" for r in summary.trials), summary.trials
    return GraphRun(root=out, settings=settings, arms=arms)


@pytest.fixture(scope="session")
def off_twins(tmp_path_factory: pytest.TempPathFactory) -> GraphRun:
    settings = SweepSettings(plant_f1_hz=tuple((a, arm_case(a).plant_f1_hz * k)
                                               for a, k in OFF.items()))
    return _run(tmp_path_factory.mktemp("identify-off"), arms=("L363", "L500"),
                settings=settings)


@pytest.fixture(scope="session")
def noisy_twin(tmp_path_factory: pytest.TempPathFactory) -> GraphRun:
    settings = SweepSettings(glink=dataclasses.replace(GLinkConfig(), noise_rms_mg=NOISY_MG))
    return _run(tmp_path_factory.mktemp("identify-noisy"), arms=("L363",), settings=settings)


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
    assert sorted(by_arm) == sorted(run.arms)
    for arm in run.arms:
        f_true, zeta_true = coupled_mode_1(run.settings.build_plant(paper_arm(arm)))
        entry = by_arm[arm]
        assert entry["plant_f1_hz"] == [run.settings.plant_target_hz(paper_arm(arm))]
        assert entry["design_f1_hz"] == [arm_case(arm).design_f1_hz]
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
    """−10 % (L363) and +7 % (L500): within 0.5 % (f1) and 15 % (ζ), truth inside every
    combined interval; a figure is drawn; one process and two give the same document."""
    figure = tmp_path / "id.png"
    code, doc = run_json(tmp_path, off_twins.root, "--jobs", "2", "--figure", figure)
    assert code == EXIT_OK
    assert doc["version"] == 1 and doc["tool"] == "mbc_daq.identify" and not doc["problems"]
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
    assert "4 bags, 4 identified, 0 with problems" in out
    for trial in ("L363-M1-rz1-z0.1-rc0", "L363-M3-rz2-z0.3", "L500-M1-rz1-z0.1-rc0"):
        assert f"  {trial} " in out
    assert out.count("mode 1 time-fit: f = ") == 2 and out.count("mode 1      psd: f = ") == 2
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


def test_doubled_damping_is_identified(tmp_path: Path) -> None:
    """Twice the arm's Rayleigh α and β (ζ1 0.0187 → ≈ 0.037): within 0.5 % / 15 %, the
    plant's coupled pole inside both combined intervals."""
    settings = SweepSettings()
    geometry = arm_case("L363").geometry
    damped = dataclasses.replace(geometry, rayleigh_alpha_per_s=2 * geometry.rayleigh_alpha_per_s,
                                 rayleigh_beta_s=2 * geometry.rayleigh_beta_s)
    plant = PlantModel.build(damped, rig=settings.rig,
                             calibrate_f1_hz=settings.plant_target_hz(paper_arm("L363")),
                             n_modes=settings.n_modes, n_elements=settings.n_elements)
    f_true, zeta_true = coupled_mode_1(plant)
    trials = {t.trial_id: t for t in arm_trials("L363")}
    for index, tid in enumerate(("L363-M1-rz1-z0.1-rc0", "L363-M3-rz2-z0.3")):
        run = run_trial(trials[tid], plant=plant, settings=settings)
        assert run.samples is not None
        write_bag(tmp_path / "sweep" / tid, Signal(t_s=run.samples.t_true_s,
                                                    accel=run.samples.accel_mps2),
                  desc=descriptor(tid, index=index), where="both")
    code, doc = run_json(tmp_path, tmp_path / "sweep", "--jobs", "1")
    assert code == EXIT_OK
    (arm,) = doc["arms"]
    for c in (c for c in arm["combined"] if c["mode"] == 1):
        assert c["f_hz"]["value"] == pytest.approx(f_true, rel=0.005), c
        assert c["zeta"]["value"] == pytest.approx(zeta_true, rel=0.15), c
        assert _inside(f_true, c["f_hz"]["ci"]) and _inside(zeta_true, c["zeta"]["ci"]), c
    assert zeta_true > 1.8 * coupled_mode_1(settings.build_plant(paper_arm("L363")))[1]
