"""How a graph sweep runs, validated once: :class:`GraphSweepOptions`.

Every option of the graph engine (where the trials run, the server's flow control and
timeout, what happens after a failed trial) is a field of one frozen, keyword-only dataclass
whose constructor checks each value and each combination, with a message that names the
parameter and what it allows. ``ros2 run mbc_profiles sweep`` builds it from its ROS
parameters (:meth:`GraphSweepOptions.from_parameters`: a bad value exits 2),
:func:`mbc_profiles.sweep.graph.run_graph_sweep` and the benchmarks take it as it is; nothing
downstream checks an option again. The ROS parameters of these options (name, default, range,
description) are declared here too, so a range is written once: the sweep node's table
(mbc_profiles.sweep_graph) includes :data:`OPTION_PARAMETERS`.

Where the trials run: in this process (``jobs`` = 1, default), in ``jobs`` local worker
processes (mbc_profiles.sweep.pool), or on the workers of a Dask cluster (``cluster``,
mbc_profiles.sweep.cluster). ``cluster`` and ``jobs`` > 1 are mutually exclusive: with a
cluster, the number of trials at once is the cluster's worker count (one task thread each),
so ``jobs`` stays 1. Worker processes and Dask workers compose private graphs, so neither
combines with ``external_nodes`` (one set of external nodes serves one graph) or with
``observe_domain`` (a public graph for ROS tools).
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterator, Mapping
from typing import Any

from mbc_plant import rig_topics as rt
from mbc_plant.ros_domain import MAX_ROS_DOMAIN_ID
from mbc_plant.ros_params import ParamSpec
from mbc_profiles.server_params import (
    DEFAULT_TRIAL_TIMEOUT_S,
    PROGRESS_EVERY,
    REAL_TIME,
    TRIAL_TIMEOUT_S,
    WINDOW,
)
from mbc_profiles.sweep.errors import GraphSweepOptionsError
from mbc_profiles.sweep.executors import EXECUTOR_CHOICES, EXECUTOR_DEFAULT
from mbc_profiles.sweep.plan import ON_FAILURE_CHOICES, ON_FAILURE_CONTINUE

MAX_JOBS = 16
"""Most local worker processes of one sweep (``jobs``)."""

PRIVATE_GRAPH = -1
"""``observe_domain`` parameter value of the default private graph."""

CLUSTER_ADDRESS = re.compile(r"^(tcp|tls)://[^\s/:]+:\d{1,5}$")
"""A Dask scheduler address across machines: tcp://host:port or tls://host:port."""

EXTERNAL_NODES = ParamSpec(
    name="external_nodes", default=False,
    description="Run only the server here; plant, glink and analyzer run as separate processes "
                "on the same ROS domain (a public graph: see observe_domain's risk).")
ON_FAILURE = ParamSpec(
    name="on_failure", default=ON_FAILURE_CONTINUE, choices=ON_FAILURE_CHOICES,
    description="After a failed trial: 'continue' with the next one, or 'stop' the sweep (the "
                "rest listed as missing in summary.json; exit status 1).")
JOBS = ParamSpec(
    name="jobs", default=1, int_range=(1, MAX_JOBS),
    constraints="1 with external_nodes, observe_domain or cluster",
    description="Local worker processes running trials at once, each a private composed "
                "graph; results and bags are the same as with 1 (one per core is fastest).")
EXECUTOR = ParamSpec(
    name="executor", default=EXECUTOR_DEFAULT, choices=EXECUTOR_CHOICES,
    description="The graph's executor: 'drain' (a SingleThreadedExecutor that takes every "
                "queued message in loops before it waits; the fastest here), 'events' "
                "(rclpy.experimental.EventsExecutor) or 'single' (SingleThreadedExecutor); "
                "same results, different speed.")
OBSERVE_DOMAIN = ParamSpec(
    name="observe_domain", default=PRIVATE_GRAPH, int_range=(PRIVATE_GRAPH, MAX_ROS_DOMAIN_ID),
    constraints="-1 or a domain with jobs:=1 and no cluster",
    description="-1: a private graph that nothing outside the sweep can reach or be reached "
                "by. N: compose the graph on ROS domain N, discoverable with the caller's "
                "ROS_AUTOMATIC_DISCOVERY_RANGE, so ROS tools can watch it (risk: every node "
                "on domain N can publish into it, and it publishes mbc/speed_command there, "
                "where a real rig's myRIO bridge would listen).")
CLUSTER = ParamSpec(
    name="cluster", default="",
    constraints="tcp://host:port or tls://host:port; not with jobs > 1, external_nodes or "
                "observe_domain",
    description="Address of a Dask scheduler: run the trials on its workers (each started "
                "with --nthreads 1, each composing a private graph; README 'A sweep over "
                "several machines'); empty = on this machine.")

OPTION_PARAMETERS: tuple[ParamSpec, ...] = (
    *(dataclasses.replace(spec, read_only=True) for spec in (
        WINDOW, PROGRESS_EVERY, TRIAL_TIMEOUT_S, REAL_TIME)),
    EXTERNAL_NODES, ON_FAILURE, JOBS, EXECUTOR, OBSERVE_DOMAIN, CLUSTER)
"""The sweep node's parameters that make a GraphSweepOptions; window … real_time are the
server's own (mbc_profiles.server_node), passed on to every server of the sweep."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class GraphSweepOptions:
    """How the graph sweep runs (module docstring); the constructor validates everything."""

    trial_timeout_s: float = DEFAULT_TRIAL_TIMEOUT_S
    """The server's watchdog: longest silence of a node within a trial (s)."""
    window: int = rt.DEFAULT_WINDOW_TICKS
    """Flow control: most ticks the server runs ahead of the analyzer."""
    progress_every: int = rt.DEFAULT_PROGRESS_EVERY_TICKS
    """Ticks between progress reports of glink and analyzer (≤ window / 2)."""
    real_time: bool = False
    """Pace the server at the control rate on the wall clock (default: as fast as it goes)."""
    on_failure: str = ON_FAILURE_CONTINUE
    """After a failed trial: ON_FAILURE_CHOICES."""
    executor: str = EXECUTOR_DEFAULT
    """The graph's rclpy executor: EXECUTOR_CHOICES."""
    jobs: int = 1
    """Local worker processes (1: the graph in this process)."""
    cluster: str | None = None
    """Dask scheduler address (tcp://host:port); None: on this machine."""
    external_nodes: bool = False
    """Plant, glink and analyzer run as separate processes (only the server here)."""
    observe_domain: int | None = None
    """None: a private graph; N: a public one on ROS domain N (opt-in)."""
    namespace: str = ""
    """ROS namespace of the graph's server and rig nodes (bags are the same in any)."""
    use_sim_time: bool = False
    """Set ``use_sim_time`` on every node of the graph (clocks follow ``<namespace>/clock``)."""

    def __post_init__(self) -> None:
        problems = list(self.problems())
        if problems:
            raise GraphSweepOptionsError("; ".join(problems))

    @property
    def public(self) -> bool:
        """The graph must be discoverable: observed from ROS tools, or external nodes."""
        return self.external_nodes or self.observe_domain is not None

    def problems(self) -> Iterator[str]:
        """Every violated rule, in words naming the parameter (empty when valid)."""
        yield from _range_problems(self)
        if self.progress_every * 2 > self.window:
            yield (f"progress_every = {self.progress_every} must be ≤ window / 2 = "
                   f"{self.window // 2} (flow control would stall)")
        if self.cluster is not None and not CLUSTER_ADDRESS.match(self.cluster):
            yield (f"cluster = {self.cluster!r} is not a Dask scheduler address; write "
                   "tcp://host:port (e.g. tcp://10.0.0.5:8786) or tls://host:port")
        yield from _combination_problems(self)

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any], *, namespace: str = "",
                        use_sim_time: bool = False) -> GraphSweepOptions:
        """The options of a node's declared OPTION_PARAMETERS values (by name)."""
        observe_domain: int = values[OBSERVE_DOMAIN.name]
        cluster: str = values[CLUSTER.name]
        return cls(trial_timeout_s=values[TRIAL_TIMEOUT_S.name], window=values[WINDOW.name],
                   progress_every=values[PROGRESS_EVERY.name], real_time=values[REAL_TIME.name],
                   on_failure=values[ON_FAILURE.name], executor=values[EXECUTOR.name],
                   jobs=values[JOBS.name], cluster=cluster or None,
                   external_nodes=values[EXTERNAL_NODES.name],
                   observe_domain=None if observe_domain == PRIVATE_GRAPH else observe_domain,
                   namespace=namespace, use_sim_time=use_sim_time)


def _range_problems(options: GraphSweepOptions) -> Iterator[str]:
    """Each option against its parameter's declared range or choices."""
    for spec, value in ((TRIAL_TIMEOUT_S, options.trial_timeout_s), (WINDOW, options.window),
                        (PROGRESS_EVERY, options.progress_every), (JOBS, options.jobs),
                        (ON_FAILURE, options.on_failure), (EXECUTOR, options.executor)):
        if not _within(spec, value):
            yield f"{spec.name} = {value!r} is not allowed; allowed: {spec.allowed()}"
    domain = options.observe_domain
    if domain is not None and not 0 <= domain <= MAX_ROS_DOMAIN_ID:
        yield f"observe_domain = {domain!r} is outside [0, {MAX_ROS_DOMAIN_ID}]"


def _within(spec: ParamSpec, value: Any) -> bool:
    if spec.choices is not None:
        return value in spec.choices
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    if spec.int_range is not None:
        low, high = spec.int_range
        return isinstance(value, int) and low <= value <= high
    if spec.float_range is not None:
        low_f, high_f = spec.float_range
        return low_f <= value <= high_f
    return True


def _combination_problems(options: GraphSweepOptions) -> Iterator[str]:
    """Options that exclude each other (module docstring)."""
    jobs, cluster = options.jobs, options.cluster
    if jobs > 1 and options.external_nodes:
        yield (f"jobs = {jobs} and external_nodes = true cannot be combined (external plant, "
               "glink and analyzer nodes serve one graph): set jobs to 1 or external_nodes "
               "to false")
    if jobs > 1 and options.observe_domain is not None:
        yield (f"jobs = {jobs} runs private graphs in worker processes, which no ROS tool can "
               f"observe, but observe_domain = {options.observe_domain}: set jobs to 1 to "
               "observe the sweep, or observe_domain to -1")
    if cluster is not None and jobs > 1:
        yield (f"cluster = {cluster} and jobs = {jobs} cannot be combined: with a cluster, "
               "the trials at once are its workers (one task thread each); leave jobs at 1 "
               "and start more Dask workers")
    if cluster is not None and options.external_nodes:
        yield (f"cluster = {cluster} and external_nodes = true cannot be combined (every Dask "
               "worker composes its own private graph): set external_nodes to false")
    if cluster is not None and options.observe_domain is not None:
        yield (f"cluster = {cluster} runs private graphs on the Dask workers, which no ROS "
               f"tool can observe, but observe_domain = {options.observe_domain}: drop the "
               "cluster to observe the sweep, or set observe_domain to -1")


__all__ = ["CLUSTER", "EXECUTOR", "EXTERNAL_NODES", "JOBS", "MAX_JOBS", "OBSERVE_DOMAIN",
           "ON_FAILURE", "OPTION_PARAMETERS", "PRIVATE_GRAPH", "GraphSweepOptions"]
