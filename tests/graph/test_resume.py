"""Interrupt and resume the graph sweep without loss; output safety; bad parameters.

The sweep runs as a subprocess (``python -m mbc_profiles.sweep_graph``, what ``ros2 run
mbc_profiles sweep`` runs) on the test's ROS domain, with a 2-trial request (L363 M2
r_n 0.5 and 1; t_r 0.5 s) so each run takes a few seconds: the signal lands while the second
trial runs.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from mbc_daq.bag import check_bag
from tests.graph._support import REPO, node_env, wait_until

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REQUEST = ("arms:=L363", "families:=M2", "m2_r_n:=[0.5, 1.0]", "t_r_s:=0.5", "report:=false",
           "reference:=none")
TRIAL_IDS = ["L363-M2-rn0.5", "L363-M2-rn1"]
EXIT_WITHIN_S = 3.0


def _args(*params: str) -> list[str]:
    """The sweep's command line; a later ``name:=`` replaces an earlier one (rcl would keep
    the first when the types differ, e.g. ``t_r_s:=0.5`` then ``t_r_s:=fast``)."""
    by_name = {p.split(":=")[0]: p for p in params}
    args = [sys.executable, "-m", "mbc_profiles.sweep_graph", "--ros-args"]
    for param in by_name.values():
        args += ["-p", param]
    return args


def _run(domain_id: int, *params: str, timeout_s: float = 120.0
         ) -> subprocess.CompletedProcess[str]:
    return subprocess.run(_args(*params), env=node_env(domain_id), cwd=REPO,
                          capture_output=True, text=True, timeout=timeout_s, check=False)


def _summary(out: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    return data


def _finished(out: Path) -> list[str]:
    try:
        return [t["trial_id"] for t in _summary(out)["trials"]]
    except (FileNotFoundError, json.JSONDecodeError):
        return []


def _comparable(summary: dict[str, Any], out: Path) -> dict[str, Any]:
    """What must equal between an interrupted+resumed and an uninterrupted run: everything
    but sweep_id, the extra (wall time) and where the bags are."""
    trials = []
    for row in summary["trials"]:
        row = dict(row)
        if row["bag"] is not None:
            assert Path(row["bag"]).parent == out
            row["bag"] = Path(row["bag"]).name
        trials.append(row)
    keep = {k: v for k, v in summary.items() if k not in ("sweep_id", "extra", "trials")}
    return {**keep, "trials": trials}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The 3-trial sweep run straight through, once."""
    from tests.ros_harness import claim_domain_id

    out = tmp_path_factory.mktemp("straight") / "sweep"
    claim = claim_domain_id()
    try:
        done = _run(claim.domain_id, *REQUEST, f"output_dir:={out}")
    finally:
        claim.release()
    assert done.returncode == 0, done.stderr
    summary = _summary(out)
    assert summary["complete"] and [t["trial_id"] for t in summary["trials"]] == TRIAL_IDS
    yield _comparable(summary, out)


def _interrupt(domain_id: int, out: Path, sig: signal.Signals) -> tuple[int, float, str]:
    """Start the sweep, wait until one trial is recorded and the next one's bag exists (so
    the signal lands mid-trial), send sig; (exit status, seconds to exit, stderr)."""
    proc = subprocess.Popen(_args(*REQUEST, f"output_dir:={out}"), env=node_env(domain_id),
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_until(lambda: len(_finished(out)) >= 1 or proc.poll() is not None,
                   timeout_s=60.0, what="summary.json with a finished trial")
        in_progress = out / TRIAL_IDS[min(len(_finished(out)), len(TRIAL_IDS) - 1)]
        wait_until(lambda: in_progress.exists() or proc.poll() is not None, timeout_s=10.0,
                   what=f"the next trial's bag {in_progress}")
        assert proc.poll() is None, "the sweep ended before it could be interrupted"
        sent = time.monotonic()
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=30.0)
        return proc.returncode, time.monotonic() - sent, stderr
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def _assert_consistent_incomplete(out: Path, *, allow_half_bag: bool) -> list[Path]:
    """summary.json is incomplete, lists trials + missing = the request in order, every
    recorded ok trial's bag is complete; returns the bag dirs that are not records."""
    summary = _summary(out)
    assert summary["complete"] is False
    recorded = [t["trial_id"] for t in summary["trials"]]
    assert recorded and summary["missing_trials"]
    assert recorded + summary["missing_trials"] == TRIAL_IDS
    for row in summary["trials"]:
        assert row["status"] == "ok", row
        assert check_bag(row["bag"]).complete
    others = [p for p in out.iterdir() if p.is_dir() and p.name not in recorded]
    for extra in others:
        assert extra.name in summary["missing_trials"]
        assert not check_bag(extra).complete, f"{extra} looks complete but is no result"
    if not allow_half_bag:
        assert others == [], f"the interrupted trial's bag was left behind: {others}"
    return others


def test_sigint_then_resume_gives_the_uninterrupted_results(
        graph_domain_id: int, tmp_path: Path, uninterrupted: dict[str, Any]) -> None:
    out = tmp_path / "sweep"
    status, exit_s, stderr = _interrupt(graph_domain_id, out, signal.SIGINT)
    assert status == 130, stderr
    assert exit_s < EXIT_WITHIN_S, f"took {exit_s:.2f} s to exit after SIGINT"
    assert "interrupted" in stderr
    assert "[FATAL]" not in stderr and "Error occurred at" not in stderr, stderr
    assert f"-p output_dir:={out.resolve()}" in stderr  # the resume hint names the directory
    _assert_consistent_incomplete(out, allow_half_bag=False)
    kept = _finished(out)

    done = _run(graph_domain_id, *REQUEST, f"output_dir:={out}")
    assert done.returncode == 0, done.stderr
    assert f"{len(kept)} trial(s) verified and kept" in done.stderr
    summary = _summary(out)
    assert summary["extra"]["trials_kept"] == len(kept)
    assert _comparable(summary, out) == uninterrupted
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == sorted(TRIAL_IDS)


def test_sigterm_stops_like_sigint(graph_domain_id: int, tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    status, exit_s, stderr = _interrupt(graph_domain_id, out, signal.SIGTERM)
    assert status == 130, stderr
    assert exit_s < EXIT_WITHIN_S, f"took {exit_s:.2f} s to exit after SIGTERM"
    assert "[FATAL]" not in stderr and "Error occurred at" not in stderr, stderr
    _assert_consistent_incomplete(out, allow_half_bag=False)


def test_sigkill_then_resume_redoes_the_killed_and_a_damaged_trial(
        graph_domain_id: int, tmp_path: Path, uninterrupted: dict[str, Any]) -> None:
    out = tmp_path / "sweep"
    status, _, _ = _interrupt(graph_domain_id, out, signal.SIGKILL)
    assert status == -signal.SIGKILL
    half = _assert_consistent_incomplete(out, allow_half_bag=True)
    assert len(half) == 1, "the killed trial's bag should be there, unfinished"
    kept = _finished(out)
    assert kept == TRIAL_IDS[:1]
    # A finished trial whose bag is damaged afterwards is not trusted either: it is redone.
    (out / kept[0] / "metadata.yaml").unlink()

    done = _run(graph_domain_id, *REQUEST, f"output_dir:={out}")
    assert done.returncode == 0, done.stderr
    assert "0 trial(s) verified and kept, 2 to run (1 recorded but redone" in done.stderr
    assert "bag incomplete" in done.stderr
    assert _comparable(_summary(out), out) == uninterrupted
    assert check_bag(half[0]).complete and check_bag(out / kept[0]).complete

    # Another request in the same directory: refused, naming the difference, nothing written.
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    done = _run(graph_domain_id, *REQUEST, "t_r_s:=0.4", f"output_dir:={out}")
    assert done.returncode == 2, done.stderr
    assert "settings.t_r_s: 0.5 there, 0.4 now" in done.stderr
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before


BAD_PARAMETERS = [
    pytest.param(("t_r_ss:=0.5",), "unknown parameter(s) t_r_ss; valid parameters:",
                 id="misspelt-name"),
    pytest.param(("t_r_s:=120.0",), "parameter t_r_s", id="t_r_s-out-of-range"),
    pytest.param(("t_r_s:=.nan",), "t_r_s", id="t_r_s-nan"),
    pytest.param(("t_r_s:=fast",), "parameter t_r_s", id="t_r_s-wrong-type"),
    pytest.param(("daq_rate_hz:=600.0",), "daq_rate_hz = 600.0 is not a G-Link rate",
                 id="daq-rate-600"),
    pytest.param(("arms:=L999",), "arms: unknown arm 'L999'; known: L363, L500",
                 id="unknown-arm"),
    # the graph options (mbc_profiles.sweep.options): each refused combination names both
    pytest.param(("jobs:=2", "external_nodes:=true"),
                 "jobs = 2 and external_nodes = true cannot be combined", id="jobs-external"),
    pytest.param(("jobs:=2", "cluster:=tcp://127.0.0.1:8786"),
                 "cluster = tcp://127.0.0.1:8786 and jobs = 2 cannot be combined",
                 id="cluster-jobs"),
    pytest.param(("cluster:=tcp://127.0.0.1:8786", "observe_domain:=5"),
                 "cluster = tcp://127.0.0.1:8786 runs private graphs on the Dask workers",
                 id="cluster-observe"),
    pytest.param(("cluster:=scheduler-host",),
                 "cluster = 'scheduler-host' is not a Dask scheduler address; write "
                 "tcp://host:port", id="cluster-address"),
    pytest.param(("progress_every:=150",), "progress_every = 150 must be ≤ window / 2 = 100",
                 id="progress-every"),
]


@pytest.mark.parametrize(("params", "needle"), BAD_PARAMETERS)
def test_bad_parameters_exit_2_naming_the_parameter_and_write_nothing(
        graph_domain_id: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str], params: tuple[str, ...], needle: str) -> None:
    """main() in this process (what the entry point calls; each case fails before any DDS
    traffic, so a subprocess per case would only add start-up time)."""
    from mbc_profiles.sweep_graph import main

    monkeypatch.setenv("ROS_DOMAIN_ID", str(graph_domain_id))
    out = tmp_path / "sweep"
    status = main(_args(*REQUEST, *params, f"output_dir:={out}")[2:])
    stderr = capsys.readouterr().err
    assert status == 2, stderr
    assert needle in stderr
    assert list(tmp_path.iterdir()) == []


def test_misspelt_parameter_exits_2_from_the_command_line(graph_domain_id: int,
                                                          tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    done = _run(graph_domain_id, *REQUEST, "t_r_ss:=0.5", f"output_dir:={out}",
                timeout_s=60.0)
    assert done.returncode == 2, done.stderr
    assert "unknown parameter(s) t_r_ss; valid parameters: arm_file, arms," in done.stderr
    assert list(tmp_path.iterdir()) == []


def test_output_dir_that_cannot_be_created_is_refused(graph_domain_id: int,
                                                      tmp_path: Path) -> None:
    blocker = tmp_path / "file.txt"
    blocker.write_text("not a directory\n", encoding="utf-8")
    done = _run(graph_domain_id, *REQUEST, f"output_dir:={blocker / 'sub'}", timeout_s=60.0)
    assert done.returncode == 2, done.stderr
    assert f"output_dir {blocker / 'sub'}: {blocker} is not a directory" in done.stderr
    assert sorted(tmp_path.iterdir()) == [blocker]
    assert blocker.read_text(encoding="utf-8") == "not a directory\n"


def test_read_only_output_dir_is_refused(tmp_path: Path) -> None:
    from mbc_profiles.sweep.resume import OutputDirError, check_output_dir

    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o500)
    try:
        if os.access(parent, os.W_OK):
            pytest.skip("running as root: chmod 0o500 does not stop writes (the not-a-"
                        "directory case above covers the refusal)")
        with pytest.raises(OutputDirError, match="is not writable"):
            check_output_dir(parent / "sweep", need_bytes=0)
    finally:
        parent.chmod(0o700)


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_a_place_where_no_directory_can_be_made_is_not_writable_even_for_root(
        tmp_path: Path) -> None:
    """/proc passes every permission check for root, yet nothing can be created in it: the
    refusal says so, not that the disk is full (it reports 0 bytes free)."""
    from mbc_profiles.sweep.resume import OutputDirError, check_output_dir

    with pytest.raises(OutputDirError, match=r"output_dir /proc/nope: /proc is not writable"):
        check_output_dir(Path("/proc/nope"), need_bytes=0)
    check_output_dir(tmp_path / "new" / "sweep", need_bytes=0)
    assert list(tmp_path.iterdir()) == []  # the write check leaves nothing behind


def test_disk_space_check_names_both_numbers(tmp_path: Path) -> None:
    import shutil

    from mbc_profiles.sweep.resume import DISK_MARGIN_BYTES, OutputDirError, check_output_dir

    free = shutil.disk_usage(tmp_path).free
    check_output_dir(tmp_path / "a" / "b", need_bytes=0)  # enough room: no error
    need = free  # free < need + margin: refused
    with pytest.raises(OutputDirError) as info:
        check_output_dir(tmp_path / "a" / "b", need_bytes=need)
    text = str(info.value)
    free_mb = float(text.split(": ")[1].split(" MB free")[0])  # free space moves a little
    assert free_mb == pytest.approx(free / 1e6, rel=0.01)
    assert f"≈ {(need + DISK_MARGIN_BYTES) / 1e6:.1f} MB" in text
    assert not (tmp_path / "a").exists()


def test_estimated_bag_bytes_is_rate_times_simulated_time() -> None:
    from mbc_profiles.sweep.resume import BAG_BYTES_PER_SIMULATED_S, estimated_bag_bytes
    from tests.graph._support import small_request

    request = small_request(arms=("L363",), families=("M2",),  # one trial, t_m 1 s (L363)
                            reference=("none",))
    (trial,) = request.trials()
    simulated_s = trial.profile.t_m_s + request.settings.t_r_s
    assert estimated_bag_bytes(request) == pytest.approx(
        simulated_s * BAG_BYTES_PER_SIMULATED_S, abs=1.0)
    assert estimated_bag_bytes(request, skip=[trial.trial_id]) == 0


def test_stale_bag_is_removed_only_when_it_holds_only_bag_files(tmp_path: Path) -> None:
    from mbc_profiles.sweep.resume import remove_stale_bag

    bag = tmp_path / "L363-M2-rn1"
    bag.mkdir()
    (bag / "L363-M2-rn1_0.mcap").write_bytes(b"\x89MCAP0\r\n")
    (bag / "notes.txt").write_text("mine\n", encoding="utf-8")
    assert remove_stale_bag(bag, output_dir=tmp_path) is False
    assert (bag / "notes.txt").exists() and (bag / "L363-M2-rn1_0.mcap").exists()
    (bag / "notes.txt").unlink()
    outside = tmp_path / "elsewhere"
    assert remove_stale_bag(bag, output_dir=outside) is False  # not inside output_dir
    assert remove_stale_bag(bag, output_dir=tmp_path) is True
    assert not bag.exists()
    assert remove_stale_bag(bag, output_dir=tmp_path) is True  # absent: nothing to do
