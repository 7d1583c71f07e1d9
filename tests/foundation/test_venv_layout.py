"""The project venv made by `make venv`: a ROS prefix with the three packages, editable."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.foundation._support import PACKAGE_NAMES, REPO_ROOT
from tools.ament_venv import ament_venv

INDEX = Path("share", "ament_index", "resource_index", "packages")


@pytest.mark.parametrize("package", PACKAGE_NAMES)
def test_ament_index_and_share(project_venv: Path, package: str) -> None:
    marker = project_venv / INDEX / package
    assert marker.is_file()
    share = project_venv / "share" / package
    # Symlinked to the source tree, so edits to package.xml or a params file take effect.
    assert (share / "package.xml").resolve() == REPO_ROOT / "src" / package / "package.xml"
    config_sources = sorted(p.name for p in (REPO_ROOT / "src" / package / "config").iterdir()
                            if p.is_file())
    assert sorted(p.name for p in (share / "config").iterdir()) == config_sources


@pytest.mark.parametrize("package", PACKAGE_NAMES)
def test_executables_in_lib_package(project_venv: Path, package: str) -> None:
    setup = ament_venv.read_setup(REPO_ROOT / "src" / package, python=Path(sys.executable))
    lib = project_venv / "lib" / package
    for entry in setup.console_scripts:
        exe = lib / entry.name
        assert exe.is_file() and os.access(exe, os.X_OK), exe
        assert exe.read_text().splitlines()[0] == f"#!{project_venv / 'bin' / 'python'}"
        assert not (project_venv / "bin" / entry.name).exists()  # not on PATH
    listed = sorted(p.name for p in lib.iterdir()) if lib.is_dir() else []
    assert listed == sorted(e.name for e in setup.console_scripts)


def test_ament_index_python_sees_the_venv(project_venv: Path) -> None:
    # A plain child interpreter of the venv, with no AMENT_PREFIX_PATH given: the .pth hook
    # puts the venv on it, so ament_index_python (as rclpy nodes use it) finds our packages.
    code = ("from ament_index_python.packages import get_package_prefix, "
            "get_package_share_directory as share\n"
            "for p in ('mbc_plant', 'mbc_daq', 'mbc_profiles'):\n"
            "    print(get_package_prefix(p), share(p))\n")
    env = {k: v for k, v in os.environ.items() if k != "AMENT_PREFIX_PATH"}
    result = subprocess.run([str(project_venv / "bin" / "python"), "-c", code], env=env,
                            capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == [
        f"{project_venv} {project_venv / 'share' / p}" for p in PACKAGE_NAMES]


def test_packages_are_editable(project_venv: Path) -> None:
    for package in PACKAGE_NAMES:
        module = importlib.import_module(package)
        assert module.__file__ is not None
        assert Path(module.__file__).resolve() == \
            REPO_ROOT / "src" / package / package / "__init__.py"


def test_activate_script_sets_ament_prefix_path(project_venv: Path) -> None:
    script = (f'source "{project_venv}/bin/activate"; echo "$AMENT_PREFIX_PATH"; '
              f'command -v ros2; deactivate; echo "${{AMENT_PREFIX_PATH-<unset>}}"')
    env = {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/")}
    result = subprocess.run(["bash", "-c", script], env=env, capture_output=True, text=True,
                            timeout=60, check=False)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0] == str(project_venv)
    assert lines[-1] == "<unset>"
    if (project_venv / "bin" / "ros2").exists():
        assert lines[1] == str(project_venv / "bin" / "ros2")


def test_make_sets_ament_prefix_path_for_its_targets() -> None:
    # `make -s -n` prints without running; the variable make exports is what targets see.
    result = subprocess.run(
        ["make", "-s", "--no-print-directory", "-f", "Makefile", "-p", "-n", "help"],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=60, check=False,
        env={**os.environ, "AMENT_PREFIX_PATH": f"/ws/install:{REPO_ROOT / '.venv'}:/opt/x"})
    exported = [line for line in result.stdout.splitlines()
                if line.startswith("AMENT_PREFIX_PATH :=")]
    assert exported == [f"AMENT_PREFIX_PATH := {REPO_ROOT / '.venv'}:/ws/install:/opt/x"]
