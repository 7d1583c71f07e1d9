"""tools/ament_venv: setup.py reading, the lib/<pkg>/ layout, and the AMENT_PREFIX_PATH hooks."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tools.ament_venv import ament_venv

SETUP_PY = textwrap.dedent("""
    from glob import glob
    from setuptools import setup
    setup(
        name="demo_pkg",
        version="1.2.3",
        packages=["demo_pkg"],
        data_files=[
            ("share/ament_index/resource_index/packages", ["resource/demo_pkg"]),
            ("share/demo_pkg", ["package.xml"]),
            ("share/demo_pkg/config", sorted(glob("config/*.yaml"))),
        ],
        entry_points={"console_scripts": [
            "hello = demo_pkg.cli:main",
            "nested = demo_pkg.cli:Runner.run",
        ]},
    )
""")

CLI_PY = textwrap.dedent("""
    import sys
    def main():
        print("hello", *sys.argv[1:])
        return 4
    class Runner:
        @staticmethod
        def run():
            print("nested ran")
            return 0
""")


@pytest.fixture
def demo_package(tmp_path: Path) -> Path:
    package = tmp_path / "src" / "demo_pkg"
    (package / "demo_pkg").mkdir(parents=True)
    (package / "demo_pkg" / "__init__.py").write_text("")
    (package / "demo_pkg" / "cli.py").write_text(CLI_PY)
    (package / "resource").mkdir()
    (package / "resource" / "demo_pkg").write_text("")
    (package / "config").mkdir()
    (package / "config" / "a.yaml").write_text("a: 1\n")
    (package / "config" / "b.yaml").write_text("b: 2\n")
    (package / "package.xml").write_text("<package format=\"3\"><name>demo_pkg</name></package>")
    (package / "setup.py").write_text(SETUP_PY)
    return package


def test_read_setup_like_colcon(demo_package: Path) -> None:
    data = ament_venv.read_setup(demo_package, python=Path(sys.executable))
    assert (data.name, data.version) == ("demo_pkg", "1.2.3")
    assert dict(data.data_files) == {
        "share/ament_index/resource_index/packages": ("resource/demo_pkg",),
        "share/demo_pkg": ("package.xml",),
        "share/demo_pkg/config": ("config/a.yaml", "config/b.yaml"),
    }
    assert data.console_scripts == (
        ament_venv.EntryPoint("hello", "demo_pkg.cli", "main"),
        ament_venv.EntryPoint("nested", "demo_pkg.cli", "Runner.run"),
    )
    assert not (demo_package / "build").exists()  # nothing was built


def test_read_setup_reports_a_broken_setup_py(tmp_path: Path) -> None:
    (tmp_path / "setup.py").write_text("raise RuntimeError('broken on purpose')\n")
    with pytest.raises(ament_venv.AmentVenvError, match="broken on purpose"):
        ament_venv.read_setup(tmp_path, python=Path(sys.executable))
    with pytest.raises(ament_venv.AmentVenvError, match=r"no setup\.py"):
        ament_venv.read_setup(tmp_path / "missing", python=Path(sys.executable))


@pytest.mark.parametrize(("spec", "expected"), [
    ("a = m:f", ament_venv.EntryPoint("a", "m", "f")),
    ("sweep_batch=mbc_profiles.sweep_batch:main",
     ament_venv.EntryPoint("sweep_batch", "mbc_profiles.sweep_batch", "main")),
    ("x = p.q:C.run [extra1, extra2]", ament_venv.EntryPoint("x", "p.q", "C.run")),
    ("mod_only = p.q", ament_venv.EntryPoint("mod_only", "p.q", None)),
])
def test_parse_entry_point(spec: str, expected: ament_venv.EntryPoint) -> None:
    assert ament_venv.parse_entry_point(spec) == expected


@pytest.mark.parametrize("spec", ["no_equals", "= m:f", "a = :f", "a = m:f:g"])
def test_parse_entry_point_rejects(spec: str) -> None:
    with pytest.raises(ament_venv.AmentVenvError, match="console_scripts entry"):
        ament_venv.parse_entry_point(spec)


def _layout(prefix: Path, package: Path) -> list[Path]:
    setup = ament_venv.read_setup(package, python=Path(sys.executable))
    return ament_venv.install_layout(prefix, package, setup, python=Path(sys.executable))


def test_install_layout_is_what_ros_expects(tmp_path: Path, demo_package: Path) -> None:
    prefix = tmp_path / "prefix"
    (prefix / "bin").mkdir(parents=True)
    pip_copy = prefix / "bin" / "hello"  # what pip writes for the entry point
    pip_copy.write_text("#!/x/python\nfrom demo_pkg.cli import main\nmain()\n")
    unrelated = prefix / "bin" / "nested"
    unrelated.write_text("#!/bin/sh\necho someone else's tool\n")
    written = _layout(prefix, demo_package)

    marker = prefix / "share/ament_index/resource_index/packages/demo_pkg"
    assert marker.is_symlink() and marker.resolve() == demo_package / "resource" / "demo_pkg"
    assert (prefix / "share/demo_pkg/package.xml").resolve() == demo_package / "package.xml"
    assert sorted(p.name for p in (prefix / "share/demo_pkg/config").iterdir()) == \
        ["a.yaml", "b.yaml"]
    hello = prefix / "lib" / "demo_pkg" / "hello"
    assert os.access(hello, os.X_OK) and hello.read_text().startswith(f"#!{sys.executable}\n")
    assert set(written) == {marker, prefix / "share/demo_pkg/package.xml",
                            prefix / "share/demo_pkg/config/a.yaml",
                            prefix / "share/demo_pkg/config/b.yaml",
                            hello, prefix / "lib" / "demo_pkg" / "nested"}
    assert not pip_copy.exists()  # package executables are not left on PATH
    assert unrelated.exists()     # ...but nothing else is touched

    env = {**os.environ, "PYTHONPATH": str(demo_package)}
    run = subprocess.run([str(hello), "a", "b c"], env=env, capture_output=True, text=True,
                         timeout=60, check=False)
    assert (run.returncode, run.stdout) == (4, "hello a b c\n")
    nested = subprocess.run([str(prefix / "lib" / "demo_pkg" / "nested")], env=env,
                            capture_output=True, text=True, timeout=60, check=False)
    assert (nested.returncode, nested.stdout) == (0, "nested ran\n")


def test_reinstall_removes_the_previous_layout(tmp_path: Path, demo_package: Path) -> None:
    prefix = tmp_path / "prefix"
    _layout(prefix, demo_package)
    (demo_package / "config" / "b.yaml").unlink()
    setup_py = demo_package / "setup.py"
    setup_py.write_text(setup_py.read_text().replace('"hello = ', '"renamed = '))
    _layout(prefix, demo_package)
    lib = prefix / "lib" / "demo_pkg"
    assert sorted(p.name for p in lib.iterdir()) == ["nested", "renamed"]
    assert sorted(p.name for p in (prefix / "share/demo_pkg/config").iterdir()) == ["a.yaml"]
    manifest = (prefix / "share/ament_venv/demo_pkg.files").read_text().splitlines()
    assert "lib/demo_pkg/renamed" in manifest and "lib/demo_pkg/hello" not in manifest


def test_copy_mode_copies(tmp_path: Path, demo_package: Path) -> None:
    prefix = tmp_path / "prefix"
    setup = ament_venv.read_setup(demo_package, python=Path(sys.executable))
    ament_venv.install_layout(prefix, demo_package, setup, python=Path(sys.executable),
                              symlink=False)
    xml = prefix / "share/demo_pkg/package.xml"
    assert not xml.is_symlink() and xml.read_text() == (demo_package / "package.xml").read_text()


def test_long_interpreter_paths_get_a_trampoline(tmp_path: Path) -> None:
    deep = tmp_path.joinpath(*["d" * 30] * 5, "with space")
    deep.mkdir(parents=True)
    python = deep / "python"
    python.symlink_to(sys.executable)
    assert ament_venv.shebang(python).startswith("#!/bin/sh\n")
    script = tmp_path / "tool"
    script.write_text(ament_venv.shebang(python) + "import sys\nprint(sys.argv[1:])\n")
    script.chmod(0o755)
    run = subprocess.run([str(script), "x y"], capture_output=True, text=True, timeout=60,
                         check=False)
    assert (run.returncode, run.stdout) == (0, "['x y']\n")
    assert ament_venv.shebang(Path("/usr/bin/python3")) == "#!/usr/bin/python3\n"


@pytest.fixture
def scratch_venv(tmp_path: Path) -> Path:
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                   timeout=120)
    return venv


def _bash(script: str, env: dict[str, str]) -> str:
    result = subprocess.run(["bash", "-c", script], env=env, capture_output=True, text=True,
                            timeout=60, check=False)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_activate_sets_and_deactivate_restores(scratch_venv: Path) -> None:
    python = scratch_venv / "bin" / "python"
    ament_venv.configure_environment(scratch_venv, python=python)
    ament_venv.configure_environment(scratch_venv, python=python)  # idempotent
    assert (scratch_venv / "bin" / "activate").read_text().count(ament_venv.ACTIVATE_BEGIN) == 1
    base = {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/")}
    show = 'echo "${AMENT_PREFIX_PATH-<unset>}"'
    script = (f"{show}; source {scratch_venv}/bin/activate; {show}; "
              f"source {scratch_venv}/bin/activate; {show}; deactivate; {show}")
    # A venv's VIRTUAL_ENV is the path it was created at.
    assert _bash(script, base).splitlines() == [
        "<unset>", str(scratch_venv), str(scratch_venv), "<unset>"]
    overlay = {**base, "AMENT_PREFIX_PATH": "/ws/install"}
    assert _bash(script, overlay).splitlines() == [
        "/ws/install", f"{scratch_venv}:/ws/install", f"{scratch_venv}:/ws/install",
        "/ws/install"]
    # deactivate also still does the venv's own job.
    assert _bash(f"source {scratch_venv}/bin/activate; deactivate; "
                 'echo "${VIRTUAL_ENV-<unset>}"', base).strip() == "<unset>"


def test_pth_hook_appends_the_venv_prefix(scratch_venv: Path) -> None:
    python = scratch_venv / "bin" / "python"
    ament_venv.configure_environment(scratch_venv, python=python)
    code = "import os, sys; print(os.environ['AMENT_PREFIX_PATH']); print(sys.prefix)"
    base = {"PATH": "/usr/bin:/bin"}
    unset = subprocess.run([str(python), "-c", code], env=base, capture_output=True,
                           text=True, timeout=60, check=True).stdout.splitlines()
    assert unset[0] == unset[1]
    overlay = subprocess.run([str(python), "-c", code],
                             env={**base, "AMENT_PREFIX_PATH": "/ws/install"},
                             capture_output=True, text=True, timeout=60,
                             check=True).stdout.splitlines()
    assert overlay[0] == f"/ws/install{os.pathsep}{overlay[1]}"
    present = subprocess.run([str(python), "-c", code],
                             env={**base, "AMENT_PREFIX_PATH": f"{unset[1]}:/other"},
                             capture_output=True, text=True, timeout=60,
                             check=True).stdout.splitlines()
    assert present[0] == f"{unset[1]}:/other"


def test_front_end_installed_only_without_a_real_ros2(tmp_path: Path) -> None:
    prefix = tmp_path / "venv"
    (prefix / "bin").mkdir(parents=True)
    python = Path(sys.executable)
    message = ament_venv.install_front_end(prefix, python=python,
                                           environ={"PATH": f"{prefix / 'bin'}:/usr/bin:/bin"})
    ours = prefix / "bin" / "ros2"
    assert "installed" in message and os.access(ours, os.X_OK)
    assert ours.read_text().startswith(f"#!{python}\n")
    # Re-installing with our own copy on PATH still counts as "no real ros2".
    ament_venv.install_front_end(prefix, python=python,
                                 environ={"PATH": f"{prefix / 'bin'}:/usr/bin:/bin"})
    assert ours.exists()
    real_bin = tmp_path / "opt" / "bin"
    real_bin.mkdir(parents=True)
    (real_bin / "ros2").write_text("#!/bin/sh\necho real\n")
    (real_bin / "ros2").chmod(0o755)
    message = ament_venv.install_front_end(
        prefix, python=python, environ={"PATH": f"{prefix / 'bin'}:{real_bin}:/usr/bin"})
    assert "real ros2cli found" in message and str(real_bin / "ros2") in message
    assert not ours.exists()  # never shadows the real one
