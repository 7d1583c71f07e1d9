"""server_params: the server's tables hold together (flow control, the default trial)."""

from __future__ import annotations

from mbc_plant import rig_topics as rt
from mbc_profiles.paper_design import paper_doe
from mbc_profiles.server_params import (
    PROGRESS_EVERY,
    SERVER_PARAMETERS,
    STANDALONE_PARAMETERS,
    TRIAL_ID,
    WINDOW,
)


def test_every_progress_period_allowed_fits_twice_in_the_largest_window() -> None:
    assert PROGRESS_EVERY.int_range is not None and WINDOW.int_range is not None
    assert 2 * PROGRESS_EVERY.int_range[1] <= WINDOW.int_range[1] == rt.MAX_WINDOW_TICKS
    assert 2 * PROGRESS_EVERY.default <= WINDOW.default


def test_the_default_standalone_trial_is_one_of_the_papers_design() -> None:
    assert TRIAL_ID.default in {trial.trial_id for trial in paper_doe()}


def test_no_parameter_is_declared_twice() -> None:
    names = [spec.name for spec in SERVER_PARAMETERS + STANDALONE_PARAMETERS]
    assert len(names) == len(set(names))
