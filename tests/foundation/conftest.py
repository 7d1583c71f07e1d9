"""Fixtures of the foundation tests."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from tests.foundation._support import PROJECT_VENV


@pytest.fixture(scope="session")
def project_venv() -> Path:
    """The project venv made by `make venv`, which these tests must be running in.

    Under `make test` (MBC_REQUIRE_VENV=1) a missing venv is a failure; elsewhere (e.g. a
    bare `pytest` with another interpreter) the venv-dependent tests are skipped.
    """
    installed = (PROJECT_VENV / "share" / "ament_index" / "resource_index" / "packages"
                 / "mbc_plant").exists()
    inside = Path(sys.prefix).resolve() == PROJECT_VENV.resolve()
    if installed and inside:
        return PROJECT_VENV
    reason = (f"needs the project venv {PROJECT_VENV} (make venv) and to run inside it "
              f"(sys.prefix = {sys.prefix})")
    if os.environ.get("MBC_REQUIRE_VENV") == "1":
        pytest.fail(reason)
    pytest.skip(reason)
