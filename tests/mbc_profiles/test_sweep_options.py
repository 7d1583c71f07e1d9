"""mbc_profiles.sweep.options: every graph-sweep option validated once, by GraphSweepOptions.

Each rule is checked with a value just inside and just outside it, and every refusal names the
parameter (and, for a combination, both); the ROS parameter values map onto the options
(-1 and "" are "none"). The command line's exit 2 for the same cases:
tests/graph/test_resume.py (BAD_PARAMETERS)."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mbc_plant import rig_topics as rt
from mbc_plant.ros_domain import MAX_ROS_DOMAIN_ID
from mbc_profiles.sweep.errors import GraphSweepOptionsError
from mbc_profiles.sweep.options import (
    MAX_JOBS,
    OPTION_PARAMETERS,
    PRIVATE_GRAPH,
    GraphSweepOptions,
)

CLUSTER = "tcp://10.0.0.5:8786"


def test_the_defaults_are_valid_and_private_in_this_process() -> None:
    options = GraphSweepOptions()
    assert (options.jobs, options.cluster, options.observe_domain) == (1, None, None)
    assert not options.public
    assert GraphSweepOptions(external_nodes=True).public
    assert GraphSweepOptions(observe_domain=0).public


def test_options_are_frozen_and_keyword_only() -> None:
    with pytest.raises(TypeError):
        GraphSweepOptions(30.0)  # type: ignore[call-arg]
    with pytest.raises(dataclasses.FrozenInstanceError):
        GraphSweepOptions().jobs = 2  # type: ignore[misc]


@pytest.mark.parametrize(("fields", "needle"), [
    ({"jobs": 0}, "jobs = 0 is not allowed; allowed: range [1, 16]"),
    ({"jobs": MAX_JOBS + 1}, "jobs = 17 is not allowed; allowed: range [1, 16]"),
    ({"on_failure": "halt"}, "on_failure = 'halt' is not allowed; allowed: one of: continue, "
                             "stop"),
    ({"executor": "multi"}, "executor = 'multi' is not allowed; allowed: one of: drain, events, "
                            "single"),
    ({"trial_timeout_s": 0.0}, "trial_timeout_s = 0.0 is not allowed; allowed: range [0.1, "
                               "3600]"),
    ({"window": 1}, "window = 1 is not allowed; allowed: range [2,"),
    ({"window": 100, "progress_every": 51}, "progress_every = 51 must be ≤ window / 2 = 50"),
    ({"observe_domain": MAX_ROS_DOMAIN_ID + 1},
     f"observe_domain = {MAX_ROS_DOMAIN_ID + 1} is outside [0, {MAX_ROS_DOMAIN_ID}]"),
    ({"cluster": "10.0.0.5:8786"}, "cluster = '10.0.0.5:8786' is not a Dask scheduler "
                                   "address; write tcp://host:port"),
    ({"cluster": "tcp://10.0.0.5"}, "cluster = 'tcp://10.0.0.5' is not a Dask scheduler"),
    ({"jobs": 2, "external_nodes": True},
     "jobs = 2 and external_nodes = true cannot be combined"),
    ({"jobs": 2, "observe_domain": 5},
     "jobs = 2 runs private graphs in worker processes, which no ROS tool can observe, but "
     "observe_domain = 5"),
    ({"jobs": 2, "cluster": CLUSTER}, f"cluster = {CLUSTER} and jobs = 2 cannot be combined"),
    ({"cluster": CLUSTER, "external_nodes": True},
     f"cluster = {CLUSTER} and external_nodes = true cannot be combined"),
    ({"cluster": CLUSTER, "observe_domain": 3},
     f"cluster = {CLUSTER} runs private graphs on the Dask workers, which no ROS tool can "
     "observe, but observe_domain = 3"),
])
def test_each_bad_value_or_combination_is_refused_naming_the_parameter(
        fields: dict[str, Any], needle: str) -> None:
    with pytest.raises(GraphSweepOptionsError) as refused:
        GraphSweepOptions(**fields)
    assert needle in str(refused.value)


@pytest.mark.parametrize("fields", [
    {"jobs": MAX_JOBS}, {"jobs": 1, "external_nodes": True, "observe_domain": 7},
    {"window": 100, "progress_every": 50}, {"cluster": CLUSTER},
    {"cluster": "tls://scheduler.lab:8786"}, {"trial_timeout_s": 0.1},
    {"observe_domain": MAX_ROS_DOMAIN_ID},
])
def test_the_edges_of_each_rule_are_allowed(fields: dict[str, Any]) -> None:
    options = GraphSweepOptions(**fields)
    assert {name: getattr(options, name) for name in fields} == fields


def test_every_problem_is_reported_at_once() -> None:
    with pytest.raises(GraphSweepOptionsError) as refused:
        GraphSweepOptions(jobs=2, external_nodes=True, on_failure="halt")
    text = str(refused.value)
    assert "on_failure = 'halt'" in text and "jobs = 2 and external_nodes" in text


@given(jobs=st.integers(1, MAX_JOBS),
       observe=st.one_of(st.none(), st.integers(0, MAX_ROS_DOMAIN_ID)),
       external=st.booleans(), cluster=st.sampled_from([None, CLUSTER]))
def test_where_the_trials_run_is_valid_exactly_when_the_rules_allow_it(
        jobs: int, observe: int | None, external: bool, cluster: str | None) -> None:
    allowed = not ((jobs > 1 or cluster is not None) and (external or observe is not None)) \
        and not (cluster is not None and jobs > 1)
    try:
        GraphSweepOptions(jobs=jobs, observe_domain=observe, external_nodes=external,
                          cluster=cluster)
    except GraphSweepOptionsError:
        assert not allowed
    else:
        assert allowed


def _parameter_values(**given: Any) -> dict[str, Any]:
    return {spec.name: given.get(spec.name, spec.default) for spec in OPTION_PARAMETERS}


def test_the_ros_parameters_map_onto_the_options() -> None:
    default = GraphSweepOptions.from_parameters(_parameter_values())
    assert default == GraphSweepOptions()  # observe_domain -1 and cluster "" are "none"
    options = GraphSweepOptions.from_parameters(
        _parameter_values(cluster=CLUSTER, window=400, progress_every=100,
                          on_failure="stop", executor="single", trial_timeout_s=5.0,
                          real_time=True),
        namespace="/rig2", use_sim_time=True)
    assert options == GraphSweepOptions(
        cluster=CLUSTER, window=400, progress_every=100, on_failure="stop",
        executor="single", trial_timeout_s=5.0, real_time=True, namespace="/rig2",
        use_sim_time=True)
    observed = GraphSweepOptions.from_parameters(_parameter_values(observe_domain=4))
    assert observed.observe_domain == 4
    assert PRIVATE_GRAPH == -1 and default.window == rt.DEFAULT_WINDOW_TICKS


def test_the_parameter_table_names_every_option_once() -> None:
    names = [spec.name for spec in OPTION_PARAMETERS]
    assert len(names) == len(set(names))
    fields = {f.name for f in dataclasses.fields(GraphSweepOptions)}
    assert set(names) == fields - {"namespace", "use_sim_time"}  # those two are the node's
