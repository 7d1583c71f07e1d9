"""The venv's `ros2` front end: ros2run-style resolution, errors, delegation to ros2cli."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.foundation._support import REPO_ROOT
from tools.ros2_front_end import ros2 as front_end

FRONT_END = REPO_ROOT / "tools" / "ros2_front_end" / "ros2.py"
INDEX = Path("share", "ament_index", "resource_index", "packages")

ECHO_ARGS = f"""#!{sys.executable}
import json, os, sys
print(json.dumps({{"argv": sys.argv[1:], "marker": os.environ.get("PREFIX_MARKER"),
                  "ament": os.environ.get("AMENT_PREFIX_PATH")}}))
sys.exit(int(os.environ.get("EXIT_WITH", "0")))
"""


def _package(prefix: Path, name: str, executables: dict[str, str | None]) -> None:
    """Register `name` in prefix's ament index; write lib/<name>/<exe> (None: not executable)."""
    (prefix / INDEX).mkdir(parents=True, exist_ok=True)
    (prefix / INDEX / name).write_text("")
    for relative, text in executables.items():
        path = prefix / "lib" / name / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text if text is not None else "not executable\n")
        path.chmod(0o755 if text is not None else 0o644)


@pytest.fixture
def fake_prefixes(tmp_path: Path) -> tuple[Path, Path]:
    overlay, underlay = tmp_path / "overlay", tmp_path / "underlay"
    _package(underlay, "pkg_a", {"echo_args": ECHO_ARGS, "README": None})
    _package(underlay, "pkg_b", {"tool": ECHO_ARGS, "sub/nested": ECHO_ARGS})
    _package(underlay, "no_exes", {})
    _package(underlay, "dupes", {"x/run": ECHO_ARGS, "y/run": ECHO_ARGS})
    _package(overlay, "pkg_b", {"tool": ECHO_ARGS, "overlay_only": ECHO_ARGS})
    return overlay, underlay


def _env(*prefixes: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "AMENT_PREFIX_PATH"}
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(map(str, prefixes))
    env["PATH"] = "/usr/bin:/bin"  # no other ros2 on PATH
    env.update(extra)
    return env


def _run(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(FRONT_END), *args], env=env,
                          capture_output=True, text=True, timeout=60, check=False)


def test_resolves_through_the_index_first_prefix_wins(fake_prefixes: tuple[Path, Path]) -> None:
    overlay, underlay = fake_prefixes
    env = _env(overlay, underlay)
    tool = front_end.resolve_executable("pkg_b", "tool", environ=env)
    assert tool.prefix == overlay and tool.path == overlay / "lib" / "pkg_b" / "tool"
    # pkg_b's prefix is the overlay, so the underlay's nested executable is not visible...
    with pytest.raises(front_end.Ros2FrontEndError, match="No executable 'nested'"):
        front_end.resolve_executable("pkg_b", "nested", environ=env)
    # ...but without the overlay it is found in the sub-folder, like ros2pkg walks it.
    nested = front_end.resolve_executable("pkg_b", "nested", environ=_env(underlay))
    assert nested.path == underlay / "lib" / "pkg_b" / "sub" / "nested"
    echo = front_end.resolve_executable("pkg_a", "echo_args", environ=env)
    assert echo.prefix == underlay


def test_exact_name_and_executable_bit(fake_prefixes: tuple[Path, Path]) -> None:
    env = _env(*fake_prefixes)
    for wrong in ("echo", "echo_args.py", "ECHO_ARGS", "README"):
        with pytest.raises(front_end.Ros2FrontEndError) as error:
            front_end.resolve_executable("pkg_a", wrong, environ=env)
        # The listing names the executable that exists, and not the non-executable file.
        assert "  echo_args" in str(error.value)
        assert "README" not in str(error.value).split("Executables of")[1]


def test_unknown_package_lists_packages_with_executables(
        fake_prefixes: tuple[Path, Path]) -> None:
    with pytest.raises(front_end.Ros2FrontEndError) as error:
        front_end.resolve_executable("nope", "x", environ=_env(*fake_prefixes))
    listing = str(error.value).split("Packages with executables:\n")[1].split()
    assert listing == ["dupes", "pkg_a", "pkg_b"]  # no_exes has none


def test_ambiguous_name_is_an_error(fake_prefixes: tuple[Path, Path]) -> None:
    with pytest.raises(front_end.Ros2FrontEndError, match="Multiple executables 'run'"):
        front_end.resolve_executable("dupes", "run", environ=_env(*fake_prefixes))


def test_empty_ament_prefix_path_is_explained() -> None:
    with pytest.raises(front_end.Ros2FrontEndError, match="AMENT_PREFIX_PATH is empty"):
        front_end.resolve_executable("pkg_a", "x", environ={})


def test_run_passes_arguments_and_exit_code(fake_prefixes: tuple[Path, Path]) -> None:
    args = ["a", "b c", "--help", "--ros-args", "-p", "rate:=617", "--prefix", "x", ""]
    result = _run(["run", "pkg_a", "echo_args", *args], _env(*fake_prefixes, EXIT_WITH="7"))
    assert result.returncode == 7, result.stderr
    assert json.loads(result.stdout)["argv"] == args


def test_run_with_prefix_command(fake_prefixes: tuple[Path, Path]) -> None:
    result = _run(["run", "--prefix", "env PREFIX_MARKER=was-here", "pkg_a", "echo_args", "z"],
                  _env(*fake_prefixes))
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out == {**out, "argv": ["z"], "marker": "was-here"}


def test_errors_exit_non_zero_with_listing(fake_prefixes: tuple[Path, Path]) -> None:
    env = _env(*fake_prefixes)
    unknown_exe = _run(["run", "pkg_b", "does_not_exist"], env)
    assert unknown_exe.returncode == 1
    assert "No executable 'does_not_exist'" in unknown_exe.stderr
    assert "  overlay_only\n  tool" in unknown_exe.stderr
    unknown_pkg = _run(["run", "nope", "x"], env)
    assert unknown_pkg.returncode == 1
    assert "Package 'nope' not found" in unknown_pkg.stderr
    assert "  pkg_a" in unknown_pkg.stderr
    usage = _run(["run", "pkg_a"], env)
    assert usage.returncode == 2 and "executable" in usage.stderr


@pytest.mark.parametrize("verb", ["topic", "node", "bag", "launch", "pkg", "daemon"])
def test_other_verbs_need_a_ros_installation(verb: str, tmp_path: Path) -> None:
    result = _run([verb, "list"], _env(tmp_path))
    assert result.returncode == 1
    assert f"ros2 {verb}: this command needs a ROS 2 installation" in result.stderr
    assert "ros2 run" in result.stderr


def test_help_and_no_verb(tmp_path: Path) -> None:
    assert _run(["--help"], _env(tmp_path)).returncode == 0
    bare = _run([], _env(tmp_path))
    assert bare.returncode == 2 and "run" in bare.stderr


def test_a_real_ros2cli_on_path_runs_instead(tmp_path: Path) -> None:
    real_bin = tmp_path / "opt_ros" / "bin"
    real_bin.mkdir(parents=True)
    real = real_bin / "ros2"
    real.write_text("#!/bin/sh\necho \"real ros2cli: $*\"\nexit 3\n")
    real.chmod(0o755)
    ours_bin = tmp_path / "venv_bin"
    ours_bin.mkdir()
    shutil.copy2(FRONT_END, ours_bin / "ros2")
    env = _env(tmp_path)
    # Our copy comes first on PATH (an activated venv), the real one later: real one runs.
    env["PATH"] = os.pathsep.join([str(ours_bin), str(real_bin), "/usr/bin", "/bin"])
    result = subprocess.run([sys.executable, str(ours_bin / "ros2"), "topic", "list"],
                            env=env, capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 3
    assert result.stdout.strip() == "real ros2cli: topic list"


def test_copies_of_the_front_end_on_path_are_not_mistaken_for_ros2cli(tmp_path: Path) -> None:
    other_copy = tmp_path / "elsewhere"
    other_copy.mkdir()
    shutil.copy2(FRONT_END, other_copy / "ros2")
    env = _env(tmp_path)
    env["PATH"] = os.pathsep.join([str(other_copy), "/usr/bin", "/bin"])
    result = _run(["topic", "list"], env)
    assert result.returncode == 1 and "needs a ROS 2 installation" in result.stderr


def test_default_environment_appends_the_venv(tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    (venv / INDEX).mkdir(parents=True)
    assert front_end.default_environment({}, venv_prefix=venv)["AMENT_PREFIX_PATH"] == str(venv)
    env = front_end.default_environment({"AMENT_PREFIX_PATH": "/ws/install"}, venv_prefix=venv)
    assert env["AMENT_PREFIX_PATH"] == f"/ws/install{os.pathsep}{venv}"
    same = front_end.default_environment({"AMENT_PREFIX_PATH": str(venv)}, venv_prefix=venv)
    assert same["AMENT_PREFIX_PATH"] == str(venv)
    not_a_prefix = front_end.default_environment({}, venv_prefix=tmp_path / "plain")
    assert "AMENT_PREFIX_PATH" not in not_a_prefix


# --------------------------------------------------------------- the installed front end


def _venv_ros2(project_venv: Path) -> Path:
    ros2 = project_venv / "bin" / "ros2"
    if not ros2.exists():
        real = front_end.find_real_ros2(os.environ, self_path=None)
        assert real is not None, "neither the venv's ros2 front end nor a real ros2 exists"
        pytest.skip(f"a real ros2cli ({real}) is installed, so the venv has no front end")
    return ros2


def _clean_env() -> dict[str, str]:
    """The user's environment without AMENT_PREFIX_PATH: the front end must supply it."""
    return {k: v for k, v in os.environ.items() if k != "AMENT_PREFIX_PATH"}


def test_venv_ros2_runs_a_package_executable_with_arguments(project_venv: Path) -> None:
    result = subprocess.run([str(_venv_ros2(project_venv)), "run", "mbc_plant", "modal_table",
                             "--help"], env=_clean_env(), capture_output=True, text=True,
                            timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: modal_table")


def test_venv_ros2_unknown_executable_lists_available(project_venv: Path) -> None:
    result = subprocess.run([str(_venv_ros2(project_venv)), "run", "mbc_profiles",
                             "does_not_exist"], env=_clean_env(), capture_output=True,
                            text=True, timeout=120, check=False)
    assert result.returncode != 0
    assert "No executable 'does_not_exist' found in package 'mbc_profiles'" in result.stderr
    assert "  sweep_batch" in result.stderr


def test_venv_ros2_resolves_to_the_venv_lib_folder(project_venv: Path) -> None:
    result = subprocess.run([str(_venv_ros2(project_venv)), "run", "--prefix", "echo",
                             "mbc_profiles", "sweep_batch", "--x"], env=_clean_env(),
                            capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == [str(project_venv / "lib" / "mbc_profiles" / "sweep_batch"),
                                     "--x"]
