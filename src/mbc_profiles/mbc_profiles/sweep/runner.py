"""One composed graph and how a trial runs on it: :class:`GraphRunner`.

A runner owns a Context (unless given one), an rclpy executor, the profile server and, unless
the plant, glink and analyzer are external processes, those three nodes. The in-process sweep
(mbc_profiles.sweep.inprocess), every worker of a pool or a Dask cluster
(mbc_profiles.sweep.worker_graph) and ``ros2 run mbc_profiles server`` run their trials
through one; the server drives each trial in simulated lock-step (docs/ARCHITECTURE.md), so a
trial's outcome and bag do not depend on which runner ran it or what ran there before.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from pathlib import Path

from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from mbc_daq.analyzer_node import AnalyzerNode
from mbc_daq.core.analysis import ReferenceRule
from mbc_daq.core.results import TrialRecord
from mbc_daq.glink_node import GLinkNode
from mbc_plant import rig_topics as rt
from mbc_plant.core.arm_model import ArmModel
from mbc_plant.core.plant import PlantModel
from mbc_plant.plant_node import PlantNode
from mbc_plant.private_graph import init_context
from mbc_plant.spin import SPIN_SLICE_S, spin_for, spin_until_future_done
from mbc_profiles.core.doe import Trial
from mbc_profiles.core.task import TaskDefinition
from mbc_profiles.core.trial import SweepSettings
from mbc_profiles.server_node import ProfileServer
from mbc_profiles.sweep.executors import EXECUTOR_DEFAULT, make_executor
from mbc_profiles.sweep.plan import (
    TrialJob,
    TrialOutcome,
    error_reason,
    plan_trial,
    record_of_outcome,
)

DEFAULT_SETTLE_S = 0.2
"""After a failed trial, wall time to let its messages still in flight drain (and be dropped
by the idle nodes) before the next descriptor."""


class GraphRunner:
    """A Context, an executor, the server and (unless external) the three rig nodes.

    Without ``context`` (or ``server``) the runner initialises its own: **private** (no
    discovery, mbc_plant.private_graph) for a composed graph, unless ``domain_id`` asks for a
    public graph on that domain (observing a sweep from ROS tools); public on ``domain_id``
    (None: ``ROS_DOMAIN_ID``) with ``external_nodes``, which must discover the other processes.
    ``namespace`` is the ROS namespace of the server and rig nodes built here ("" or "/" = the
    default; e.g. "/rig2": every rig topic under /rig2, bags the same).
    """

    def __init__(self, *, context: Context | None = None, domain_id: int | None = None,
                 external_nodes: bool = False, server: ProfileServer | None = None,
                 server_parameters: Sequence[Parameter] = (),
                 node_parameters: dict[str, Sequence[Parameter]] | None = None,
                 extra_nodes: Sequence[Node] = (), settle_s: float = DEFAULT_SETTLE_S,
                 executor: str = EXECUTOR_DEFAULT, namespace: str = "") -> None:
        self._own_context = context is None and server is None
        if server is not None:
            context = server.context
        if context is None:
            # composed and no domain asked for: a private graph (mbc_plant.private_graph)
            context = init_context(private=domain_id is None and not external_nodes,
                                   context=Context(), args=[], domain_id=domain_id,
                                   signal_handler_options=SignalHandlerOptions.NO)
        self.context = context
        self.executor_kind = executor
        self._settle_s = settle_s
        self._nodes: list[Node] = []
        self._owned: list[Node] = []
        try:
            self.executor = make_executor(executor, context)
            if server is None:
                server = ProfileServer(context=context, use_global_arguments=False,
                                       namespace=namespace,
                                       parameter_overrides=list(server_parameters))
                self._owned.append(server)
            self.server = server
            self._nodes.append(server)
            if not external_nodes:
                params = node_parameters or {}
                factories: tuple[tuple[Callable[..., Node], str], ...] = (
                    (PlantNode, rt.PLANT), (GLinkNode, rt.GLINK), (AnalyzerNode, rt.ANALYZER))
                for factory, name in factories:
                    node = factory(context=context, use_global_arguments=False,
                                   namespace=namespace,
                                   parameter_overrides=list(params.get(name, ())))
                    self._owned.append(node)
                    self._nodes.append(node)
            self._nodes.extend(extra_nodes)
            for node in self._nodes:
                self.executor.add_node(node)
        except BaseException:
            self.close()
            raise

    @property
    def owned_nodes(self) -> tuple[Node, ...]:
        """The nodes this runner built (the server unless given, and the rig nodes)."""
        return tuple(self._owned)

    def run_job(self, job: TrialJob) -> TrialOutcome:
        """Run one trial to its outcome (the server's watchdog bounds the wait)."""
        try:
            future = self.server.start_trial(job)
            spin_until_future_done(self.executor, future, context=self.context)
            outcome = future.result()
            if not isinstance(outcome, TrialOutcome):
                raise RuntimeError(f"trial {job.descriptor.trial_id} ended without an outcome")
        except ExternalShutdownException:
            raise  # Ctrl-C / context shut down: the sweep ends, not just this trial
        except Exception as error:  # a callback raised: fail this trial, keep the sweep
            if not self.context.ok():  # e.g. a publish on the context SIGTERM shut down
                raise ExternalShutdownException() from error
            reason = error_reason(error)
            self.server.abort(reason)
            outcome = TrialOutcome(trial_id=job.descriptor.trial_id, ok=False, reason=reason)
        if not outcome.ok:
            self.spin_for(self._settle_s)
        return outcome

    def spin_for(self, duration_s: float) -> None:
        """Spin for a while (wall clock), e.g. to let messages of a failed trial drain."""
        spin_for(self.executor, duration_s, slice_s=SPIN_SLICE_S)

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


def graph_record(trial: Trial, *, arm: ArmModel, task: TaskDefinition | None,
                 plant: PlantModel, settings: SweepSettings,
                 runner: GraphRunner, sweep_id: str, trial_index: int, output_dir: Path,
                 progress_every: int,
                 reference: ReferenceRule | None = None) -> TrialRecord:
    """One trial through the graph as a results row (same fields as the batch engine's);
    ``reference``: its arm's reference rule, for the descriptor."""
    planned = plan_trial(trial, arm=arm, task=task, plant=plant, settings=settings,
                         sweep_id=sweep_id,
                         trial_index=trial_index, output_dir=output_dir,
                         progress_every=progress_every, reference=reference)
    if planned.job is None:
        return planned.base
    return record_of_outcome(planned, runner.run_job(planned.job))


__all__ = ["DEFAULT_SETTLE_S", "GraphRunner", "graph_record"]
