"""ament_python package mbc_plant: built by colcon or by tools/ament_venv (make venv)."""

from __future__ import annotations

from glob import glob
from os.path import isfile

from setuptools import find_packages, setup

PACKAGE_NAME = "mbc_plant"

setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE_NAME, PACKAGE_NAME + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE_NAME]),
        ("share/" + PACKAGE_NAME, ["package.xml"]),
        ("share/" + PACKAGE_NAME + "/config", sorted(f for f in glob("config/*") if isfile(f))),
        ("share/" + PACKAGE_NAME + "/arms", sorted(glob("arms/*.yaml"))),
        ("share/" + PACKAGE_NAME + "/examples", sorted(glob("examples/*.yaml"))),
    ],
    # Runtime dependencies are declared in package.xml (rosdep) and pinned for the venv in
    # requirements/; none are listed here so that pip never resolves ROS packages by itself.
    install_requires=[],
    # `colcon test` runs pytest (colcon picks it because of this test extra) in this
    # directory: test/ links the repository's tests/mbc_plant/ and tests/conftest.py (the
    # ROS test harness); pytest's configuration is the repository's pyproject.toml.
    extras_require={"test": ["pytest"]},
    zip_safe=False,
    maintainer="mbc-rig maintainers",
    maintainer_email="mbc-rig@example.com",
    description=(
        "Plant of the MBC rig emulator: servo speed loop, motor, harmonic drive and the "
        "reduced-modal flexible composite arm; publishes joint state and the sensor-point"
        " acceleration."
    ),
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "modal_table = mbc_plant.modal_table:main",
            "plant = mbc_plant.plant_node:main",
        ],
    },
)
