"""The graph engine: every trial of a request through the ROS 2 node graph, one bag per trial.

:func:`run_graph_sweep` plans the sweep (a :class:`~mbc_profiles.sweep.book.SweepBook` with
the kept records of a resumed sweep) and runs its trials where the options say
(mbc_profiles.sweep.options): one after the other on one graph in this process
(mbc_profiles.sweep.inprocess; or only the server here with ``external_nodes``), in
``jobs`` local worker processes (mbc_profiles.sweep.pool), or on the workers of a Dask
cluster (mbc_profiles.sweep.cluster), both through mbc_profiles.sweep.dispatch. However they
run, the server drives each trial in simulated lock-step (docs/ARCHITECTURE.md), so the
records and bags are bit-identical to the batch engine and between runs.

Infeasible trials are recorded without running; a trial that fails (timeout, a node's error,
a dead worker) is recorded failed with the reason, and the sweep goes on
(``on_failure="continue"``) or ends cleanly with the rest listed as missing
(``on_failure="stop"``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from mbc_daq.core.results import SweepSummary
from mbc_plant.core.plant import PlantModel
from mbc_profiles.core.doe import Trial
from mbc_profiles.sweep.book import SweepBook, clear_bag_dir
from mbc_profiles.sweep.dispatch import run_on_pool
from mbc_profiles.sweep.graph_spec import GraphSpec
from mbc_profiles.sweep.inprocess import run_in_process
from mbc_profiles.sweep.options import GraphSweepOptions
from mbc_profiles.sweep.plan import (
    ON_FAILURE_STOP,
    PlannedTrial,
    ProgressCallback,
    plan_trial,
)
from mbc_profiles.sweep.pool import QUEUE_AHEAD, LocalTrialPool
from mbc_profiles.sweep.request import SweepRequest
from mbc_profiles.sweep.resume import ResumeState
from mbc_profiles.sweep.runner import GraphRunner

DEFAULT_OPTIONS = GraphSweepOptions()


def run_graph_sweep(request: SweepRequest, options: GraphSweepOptions = DEFAULT_OPTIONS, *,
                    sweep_id: str, output_dir: Path,
                    progress: ProgressCallback | None = None,
                    context: Context | None = None, extra_nodes: Sequence[Node] = (),
                    node_parameters: dict[str, Sequence[Parameter]] | None = None,
                    resume: ResumeState | None = None,
                    checkpoint: Callable[[SweepSummary], None] | None = None) -> SweepSummary:
    """Run every trial through the graph as ``options`` say; bags under output_dir/<trial_id>/.

    ``context`` reuses an initialised rclpy Context (then ``options.observe_domain`` is
    ignored); without one the composed graph is private, or public on ``observe_domain``
    (GraphRunner). ``extra_nodes`` are spun with the graph (e.g. the sweep node, for its
    parameter services); ``node_parameters`` gives parameter overrides of the plant/glink/
    analyzer nodes (in this process and in every worker). If the context shuts down (Ctrl-C)
    the sweep stops: the summary lists the trials not run in ``missing_trials`` (complete =
    False). ``summary.extra`` holds the wall time, the simulated time (Σ t_m + t_r of the
    trials run), the ticks run and the wall µs per tick.

    ``resume`` (from :func:`mbc_profiles.sweep.resume.load_resume_state`) keeps its verified
    records in place and runs only the other trials; a stale bag directory of a trial to run
    is removed first if it holds only bag files. ``checkpoint`` is called with the summary so
    far (``complete`` False, the rest in ``missing_trials``) after every trial, so that a
    SIGKILL loses at most the trials in progress. A trial in progress when the context shuts
    down is not recorded and its unfinished bag is removed.

    ``options.on_failure`` is ``"continue"`` (a failed trial is recorded and the sweep goes
    on) or ``"stop"``: the first failed trial is recorded and no further trial starts, the
    trials not run listed in ``missing_trials`` and ``summary.extra["stopped_on_failure"]``
    naming it. With ``jobs`` > 1 or a ``cluster``, the records and bags are the same as with
    ``jobs`` = 1 and summary.json lists them in design order.
    """
    settings = request.settings
    plants: dict[str, PlantModel] = {key: settings.build_plant(request.arm(key))
                                     for key in request.arms}
    kept = dict(resume.kept) if resume is not None else {}
    book = SweepBook(request, sweep_id=sweep_id, plants=plants, kept=kept)
    rules = request.reference_rules()
    start = time.monotonic()

    def prepare(index: int, trial: Trial) -> PlannedTrial:
        clear_bag_dir(output_dir / trial.trial_id, output_dir=output_dir)
        return plan_trial(trial, arm=request.arm(trial.arm_key),
                          task=request.task(trial.arm_key), plant=plants[trial.arm_key],
                          settings=settings,
                          sweep_id=sweep_id, trial_index=index, output_dir=output_dir,
                          progress_every=options.progress_every,
                          reference=rules[trial.arm_key])

    spec = GraphSpec.of(options, node_parameters=node_parameters)
    if options.cluster is not None:
        stopped_on = _run_on_cluster(book, options, spec=spec, prepare=prepare,
                                     output_dir=output_dir, progress=progress,
                                     checkpoint=checkpoint, context=context,
                                     extra_nodes=extra_nodes)
    elif options.jobs > 1:
        queue_ahead = 0 if options.on_failure == ON_FAILURE_STOP else QUEUE_AHEAD
        with LocalTrialPool(jobs=options.jobs, spec=spec, queue_ahead=queue_ahead) as pool:
            stopped_on = run_on_pool(book, pool, prepare=prepare, output_dir=output_dir,
                                     progress=progress, checkpoint=checkpoint,
                                     on_failure=options.on_failure, context=context,
                                     extra_nodes=extra_nodes, executor=options.executor)
    else:
        def make_runner() -> GraphRunner:
            return GraphRunner(context=context, domain_id=options.observe_domain,
                               external_nodes=options.external_nodes,
                               extra_nodes=extra_nodes, **spec.runner_arguments())

        stopped_on = run_in_process(book, make_runner=make_runner, prepare=prepare,
                                    output_dir=output_dir, progress=progress,
                                    checkpoint=checkpoint, on_failure=options.on_failure)
    summary = book.summary()
    trials = book.trials
    if progress is not None and trials and not summary.missing_trials:
        progress(len(trials), len(trials), trials[-1])
    wall_s = time.monotonic() - start
    return dataclasses.replace(summary, extra={
        **summary.extra,
        "trials_kept": len(kept),
        "wall_time_s": wall_s,
        "simulated_time_s": book.simulated_s,
        "ticks_run": book.ticks,
        "us_per_tick": wall_s / book.ticks * 1e6 if book.ticks else None,
        "external_nodes": options.external_nodes,
        "real_time": options.real_time,
        "on_failure": options.on_failure,
        "stopped_on_failure": stopped_on,
        "jobs": options.jobs,
        "executor": options.executor,
        **({"cluster": options.cluster} if options.cluster is not None else {}),
    })


def _run_on_cluster(book: SweepBook, options: GraphSweepOptions, *, spec: GraphSpec,
                    prepare: Callable[[int, Trial], PlannedTrial], output_dir: Path,
                    progress: ProgressCallback | None,
                    checkpoint: Callable[[SweepSummary], None] | None,
                    context: Context | None, extra_nodes: Sequence[Node]) -> str | None:
    """The trials on a Dask cluster (mbc_profiles.sweep.cluster)."""
    # imported here: dask.distributed adds 20 MB RSS and 0.5 s to every sweep process that
    # does not use a cluster (129 -> 149 MB, measured; tests/foundation/test_layering.py)
    from mbc_profiles.sweep.cluster import ClusterTrialPool

    assert options.cluster is not None
    with ClusterTrialPool(address=options.cluster, spec=spec, output_dir=output_dir) as pool:
        return run_on_pool(book, pool, prepare=prepare, output_dir=output_dir,
                           progress=progress, checkpoint=checkpoint,
                           on_failure=options.on_failure, context=context,
                           extra_nodes=extra_nodes, executor=options.executor)


__all__ = ["DEFAULT_OPTIONS", "run_graph_sweep"]
