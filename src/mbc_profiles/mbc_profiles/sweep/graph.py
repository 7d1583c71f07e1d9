"""The graph engine: every trial of a request through the ROS 2 node graph, one bag per trial.

In one process (default) the server, plant, G-Link and analyzer nodes share one Context and one
rclpy EventsExecutor; with ``external_nodes=True`` only the server runs here and the plant,
glink and analyzer nodes are separate processes on the same ROS domain (started by the user or
a test). Either way the server drives each trial in simulated lock-step
(docs/ARCHITECTURE.md), so the results are bit-identical to the batch engine and between runs.

Infeasible trials are recorded without running; a trial that fails (timeout, a node's error)
is recorded failed with the reason, and the sweep goes on (``on_failure="continue"``) or ends
cleanly with the rest listed as missing (``on_failure="stop"``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from mbc_plant import rig_topics as rt
from mbc_plant.core.plant import PlantModel
from mbc_profiles.core.command import trial_tick_count
from mbc_profiles.core.doe import Trial
from mbc_profiles.core.results import (
    STATUS_FAILED,
    SweepSummary,
    TrialRecord,
    profile_params,
    summarise,
)
from mbc_profiles.core.trial import SweepSettings, TrialRun, check_trial
from mbc_profiles.server_node import (
    DEFAULT_TRIAL_TIMEOUT_S,
    ProfileServer,
    TrialJob,
    TrialOutcome,
)
from mbc_profiles.sweep.output import software_versions
from mbc_profiles.sweep.request import SweepRequest
from mbc_profiles.sweep.resume import ResumeState, remove_stale_bag, request_identity
from mbc_profiles.trial_msg import build_descriptor

ProgressCallback = Callable[[int, int, Trial], None]

SPIN_SLICE_S = 0.1

ON_FAILURE_CONTINUE = "continue"
ON_FAILURE_STOP = "stop"
ON_FAILURE_CHOICES = (ON_FAILURE_CONTINUE, ON_FAILURE_STOP)
"""What the sweep does after a failed trial: run the next one, or stop (rest missing)."""

DEFAULT_SETTLE_S = 0.2
"""After a failed trial, wall time to let its messages still in flight drain (and be dropped
by the idle nodes) before the next descriptor."""


class GraphRunner:
    """A Context, an EventsExecutor, the server and (unless external) the three rig nodes."""

    def __init__(self, *, context: Context | None = None, domain_id: int | None = None,
                 external_nodes: bool = False, server: ProfileServer | None = None,
                 server_parameters: Sequence[Parameter] = (),
                 node_parameters: dict[str, Sequence[Parameter]] | None = None,
                 extra_nodes: Sequence[Node] = (), settle_s: float = DEFAULT_SETTLE_S) -> None:
        from rclpy.experimental import EventsExecutor

        self._own_context = context is None and server is None
        if server is not None:
            context = server.context
        if context is None:
            context = Context()
            rclpy.init(args=[], context=context, domain_id=domain_id,
                       signal_handler_options=SignalHandlerOptions.NO)
        self.context = context
        self._settle_s = settle_s
        self._nodes: list[Node] = []
        self._owned: list[Node] = []
        try:
            self.executor = EventsExecutor(context=context)
            if server is None:
                server = ProfileServer(context=context, use_global_arguments=False,
                                       parameter_overrides=list(server_parameters))
                self._owned.append(server)
            self.server = server
            self._nodes.append(server)
            if not external_nodes:
                from mbc_daq.analyzer_node import AnalyzerNode
                from mbc_daq.glink_node import GLinkNode
                from mbc_plant.plant_node import PlantNode

                params = node_parameters or {}
                factories: tuple[tuple[Callable[..., Node], str], ...] = (
                    (PlantNode, rt.PLANT), (GLinkNode, rt.GLINK), (AnalyzerNode, rt.ANALYZER))
                for factory, name in factories:
                    node = factory(context=context, use_global_arguments=False,
                                   parameter_overrides=list(params.get(name, ())))
                    self._owned.append(node)
                    self._nodes.append(node)
            self._nodes.extend(extra_nodes)
            for node in self._nodes:
                self.executor.add_node(node)
        except BaseException:
            self.close()
            raise

    def run_job(self, job: TrialJob) -> TrialOutcome:
        """Run one trial to its outcome (the server's watchdog bounds the wait)."""
        try:
            future = self.server.start_trial(job)
            spin_until_done(self.executor, future, context=self.context)
            outcome = future.result()
            if not isinstance(outcome, TrialOutcome):
                raise RuntimeError(f"trial {job.descriptor.trial_id} ended without an outcome")
        except ExternalShutdownException:
            raise  # Ctrl-C / context shut down: the sweep ends, not just this trial
        except Exception as error:  # a callback raised: fail this trial, keep the sweep
            if not self.context.ok():  # e.g. a publish on the context SIGTERM shut down
                raise ExternalShutdownException() from error
            last = traceback.extract_tb(error.__traceback__)[-1]
            reason = f"{type(error).__name__}: {error} (at {last.filename}:{last.lineno})"
            self.server.abort(reason)
            outcome = TrialOutcome(trial_id=job.descriptor.trial_id, ok=False, reason=reason)
        if not outcome.ok:
            self.spin_for(self._settle_s)
        return outcome

    def spin_for(self, duration_s: float) -> None:
        """Spin for a while (wall clock), e.g. to let messages of a failed trial drain."""
        deadline = time.monotonic() + duration_s
        while (remaining := deadline - time.monotonic()) > 0.0:
            self.executor.spin_once(timeout_sec=remaining)

    def close(self) -> None:
        executor = getattr(self, "executor", None)
        for node in reversed(self._nodes):
            if executor is not None:
                with contextlib.suppress(Exception):  # already removed / shut down
                    executor.remove_node(node)
        for node in reversed(self._owned):
            node.destroy_node()
        self._nodes.clear()
        self._owned.clear()
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if self._own_context:
            self.context.try_shutdown()

    def __enter__(self) -> GraphRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def spin_until_done(executor: Any, future: Future, *, context: Context) -> None:
    """Spin until the future is done, in slices.

    rclpy 7.1's EventsExecutor runs timers only while a spin call has a timeout (a plain
    ``spin()`` or ``spin_until_future_complete(f)`` never fires them), and the server's
    watchdog and pacing are timers: so spin in bounded slices. Raises
    ExternalShutdownException when the context shuts down (Ctrl-C).
    """
    while not future.done():
        if not context.ok():
            raise ExternalShutdownException()
        executor.spin_until_future_complete(future, timeout_sec=SPIN_SLICE_S)


def graph_record(trial: Trial, *, plant: PlantModel, settings: SweepSettings,
                 runner: GraphRunner, sweep_id: str, trial_index: int, output_dir: Path,
                 progress_every: int) -> TrialRecord:
    """One trial through the graph as a results row (same fields as the batch engine's)."""
    rig_check = check_trial(trial, plant=plant, settings=settings)
    base = TrialRecord.from_run(TrialRun(trial=trial, rig_check=rig_check, command=None,
                                         plant=None, samples=None, residual=None))
    if not rig_check.feasible:
        return base
    bag_dir = output_dir / trial.trial_id
    # Absolute for the analyzer (it may run in another process and directory); the record
    # keeps the path as the caller gave it (relative to the sweep's working directory).
    descriptor = build_descriptor(trial, settings=settings, sweep_id=sweep_id,
                                  trial_index=trial_index, bag_dir=bag_dir.absolute(),
                                  progress_every_ticks=progress_every)
    outcome = runner.run_job(TrialJob(trial=trial, rig=settings.rig, t_r_s=settings.t_r_s,
                                      descriptor=descriptor))
    if not outcome.ok:
        return TrialRecord.failed(trial.trial_id, arm=trial.arm_key, family=trial.family.value,
                                  params=profile_params(trial.design.params),
                                  reason=outcome.reason)
    return record_from_result(base, outcome.result, bag=str(bag_dir))


def record_from_result(base: TrialRecord, result: dict[str, str], *, bag: str) -> TrialRecord:
    """Fill a record's measured fields from the analyzer's /mbc/trial_result values."""
    def number(key: str) -> float:
        value = float(result[key])
        if not math.isfinite(value):
            raise ValueError(f"trial_result {key} = {result[key]!r} is not finite")
        return value

    return dataclasses.replace(
        base, rms_mps2=number("rms_mps2"), saturation_count=int(result["saturation_count"]),
        torque_saturated_ticks=int(result["torque_saturated_ticks"]),
        peak_motor_torque_nm=number("peak_motor_torque_nm"),
        peak_gearbox_torque_nm=number("peak_gearbox_torque_nm"),
        n_samples=int(result["n_samples"]), bag=bag)


def graph_parameters(*, window: int, progress_every: int, trial_timeout_s: float,
                     real_time: bool) -> list[Parameter]:
    return [Parameter("window", value=int(window)),
            Parameter("progress_every", value=int(progress_every)),
            Parameter("trial_timeout_s", value=float(trial_timeout_s)),
            Parameter("real_time", value=bool(real_time))]


def run_graph_sweep(request: SweepRequest, *, sweep_id: str, output_dir: Path,
                    progress: ProgressCallback | None = None, external_nodes: bool = False,
                    trial_timeout_s: float = DEFAULT_TRIAL_TIMEOUT_S,
                    domain_id: int | None = None, real_time: bool = False,
                    window: int = rt.DEFAULT_WINDOW_TICKS,
                    progress_every: int = rt.DEFAULT_PROGRESS_EVERY_TICKS,
                    context: Context | None = None, extra_nodes: Sequence[Node] = (),
                    node_parameters: dict[str, Sequence[Parameter]] | None = None,
                    resume: ResumeState | None = None,
                    checkpoint: Callable[[SweepSummary], None] | None = None,
                    on_failure: str = ON_FAILURE_CONTINUE) -> SweepSummary:
    """Run every trial through the graph; bags under output_dir/<trial_id>/.

    ``context`` reuses an initialised rclpy Context (then ``domain_id`` is ignored);
    ``extra_nodes`` are spun with the graph (e.g. the sweep node, for its parameter services);
    ``node_parameters`` gives parameter overrides of the in-process plant/glink/analyzer nodes.
    If the context shuts down (Ctrl-C) the sweep stops: the summary lists the trials not run
    in ``missing_trials`` (complete = False). ``summary.extra`` holds the wall time, the
    simulated time (Σ t_m + t_r of the trials run), the ticks run and the wall µs per tick.

    ``resume`` (from :func:`mbc_profiles.sweep.resume.load_resume_state`) keeps its verified
    records in place and runs only the other trials; a stale bag directory of a trial to run
    is removed first if it holds only bag files. ``checkpoint`` is called with the summary so
    far (``complete`` False, the rest in ``missing_trials``) after every trial, so that a
    SIGKILL loses at most the trial in progress. The trial in progress when the context shuts
    down is not recorded and its unfinished bag is removed.

    ``on_failure`` is ``"continue"`` (a failed trial is recorded and the sweep goes on) or
    ``"stop"``: the first failed trial is recorded and the sweep ends there, the trials not
    run listed in ``missing_trials`` and ``summary.extra["stopped_on_failure"]`` naming it.
    """
    if on_failure not in ON_FAILURE_CHOICES:
        raise ValueError(f"on_failure = {on_failure!r} is not allowed; allowed: "
                         + ", ".join(ON_FAILURE_CHOICES))
    settings = request.settings
    trials = request.trials()
    plants: dict[str, PlantModel] = {key: settings.build_plant(key) for key in request.arms}
    records: list[TrialRecord] = []
    start = time.monotonic()
    ticks = 0
    simulated_s = 0.0
    interrupted_at: int | None = None
    kept = dict(resume.kept) if resume is not None else {}
    interrupted_bag: Path | None = None
    stopped_on: str | None = None

    def summary_after(done: int) -> SweepSummary:
        """The records of trials[:done] plus the kept ones after; the rest missing."""
        later = trials[done:]
        rows = [*records, *(kept[t.trial_id] for t in later if t.trial_id in kept)]
        summary = summarise(rows, settings=settings, plants=plants,
                            design_f1_hz={a: request.design_f1(a) for a in request.arms},
                            sweep_id=sweep_id, engine="graph", software=software_versions(),
                            missing_trials=[t.trial_id for t in later
                                            if t.trial_id not in kept])
        return dataclasses.replace(summary, extra={"request": request_identity(request)})

    with GraphRunner(context=context, domain_id=domain_id, external_nodes=external_nodes,
                     server_parameters=graph_parameters(
                         window=window, progress_every=progress_every,
                         trial_timeout_s=trial_timeout_s, real_time=real_time),
                     node_parameters=node_parameters, extra_nodes=extra_nodes) as runner:
        for i, trial in enumerate(trials):
            if progress is not None:
                progress(i, len(trials), trial)
            if trial.trial_id in kept:
                records.append(kept[trial.trial_id])
                continue
            bag_dir = output_dir / trial.trial_id
            interrupted_bag = None
            try:
                if not runner.context.ok():
                    raise ExternalShutdownException()
                if not remove_stale_bag(bag_dir, output_dir=output_dir):
                    raise FileExistsError(
                        f"{bag_dir} exists and holds files other than a bag; move them away "
                        "and re-run the sweep to redo this trial")
                interrupted_bag = bag_dir
                record = graph_record(trial, plant=plants[trial.arm_key], settings=settings,
                                      runner=runner, sweep_id=sweep_id, trial_index=i,
                                      output_dir=output_dir, progress_every=progress_every)
                if not runner.context.ok():  # shut down during the trial: not a result
                    raise ExternalShutdownException()
                interrupted_bag = None
            except (ExternalShutdownException, KeyboardInterrupt):
                interrupted_at = i
                break
            except Exception as error:  # one trial's failure must not end the sweep
                if not runner.context.ok():  # the error is the shutdown's: not a result
                    interrupted_at = i
                    break
                last = traceback.extract_tb(error.__traceback__)[-1]
                record = TrialRecord.failed(
                    trial.trial_id, arm=trial.arm_key, family=trial.family.value,
                    params=profile_params(trial.design.params),
                    reason=f"{type(error).__name__}: {error} (at {last.filename}:{last.lineno})")
            if record.status != STATUS_FAILED and record.bag is not None:
                ticks += trial_tick_count(t_m_s=trial.design.t_m_s, t_r_s=settings.t_r_s,
                                          control_rate_hz=settings.rig.control_rate_hz)
                simulated_s += trial.design.t_m_s + settings.t_r_s
            records.append(record)
            if record.status == STATUS_FAILED and on_failure == ON_FAILURE_STOP:
                stopped_on = trial.trial_id
                interrupted_at = i + 1  # this trial is recorded; the rest are missing
                interrupted_bag = None
                break
            if checkpoint is not None and i + 1 < len(trials):
                checkpoint(summary_after(i + 1))
    summary = summary_after(len(trials) if interrupted_at is None else interrupted_at)
    if interrupted_at is not None and interrupted_bag is not None:
        # the trial in progress is not a result: never leave its (half) bag behind
        remove_stale_bag(interrupted_bag, output_dir=output_dir)
    if progress is not None and trials and not summary.missing_trials:
        progress(len(trials), len(trials), trials[-1])
    wall_s = time.monotonic() - start
    return dataclasses.replace(summary, extra={
        **summary.extra,
        "trials_kept": len(kept),
        "wall_time_s": wall_s,
        "simulated_time_s": simulated_s,
        "ticks_run": ticks,
        "us_per_tick": wall_s / ticks * 1e6 if ticks else None,
        "external_nodes": external_nodes,
        "real_time": real_time,
        "on_failure": on_failure,
        "stopped_on_failure": stopped_on,
    })


def run_server_main(args: Sequence[str] | None) -> int:
    """`ros2 run mbc_profiles server`: one paper trial (-p trial_id:=...) against external
    plant, glink and analyzer nodes; prints the result, exit 0 ok / 1 failed / 2 bad input."""
    from mbc_plant.ros_params import ParameterOverrideError
    from mbc_profiles.core.doe import paper_doe

    rclpy.init(args=list(args) if args is not None else None)
    server: ProfileServer | None = None
    try:
        try:
            server = ProfileServer(standalone=True)
        except ParameterOverrideError as err:
            print(f"server: {err}", file=sys.stderr)
            return 2
        assert server.standalone is not None
        job = server.standalone
        base = SweepSettings()
        settings = SweepSettings(t_r_s=job.t_r_s,
                                 glink=dataclasses.replace(base.glink, seed=job.noise_seed))
        trial = next((t for t in paper_doe() if t.trial_id == job.trial_id), None)
        if trial is None:
            print(f"server: trial_id {job.trial_id!r} is not in the paper's design "
                  "(e.g. L363-M1-rz1-z0.1-rc0, L500-M2-rn1.5)", file=sys.stderr)
            return 2
        with GraphRunner(server=server, external_nodes=True) as runner:
            record = graph_record(trial, plant=settings.build_plant(trial.arm_key),
                                  settings=settings, runner=runner, sweep_id="server",
                                  trial_index=0, output_dir=Path(job.output_dir),
                                  progress_every=server.progress_every)
        detail = (f"RMS {record.rms_mps2!r} m/s², bag {record.bag}"
                  if record.rms_mps2 is not None else record.reason)
        print(f"{record.trial_id}: {record.status}: {detail}")
        return 1 if record.status == STATUS_FAILED else 0
    except KeyboardInterrupt:
        return 130
    finally:
        if server is not None:
            server.destroy_node()
        rclpy.try_shutdown()


__all__ = ["ON_FAILURE_CHOICES", "GraphRunner", "graph_record", "record_from_result",
           "run_graph_sweep"]
