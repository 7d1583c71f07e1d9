"""The trajectory family through the node graph (issue 11): a JointTrajectory read from a bag,
equal to the L363 Modification-3 design r_z = 1, ζ = 0.1, runs as a graph trial; its RMS is
the batch engine's exactly and the design's within the cell-averaging bound of
mbc_profiles.core.trajectory; the bags alone reproduce the sweep's reductions under its named
reference, and resume keeps the trials and refuses a changed trajectory naming the file.

The output (24 bits), the G-Link (24 bits, no noise) are made fine so that the two moves
differ by cell averaging alone (the bound's premise; test_trajectory_equivalence.py has the
batch figures at the rig's own 12 bits)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from mbc_daq.bag import QosDescription, Rosbag2McapWriter
from mbc_daq.core.analysis import residual_rms
from mbc_daq.core.glink import GLinkConfig
from mbc_daq.core.results import write_json_atomic
from mbc_daq.offline.sweep_analysis import analyze_sweep
from mbc_daq.report.from_bags import summary_from_bags
from mbc_plant.core.plant import PlantModel, simulate
from mbc_plant.core.rig import AnalogOutput, Rig
from mbc_profiles.core.command import command_volts
from mbc_profiles.core.profiles import ProfileDesign, modification_3
from mbc_profiles.core.trajectory import position_samples
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.sweep.batch import run_batch_sweep
from mbc_profiles.sweep.graph import run_graph_sweep
from mbc_profiles.sweep.options import GraphSweepOptions
from mbc_profiles.sweep.output import software_versions
from mbc_profiles.sweep.request import request_from_files
from mbc_profiles.sweep.resume import ResumeMismatchError, load_resume_state
from mbc_profiles.trajectory_io.bag_topic import JOINT_TRAJECTORY_TYPE
from mbc_profiles.trajectory_io.load import TrajectorySource, load_trajectory
from tests.mbc_profiles._trajectory_msgs import joint_trajectory_message

pytestmark = [pytest.mark.ros, pytest.mark.slow]

THETA_M = math.radians(60.0)
T_M = 1.0
T_R = 0.5
M3_ID = "L363-M3-rz1-z0.1"
DESIGN = modification_3(theta_m_rad=THETA_M, t_m_s=T_M, f1_hz=6.839, r_z=1.0, zeta=0.1)
FINE = SweepSettings(t_r_s=T_R, rig=Rig(output=AnalogOutput(bits=24)),
                     glink=GLinkConfig(noise_rms_mg=0.0, bits=24))


def _joint_trajectory_bag(path: Path) -> Path:
    """The design as four JointTrajectory waypoints with velocities at its breakpoints: the
    cubic Hermite through them is the design's θ(t) exactly (a piecewise quadratic)."""
    tb = np.array([0.0, DESIGN.t_a_s, DESIGN.t_a_s + DESIGN.t_c_s, T_M])
    velocities = np.array([0.0, DESIGN.omega_max_radps, DESIGN.omega_max_radps, 0.0])
    msg = joint_trajectory_message(tb, 0.25 + DESIGN.theta_rad(tb), velocities)
    with Rosbag2McapWriter(path, fsync=False) as writer:
        writer.add_topic("/traj", JOINT_TRAJECTORY_TYPE, qos=QosDescription(depth=1))
        writer.write("/traj", serialize_message(msg), log_time_ns=0)
    return path


def _bound(design: ProfileDesign, rms_design: float, plant: PlantModel) -> float:
    """π f1 h RMS_design + Σ_j |Δα_j| h² / 8 · P (mbc_profiles.core.trajectory), P the
    residual RMS per rad of a one-cell joint-angle pulse at t_m − h over this t_r."""
    h = 1.0 / FINE.rig.control_rate_hz
    n = round((T_M + T_R) / h) + 1
    area_rad = 1e-5
    omega = np.zeros(n)
    omega[round(T_M / h) - 1] = area_rad / h
    out = simulate(plant, command_volts(omega, rig=FINE.rig))
    pulse = residual_rms(np.arange(n) * h, out.sensor_specific_force_mps2[:, 0], t_m_s=T_M,
                         sample_rate_hz=FINE.rig.control_rate_hz, t_r_s=T_R).rms_mps2 / area_rad
    kinks = 2.0 * design.peak_abs_alpha_radps2  # t_a and t_a + t_c, both off the tick grid
    f1 = float(plant.modes.frequencies_hz[0])
    return math.pi * f1 * h * rms_design + kinks * h**2 / 8.0 * pulse


def test_a_joint_trajectory_equal_to_an_m3_design_runs_through_the_graph(tmp_path: Path) -> None:
    bag = _joint_trajectory_bag(tmp_path / "traj_bag")
    samples = load_trajectory(TrajectorySource(path=bag))
    request = request_from_files(arms=["L363"], families=["M3", "trajectory"],
                                 grid_overrides={"m3_r_z": (1.0,), "m3_zeta": (0.1,)},
                                 base=FINE, t_r_s=T_R, reference=[M3_ID], trajectory=samples)
    traj_id = request.trials()[-1].trial_id
    assert [t.trial_id for t in request.trials()] == [M3_ID, traj_id]
    out = tmp_path / "sweep"
    graph = run_graph_sweep(request, GraphSweepOptions(trial_timeout_s=20.0),
                            sweep_id="graph-traj", output_dir=out)
    batch = run_batch_sweep(request, sweep_id="graph-traj")
    g = {t.trial_id: t for t in graph.trials}
    b = {t.trial_id: t for t in batch.trials}
    for trial_id in (M3_ID, traj_id):  # graph = batch engine, bit for bit
        assert g[trial_id].status == "ok" and g[trial_id].rms_mps2 == b[trial_id].rms_mps2
        assert g[trial_id].reduction_pct == b[trial_id].reduction_pct
    assert g[M3_ID].is_reference and g[traj_id].reduction_pct is not None
    rms_traj, rms_design = g[traj_id].rms_mps2, g[M3_ID].rms_mps2
    assert rms_traj is not None and rms_design is not None
    plant = request.settings.build_plant(request.arm("L363"))
    assert 0.0 < abs(rms_traj - rms_design) <= _bound(DESIGN, rms_design, plant)

    # the bags alone: the named reference travelled with them, so the same reductions
    analysis = analyze_sweep(out)
    rows = {r.trial_id: r for r in analysis.report.rows}
    assert {i: (rows[i].rms_mps2, rows[i].reduction_pct, rows[i].is_reference)
            for i in rows} == {i: (g[i].rms_mps2, g[i].reduction_pct, g[i].is_reference)
                               for i in (M3_ID, traj_id)}
    from_bags, _ = summary_from_bags(analysis, sweep_dir=out)
    assert [(t.trial_id, t.family, t.t_a_s) for t in from_bags.trials] == [
        (M3_ID, "M3", DESIGN.t_a_s), (traj_id, "trajectory", None)]

    # resume: the bags' descriptors rebuild the same trials; a changed file is named
    write_json_atomic(out / "summary.json", graph.to_json())
    state = load_resume_state(out, request, software=software_versions())
    assert state is not None and set(state.kept) == {M3_ID, traj_id} and not state.redo
    moved = position_samples(samples.t_s, [v[0] for v in samples.values],  # cruise 1e-4 faster
                             velocities=[v[1] * 1.0001 for v in samples.values],
                             source=str(bag))
    changed = dataclasses.replace(request, trajectory=moved)
    with pytest.raises(ResumeMismatchError, match=f"trajectory {bag} changed: its samples'"):
        load_resume_state(out, changed, software=software_versions())


def test_the_sweep_node_reads_the_trajectory_parameters(graph_domain_id: int,
                                                        tmp_path: Path) -> None:
    from rclpy.parameter import Parameter

    from mbc_plant.ros_params import ParameterOverrideError
    from mbc_profiles.sweep_graph import SweepNode
    from tests.ros_harness import ros_test_graph

    bag = _joint_trajectory_bag(tmp_path / "traj_bag")
    truncated = tmp_path / "truncated.csv"
    t = np.arange(801) / 1000.0
    truncated.write_text("t_s,theta_rad\n" + "".join(
        f"{a!r},{b!r}\n" for a, b in zip(t.tolist(), DESIGN.theta_rad(t).tolist(),
                                         strict=True)))

    def node(**values: object) -> SweepNode:
        return SweepNode(context=graph.context, parameter_overrides=[
            Parameter("arms", value=["L363"]), Parameter("families", value=["trajectory"]),
            *(Parameter(k, value=v) for k, v in values.items())])

    with ros_test_graph(domain_id=graph_domain_id) as graph:
        request = node(trajectory=str(bag), trajectory_topic="/traj").options.request
        assert request.trajectory == load_trajectory(TrajectorySource(path=bag, topic="/traj"))
        assert [t.family for t in request.trials()] == ["M1", "M1", "trajectory"]
        with pytest.raises(ParameterOverrideError, match=f"{truncated} does not end at rest"):
            node(trajectory=str(truncated))
        with pytest.raises(ParameterOverrideError, match="give -p trajectory:=FILE"):
            node(trajectory_topic="/traj")
        with pytest.raises(ParameterOverrideError, match="families names trajectory but no "
                                                         "trajectory is given"):
            node()
