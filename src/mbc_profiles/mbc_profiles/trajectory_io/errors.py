"""The one error of the trajectory readers."""

from __future__ import annotations

from mbc_profiles.core.trajectory import TrajectoryError


class TrajectoryFileError(TrajectoryError):
    """A trajectory file, message or bag cannot be read; the message names the file and the
    row, column or field, and what is allowed there."""
