"""Arm files on disk: the paper's two shipped in ``share/mbc_plant/arms/``, or a user's.

The format and its reader are mbc_plant.core.arm_model (no paths, no ROS); this module finds
the shipped files through the ament index, like the packages' config files, and reads any
file by path. docs/ARM_AND_TASK_FILES.md documents every field.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

from ament_index_python.packages import get_package_share_directory

from mbc_plant.core.arm_model import ArmModel, ArmModelError, arm_from_text
from mbc_plant.core.definition_io import load_yaml_mapping

ARMS_DIR = "arms"
"""The shipped arm files' directory under share/mbc_plant/."""


def shipped_arms_dir() -> Path:
    return Path(get_package_share_directory("mbc_plant")) / ARMS_DIR


def _read(path: str | Path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ArmModelError(f"arm file {path}: cannot be read ({err})") from None


def load_arm_file(path: str | Path) -> ArmModel:
    """Read and validate an arm file (ArmModelError naming the file and the field)."""
    return arm_from_text(_read(path), source=f"arm file {path}")


def read_arm_mapping(path: str | Path) -> dict[str, Any]:
    """An arm file's fields as written (its material names and all), validated: the base a
    calibrated arm is written from (mbc_plant.core.arm_update)."""
    load_arm_file(path)
    return load_yaml_mapping(_read(path), source=f"arm file {path}")


@functools.cache
def shipped_arm_files() -> dict[str, Path]:
    """The shipped arm files by arm name, in file-name order."""
    files = {load_arm_file(path).key: path
             for path in sorted(shipped_arms_dir().glob("*.yaml"))}
    if not files:
        raise ArmModelError(f"no arm files in {shipped_arms_dir()}: reinstall mbc_plant")
    return files


@functools.cache
def paper_arms() -> dict[str, ArmModel]:
    """The shipped arms (the paper's L363 and L500) by name, in file-name order."""
    return {key: load_arm_file(path) for key, path in shipped_arm_files().items()}


def paper_arm(key: str) -> ArmModel:
    """A shipped arm by name; the error lists the shipped ones."""
    arms = paper_arms()
    if key not in arms:
        raise ArmModelError(f"unknown arm {key!r}; shipped arms: {', '.join(arms)} (or give "
                            "an arm file)")
    return arms[key]
