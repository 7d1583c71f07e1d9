"""Trajectory CSV files: a header naming the columns, then one sample per row (SI units).

Headers (exactly, in this order; spaces around the names are allowed; `columns.COLUMN_SETS`):

* ``t_s,theta_rad`` — joint angle samples (linear between samples);
* ``t_s,theta_rad,omega_radps`` — with speeds (cubic Hermite);
* ``t_s,theta_rad,omega_radps,alpha_radps2`` — with accelerations too (quintic Hermite);
* ``t_s,omega_radps`` — joint speed samples (ω linear between samples, θ its integral).

Every other row holds one number per column. Blank lines at the end are ignored; anything
else (a comment, a missing or extra cell, a word) is an error naming the file, the line and
the column.
"""

from __future__ import annotations

import csv
from pathlib import Path

from mbc_profiles.core.trajectory import TrajectoryError, TrajectorySamples
from mbc_profiles.trajectory_io.columns import COLUMN_SETS, columns_text, samples_from_columns
from mbc_profiles.trajectory_io.errors import TrajectoryFileError


def read_trajectory_csv(path: str | Path) -> TrajectorySamples:
    """The samples of a trajectory CSV file (module doc)."""
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise TrajectoryFileError(f"{file}: not a text file (not UTF-8); a trajectory CSV "
                                  "is text with a header such as t_s,theta_rad") from None
    except OSError as error:
        raise TrajectoryFileError(f"{file}: cannot be read: {error.strerror}") from None
    rows = list(csv.reader(text.splitlines()))
    while rows and not any(cell.strip() for cell in rows[-1]):
        rows.pop()
    if not rows:
        raise TrajectoryFileError(f"{file}: empty; the first line must be a header, one of "
                                  f"{columns_text()}")
    header = tuple(cell.strip() for cell in rows[0])
    if header not in COLUMN_SETS:
        raise TrajectoryFileError(f"{file}: line 1: header {','.join(header)!r} is not one of "
                                  f"{columns_text()} (SI units: s, rad, rad/s, rad/s²)")
    columns: list[list[float]] = [[] for _ in header]
    for line_no, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise TrajectoryFileError(f"{file}: line {line_no}: {len(row)} cell(s), the header "
                                      f"{','.join(header)} has {len(header)}")
        for name, cell, column in zip(header, row, columns, strict=True):
            try:
                column.append(float(cell))
            except ValueError:
                raise TrajectoryFileError(f"{file}: line {line_no}, column {name}: {cell!r} "
                                          "is not a number") from None
    try:
        return samples_from_columns(header, columns, source=str(file))
    except TrajectoryError as error:  # a column index i is data row i, on line i + 2
        raise TrajectoryFileError(f"{error} (value [i] is on line i + 2)") from None
