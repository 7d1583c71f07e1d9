"""Every executable's command line: ``--help`` before any ROS work, refusals that say what to
write, quiet ends on SIGTERM (mbc_plant.ros_main, mbc_plant.ros_params).

The table of executables is read from the packages' setup.py (console_scripts), so a new
executable is covered (or fails the first test) without editing this file. Node executables
have an ``EXECUTABLE`` (ros_main.Executable) in their module; the others are argparse tools.
"""

from __future__ import annotations

import importlib
import os
import re
import signal
import subprocess
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
import yaml

from mbc_plant.ros_main import Executable
from mbc_plant.ros_params import ParamKind, coerce
from tests.foundation._support import PACKAGE_NAMES, REPO_ROOT

ENTRY = re.compile(r'"(?P<name>\w+) = (?P<module>[\w.]+):(?P<func>\w+)"')
RUN_TIMEOUT_S = 60.0
"""Bound of one executable's run in a subprocess (a hang fails instead of blocking)."""


@dataclass(frozen=True)
class Console:
    package: str
    name: str
    module: str
    func: str

    def load(self) -> ModuleType:
        return importlib.import_module(self.module)

    def main(self) -> Callable[..., int]:
        func: Callable[..., int] = getattr(self.load(), self.func)
        return func

    @property
    def executable(self) -> Executable | None:
        exe = getattr(self.load(), "EXECUTABLE", None)
        return exe if isinstance(exe, Executable) else None


def _console_scripts() -> list[Console]:
    out = []
    for package in PACKAGE_NAMES:
        setup = (REPO_ROOT / "src" / package / "setup.py").read_text(encoding="utf-8")
        out += [Console(package, m["name"], m["module"], m["func"])
                for m in ENTRY.finditer(setup)]
    return sorted(out, key=lambda c: (c.package, c.name))


SCRIPTS = _console_scripts()
NODE_SCRIPTS = [c for c in SCRIPTS if c.executable is not None]
ARGPARSE_SCRIPTS = [c for c in SCRIPTS if c.executable is None]
IDS = [f"{c.package}.{c.name}" for c in SCRIPTS]


def test_the_table_holds_every_executable() -> None:
    names = {c.name for c in SCRIPTS}
    assert names == {"sweep", "sweep_batch", "server", "plant", "modal_table", "glink",
                     "analyzer", "analyze", "identify", "calibrate", "compare"}
    assert {c.name for c in NODE_SCRIPTS} == {"sweep", "server", "plant", "glink", "analyzer"}
    for console in NODE_SCRIPTS:
        exe = console.executable
        assert exe is not None and (exe.package, exe.name) == (console.package, console.name)


class RosStartedError(AssertionError):
    """rclpy.init / Context.init was called although nothing should start ROS."""


@pytest.fixture
def no_ros(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[str]]:
    """Make every way into rcl (rclpy.init, Context.init) fail loudly, and record attempts:
    no Context initialised means no DDS participant."""
    import rclpy
    import rclpy.context

    calls: list[str] = []

    def refuse(*args: Any, **kwargs: Any) -> None:
        calls.append("init")
        raise RosStartedError("ROS was initialised")

    monkeypatch.setattr(rclpy, "init", refuse)
    monkeypatch.setattr(rclpy.context.Context, "init", refuse)
    yield calls
    assert calls == []


def _argv(console: Console, *args: str) -> list[str]:
    """Node mains take the whole argv (program first), argparse mains the arguments only."""
    return [console.name, *args] if console.executable is not None else list(args)


def _status(main: Callable[..., int], argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exit_:  # argparse
        return int(exit_.code or 0)


# -- --help ----------------------------------------------------------------------------------

@pytest.mark.parametrize("flag", ["--help", "-h"])
@pytest.mark.parametrize("console", SCRIPTS, ids=IDS)
def test_help_exits_0_without_starting_ros(console: Console, flag: str, no_ros: list[str],
                                           capsys: pytest.CaptureFixture[str]) -> None:
    status = _status(console.main(), _argv(console, flag))
    out = capsys.readouterr().out
    assert status == 0
    assert out.startswith("usage:")
    exe = console.executable
    if exe is None:
        return
    assert f"ros2 run {exe.package} {exe.name}" in out
    for spec in exe.parameters:
        line = next((ln for ln in out.splitlines() if ln.startswith(f"  {spec.name} (")), None)
        assert line is not None, f"{spec.name} missing from --help"
        assert f"({spec.type_text()}, default {spec.default_text()}" in line
        flat = " ".join(out.split())
        assert " ".join(spec.description.split()) in flat
        assert f"allowed: {spec.spelling()}" in flat and spec.allowed() in flat
    assert f"--ros-args -p {exe.example[0]}" in out
    assert "--params-file " in out and f"config/{exe.params_file}" in out


@pytest.mark.slow
@pytest.mark.parametrize("console", SCRIPTS, ids=IDS)
def test_help_through_ros2_run_with_ros_unable_to_start(console: Console,
                                                        project_venv: Path) -> None:
    """The real command line. ROS_DOMAIN_ID=not-a-domain makes any rclpy.init fail (the
    control below shows it), so exit 0 proves --help started no ROS context."""
    env = {**os.environ, "ROS_DOMAIN_ID": "not-a-domain"}
    done = subprocess.run([str(project_venv / "bin" / "ros2"), "run", console.package,
                           console.name, "--help"], env=env, capture_output=True, text=True,
                          timeout=RUN_TIMEOUT_S, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage:") and done.stderr == ""
    exe = console.executable
    if exe is not None:
        assert all(f"  {spec.name} (" in done.stdout for spec in exe.parameters)


@pytest.mark.slow
def test_control_a_node_cannot_start_on_a_bad_domain_id(project_venv: Path) -> None:
    env = {**os.environ, "ROS_DOMAIN_ID": "not-a-domain"}
    done = subprocess.run([str(project_venv / "bin" / "ros2"), "run", "mbc_plant", "plant"],
                          env=env, capture_output=True, text=True, timeout=RUN_TIMEOUT_S,
                          check=False)
    assert done.returncode == 2
    assert "plant: ROS could not start" in done.stderr and "ROS_DOMAIN_ID" in done.stderr
    assert "Traceback" not in done.stderr


# -- refusals ---------------------------------------------------------------------------------

@pytest.mark.parametrize("console", SCRIPTS, ids=IDS)
def test_an_unknown_flag_exits_2_naming_it(console: Console, no_ros: list[str],
                                           capsys: pytest.CaptureFixture[str],
                                           tmp_path: Path) -> None:
    extra = {"analyze": [str(tmp_path)], "identify": [str(tmp_path)],  # required arguments
             "calibrate": ["--results", "t.csv", "--arm", "L363"]}.get(console.name, [])
    status = _status(console.main(), _argv(console, *extra, "--no-such-flag"))
    assert status == 2
    assert "--no-such-flag" in capsys.readouterr().err


def _parameter_cases() -> list[Any]:
    cases = []
    for console in NODE_SCRIPTS:
        exe = console.executable
        assert exe is not None
        names = {spec.name for spec in exe.parameters}
        name = "output_dir" if "output_dir" in names else exe.parameters[0].name
        cases.append(pytest.param(console, name, id=f"{console.package}.{console.name}"))
    return cases


@pytest.mark.parametrize(("console", "name"), _parameter_cases())
@pytest.mark.parametrize("spelling", ["--{name} x", "--{name}=x", "--{dashed}=x",
                                      "-p {name}:=x", "{name}:=x"])
def test_a_parameter_outside_ros_args_is_refused_with_the_spelling_to_use(
        console: Console, name: str, spelling: str, no_ros: list[str],
        capsys: pytest.CaptureFixture[str]) -> None:
    args = spelling.format(name=name, dashed=name.replace("_", "-")).split()
    status = console.main()(_argv(console, *args))
    err = capsys.readouterr().err
    assert status == 2
    assert f"--ros-args -p {name}:=x" in err
    assert err.startswith(f"{console.name}: ")


@pytest.mark.parametrize("console", NODE_SCRIPTS, ids=[c.name for c in NODE_SCRIPTS])
def test_ros_args_are_checked_by_rcl_before_anything_starts(
        console: Console, no_ros: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    main = console.main()
    # a parameter flag after --ros-args: rcl refuses it; the message says what to write
    name = console.executable.parameters[0].name if console.executable else ""
    assert main([console.name, "--ros-args", f"--{name}", "3"]) == 2
    assert f"--ros-args -p {name}:=3" in capsys.readouterr().err
    # a malformed rule (mixed integer and double array), refused by rcl's own parser
    assert main([console.name, "--ros-args", "-p", "m1_r_z:=[1,2.5]"]) == 2
    assert "[1.0,2.5], not [1,2.5]" in capsys.readouterr().err
    # --ros-args … -- ends the ROS arguments (rcl's rule): what follows is ours again
    assert main([console.name, "--ros-args", "-p", f"{name}:=3", "--", "--help"]) == 0
    assert capsys.readouterr().out.startswith("usage:")
    assert main([console.name, "--ros-args", "-p", f"{name}:=3", "--", "--bogus"]) == 2
    assert "'--bogus'" in capsys.readouterr().err


# -- the tables are what the nodes declare ---------------------------------------------------

def _node_factories() -> dict[str, Callable[..., Any]]:
    from mbc_daq.analyzer_node import AnalyzerNode
    from mbc_daq.glink_node import GLinkNode
    from mbc_plant.plant_node import PlantNode
    from mbc_profiles.server_node import ProfileServer
    from mbc_profiles.sweep_graph import SweepNode

    return {"plant": PlantNode, "glink": GLinkNode, "analyzer": AnalyzerNode,
            "server": lambda **kw: ProfileServer(standalone=True, **kw), "sweep": SweepNode}


@pytest.mark.ros
def test_each_node_declares_exactly_its_table_with_its_descriptors(ros_domain_id: int) -> None:
    from rclpy.node import Node

    from tests.ros_harness import ros_test_graph

    factories = _node_factories()
    assert set(factories) == {c.name for c in NODE_SCRIPTS}
    with ros_test_graph(domain_id=ros_domain_id) as graph:
        probe = Node("probe", context=graph.context)
        rclpy_own = set(probe.list_parameters([], 0).names)  # use_sim_time, …
        probe.destroy_node()
        for console in NODE_SCRIPTS:
            exe = console.executable
            assert exe is not None
            node = factories[console.name](context=graph.context)
            try:
                declared = set(node.list_parameters([], 0).names) - rclpy_own
                assert declared == {spec.name for spec in exe.parameters}, console.name
                assert node.get_name() == exe.node_name
                for spec in exe.parameters:
                    descriptor = node.describe_parameter(spec.name)
                    assert descriptor.description == spec.description
                    assert descriptor.read_only == spec.read_only
                    assert descriptor.additional_constraints == spec.allowed()
            finally:
                node.destroy_node()


# -- the params files hold the tables' defaults -----------------------------------------------

@pytest.mark.parametrize("console", NODE_SCRIPTS, ids=[c.name for c in NODE_SCRIPTS])
def test_params_file_lists_parameters_of_the_table_with_their_defaults(
        console: Console) -> None:
    exe = console.executable
    assert exe is not None
    path = REPO_ROOT / "src" / exe.package / "config" / exe.params_file
    section = yaml.safe_load(path.read_text(encoding="utf-8"))[exe.node_name]["ros__parameters"]
    specs = {spec.name: spec for spec in exe.parameters}
    assert set(section) <= set(specs), f"{path}: not parameters of {exe.name}"
    for name, value in section.items():
        spec = specs[name]
        got = coerce(spec, value, node_name=exe.node_name)
        want = coerce(spec, list(spec.default) if spec.value_kind is ParamKind.NAMES
                      else spec.default, node_name=exe.node_name)
        assert got == want, f"{path}: {name} = {value!r}, the default is {spec.default!r}"
    unset = {n for n, s in specs.items() if s.default is None}
    # an empty string array cannot be given in a params file (rcl reads [] as no value, which
    # the node refuses): such a parameter is named in a comment instead
    empty = {n for n, s in specs.items() if s.value_kind is ParamKind.NAMES and not s.default}
    text = path.read_text(encoding="utf-8")
    assert all(re.search(rf"^\s*#.*\b{n}\b", text, flags=re.M) for n in empty - set(section)), \
        f"{path}: a comment must name {sorted(empty - set(section))}"
    assert set(specs) - set(section) <= unset | empty, f"{path} lacks {set(specs) - set(section)}"


# -- quiet ends -------------------------------------------------------------------------------

@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize(("package", "name", "ready_text", "status"), [
    ("mbc_profiles", "server", "server: trial L363-M1-rz1-z0.1-rc0: waiting for plant", 130),
    ("mbc_plant", "plant", "plant: running", 0),
])
def test_sigterm_while_waiting_exits_cleanly_without_traceback(
        project_venv: Path, ros_domain_id: int, tmp_path: Path, package: str, name: str,
        ready_text: str, status: int) -> None:
    """The server waits for nodes that never come (the default 30 s trial timeout is far
    away), the plant for trials; SIGTERM once each says so on stderr."""
    env = {**os.environ, "ROS_DOMAIN_ID": str(ros_domain_id)}
    proc = subprocess.Popen([str(project_venv / "bin" / "ros2"), "run", package, name,
                             "--ros-args", "-p", f"output_dir:={tmp_path}"]
                            if name == "server" else
                            [str(project_venv / "bin" / "ros2"), "run", package, name],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        seen = []
        for line in proc.stderr:  # bounded: the process ends (and EOF comes) if it fails
            seen.append(line)
            if ready_text in line:
                break
        assert any(ready_text in line for line in seen), "".join(seen)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=RUN_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    stderr = "".join(seen) + err
    assert proc.returncode == status, stderr
    assert "Traceback" not in stderr and "[FATAL]" not in stderr
    assert "ExternalShutdownException" not in stderr
    if name == "server":
        assert err.strip() == "server: interrupted"
        assert list(tmp_path.iterdir()) == []

