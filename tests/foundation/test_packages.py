"""The three ament_python packages: metadata that agrees, dependencies, ROS-free cores."""

from __future__ import annotations

import configparser
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from tests.foundation._support import PACKAGE_NAMES, REPO_ROOT
from tools.ament_venv import ament_venv

SRC = REPO_ROOT / "src"
MESSAGE_PACKAGES = ("builtin_interfaces", "std_msgs", "sensor_msgs", "geometry_msgs",
                    "std_srvs", "diagnostic_msgs", "rosgraph_msgs")
REQUIRED_EXECUTABLES = {"mbc_plant": {"modal_table"}, "mbc_profiles": {"sweep_batch"}}
ALLOWED_SIBLINGS = {"mbc_plant": set(), "mbc_daq": {"mbc_plant"},
                    "mbc_profiles": {"mbc_plant", "mbc_daq"}}
ROS_MODULES = ("rclpy", "rcl_interfaces", "ament_index_python", "rosidl_runtime_py",
               "launch", "launch_ros", *MESSAGE_PACKAGES)


def _manifest(package: str) -> ET.Element:
    return ET.parse(SRC / package / "package.xml").getroot()


def _deps(root: ET.Element, tag: str) -> set[str]:
    return {(e.text or "").strip() for e in root.iter(tag)}


@pytest.mark.parametrize("package", PACKAGE_NAMES)
def test_package_xml_format_3_ament_python(package: str) -> None:
    root = _manifest(package)
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == package
    assert root.findtext("export/build_type") == "ament_python"
    for required in ("version", "description", "maintainer", "license"):
        assert (root.findtext(required) or "").strip(), f"{package}: <{required}> is empty"
    maintainer = root.find("maintainer")
    assert maintainer is not None and maintainer.get("email")


@pytest.mark.parametrize("package", PACKAGE_NAMES)
def test_package_xml_dependencies(package: str) -> None:
    root = _manifest(package)
    run = _deps(root, "exec_depend") | _deps(root, "depend")
    assert {"rclpy", *MESSAGE_PACKAGES, "python3-numpy", "python3-scipy"} <= run
    assert "python3-pytest" in _deps(root, "test_depend")
    siblings = {d for d in run if d.startswith("mbc_")}
    assert siblings == ALLOWED_SIBLINGS[package]


@pytest.mark.parametrize("package", PACKAGE_NAMES)
def test_setup_agrees_with_package_xml(package: str) -> None:
    setup = ament_venv.read_setup(SRC / package, python=Path(sys.executable))
    assert setup.name == package
    assert setup.version == _manifest(package).findtext("version")
    files = dict(setup.data_files)
    assert files["share/ament_index/resource_index/packages"] == (f"resource/{package}",)
    assert files[f"share/{package}"] == ("package.xml",)
    assert f"share/{package}/config" in files
    assert (SRC / package / "resource" / package).is_file()
    names = {entry.name for entry in setup.console_scripts}
    assert REQUIRED_EXECUTABLES.get(package, set()) <= names
    for entry in setup.console_scripts:
        assert entry.module.startswith(f"{package}.") and entry.attr is not None


@pytest.mark.parametrize("package", PACKAGE_NAMES)
def test_setup_cfg_puts_scripts_in_lib_package(package: str) -> None:
    config = configparser.ConfigParser()
    config.read(SRC / package / "setup.cfg")
    assert config["develop"]["script_dir"] == f"$base/lib/{package}"
    assert config["install"]["install_scripts"] == f"$base/lib/{package}"


@pytest.mark.parametrize("package", PACKAGE_NAMES)
def test_every_python_folder_is_a_regular_package(package: str) -> None:
    # setuptools' find_packages (and so a colcon install) skips folders without __init__.py.
    root = SRC / package / package
    missing = sorted(str(folder.relative_to(SRC)) for folder in [root, *root.rglob("*")]
                     if folder.is_dir() and folder.name != "__pycache__"
                     and any(folder.glob("*.py")) and not (folder / "__init__.py").exists())
    assert missing == [], f"add __init__.py to: {', '.join(missing)}"


def _core_modules() -> list[str]:
    modules = []
    for package in PACKAGE_NAMES:
        core = SRC / package / package / "core"
        for path in sorted(core.rglob("*.py")):
            parts = path.relative_to(SRC / package).with_suffix("").parts
            modules.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return modules


# The AST rule (no ROS import under core/, directly or through our modules) is in
# tests/foundation/test_layering.py; this runtime check also catches dynamic imports.
_IMPORT_WITHOUT_ROS = textwrap.dedent("""
    import importlib, sys
    BLOCKED = set(sys.argv[1].split(","))
    class Block:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ImportError(f"ROS module {name!r} imported by a numeric core")
            return None
    sys.meta_path.insert(0, Block())
    for module in sys.argv[2:]:
        importlib.import_module(module)
    print(len(sys.argv) - 2)
""")


def test_core_modules_import_without_ros() -> None:
    # Transitively, too: every core module imports with rclpy and all messages blocked.
    modules = _core_modules()
    assert "mbc_plant.core.rig" in modules
    result = subprocess.run(
        [sys.executable, "-c", _IMPORT_WITHOUT_ROS, ",".join(ROS_MODULES), *modules],
        capture_output=True, text=True, timeout=120, check=False,
        env={"PATH": "/usr/bin:/bin",
             "PYTHONPATH": ":".join(str(SRC / p) for p in PACKAGE_NAMES)})
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == str(len(modules))
