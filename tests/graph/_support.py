"""Shared pieces of the graph tests: the small sweep both engines run, and bag readers."""

from __future__ import annotations

import dataclasses
import functools
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mbc_daq.bag import BagMessage, iter_bag_messages
from mbc_daq.core.results import SweepSummary
from mbc_plant import rig_topics as rt
from mbc_plant.arm_files import paper_arm
from mbc_profiles.core.doe import DoeGrid
from mbc_profiles.core.trial import SweepSettings, TrialRun
from mbc_profiles.sweep.plan import longest_first, plan_trial
from mbc_profiles.sweep.request import SweepRequest

REPO = Path(__file__).resolve().parents[2]
SWEEP_ID = "graph-test"
T_R_S = 0.5
"""Short residual time: the trials stay fast, and the window still holds ~300 samples."""

REFERENCE_TRIAL = "L363-M1-rz1-z0.1-rc0"


def small_request(*, arms: Sequence[str] = ("L363", "L500"), t_r_s: float = T_R_S,
                  families: Sequence[str] = ("M1", "M2", "M3"),
                  reference: Sequence[str] = ("auto",)) -> SweepRequest:
    """5 feasible trials (L363 M1 reference, M2, M3; L500 M1 reference, M3) and 2 infeasible
    ones. Each arm's grid holds its reference, so a request of all families adds none; a
    request without M1 adds the arm's reference unless ``reference`` is ``none``."""
    grids = {
        "L363": DoeGrid(m1_r_z=(1.0,), m1_zeta=(0.1,), m1_r_c=(0.0,), m2_r_n=(1.5,),
                        m3_r_z=(2.0, 3.0), m3_zeta=(0.9,)),
        "L500": DoeGrid(m1_r_z=(1.0,), m1_zeta=(0.1,), m1_r_c=(2.0,), m2_r_n=(7.0,),
                        m3_r_z=(1.0,), m3_zeta=(0.5,)),
    }
    return SweepRequest(arms=tuple(arms), families=tuple(families),
                        grids=tuple((a, grids[a]) for a in arms),
                        settings=SweepSettings(t_r_s=t_r_s), reference=tuple(reference))


def reference_request() -> SweepRequest:
    """Only the L363 reference trial (M1 r_z 1, ζ 0.1, r_c 0)."""
    return small_request(arms=("L363",), families=("M1",))


@dataclass(frozen=True)
class EngineRuns:
    """The small sweep through the graph (bags in out_dir) and through the batch engine."""

    request: SweepRequest
    graph: SweepSummary
    batch: SweepSummary
    batch_runs: dict[str, TrialRun]
    out_dir: Path
    wall_s: float


def messages(bag: Path | str, topic: str) -> list[BagMessage]:
    return list(iter_bag_messages(bag, topics=[topic]))


def decoded(bag: Path | str, topic: str) -> list[Any]:
    """Every message of a topic, deserialized, in log-time order (cached per bag and topic:
    bags are immutable once closed)."""
    return list(_decoded(str(bag), topic))


@functools.lru_cache(maxsize=256)
def _decoded(bag: str, topic: str) -> tuple[Any, ...]:
    from rclpy.serialization import deserialize_message

    msg_type = rt.topic_spec(topic).msg_type
    return tuple(deserialize_message(m.cdr_bytes, msg_type) for m in messages(bag, topic))


def recording(bag: Path) -> list[BagMessage]:
    """All messages in the order they were written (not sorted)."""
    return list(iter_bag_messages(bag, log_time_order=False))


def stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


# -- external node processes -------------------------------------------------------------------

NODE_MODULES = {rt.PLANT: "mbc_plant.plant_node", rt.GLINK: "mbc_daq.glink_node",
                rt.ANALYZER: "mbc_daq.analyzer_node"}


def node_env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    paths = [str(REPO / "src" / p) for p in ("mbc_plant", "mbc_daq", "mbc_profiles")]
    env["PYTHONPATH"] = os.pathsep.join([*paths, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


class NodeProcesses:
    """plant, glink and analyzer as separate processes; always torn down by close()."""

    def __init__(self, domain_id: int, *, log_dir: Path,
                 names: Sequence[str] = (rt.PLANT, rt.GLINK, rt.ANALYZER),
                 extra_args: Sequence[str] = ()) -> None:
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._logs: dict[str, Path] = {}
        env = node_env(domain_id)
        try:
            for name in names:
                log = log_dir / f"{name}.log"
                self._logs[name] = log
                with open(log, "wb") as handle:
                    self.procs[name] = subprocess.Popen(
                        [sys.executable, "-m", NODE_MODULES[name], "--ros-args",
                         "-r", f"__node:={name}", *extra_args],
                        env=env, stdout=handle, stderr=subprocess.STDOUT, cwd=REPO)
        except BaseException:
            self.close()
            raise

    def stop(self, name: str, *, timeout_s: float = 10.0) -> int | None:
        """SIGINT (clean rclpy shutdown), then SIGKILL if it does not exit in time."""
        proc = self.procs.get(name)
        if proc is None:
            return None
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=timeout_s)
        return proc.returncode

    def log(self, name: str) -> str:
        path = self._logs.get(name)
        return path.read_text(errors="replace") if path and path.exists() else ""

    def alive(self) -> dict[str, bool]:
        return {name: proc.poll() is None for name, proc in self.procs.items()}

    def close(self) -> None:
        for name in list(self.procs):
            self.stop(name)

    def __iter__(self) -> Iterator[str]:
        return iter(self.procs)


def dispatch_order(request: SweepRequest) -> list[str]:
    """The feasible trials in the order a pool or a cluster hands them out (longest first)."""
    settings = request.settings
    plants = {arm: settings.build_plant(paper_arm(arm)) for arm in request.arms}
    planned = [plan_trial(t, arm=request.arm(t.arm_key), task=request.task(t.arm_key),
                          plant=plants[t.arm_key], settings=settings, sweep_id=SWEEP_ID,
                          trial_index=i, output_dir=Path("out"), progress_every=50)
               for i, t in enumerate(request.trials())]
    return [p.trial.trial_id for p in sorted((p for p in planned if p.job is not None),
                                             key=longest_first)]


def dispatch_order_sparing_references(request: SweepRequest,
                                      summary: SweepSummary) -> list[str]:
    """dispatch_order without the trials ``summary`` took as references: a killed reference
    takes every reduction of its arm with it (ranked by RMS alone), which is not what a test
    of one dead worker is about."""
    references = {t.trial_id for t in summary.trials if t.is_reference}
    return [t for t in dispatch_order(request) if t not in references]


def pid_writing_under(directory: Path, pids: set[int]) -> int | None:
    """The process among pids with a file under directory open (e.g. the analyzer that
    records a trial's bag there), None if none has."""
    prefix = str(directory.absolute()) + "/"
    for pid in sorted(pids):
        try:
            fds = list(Path(f"/proc/{pid}/fd").iterdir())
        except OSError:
            continue
        for fd in fds:
            try:
                if os.readlink(fd).startswith(prefix):
                    return pid
            except OSError:
                continue
    return None


def wait_until(predicate: Any, *, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def same_cdr(a: bytes, b: bytes, *, allow_transport_padding: bool) -> bool:
    """Equal CDR bytes; with allow_transport_padding also when one is the other plus the 1–3
    zero bytes DDS appends between processes to align a payload to 4 bytes (the message
    is the same: the CDR length is implied by its content)."""
    if a == b:
        return True
    if not allow_transport_padding:
        return False
    short, long_ = sorted((a, b), key=len)
    extra = long_[len(short):]
    return (long_.startswith(short) and 0 < len(extra) < 4 and len(long_) % 4 == 0
            and extra == bytes(len(extra)))


def assert_same_recording(bag_a: Path | str, bag_b: Path | str, *,
                          allow_transport_padding: bool = False) -> None:
    """Two bags hold the same messages, bytes and log times, written in the same order.

    The only difference allowed is where they are: the descriptor's bag_dir (and therefore
    the /mbc/trial bytes) and the file names; across processes also the transport's trailing
    alignment padding (same_cdr).
    """
    from rclpy.serialization import deserialize_message

    from mbc_daq.bag import read_bag_metadata
    from mbc_plant.trial_descriptor import descriptor_from_status

    a, b = recording(Path(bag_a)), recording(Path(bag_b))
    assert len(a) == len(b), f"{len(a)} vs {len(b)} messages"
    for i, (ma, mb) in enumerate(zip(a, b, strict=True)):
        assert (ma.topic, ma.log_time_ns) == (mb.topic, mb.log_time_ns), f"message {i}"
        if ma.topic == rt.TRIAL:
            da = descriptor_from_status(deserialize_message(ma.cdr_bytes, rt.topic_spec(
                rt.TRIAL).msg_type))
            db = descriptor_from_status(deserialize_message(mb.cdr_bytes, rt.topic_spec(
                rt.TRIAL).msg_type))
            assert dataclasses.replace(da, bag_dir="<bag>") == \
                dataclasses.replace(db, bag_dir="<bag>")
        else:
            assert same_cdr(ma.cdr_bytes, mb.cdr_bytes,
                            allow_transport_padding=allow_transport_padding), \
                f"message {i} on {ma.topic} differs"
    meta_a, meta_b = read_bag_metadata(bag_a), read_bag_metadata(bag_b)
    assert meta_a.topics == meta_b.topics
    assert (meta_a.message_count, meta_a.starting_time_ns, meta_a.duration_ns) == \
        (meta_b.message_count, meta_b.starting_time_ns, meta_b.duration_ns)
