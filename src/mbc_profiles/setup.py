"""ament_python package mbc_profiles: built by colcon or by tools/ament_venv (make venv)."""

from __future__ import annotations

from glob import glob
from os.path import isfile

from setuptools import find_packages, setup

PACKAGE_NAME = "mbc_profiles"

setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE_NAME, PACKAGE_NAME + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE_NAME]),
        ("share/" + PACKAGE_NAME, ["package.xml"]),
        ("share/" + PACKAGE_NAME + "/config", sorted(f for f in glob("config/*") if isfile(f))),
        ("share/" + PACKAGE_NAME + "/tasks", sorted(glob("tasks/*.yaml"))),
        ("share/" + PACKAGE_NAME + "/examples", sorted(glob("examples/*.yaml"))),
    ],
    # Runtime dependencies are declared in package.xml (rosdep) and pinned for the venv in
    # requirements/; none are listed here so that pip never resolves ROS packages by itself.
    install_requires=[],
    # `colcon test` runs pytest (colcon picks it because of this test extra) in this
    # directory: test/ links the repository's tests/mbc_profiles/ and tests/conftest.py (the
    # ROS test harness); pytest's configuration is the repository's pyproject.toml.
    extras_require={"test": ["pytest"]},
    zip_safe=False,
    maintainer="mbc-rig maintainers",
    maintainer_email="mbc-rig@example.com",
    description=(
        "Motion profiles of the MBC rig emulator: Modification-1/2/3 velocity profiles, "
        "the 12-bit speed-command profile server and the design-of-experiments sweep."
    ),
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "calibrate = mbc_profiles.calibrate:main",
            "server = mbc_profiles.server_standalone:main",
            "sweep = mbc_profiles.sweep_graph:main",
            "sweep_batch = mbc_profiles.sweep_batch:main",
            "compare = mbc_profiles.comparison.cli:main",
        ],
    },
)
