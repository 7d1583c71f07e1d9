#!/usr/bin/env python3
"""A minimal `ros2` command for virtual environments that have no ros2cli.

ros2cli is not published as a wheel, so the project venv (SPEC §4 decision 5) gets this front
end as `<venv>/bin/ros2`. It implements only `ros2 run`, resolved the way ros2run does it:
the ament index on AMENT_PREFIX_PATH gives the package's prefix, and the executable is the
file `<prefix>/lib/<package>/<executable>` with that exact name and the executable bit.
Every other verb exits non-zero with a message saying it needs a ROS 2 installation.

It never shadows a real ros2cli: if another `ros2` is found on PATH, that one runs instead.
Standard library only, so it works before and without the ROS wheels.
"""

from __future__ import annotations

import argparse
import os
import shlex
import shutil
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

FRONT_END_MARKER = "mbc-rig ros2 front end"
"""Text present in this file (and so in every installed copy) to recognise it on PATH."""

DELEGATION_GUARD_ENV = "MBC_ROS2_FRONT_END_DELEGATED"
"""Set when handing over to a real ros2cli, so that a misconfigured PATH cannot loop."""

RESOURCE_INDEX_PACKAGES = Path("share", "ament_index", "resource_index", "packages")

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2


class Ros2FrontEndError(Exception):
    """A `ros2 run` request that cannot be resolved; the message says what exists instead."""


@dataclass(frozen=True)
class ResolvedExecutable:
    """The file `ros2 run <package> <executable>` runs."""

    package: str
    prefix: Path
    path: Path


def ament_prefixes(environ: Mapping[str, str]) -> list[Path]:
    """The prefixes on AMENT_PREFIX_PATH, in order, without empty entries or repeats."""
    seen: set[str] = set()
    prefixes: list[Path] = []
    for entry in environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if entry and entry not in seen:
            seen.add(entry)
            prefixes.append(Path(entry))
    return prefixes


def package_prefix(package: str, prefixes: Sequence[Path]) -> Path | None:
    """First prefix whose ament index registers `package` (like get_package_prefix)."""
    for prefix in prefixes:
        if (prefix / RESOURCE_INDEX_PACKAGES / package).is_file():
            return prefix
    return None


def registered_packages(prefixes: Sequence[Path]) -> dict[str, Path]:
    """Every package of the ament index, mapped to the first prefix that registers it."""
    packages: dict[str, Path] = {}
    for prefix in prefixes:
        index = prefix / RESOURCE_INDEX_PACKAGES
        if not index.is_dir():
            continue
        for marker in index.iterdir():
            if marker.is_file() and not marker.name.startswith("."):
                packages.setdefault(marker.name, prefix)
    return packages


def executable_paths(prefix: Path, package: str) -> list[Path]:
    """Executable files under `<prefix>/lib/<package>/`, walked like ros2pkg does it.

    Sub-folders are searched too (hidden ones skipped), in sorted order; a file counts when
    it is a regular file with the executable bit for this user.
    """
    lib_dir = prefix / "lib" / package
    found: list[Path] = []
    for dirpath, dirnames, filenames in os.walk(lib_dir):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for filename in sorted(filenames):
            path = Path(dirpath, filename)
            if path.is_file() and os.access(path, os.X_OK):
                found.append(path)
    return found


def package_executables(prefix: Path, package: str) -> list[str]:
    """Names (basenames) of the package's executables, sorted and without repeats."""
    return sorted({path.name for path in executable_paths(prefix, package)})


def packages_with_executables(prefixes: Sequence[Path]) -> dict[str, list[str]]:
    """Package name → its executables, for every indexed package that has at least one."""
    found: dict[str, list[str]] = {}
    for package, prefix in sorted(registered_packages(prefixes).items()):
        executables = package_executables(prefix, package)
        if executables:
            found[package] = executables
    return found


def _bullets(names: Sequence[str]) -> str:
    return "\n".join(f"  {name}" for name in names) if names else "  (none)"


def resolve_executable(package: str, executable: str, *,
                       environ: Mapping[str, str]) -> ResolvedExecutable:
    """Find `<prefix>/lib/<package>/<executable>` through the ament index.

    Raises Ros2FrontEndError naming the packages (or executables) that do exist.
    """
    prefixes = ament_prefixes(environ)
    if not prefixes:
        raise Ros2FrontEndError(
            "AMENT_PREFIX_PATH is empty, so no package can be found; run through `make`, "
            "activate the venv (source .venv/bin/activate) or source a workspace's setup.bash")
    prefix = package_prefix(package, prefixes)
    if prefix is None:
        available = sorted(packages_with_executables(prefixes))
        raise Ros2FrontEndError(
            f"Package '{package}' not found in the ament index on AMENT_PREFIX_PATH "
            f"({os.pathsep.join(map(str, prefixes))}).\n"
            f"Packages with executables:\n{_bullets(available)}")
    matches = [path for path in executable_paths(prefix, package) if path.name == executable]
    if not matches:
        raise Ros2FrontEndError(
            f"No executable '{executable}' found in package '{package}' "
            f"(looked in {prefix / 'lib' / package}).\n"
            f"Executables of '{package}':\n{_bullets(package_executables(prefix, package))}")
    if len(matches) > 1:
        raise Ros2FrontEndError(
            f"Multiple executables '{executable}' found in package '{package}':\n"
            f"{_bullets([str(path) for path in matches])}")
    return ResolvedExecutable(package=package, prefix=prefix, path=matches[0])


def run_command(resolved: ResolvedExecutable, arguments: Sequence[str], *,
                prefix_command: str | None) -> list[str]:
    """The argv that `ros2 run [--prefix P] pkg exe args...` executes."""
    head = shlex.split(prefix_command) if prefix_command else []
    return [*head, str(resolved.path), *arguments]


def _is_front_end(path: Path) -> bool:
    try:
        with path.open("rb") as handle:
            return FRONT_END_MARKER.encode() in handle.read(4096)
    except OSError:
        return False


def find_real_ros2(environ: Mapping[str, str], *, self_path: Path | None) -> Path | None:
    """A `ros2` on PATH that is not this front end (nor another copy of it), if any."""
    own = self_path.resolve() if self_path is not None else None
    for entry in environ.get("PATH", "").split(os.pathsep):
        if not entry:
            continue
        candidate = Path(entry) / "ros2"
        if not (candidate.is_file() and os.access(candidate, os.X_OK)):
            continue
        if own is not None and candidate.resolve() == own:
            continue
        if _is_front_end(candidate):
            continue
        return candidate
    return None


def default_environment(environ: Mapping[str, str], *, venv_prefix: Path) -> dict[str, str]:
    """Environment with this venv's prefix on AMENT_PREFIX_PATH (appended if missing).

    Appending keeps explicit overlays (a sourced workspace) ahead of the venv, as ROS does.
    """
    env = dict(environ)
    entries = [e for e in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if e]
    if str(venv_prefix) not in entries and (venv_prefix / RESOURCE_INDEX_PACKAGES).is_dir():
        entries.append(str(venv_prefix))
    if entries:
        env["AMENT_PREFIX_PATH"] = os.pathsep.join(entries)
    return env


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ros2",
        description=(
            "ros2 front end of the mbc-rig virtual environment: only `ros2 run` is provided "
            "here; other verbs need a ROS 2 installation (ros2cli)."),
        epilog="Resolves executables through the ament index on AMENT_PREFIX_PATH.")
    verbs = parser.add_subparsers(dest="verb", metavar="verb")
    run = verbs.add_parser(
        "run", help="run a package specific executable",
        description="Run an executable of a package: <prefix>/lib/<package>/<executable>.")
    run.add_argument("--prefix", metavar="PREFIX",
                     help="prefix command, e.g. 'gdb -ex run --args' or 'python3 -X dev'")
    run.add_argument("package", help="name of the ROS package")
    run.add_argument("executable", help="name of the executable")
    run.add_argument("argv", nargs=argparse.REMAINDER,
                     help="arguments passed to the executable (including --ros-args ...)")
    return parser


NEEDS_ROS = (
    "ros2 {verb}: this command needs a ROS 2 installation (ros2cli), which is not available "
    "as a wheel. The mbc-rig venv provides only `ros2 run <package> <executable> [args...]`.\n"
    "Install ROS 2 Jazzy and use the colcon workspace in ros2_ws/ for the other verbs.")


def main(argv: Sequence[str] | None = None, *, environ: Mapping[str, str] | None = None,
         self_path: Path | None = None, venv_prefix: Path | None = None,
         exec_: bool = True) -> int:
    """Entry point; returns an exit code, or replaces the process by the executable."""
    args = list(sys.argv[1:] if argv is None else argv)
    env_in = dict(os.environ if environ is None else environ)
    me = Path(__file__) if self_path is None else self_path
    prefix = Path(sys.prefix) if venv_prefix is None else venv_prefix
    env = default_environment(env_in, venv_prefix=prefix)

    if not env_in.get(DELEGATION_GUARD_ENV):
        real = find_real_ros2(env_in, self_path=me)
        if real is not None:
            env_out = {**env, DELEGATION_GUARD_ENV: "1"}
            if exec_:
                os.execve(str(real), [str(real), *args], env_out)
            print(f"delegating to {real}", file=sys.stderr)
            return EXIT_OK

    known_verbs = {"run", "-h", "--help"}
    if args and args[0] not in known_verbs and not args[0].startswith("-"):
        print(NEEDS_ROS.format(verb=args[0]), file=sys.stderr)
        return EXIT_FAILURE

    parser = _parser()
    try:
        options = parser.parse_args(args)
    except SystemExit as stop:  # argparse: --help (0) or a usage error (2)
        return int(stop.code) if isinstance(stop.code, int) else EXIT_USAGE
    if options.verb is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE

    try:
        resolved = resolve_executable(options.package, options.executable, environ=env)
    except Ros2FrontEndError as error:
        print(f"ros2 run: {error}", file=sys.stderr)
        return EXIT_FAILURE
    command = run_command(resolved, options.argv, prefix_command=options.prefix)
    if not exec_:
        print(shlex.join(command))
        return EXIT_OK
    executable = shutil.which(command[0], path=env.get("PATH")) or command[0]
    try:
        os.execve(executable, command, env)
    except OSError as error:
        print(f"ros2 run: cannot execute {command[0]}: {error}", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
