"""`ros2 run mbc_profiles server`: the profile server alone, running one trial (any arm, task
and parameters) against plant, glink and analyzer nodes that run as separate processes.

The node is mbc_profiles.server_node.ProfileServer (standalone: its SERVER_PARAMETERS and
STANDALONE_PARAMETERS); the trial runs through mbc_profiles.sweep.runner like one trial of a
sweep with ``external_nodes``. Exit status: 0 the trial ran, 1 it failed (the reason is
printed), 2 a bad command line or parameter, 130 interrupted (Ctrl-C, SIGTERM).
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Sequence
from pathlib import Path

from mbc_daq.core.results import STATUS_FAILED
from mbc_plant import rig_topics as rt
from mbc_plant.arm_files import load_arm_file, paper_arm
from mbc_plant.cli_args import EXIT_USAGE
from mbc_plant.ros_main import EXIT_INTERRUPTED, Executable, run_main
from mbc_profiles.core.doe import Trial, rebuild_trial
from mbc_profiles.core.families import family_spec, parse_trial_id
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.paper_design import paper_task
from mbc_profiles.server_node import ProfileServer
from mbc_profiles.server_params import (
    SERVER_PARAMETERS,
    STANDALONE_PARAMETERS,
    TRIAL_ID,
    StandaloneJob,
)
from mbc_profiles.sweep.request import SweepRequest, settings_for_arms
from mbc_profiles.sweep.runner import GraphRunner, graph_record
from mbc_profiles.task_files import load_task_file
from mbc_profiles.trajectory_io.load import TrajectorySource, load_trajectory

EXECUTABLE = Executable(
    package="mbc_profiles", name="server", node_name=rt.SERVER, params_file="sweep.yaml",
    parameters=SERVER_PARAMETERS + STANDALONE_PARAMETERS, interrupted_status=EXIT_INTERRUPTED,
    example=(f"{TRIAL_ID.name}:=L500-M2-rn1.5", "output_dir:=bags/manual", "t_r_s:=1.0"),
    about=f"""The profile server (the myRIO's clock) alone: runs the one trial trial_id (any
    parameters of a family, on the task's grid or not; the arm and task of arm_file and
    task_file, default the paper's shipped ones) against `ros2 run mbc_plant plant`, `ros2
    run mbc_daq glink` and `ros2 run mbc_daq analyzer` running separately on the same
    ROS_DOMAIN_ID. It waits for their endpoints, publishes the trial descriptor on
    {rt.TRIAL}, then the speed command tick by tick under flow control, and prints the analyzer's
    residual RMS and the bag written to <output_dir>/<trial_id>/.

    Exit status 0 when the trial ran, 1 when it failed (the reason names the node or topic,
    e.g. a node that never appeared within trial_timeout_s), 2 for a bad command line or
    parameter, 130 when stopped by Ctrl-C or SIGTERM. A whole design is `ros2 run
    mbc_profiles sweep`.""")


def standalone_request(job: StandaloneJob) -> tuple[SweepRequest, Trial]:
    """The one-trial request of the server's parameters: its arm and task (files, or the
    shipped ones of the arm the id names) and the trial the id describes, on the task's grid
    or not. ValueError (a DefinitionError, FamilyError, …) names what is wrong."""
    arm_key, family, params = parse_trial_id(job.trial_id)
    arm = load_arm_file(job.arm_file) if job.arm_file else paper_arm(arm_key)
    task = load_task_file(job.task_file) if job.task_file else paper_task(arm_key)
    if arm.key != arm_key or task.arm != arm_key:
        raise ValueError(f"trial_id {job.trial_id!r} is of arm {arm_key}, but the arm file "
                         f"names {arm.key} and the task file {task.arm}")
    defined = family_spec(family).defined is not None
    if defined != bool(job.trajectory):
        raise ValueError(f"trial_id {job.trial_id!r} is of family {family}, which "
                         + ("is defined by data: give its file, -p trajectory:=FILE" if defined
                            else "is built from its parameters: leave trajectory empty"))
    samples = None if not defined else load_trajectory(TrajectorySource(
        path=Path(job.trajectory), joint=job.trajectory_joint or None,
        topic=job.trajectory_topic or None))
    base = SweepSettings(t_r_s=job.t_r_s,
                         glink=dataclasses.replace(SweepSettings().glink, seed=job.noise_seed))
    request = SweepRequest(arms=(arm.key,), families=(family,) if defined else task.families,
                           arm_models=(arm,), tasks=(task,), trajectory=samples,
                           settings=settings_for_arms((arm,), base=base))
    trial = rebuild_trial(arm_key, family, params, task=request.move_task(arm_key),
                          definition=None if samples is None else samples.to_dict(),
                          control_rate_hz=request.settings.rig.control_rate_hz)
    if defined and job.trial_id not in (trial.trial_id, f"{arm_key}-{family}"):
        raise ValueError(f"trial_id {job.trial_id!r} names another {family} than the file "
                         f"{job.trajectory} (its trial is {trial.trial_id})")
    return request, trial


def run_standalone(server: ProfileServer) -> int:
    """Run the server's one trial (its standalone parameters) and print how it ended."""
    assert server.standalone is not None
    job = server.standalone
    try:
        request, trial = standalone_request(job)
    except ValueError as error:
        print(f"server: {error}", file=sys.stderr)
        return EXIT_USAGE
    settings = request.settings
    arm = request.arm(trial.arm_key)
    with GraphRunner(server=server, external_nodes=True) as runner:
        # Said once the runner (its executor) exists: a SIGTERM from here on ends the wait
        # through the spin loop (before, it could shut the context down under the executor
        # being built: "failed to create guard_condition", in one of two full-suite runs).
        print(f"server: trial {trial.trial_id}: waiting for {', '.join(server.ready_nodes)} "
              f"(ROS domain {server.context.get_domain_id()}, up to "
              f"{server.trial_timeout_s:g} s of silence)", file=sys.stderr, flush=True)
        record = graph_record(trial, arm=arm, task=request.task(trial.arm_key),
                              plant=settings.build_plant(arm), settings=settings,
                              runner=runner, sweep_id="server", trial_index=0,
                              output_dir=Path(job.output_dir),
                              progress_every=server.progress_every,
                              reference=request.reference_rules()[trial.arm_key])
    detail = (f"RMS {record.rms_mps2!r} m/s², bag {record.bag}"
              if record.rms_mps2 is not None else record.reason)
    print(f"{record.trial_id}: {record.status}: {detail}")
    return 1 if record.status == STATUS_FAILED else 0


def main(args: Sequence[str] | None = None) -> int:
    """Run one trial against external nodes (``--help``: EXECUTABLE); args = the whole argv."""
    return run_main(EXECUTABLE, args=args, build=lambda: ProfileServer(standalone=True),
                    run=run_standalone)


if __name__ == "__main__":
    sys.exit(main())
