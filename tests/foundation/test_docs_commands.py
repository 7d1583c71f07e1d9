"""Every command line in the fenced bash blocks of README.md and docs/*.md exists and accepts
its arguments, checked against the code (docs/TESTING.md "Docs commands").

* ``make T VAR=…``: T is a Makefile target and make uses VAR; ``make -n`` then gives the
  commands the recipe runs, and each of those is checked in turn (so ``make sweep
  SWEEP_ARGS=…`` is checked as the ``ros2 run mbc_profiles sweep --ros-args …`` it runs).
* ``ros2 run <pkg> <exe> …`` (bare or ``.venv/bin/ros2``): resolved through the venv's ament
  index by the ros2 front end's own resolver; then its entry point's ``main()`` runs
  in-process with that argv until it has accepted the arguments: for a node, until the
  node's ``__init__`` has declared its parameters and refused unknown ones (rcl parses the
  ROS arguments, ``mbc_plant.ros_params`` checks names and values: the code's own
  declarations are the single source of parameter names), for a command-line program until
  argparse has parsed them. Nothing past that point runs.
* ``.venv/bin/python -m <module> …``: the module exists; its ``main()`` is checked the same
  way (pytest: its path arguments exist). ``.venv/bin/<tool>``: the file is executable.
* ``cd``, ``source``, ``deactivate``, ``colcon build``: the directory / file / venv exist.
* ``cp SOURCE DEST`` (no options): SOURCE exists; the block's later commands are checked in a
  scratch directory holding DEST (tests/foundation/doc_blocks.py), so they can name the copy.

A command of another kind fails the test until this file learns to check it. The ``slow``
tests run the cheap commands for real (``--help``, ``modal_table``, ``sweep_batch`` on a
subset, ``analyze`` of bags a graph sweep writes here, pytest's collection).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import inspect
import io
import os
import re
import shlex
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

import pytest

from tests.foundation._support import PACKAGE_NAMES, PROJECT_VENV, REPO_ROOT
from tests.foundation.doc_blocks import (
    ASSIGNMENT,
    COLCON_PRODUCTS,
    DOCS,
    PLACEHOLDERS,
    DocCommand,
    commands_of_text,
    copy_source,
    doc_commands,
    is_plain_copy,
    materialise_copies,
)
from tools.ros2_front_end.ros2 import Ros2FrontEndError, resolve_executable

DOC_COMMANDS = doc_commands()


# -- what a command is --------------------------------------------------------------------

def _without_assignments(argv: Sequence[str]) -> tuple[str, ...]:
    words = list(argv)
    while words and ASSIGNMENT.match(words[0]):
        words.pop(0)
    return tuple(words)


def _venv_path(word: str) -> Path | None:
    """The venv file a word names: `.venv/bin/x` (relative or absolute)."""
    path = Path(os.path.normpath(REPO_ROOT / word))  # not resolved: bin/python is a link
    return path if path.parent == PROJECT_VENV / "bin" else None


def _is_ros2(word: str) -> bool:
    venv = _venv_path(word)
    return word == "ros2" or (venv is not None and venv.name == "ros2")


def _is_venv_python(word: str) -> bool:
    venv = _venv_path(word)
    return venv is not None and venv.name.startswith("python")


@dataclass(frozen=True)
class EntryPoint:
    """What a command runs in this tree: `module.main` with `argv` (sys.argv[1:])."""

    program: str
    module: str
    argv: tuple[str, ...]


def _console_script(package: str, executable: str) -> str:
    for ep in entry_points(group="console_scripts", name=executable):
        if ep.dist is not None and ep.dist.name.replace("-", "_") == package:
            return ep.module
    raise AssertionError(f"ros2 run {package} {executable}: no console_scripts entry "
                         f"'{executable}' in {package}'s setup.py")


def _make_targets() -> set[str]:
    text = (REPO_ROOT / "Makefile").read_text(encoding="utf-8")
    phony = re.search(r"^\.PHONY:(.*)$", text, flags=re.M)
    return set(phony.group(1).split()) if phony else set()


def _make_recipe(argv: Sequence[str]) -> list[DocCommand]:
    """The commands `make …` runs (dry run; the venv and browser set-up left out)."""
    targets = [w for w in argv[1:] if not ASSIGNMENT.match(w) and not w.startswith("-")]
    assignments = [w for w in argv[1:] if ASSIGNMENT.match(w)]
    unknown = sorted(set(targets) - _make_targets())
    assert not unknown, f"no Makefile target {', '.join(unknown)}; targets: " \
                        f"{', '.join(sorted(_make_targets()))}"
    makefile = (REPO_ROOT / "Makefile").read_text(encoding="utf-8")
    for assignment in assignments:
        name = assignment.split("=", 1)[0]
        assert f"$({name})" in makefile, f"the Makefile does not use {name} (make ignores it)"
    dry = subprocess.run(["make", "-n", "--no-print-directory", "-o", "venv", "-o", "browser",
                          *argv[1:]], cwd=REPO_ROOT, capture_output=True, text=True,
                         timeout=120, check=False)
    assert dry.returncode == 0, f"make -n {shlex.join(argv[1:])}: {dry.stderr.strip()}"
    recipe = dry.stdout.replace("\\\n", " ")  # a recipe line continued with a backslash
    return [replace(c, where="make -n") for line in recipe.splitlines() if line.strip()
            for c in commands_of_text(f"```bash\n{line}\n```\n", doc="make -n")]


# -- does it accept its arguments? --------------------------------------------------------

class _ArgumentsAccepted(BaseException):
    """Raised where a program has accepted its arguments (a BaseException, so that the
    program's own `except Exception` does not take it for a failure of its own)."""


@dataclass(frozen=True)
class Outcome:
    accepted: bool
    detail: str


def _node_classes(module: object) -> list[type]:
    """The Node classes a program module defines, or (none defined) the most derived ones it
    imports from our packages (the server's main builds mbc_profiles.server_node's
    ProfileServer); a base class is never one (its __init__ ends before the node's)."""
    from rclpy.node import Node

    name = getattr(module, "__name__", None)
    ours = [value for value in vars(module).values()
            if inspect.isclass(value) and issubclass(value, Node)
            and value.__module__.startswith(tuple(f"{p}." for p in PACKAGE_NAMES))]
    defined = [cls for cls in ours if cls.__module__ == name]
    return defined or [cls for cls in ours
                       if not any(o is not cls and issubclass(o, cls) for o in ours)]


def _stop_after(function: Callable[..., Any]) -> Callable[..., Any]:
    """``function`` (a node's ``__init__`` or ``ArgumentParser.parse_args``), then stop the
    program: the node just built is destroyed and :class:`_ArgumentsAccepted` raised."""
    def stopping(self: Any, *args: Any, **kwargs: Any) -> Any:
        function(self, *args, **kwargs)
        if hasattr(self, "destroy_node"):
            self.destroy_node()
        raise _ArgumentsAccepted(type(self).__name__)
    return stopping


def run_until_arguments_accepted(entry: EntryPoint, monkeypatch: pytest.MonkeyPatch,
                                 *, ros_domain_id: int | None) -> Outcome:
    """Run ``entry.module.main()`` with ``sys.argv = [program, *argv]`` until it has accepted
    its arguments (a node of the module constructed, or argparse done), then stop it."""
    module = importlib.import_module(entry.module)
    main = getattr(module, "main", None)
    assert callable(main), f"{entry.module} has no main()"
    with monkeypatch.context() as patch:
        nodes = _node_classes(module) if "rclpy" in sys.modules else []
        for cls in nodes:
            patch.setattr(cls, "__init__", _stop_after(cls.__init__))  # type: ignore[misc]
        if not nodes:
            patch.setattr(argparse.ArgumentParser, "parse_args",
                          _stop_after(argparse.ArgumentParser.parse_args))
        if nodes:
            assert ros_domain_id is not None
            patch.setenv("ROS_DOMAIN_ID", str(ros_domain_id))
        patch.setattr(sys, "argv", [entry.program, *entry.argv])
        out, err = io.StringIO(), io.StringIO()
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = main()
        except _ArgumentsAccepted as accepted:
            return Outcome(True, f"accepted by {accepted}")
        except SystemExit as exit_:
            return Outcome(exit_.code in (0, None),
                           f"exit status {exit_.code}: {err.getvalue().strip()}")
        except Exception as error:  # e.g. rclpy's UnknownROSArgsError from rclpy.init
            return Outcome(False, f"{type(error).__name__}: {error}")
        return Outcome(False, f"main() returned {code!r} before accepting its arguments: "
                              f"{err.getvalue().strip()}")


def entry_point_of(command: DocCommand) -> EntryPoint | None:
    """The program a `ros2 run` or `python -m` command runs (None for other commands);
    raises AssertionError when it does not resolve."""
    argv = _without_assignments(command.argv)
    if _is_ros2(argv[0]):
        assert argv[1:2] == ("run",) and len(argv) >= 4, \
            f"the venv's ros2 implements `ros2 run <pkg> <exe>` only: {command}"
        package, executable = argv[2], argv[3]
        try:
            resolved = resolve_executable(package, executable,
                                          environ={"AMENT_PREFIX_PATH": str(PROJECT_VENV)})
        except Ros2FrontEndError as error:
            raise AssertionError(f"{command}: {error}") from None
        return EntryPoint(program=str(resolved.path),
                          module=_console_script(package, executable), argv=argv[4:])
    if _is_venv_python(argv[0]):
        assert argv[1:2] == ("-m",) and len(argv) >= 3, f"python without -m: {command}"
        assert importlib.util.find_spec(argv[2]) is not None, f"no module {argv[2]}: {command}"
        return EntryPoint(program=argv[2], module=argv[2], argv=argv[3:])
    return None


def check_command(command: DocCommand, monkeypatch: pytest.MonkeyPatch,
                  ros_domain_id: Iterator[int]) -> list[str]:
    """Everything wrong with one doc command ([] when it exists and takes its arguments).

    ``ros_domain_id`` yields the domain for node programs (asked for only when needed)."""
    if command.copies:  # in a scratch directory holding the block's copies, as its shell would
        with tempfile.TemporaryDirectory(prefix="doc-block-") as scratch, \
                monkeypatch.context() as patch:
            materialise_copies(command, Path(scratch))
            patch.chdir(scratch)
            return _check(command, monkeypatch, ros_domain_id, cwd=Path(scratch))
    return _check(command, monkeypatch, ros_domain_id, cwd=REPO_ROOT / command.cwd)


def _check(command: DocCommand, monkeypatch: pytest.MonkeyPatch, ros_domain_id: Iterator[int],
           *, cwd: Path) -> list[str]:
    argv = _without_assignments(command.argv)
    head = argv[0]
    if head == "cp":
        if not is_plain_copy(argv):
            return [f"{command}: only `cp SOURCE DEST` (no options) is known"]
        source = copy_source(command, argv[1], cwd)
        return ([] if source.is_file() else [f"{command}: no such file {argv[1]}"]) + (
            [] if (cwd / argv[2]).parent.is_dir() else [f"{command}: no directory for "
                                                        f"{argv[2]}"])
    if head == "make":
        problems: list[str] = []
        for inner in _make_recipe(argv):
            problems += [f"{command} runs {p}" for p in
                         check_command(inner, monkeypatch, ros_domain_id)]
        return problems
    if head == "cd":
        return [] if len(argv) == 2 and (cwd / argv[1]).is_dir() else [f"{command}: no such "
                                                                       "directory"]
    if head in ("source", "."):
        if (command.cwd, argv[1]) in COLCON_PRODUCTS or (cwd / argv[1]).is_file():
            return []
        return [f"{command}: no such file"]
    if head == "deactivate":
        return [] if command.activated else [f"{command}: no venv was activated before"]
    if head == "colcon":
        ok = argv[1:] == ("build",) and (PROJECT_VENV / "bin" / "colcon").exists()
        return [] if ok else [f"{command}: only `colcon build` (the venv's colcon) is known"]
    entry = entry_point_of(command)
    if entry is None:
        venv = _venv_path(head)
        if venv is not None:
            return [] if os.access(venv, os.X_OK) else [f"{command}: {venv} is not executable"]
        return [f"{command}: tests/foundation/test_docs_commands.py cannot check `{head}` "
                "commands yet: teach it"]
    if entry.module == "pytest":
        paths = [w.split("::")[0] for w in entry.argv if not w.startswith("-")
                 and ("/" in w or w.endswith(".py"))]
        return [f"{command}: no such test path {p}" for p in paths if not (cwd / p).exists()]
    needs_ros = bool(_node_classes(importlib.import_module(entry.module)))
    ignored = entry.argv[:entry.argv.index("--ros-args")] if "--ros-args" in entry.argv \
        else entry.argv
    if needs_ros and ignored:
        return [f"{command}: a node takes ROS arguments only, after --ros-args; rclpy would "
                f"ignore {shlex.join(ignored)}"]
    outcome = run_until_arguments_accepted(
        entry, monkeypatch, ros_domain_id=next(ros_domain_id) if needs_ros else None)
    return [] if outcome.accepted else [f"{command}: arguments refused: {outcome.detail}"]


def _domain(request: pytest.FixtureRequest) -> Iterator[int]:
    while True:
        yield int(request.getfixturevalue("ros_domain_id"))


# -- the tests ----------------------------------------------------------------------------

def test_every_doc_with_a_bash_block_gives_commands() -> None:
    by_doc: dict[str, int] = {}
    for command in DOC_COMMANDS:
        doc = command.where.rsplit(":", 1)[0]
        by_doc[doc] = by_doc.get(doc, 0) + 1
    for path in DOCS:
        blocks = len(re.findall(r"^```(?:bash|sh|shell)\s*$", path.read_text(encoding="utf-8"),
                                flags=re.M))
        doc = str(path.relative_to(REPO_ROOT))
        assert (by_doc.get(doc, 0) > 0) == (blocks > 0), doc
    assert by_doc["README.md"] >= 20


@pytest.mark.ros
@pytest.mark.parametrize("command", DOC_COMMANDS, ids=str)
def test_doc_command_exists_and_accepts_its_arguments(
        command: DocCommand, project_venv: Path, monkeypatch: pytest.MonkeyPatch,
        request: pytest.FixtureRequest) -> None:
    problems = check_command(command, monkeypatch, _domain(request))
    assert not problems, "\n".join(problems)


BAD_COMMANDS = {
    "sweep_batch: no such option": "ros2 run mbc_profiles sweep_batch --arm-list L363",
    "sweep: no --ros-args": "make sweep SWEEP_ARGS='--arms L363'",
    "sweep: undeclared -p": ".venv/bin/ros2 run mbc_profiles sweep --ros-args -p arm:=L363",
    "sweep: before --ros-args": "ros2 run mbc_profiles sweep --arms L363",
    "sweep: -p out of range": "ros2 run mbc_profiles sweep --ros-args -p jobs:=99",
    "plant: undeclared -p": ".venv/bin/ros2 run mbc_plant plant --ros-args -p window:=3",
    "server: undeclared -p": "ros2 run mbc_profiles server --ros-args -p trial:=L363-M2-rn1",
    "analyze: bad axis": ".venv/bin/ros2 run mbc_daq analyze bags/latest --axis w",
    "bench: no such option": "make bench BENCH_ARGS=--quik",
    "make: no such target": "make sweeep",
    "make: unused variable": "make sweep SWEEP_ARG=x",
    "unknown executable": "ros2 run mbc_plant plantt",
    "unknown package": "ros2 run mbc_plants plant",
    "other ros2 verb": "ros2 topic list",
    "python -m: no module": ".venv/bin/python -m mbc_profiles.sweep_batches",
    "pytest: no such path": "make pytest PYTEST_ARGS=tests/mbc_plantt",
    "unknown tool": "rosdep install --from-paths src",
    "no such directory": "cd ros2_wss",
    "cp: no such source": "cp src/mbc_plant/examples/L421.yaml my_arm.yaml",
    "cp: with options": "cp -r src/mbc_plant/examples my_examples",
    "sweep: a file no cp made": "ros2 run mbc_profiles sweep --ros-args -p arm_file:=my_arm.yaml",
}


@pytest.mark.ros
@pytest.mark.parametrize("text", list(BAD_COMMANDS.values()), ids=list(BAD_COMMANDS))
def test_a_wrong_command_in_a_doc_is_found(text: str, project_venv: Path,
                                           monkeypatch: pytest.MonkeyPatch,
                                           request: pytest.FixtureRequest) -> None:
    [command] = commands_of_text(f"```bash\n{text}   # a comment\n```\n", doc="bad.md")
    try:
        problems = check_command(command, monkeypatch, _domain(request))
    except AssertionError as error:
        problems = [str(error)]
    assert problems, f"{text!r} passed the check"


def test_block_parsing_follows_the_shell() -> None:
    text = ("```python\nmake nothing\n```\n"
            "```bash\ncd ros2_ws && colcon build && source install/setup.bash  # ok\n"
            "make sweep SWEEP_ARGS=\"--ros-args -p a:=b\" \\\n  SWEEP_JOBS=1\n```\n"
            "```bash\nsource .venv/bin/activate; ros2 run p e\ndeactivate\n```\n"
            "```bash\ncp a.yaml b.yaml && cp b.yaml c.yaml\nros2 run p e c.yaml\n```\n")
    commands = commands_of_text(text, doc="t.md")
    assert [(c.where, c.argv, c.cwd, c.activated) for c in commands] == [
        ("t.md:5", ("cd", "ros2_ws"), ".", False),
        ("t.md:5", ("colcon", "build"), "ros2_ws", False),
        ("t.md:5", ("source", "install/setup.bash"), "ros2_ws", False),
        ("t.md:6", ("make", "sweep", "SWEEP_ARGS=--ros-args -p a:=b", "SWEEP_JOBS=1"),
         "ros2_ws", False),
        ("t.md:10", ("source", ".venv/bin/activate"), ".", False),
        ("t.md:10", ("ros2", "run", "p", "e"), ".", True),
        ("t.md:11", ("deactivate",), ".", True),
        ("t.md:14", ("cp", "a.yaml", "b.yaml"), ".", False),
        ("t.md:14", ("cp", "b.yaml", "c.yaml"), ".", False),
        ("t.md:15", ("ros2", "run", "p", "e", "c.yaml"), ".", False),
    ]
    assert [c.copies for c in commands[-3:]] == [
        (), (("a.yaml", "b.yaml"),), (("a.yaml", "b.yaml"), ("b.yaml", "c.yaml"))]
    assert all(not c.copies for c in commands[:-3])  # a new block is a fresh shell


# -- real runs of the cheap ones ----------------------------------------------------------

def _is_cheap(entry: EntryPoint) -> bool:
    """Worth running for real here: seconds, not minutes."""
    program = Path(entry.program).name
    if "--help" in entry.argv or "-h" in entry.argv or program == "modal_table":
        return True
    if entry.module == "mbc_profiles.sweep_batch":  # a subset of the design only
        return "--arms" in entry.argv and "--families" in entry.argv
    if entry.module == "mbc_daq.analyze":  # the bags of the sweep this test writes
        return bool(entry.argv) and entry.argv[0].startswith("bags/")
    return entry.module == "pytest"


def _runnable(command: DocCommand) -> EntryPoint | None:
    if command.copies:
        return None  # a block working on its copies: tests/graph/test_own_arm.py runs it
    try:
        entry = entry_point_of(command)
    except AssertionError:
        return None  # the fast test reports it
    return entry if entry is not None and _is_cheap(entry) else None


CHEAP_COMMANDS = [c for c in DOC_COMMANDS if _runnable(c) is not None]


@pytest.fixture(scope="module")
def graph_workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A working directory whose bags/latest is a sweep the graph really recorded (the L363
    reference trial: the bag the docs' analyze examples name)."""
    from mbc_profiles.sweep.graph import run_graph_sweep
    from mbc_profiles.sweep.options import GraphSweepOptions
    from mbc_profiles.sweep.output import update_latest_link
    from tests.graph._support import SWEEP_ID, reference_request
    from tests.ros_harness import claim_domain_id

    workdir = tmp_path_factory.mktemp("docs-workdir")
    sweep_dir = workdir / "bags" / SWEEP_ID
    claim = claim_domain_id()
    try:
        summary = run_graph_sweep(reference_request(), GraphSweepOptions(
            trial_timeout_s=20.0, observe_domain=claim.domain_id), sweep_id=SWEEP_ID,
            output_dir=sweep_dir)
    finally:
        claim.release()
    (sweep_dir / "summary.json").write_text(summary.to_json(), encoding="utf-8")
    update_latest_link(sweep_dir)
    return workdir


def _real_argv(command: DocCommand, entry: EntryPoint, scratch: Path) -> list[str]:
    """The command with the venv's absolute paths, placeholders filled in and absolute output
    paths (/tmp/…, /data/…) moved into scratch."""
    args: list[str] = []
    for word in entry.argv:
        for placeholder, value in PLACEHOLDERS.items():
            word = word.replace(placeholder, value)
        if word.startswith("/") and not word.startswith(str(REPO_ROOT)):
            word = str(scratch / word.strip("/").replace("/", "_"))
        args.append(word)
    if entry.module == "pytest":
        return [str(PROJECT_VENV / "bin" / "python"), "-m", "pytest", "--collect-only", "-q",
                "-p", "no:cacheprovider", *args]
    if _is_venv_python(_without_assignments(command.argv)[0]):
        return [str(PROJECT_VENV / "bin" / "python"), "-m", entry.module, *args]
    return [str(PROJECT_VENV / "bin" / "ros2"), "run", *_without_assignments(command.argv)[2:4],
            *args]


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.parametrize("command", CHEAP_COMMANDS, ids=str)
def test_cheap_doc_command_runs(command: DocCommand, project_venv: Path, tmp_path: Path,
                                request: pytest.FixtureRequest) -> None:
    entry = _runnable(command)
    assert entry is not None
    needs_bags = entry.module == "mbc_daq.analyze"
    cwd = request.getfixturevalue("graph_workdir") if needs_bags else REPO_ROOT / command.cwd
    argv = _real_argv(command, entry, tmp_path)
    if entry.module == "mbc_profiles.sweep_batch" and "--output-dir" not in argv:
        argv += ["--output-dir", str(tmp_path / "sweep")]
    env = {**os.environ, "ROS_DOMAIN_ID": str(request.getfixturevalue("ros_domain_id"))}
    result = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True,
                            timeout=600, check=False, stdin=subprocess.DEVNULL)
    assert result.returncode == 0, (f"{command}\n$ {shlex.join(argv)} (in {cwd})\n"
                                    f"exit {result.returncode}\n{result.stdout[-2000:]}\n"
                                    f"{result.stderr[-4000:]}")


def test_the_cheap_set_holds_what_the_docs_promise() -> None:
    """The real runs cover the docs' cheap examples (a doc edit must not silently drop them)."""
    modules = {e.module for c in CHEAP_COMMANDS if (e := _runnable(c)) is not None}
    assert {"mbc_plant.modal_table", "mbc_profiles.sweep_batch", "mbc_daq.analyze",
            "pytest"} <= modules
