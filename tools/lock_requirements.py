"""Resolve requirements/dev.txt into the fully pinned requirements/lock.txt (`make lock`).

A scratch virtual environment is created with the given interpreter, the top-level pins are
installed into it, and every distribution pip installed there is written as `name==version`.
Distributions that pip did not install are left out: the ROS wheels carry their own
`*.egg-info` records (e.g. `rclpy`, `std_msgs`) that are not packages on any index.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

_LIST_PIP_INSTALLED = r"""
import importlib.metadata as md, json, pathlib
rows = []
for dist in md.distributions():
    path = pathlib.Path(str(dist._path))  # the .dist-info / .egg-info folder
    installer = (dist.read_text("INSTALLER") or "").strip()
    if path.suffix == ".dist-info" and installer == "pip":
        rows.append([dist.metadata["Name"], dist.version])
print(json.dumps(sorted(rows, key=lambda r: r[0].lower())))
"""


def resolve(python: str, requirements: Path) -> list[tuple[str, str]]:
    """Install `requirements` into a scratch venv and list what pip installed there."""
    with tempfile.TemporaryDirectory(prefix="mbc-lock-") as scratch:
        venv = Path(scratch) / "venv"
        subprocess.run([python, "-m", "venv", str(venv)], check=True)
        venv_python = str(venv / "bin" / "python")
        subprocess.run([venv_python, "-m", "pip", "install", "--quiet", "--no-input",
                        "--disable-pip-version-check", "-r", str(requirements)], check=True)
        listed = subprocess.run([venv_python, "-c", _LIST_PIP_INSTALLED], check=True,
                                capture_output=True, text=True).stdout
    return [(str(name), str(version)) for name, version in json.loads(listed.splitlines()[-1])]


def render(pins: Sequence[tuple[str, str]], *, source: Path, python_version: str) -> str:
    """The lock file text."""
    header = (
        "# Fully resolved, pinned set installed by `make venv` (CPython "
        f"{python_version}).\n"
        f"# Generated from {source.as_posix()} by `make lock` (tools/lock_requirements.py);"
        " do not edit by hand.\n")
    return header + "".join(f"{name}=={version}\n" for name, version in pins)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--python", default=sys.executable, help="interpreter of the venv")
    parser.add_argument("--input", type=Path, required=True, help="top-level requirements")
    parser.add_argument("--output", type=Path, required=True, help="lock file to write")
    args = parser.parse_args(argv)
    version = subprocess.run(
        [args.python, "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
        check=True, capture_output=True, text=True).stdout.strip()
    pins = resolve(args.python, args.input)
    args.output.write_text(render(pins, source=args.input, python_version=version))
    print(f"lock: wrote {len(pins)} pins to {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
