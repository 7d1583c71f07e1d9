"""Where a sweep's outputs go: `<root>/<sweep-id>/` with summary.json, and a `latest` link."""

from __future__ import annotations

import datetime as dt
import os
from importlib import metadata
from pathlib import Path

DEFAULT_OUTPUT_ROOT = Path("bags")
"""Relative to the working directory (the repository root under `make sweep`)."""

_DISTRIBUTIONS = ("mbc_profiles", "mbc_plant", "mbc_daq", "numpy", "scipy", "ros-rclpy", "mcap")


def new_sweep_id(engine: str, *, now: dt.datetime | None = None) -> str:
    """Sortable, readable id, e.g. '20261213-091502-batch' (UTC)."""
    stamp = (now or dt.datetime.now(dt.UTC)).strftime("%Y%m%d-%H%M%S")
    return f"{stamp}-{engine}"


def software_versions() -> dict[str, str]:
    """Versions of our packages and the libraries the figures depend on."""
    versions: dict[str, str] = {}
    for name in _DISTRIBUTIONS:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def update_latest_link(sweep_dir: Path) -> Path:
    """Point `<root>/latest` at this sweep (relative symlink, replaced atomically)."""
    link = sweep_dir.parent / "latest"
    tmp = sweep_dir.parent / f".latest.{os.getpid()}"
    tmp.unlink(missing_ok=True)
    tmp.symlink_to(sweep_dir.name)
    os.replace(tmp, link)
    return link
