"""sweep_batch's command line: an output directory that cannot be created is refused before
any trial runs, and --help says what each exit status means."""

from __future__ import annotations

from pathlib import Path

import pytest

from mbc_plant.cli_args import EXIT_USAGE
from mbc_profiles import sweep_batch


def test_an_output_dir_that_cannot_be_made_exits_2_before_any_trial(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    ran: list[object] = []  # the sweep must not start
    monkeypatch.setattr(sweep_batch, "run_batch_sweep",
                        lambda *args, **kwargs: ran.append(args))
    code = sweep_batch.main(["--arms", "L363", "--families", "M2", "--no-report",
                             "--output-dir", str(blocker / "sweep")])
    assert code == EXIT_USAGE
    assert ran == []
    err = capsys.readouterr().err
    assert f"cannot create the output directory {blocker / 'sweep'}" in err


def test_help_names_every_exit_status(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        sweep_batch.main(["--help"])
    assert exit_.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "Exit status: 0 done; 1 the report could not be written" in out
    assert "2 a bad option, a trajectory that cannot be read or run, or an output directory" in out
