"""A table of measured per-trial results, read and checked for calibration (issue #13).

A CSV file with a header row: ``trial_id`` and one measured quantity, ``reduction_pct`` (the
reduction ratio vs the arm's reference, %, SPEC §3) or ``rms_mps2`` (the residual RMS,
m/s²); with both, ``reduction_pct`` is the one used. Other columns are ignored, so the
sweep's own tables (``tables/*.csv``) can be given as they are. Trial ids are those the sweep
writes (``L363-M2-rn1.5``); any subset of the design's trials, in any order.

Checked, each with the row (the file's line number) and column named: a missing column, an
id the design does not have (all of them listed), an id given twice (both lines), a value
that is not a finite number. An empty value is a trial without a measurement and is skipped
(listed). Fewer than :data:`MIN_ROWS` rows with a value are refused.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

TRIAL_ID = "trial_id"
REDUCTION = "reduction_pct"
RMS = "rms_mps2"
QUANTITIES: tuple[str, ...] = (REDUCTION, RMS)
"""The measured columns, in order of preference."""
MIN_ROWS = 4
"""A one-parameter fit with an interval needs a few more rows than parameters."""


class ResultsTableError(ValueError):
    """The results table cannot be used; the message names the file, row and column."""


@dataclass(frozen=True)
class MeasuredRow:
    trial_id: str
    value: float
    line: int
    """Line of the file (the header is line 1)."""


@dataclass(frozen=True)
class ResultsTable:
    source: str
    quantity: str
    """REDUCTION or RMS."""
    rows: tuple[MeasuredRow, ...]
    skipped: tuple[tuple[str, str], ...]
    """(trial id, why it is not used): rows without a value."""

    @property
    def trial_ids(self) -> tuple[str, ...]:
        return tuple(r.trial_id for r in self.rows)


def parse_results_table(text: str, *, source: str, known_ids: Iterable[str]) -> ResultsTable:
    """The checked table of the module doc from the CSV ``text``; ``known_ids``: the trial ids
    of the design the table is compared with."""
    reader = csv.reader(io.StringIO(text))
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise ResultsTableError(f"{source}: the file is empty; it needs a header row with "
                                f"{TRIAL_ID} and {' or '.join(QUANTITIES)}") from None
    if TRIAL_ID not in header:
        raise ResultsTableError(f"{source}: line 1: no column {TRIAL_ID!r} (columns: "
                                f"{', '.join(header) or 'none'})")
    quantity = next((q for q in QUANTITIES if q in header), None)
    if quantity is None:
        raise ResultsTableError(f"{source}: line 1: no column {REDUCTION!r} or {RMS!r} "
                                f"(columns: {', '.join(header)}); give one of them")
    id_col, value_col = header.index(TRIAL_ID), header.index(quantity)
    known = set(known_ids)
    rows: list[MeasuredRow] = []
    skipped: list[tuple[str, str]] = []
    first_line: dict[str, int] = {}
    unknown: list[str] = []
    for line_no, cells in enumerate(reader, start=2):
        if not any(c.strip() for c in cells):
            continue
        if len(cells) <= max(id_col, value_col):
            raise ResultsTableError(f"{source}: line {line_no}: {len(cells)} cells; column "
                                    f"{header[max(id_col, value_col)]!r} is missing")
        trial_id, text_value = cells[id_col].strip(), cells[value_col].strip()
        if trial_id in first_line:
            raise ResultsTableError(f"{source}: line {line_no}: {TRIAL_ID} {trial_id!r} "
                                    f"repeats line {first_line[trial_id]}; give each trial once")
        first_line[trial_id] = line_no
        if trial_id not in known:
            unknown.append(f"{trial_id!r} (line {line_no})")
            continue
        if not text_value:
            skipped.append((trial_id, f"line {line_no}: no {quantity} value"))
            continue
        try:
            value = float(text_value)
        except ValueError:
            value = math.nan
        if not math.isfinite(value) or (quantity == RMS and value < 0.0):
            allowed = "a finite number ≥ 0" if quantity == RMS else "a finite number"
            raise ResultsTableError(f"{source}: line {line_no}, column {quantity}: "
                                    f"{text_value!r} is not {allowed}")
        rows.append(MeasuredRow(trial_id=trial_id, value=value, line=line_no))
    if unknown:
        raise ResultsTableError(
            f"{source}: {len(unknown)} trial id(s) not in the design: {', '.join(unknown)}; "
            "ids are the sweep's (e.g. L363-M2-rn1.5)")
    if len(rows) < MIN_ROWS:
        raise ResultsTableError(f"{source}: {len(rows)} usable row(s) with a {quantity} value; "
                                f"at least {MIN_ROWS} are needed")
    return ResultsTable(source=source, quantity=quantity, rows=tuple(rows),
                        skipped=tuple(skipped))


def read_results_table(path: str | os.PathLike[str], *, known_ids: Iterable[str]
                       ) -> ResultsTable:
    """parse_results_table of a file (ResultsTableError if it cannot be read)."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as err:
        raise ResultsTableError(f"{path}: cannot be read: {err}") from None
    return parse_results_table(text, source=str(path), known_ids=known_ids)


def table_csv(values: Mapping[str, float], *, quantity: str = REDUCTION) -> str:
    """A results table as CSV text (trial id → value), the form parse_results_table reads."""
    if quantity not in QUANTITIES:
        raise ResultsTableError(f"quantity = {quantity!r}; known: {', '.join(QUANTITIES)}")
    lines = [f"{TRIAL_ID},{quantity}"] + [f"{tid},{v!r}" for tid, v in values.items()]
    return "\n".join(lines) + "\n"


__all__ = ["MIN_ROWS", "QUANTITIES", "REDUCTION", "RMS", "TRIAL_ID", "MeasuredRow",
           "ResultsTable", "ResultsTableError", "parse_results_table", "read_results_table",
           "table_csv"]
