"""The report rebuilt from bags alone: identical tables, and the figures' streams from the bags.

A small sweep is run in batch (the numeric cores the graph runs) and each feasible trial is
written into a rosbag2/MCAP bag with the graph's topics, the way the analyzer records them
(/glink/imu, /mbc/speed_command, /mbc/reference, /mbc/joint_states, /mbc/trial). The live
report is rendered from summary.json; the offline one from the bags (analyze_sweep +
render_report_from_analysis). Their Markdown and CSV tables must be byte-identical.
"""

from __future__ import annotations

import csv
import io
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import Vector3Stamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu, JointState

from mbc_daq.bag import QosDescription, Rosbag2McapWriter
from mbc_daq.core.results import SweepSummary
from mbc_daq.offline.sweep_analysis import SweepAnalysis, analyze_sweep
from mbc_daq.offline.topics import TRIAL_TYPE
from mbc_daq.report import (
    ReportFiles,
    history_from_bag,
    render_report,
    render_report_from_analysis,
    render_report_from_bags,
)
from mbc_plant import rig_topics as rt
from mbc_plant.arm_files import paper_arm
from mbc_plant.sim_time import seconds_to_ns, split_ns
from mbc_plant.trial_descriptor import descriptor_to_status
from mbc_profiles.core.doe import DoeGrid
from mbc_profiles.core.records import record_from_run, summarise
from mbc_profiles.core.trial import SweepSettings, TrialRun, run_trial
from mbc_profiles.paper_design import paper_task
from mbc_profiles.sweep.report import BatchHistories
from mbc_profiles.sweep.request import SweepRequest
from mbc_profiles.trial_msg import build_descriptor

pytestmark = pytest.mark.slow

NS = 1_000_000_000
QOS = QosDescription(depth=1000)
INFEASIBLE = "L363-M3-rz3-z0.9"
DROPPED = "L363-M2-rn1"


def small_request() -> SweepRequest:
    """Both reference candidates, one M2, one feasible and one infeasible M3 (4 bags)."""
    grid = DoeGrid(m1_r_z=(1.0,), m1_zeta=(0.1,), m1_r_c=(0.0, 2.0), m2_r_n=(1.0,),
                   m3_r_z=(2.0, 3.0), m3_zeta=(0.9,))
    return SweepRequest(arms=("L363",), grids=(("L363", grid),),
                        settings=SweepSettings(t_r_s=1.0))


def stamped(t_s: float) -> tuple[int, int]:
    return split_ns(seconds_to_ns(float(t_s)))


def write_trial_bag(bag_dir: Path, run: TrialRun, *, index: int, settings: SweepSettings,
                    sweep_id: str) -> None:
    """The trial's streams as the analyzer records them (log time = the sample's stamp)."""
    assert run.command is not None and run.plant is not None and run.samples is not None
    # The graph's descriptor through the graph's codec, as the server publishes it.
    desc = build_descriptor(run.trial, arm=paper_arm(run.trial.arm_key),
                            task=paper_task(run.trial.arm_key), settings=settings,
                            sweep_id=sweep_id, trial_index=index,
                            bag_dir=bag_dir.absolute(), progress_every_ticks=50)
    cmd, plant, samples = run.command, run.plant, run.samples
    with Rosbag2McapWriter(bag_dir, fsync=False) as bag:
        bag.add_topic(rt.TRIAL, TRIAL_TYPE, qos=QosDescription(depth=1))
        for spec in (rt.SPEED_COMMAND, rt.REFERENCE, rt.JOINT_STATES, rt.GLINK_IMU):
            bag.add_topic(spec, rt.topic_spec(spec).type_name, qos=QOS)
        bag.write(rt.TRIAL, serialize_message(descriptor_to_status(desc)), 0)
        for k in range(len(cmd)):
            sec, nsec = stamped(cmd.t_s[k])
            log = sec * NS + nsec
            v = Vector3Stamped()
            v.header.stamp.sec, v.header.stamp.nanosec = sec, nsec
            v.header.frame_id = rt.COMMAND_FRAME
            v.vector.x, v.vector.y, v.vector.z = (float(cmd.volts_v[k]),
                                                  float(cmd.dac_code[k]), float(cmd.tick[k]))
            bag.write(rt.SPEED_COMMAND, serialize_message(v), log)
            ref = JointState()
            ref.header.stamp = v.header.stamp
            ref.name = [rt.JOINT_NAME]
            ref.position, ref.velocity = [float(cmd.theta_rad[k])], [float(cmd.omega_radps[k])]
            bag.write(rt.REFERENCE, serialize_message(ref), log)
            js = JointState()
            js.header.stamp = v.header.stamp
            js.name = [rt.JOINT_NAME]
            js.position = [float(plant.joint_angle_rad[k])]
            js.velocity = [float(plant.joint_speed_radps[k])]
            js.effort = [float(plant.gearbox_torque_nm[k])]
            bag.write(rt.JOINT_STATES, serialize_message(js), log)
        for j in range(len(samples)):
            sec, nsec = stamped(samples.t_true_s[j])
            imu = Imu()
            imu.header.stamp.sec, imu.header.stamp.nanosec = sec, nsec
            imu.header.frame_id = rt.GLINK_FRAME
            imu.orientation_covariance[0] = -1.0
            a = samples.accel_mps2[j]
            imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z = (
                float(a[0]), float(a[1]), float(a[2]))
            bag.write(rt.GLINK_IMU, serialize_message(imu), sec * NS + nsec)


@dataclass(frozen=True)
class RecordedSweep:
    request: SweepRequest
    sweep_dir: Path
    summary: SweepSummary
    live: ReportFiles
    analysis: SweepAnalysis


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> RecordedSweep:
    request = small_request()
    settings = request.settings
    sweep_dir = tmp_path_factory.mktemp("graph-like") / "sweep"
    plant = settings.build_plant(paper_arm("L363"))
    records = []
    for i, trial in enumerate(request.trials()):
        run = run_trial(trial, plant=plant, settings=settings)
        bag = None
        if run.feasible:
            bag = trial.trial_id
            write_trial_bag(sweep_dir / bag, run, index=i, settings=settings,
                            sweep_id="offline-test")
        records.append(record_from_run(run, length_mm=363, bag=bag))
    summary = summarise(records, settings=settings, plants={"L363": plant},
                        arms={"L363": request.arm("L363")},
                        tasks={"L363": request.move_task("L363")},
                        sweep_id="offline-test", engine="graph",
                        software={"mbc_daq": "0.1.0"})
    (sweep_dir / "summary.json").write_text(summary.to_json())
    live = render_report(sweep_dir, summary)
    return RecordedSweep(request=request, sweep_dir=sweep_dir, summary=summary, live=live,
                         analysis=analyze_sweep(sweep_dir))


def table_files(files: ReportFiles) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in files.tables}


def test_report_from_bags_has_identical_tables(recorded: RecordedSweep, tmp_path: Path
                                               ) -> None:
    assert not recorded.live.warnings  # every history came from a bag
    analysis = recorded.analysis
    assert not analysis.problems and len(analysis.analyses) == 4
    offline = render_report_from_analysis(recorded.sweep_dir, analysis, output_dir=tmp_path)
    live_tables, offline_tables = table_files(recorded.live), table_files(offline)
    assert sorted(live_tables) == sorted(offline_tables)
    assert len(live_tables) == 3 * 2 + 2 + 1  # 3 families, overview, modal table
    for name, content in live_tables.items():
        assert offline_tables[name] == content, f"{name} differs"
    m3 = {r["trial_id"]: r for r in csv.DictReader(io.StringIO(
        (tmp_path / "tables" / "L363-M3.csv").read_text()))}
    assert m3[INFEASIBLE]["status"] == "infeasible" and "t_a" in m3[INFEASIBLE]["reason"]
    # …and the numbers are the sweep's own, not approximately but exactly.
    rms = {t.trial_id: t.rms_mps2 for t in recorded.summary.trials}
    for row in csv.DictReader(io.StringIO((tmp_path / "tables" / "L363-M1.csv").read_text())):
        assert float(row["rms_mps2"]) == rms[row["trial_id"]]
    page = offline.html.read_text(encoding="utf-8")
    assert "report built from <b>bags</b>" in page
    assert "Recomputed from 4 bags" in page


def test_figures_streams_from_a_bag_equal_the_batch_run(recorded: RecordedSweep) -> None:
    batch = BatchHistories(recorded.request)
    trial_id = "L363-M1-rz1-z0.1-rc2"
    from_bag = history_from_bag(recorded.sweep_dir / trial_id)
    again = batch(trial_id)
    assert from_bag.t_m_s == again.t_m_s and from_bag.t_r_s == again.t_r_s
    assert np.array_equal(from_bag.accel_mps2, again.accel_mps2)
    assert np.max(np.abs(from_bag.accel_t_s - again.accel_t_s)) <= 1e-9  # ns stamps
    for name in ("command_v", "reference_speed_radps", "joint_speed_radps"):
        assert np.array_equal(getattr(from_bag, name), getattr(again, name)), name
    assert np.max(np.abs(from_bag.command_t_s - again.command_t_s)) <= 1e-9
    live_rms = recorded.summary.trial(trial_id).rms_mps2
    assert from_bag.residual().rms_mps2 == live_rms == again.residual().rms_mps2


def test_bags_alone_without_summary(recorded: RecordedSweep, tmp_path: Path) -> None:
    files = render_report_from_analysis(recorded.sweep_dir, recorded.analysis,
                                        output_dir=tmp_path, use_summary=False)
    rows = {}
    for family in ("M1", "M2", "M3"):
        text = (tmp_path / "tables" / f"L363-{family}.csv").read_text()
        rows.update({r["trial_id"]: r for r in csv.DictReader(io.StringIO(text))})
    assert INFEASIBLE not in rows  # never run, so no bag: unknown without summary.json
    live = {}
    for family in ("M1", "M2", "M3"):
        text = (recorded.sweep_dir / "tables" / f"L363-{family}.csv").read_text()
        live.update({r["trial_id"]: r for r in csv.DictReader(io.StringIO(text))})
    for trial_id, row in rows.items():
        assert {k: v for k, v in row.items() if k != "bag"} == live[trial_id], trial_id
    page = files.html.read_text(encoding="utf-8")
    assert "No summary.json" in page and "offline-test" in page  # sweep id from descriptors
    assert "60" in page  # θ_m from the descriptors' theta_m_rad


def test_a_missing_bag_becomes_a_failed_row_and_a_warning(recorded: RecordedSweep,
                                                          tmp_path: Path) -> None:
    copy = tmp_path / "sweep"
    shutil.copytree(recorded.sweep_dir, copy)
    for bag in ("L363-M1-rz1-z0.1-rc0", "L363-M3-rz2-z0.9", DROPPED):
        shutil.rmtree(copy / bag)
    files = render_report_from_bags(copy)  # analyze_sweep + the report, as `analyze --report`
    m2 = list(csv.DictReader(io.StringIO((copy / "tables" / "L363-M2.csv").read_text())))
    assert [(r["trial_id"], r["status"]) for r in m2] == [(DROPPED, "failed")]
    assert "no bag of this trial was found" in m2[0]["reason"]
    # The one reference candidate left is the reference now (its RMS from its bag).
    m1 = {r["trial_id"]: r for r in csv.DictReader(io.StringIO(
        (copy / "tables" / "L363-M1.csv").read_text()))}
    survivor = "L363-M1-rz1-z0.1-rc2"
    assert m1[survivor]["is_reference"] == "true"
    assert float(m1[survivor]["rms_mps2"]) == recorded.summary.trial(survivor).rms_mps2
    page = files.html.read_text(encoding="utf-8")
    assert "bag not analysed: no bag of this trial was found" in page


def test_analyze_cli_report_regenerates_identical_tables(recorded: RecordedSweep,
                                                         tmp_path: Path) -> None:
    from mbc_daq.analyze import main as analyze_main

    out, err = io.StringIO(), io.StringIO()
    code = analyze_main([str(recorded.sweep_dir), "--report", "--report-dir", str(tmp_path)],
                        stdout=out, stderr=err)
    assert code == 0, err.getvalue()
    live_tables = table_files(recorded.live)
    for name, content in live_tables.items():
        assert (tmp_path / "tables" / name).read_bytes() == content, f"{name} differs"
    assert (tmp_path / "report.html").is_file()
