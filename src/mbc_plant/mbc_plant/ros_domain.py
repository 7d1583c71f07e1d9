"""ROS domain ids claimed per process, so concurrent test runs, benchmarks and sweeps on one
machine never share a DDS graph.

A claim is an flock on `<lock dir>/domain-NNN.lock`; the kernel drops it when the process
dies, so a crashed run never leaves an id taken. No rclpy import: plain files and locks.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

DOMAIN_ID_MIN = 1
DOMAIN_ID_MAX = 101
"""Claimed ids lie in [1, 101]: 0 is everyone's default, and above 101 the DDS ports of a
domain reach into Linux's ephemeral port range (ROS 2 docs, "The ROS_DOMAIN_ID")."""

DOMAIN_RANGE_ENV = "MBC_TEST_ROS_DOMAIN_RANGE"
"""Optional override of the claimable ids, e.g. `MBC_TEST_ROS_DOMAIN_RANGE=60-80`."""

MAX_ROS_DOMAIN_ID = 232
"""Largest ROS domain id Fast DDS accepts (its port formula overflows above it)."""

LOCK_DIR_ENV = "MBC_TEST_ROS_DOMAIN_LOCK_DIR"
DEFAULT_LOCK_DIR = Path(tempfile.gettempdir()) / "ros_domain_id_locks"


class DomainIdError(RuntimeError):
    """A domain id cannot be claimed as asked; the message says why."""


class DomainIdUnavailableError(DomainIdError):
    """Every claimable ROS domain id is held by another run."""


def domain_id_candidates(environ: Mapping[str, str] | None = None) -> list[int]:
    """The ids a session may claim: [1, 101] or MBC_TEST_ROS_DOMAIN_RANGE, minus the caller's
    own ROS_DOMAIN_ID (their live system) if set."""
    env = os.environ if environ is None else environ
    low, high = DOMAIN_ID_MIN, DOMAIN_ID_MAX
    spec = env.get(DOMAIN_RANGE_ENV, "").strip()
    if spec:
        try:
            low_text, high_text = spec.split("-", 1)
            low, high = int(low_text), int(high_text)
        except ValueError:
            raise DomainIdError(
                f"{DOMAIN_RANGE_ENV}={spec!r} is not of the form 'LOW-HIGH' (e.g. '60-80')"
            ) from None
        if not 0 <= low <= high <= MAX_ROS_DOMAIN_ID:
            raise DomainIdError(f"{DOMAIN_RANGE_ENV}={spec!r}: need 0 <= LOW <= HIGH <= "
                                f"{MAX_ROS_DOMAIN_ID} (Fast DDS limit)")
    excluded: set[int] = set()
    own = env.get("ROS_DOMAIN_ID", "").strip()
    if own.isdigit():
        excluded.add(int(own))
    return [i for i in range(low, high + 1) if i not in excluded]


@dataclass
class DomainClaim:
    """A ROS domain id held by this process until `release()` (or process exit)."""

    domain_id: int
    lock_path: Path
    _fd: int | None = field(repr=False)

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


def claim_domain_id(*, candidates: Sequence[int] | None = None,
                    lock_dir: Path | None = None) -> DomainClaim:
    """Claim a free domain id: the first candidate whose lock file this process can flock.

    Scanning starts at an offset derived from the pid, so concurrent runs rarely contend.
    flock locks belong to the open file, so a second claim in the same process gets a
    different id, and the kernel releases every lock when the process dies.
    """
    ids = list(domain_id_candidates() if candidates is None else candidates)
    if not ids:
        raise DomainIdUnavailableError("no ROS domain id to claim: the candidate list is empty")
    directory = lock_dir or Path(os.environ.get(LOCK_DIR_ENV, DEFAULT_LOCK_DIR))
    directory.mkdir(parents=True, exist_ok=True)
    with contextlib.suppress(OSError):
        directory.chmod(0o1777)  # shared by every user's test runs, like /tmp
    start = os.getpid() % len(ids)
    for domain_id in ids[start:] + ids[:start]:
        path = directory / f"domain-{domain_id:03d}.lock"
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError:
            continue  # e.g. another user's file we may not open: treat as taken
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        return DomainClaim(domain_id=domain_id, lock_path=path, _fd=fd)
    raise DomainIdUnavailableError(
        f"all {len(ids)} ROS domain ids {ids[0]}..{ids[-1]} are claimed by other test runs "
        f"(lock files in {directory}); wait for them, or widen the range with "
        f"{DOMAIN_RANGE_ENV}=LOW-HIGH")


@contextlib.contextmanager
def given_or_claimed(domain_id: int | None) -> Iterator[int]:
    """``domain_id`` if the caller gives one, else a domain id claimed for the ``with`` block
    and released after it (even when the block raises)."""
    if domain_id is not None:
        yield domain_id
        return
    claim = claim_domain_id()
    try:
        yield claim.domain_id
    finally:
        claim.release()
