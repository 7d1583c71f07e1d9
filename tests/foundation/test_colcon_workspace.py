"""ros2_ws/ is a colcon workspace over src/: it builds, its install/ resolves executables, and
`colcon test` runs each package's tests (tests/<package>/, linked from src/<package>/test/)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.foundation._support import PACKAGE_NAMES, REPO_ROOT

pytestmark = pytest.mark.slow


def test_ros2_ws_src_points_at_the_packages() -> None:
    link = REPO_ROOT / "ros2_ws" / "src"
    assert link.is_symlink() and os.readlink(link) == "../src"  # relative: works in any clone
    for package in PACKAGE_NAMES:
        assert (link / package / "package.xml").is_file()


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory: pytest.TempPathFactory, project_venv: Path) -> Path:
    """`colcon build` of a copy of ros2_ws/ (and the src/ it points at); its install/."""
    colcon = shutil.which("colcon") or str(project_venv / "bin" / "colcon")
    root = tmp_path_factory.mktemp("colcon")
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", ".mypy_cache")
    shutil.copytree(REPO_ROOT / "src", root / "src", symlinks=True, ignore=ignore)
    # src/<package>/test/ links ../../../tests: `colcon test` runs the repository's tests
    shutil.copytree(REPO_ROOT / "tests", root / "tests", symlinks=True, ignore=ignore)
    shutil.copy2(REPO_ROOT / "pyproject.toml", root / "pyproject.toml")
    workspace = root / "ros2_ws"
    workspace.mkdir()
    os.symlink(os.readlink(REPO_ROOT / "ros2_ws" / "src"), workspace / "src")
    result = subprocess.run(
        [colcon, "build", "--event-handlers", "console_cohesion+", "summary+"],
        cwd=workspace, capture_output=True, text=True, timeout=300, check=False,
        env={**os.environ, "COLCON_HOME": str(root / "colcon_home")})
    assert result.returncode == 0, f"colcon build failed:\n{result.stdout}\n{result.stderr}"
    for package in PACKAGE_NAMES:
        assert f"Finished <<< {package}" in result.stdout
    return workspace / "install"


def _in_sourced_shell(install: Path, command: str) -> subprocess.CompletedProcess[str]:
    # A fresh shell as a user would have it (venv on PATH, nothing sourced yet): source the
    # workspace, then run.
    script = f'source "{install}/setup.bash" && {command}'
    env = {k: v for k, v in os.environ.items()
           if k not in {"AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH", "PYTHONPATH"}}
    env["PATH"] = f"{REPO_ROOT / '.venv' / 'bin'}{os.pathsep}{env.get('PATH', '/usr/bin:/bin')}"
    return subprocess.run(["bash", "-c", script], env=env, capture_output=True, text=True,
                          timeout=120, check=False)


def test_ament_index_resolves_to_the_colcon_install(colcon_install: Path) -> None:
    result = _in_sourced_shell(
        colcon_install,
        "python -c 'from ament_index_python.packages import get_package_prefix as p; "
        "print(p(\"mbc_profiles\"))' && ros2 run --prefix echo mbc_profiles sweep_batch")
    assert result.returncode == 0, result.stderr
    prefix, executable = result.stdout.split()
    assert Path(prefix) == colcon_install / "mbc_profiles"
    assert Path(executable) == colcon_install / "mbc_profiles" / "lib" / "mbc_profiles" / \
        "sweep_batch"
    assert os.access(executable, os.X_OK)


def test_colcon_installed_executable_runs(colcon_install: Path) -> None:
    result = _in_sourced_shell(
        colcon_install,
        "ros2 run mbc_plant modal_table --help && python -c "
        "'import mbc_plant, mbc_profiles; print(mbc_plant.__file__); print(mbc_profiles.__file__)'")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith("usage: modal_table")
    # The code imported is the colcon install's copy, not the venv's editable source tree.
    assert all(Path(line).is_relative_to(colcon_install) for line in lines[-2:])


def test_colcon_install_has_the_ament_layout(colcon_install: Path) -> None:
    for package in PACKAGE_NAMES:
        prefix = colcon_install / package
        assert (prefix / "share" / "ament_index" / "resource_index" / "packages" /
                package).is_file()
        assert (prefix / "share" / package / "package.xml").is_file()
        assert (prefix / "share" / package / "config" / "README.md").is_file()


def test_each_package_links_its_tests_for_colcon() -> None:
    """src/<package>/test/ holds the package's tests (a link to tests/<package>/) and the
    shared harness (a link to tests/conftest.py); setup.py's test extra makes colcon use
    pytest."""
    for package in PACKAGE_NAMES:
        test_dir = REPO_ROOT / "src" / package / "test"
        assert os.readlink(test_dir / package) == f"../../../tests/{package}"
        assert os.readlink(test_dir / "conftest.py") == "../../../tests/conftest.py"
        assert any((test_dir / package).glob("test_*.py"))
        assert 'extras_require={"test": ["pytest"]}' in \
            (REPO_ROOT / "src" / package / "setup.py").read_text(encoding="utf-8")


COLCON_TEST_SELECTION = "laminate or butterworth or profiles_doe or ros_take"
"""A few tests of each package (the whole of them is `make test`'s job): numeric cores and,
in mbc_plant, ROS tests that need the harness's fixtures from tests/conftest.py."""


def test_colcon_test_runs_each_packages_tests(colcon_install: Path, project_venv: Path) -> None:
    colcon = shutil.which("colcon") or str(project_venv / "bin" / "colcon")
    workspace = colcon_install.parent
    env = {**os.environ, "COLCON_HOME": str(workspace.parent / "colcon_home")}
    test = subprocess.run(
        [colcon, "test", "--event-handlers", "console_cohesion+", "summary+",
         "--pytest-args", "-k", COLCON_TEST_SELECTION],
        cwd=workspace, capture_output=True, text=True, timeout=600, check=False, env=env)
    assert test.returncode == 0, f"colcon test failed:\n{test.stdout}\n{test.stderr}"
    result = subprocess.run([colcon, "test-result", "--all"], cwd=workspace,
                            capture_output=True, text=True, timeout=60, check=False, env=env)
    assert result.returncode == 0, f"{result.stdout}\n{result.stderr}"
    counts: dict[str, str] = {}
    for line in result.stdout.splitlines():
        # build/<package>/pytest.xml: N tests, 0 errors, 0 failures, 0 skipped
        path, _, figures = line.partition(": ")
        if path.endswith("pytest.xml"):
            counts[Path(path).parent.name] = figures
    assert set(counts) == set(PACKAGE_NAMES), result.stdout
    for package, figures in counts.items():
        assert re.fullmatch(r"[1-9][0-9]* tests, 0 errors, 0 failures, 0 skipped", figures), \
            (package, figures)
