"""The command-line options of the tools that read a recording (analyze, identify): which
topic and axis, the residual window and filter, the motion start, the worker processes; and
their ``--json`` writer.

One definition for both, so a bag is read the same way by each (mbc_daq.offline.OfflineOptions).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, TextIO

from mbc_daq.offline.bag_analysis import OfflineOptions
from mbc_daq.offline.imu import AXES
from mbc_daq.offline.sweep_analysis import default_jobs
from mbc_plant import rig_topics as rt
from mbc_plant.cli_args import finite_number, integer
from mbc_plant.sim_time import SimTimeError, decimal_seconds_to_ns


def _t_start(text: str) -> str:
    if text != "first":
        try:
            decimal_seconds_to_ns(text, name="t_start")
        except SimTimeError as err:
            raise argparse.ArgumentTypeError(f"{err}, or 'first'") from None
    return text


def add_recording_arguments(p: argparse.ArgumentParser) -> None:
    """--topic, --axis, --t-m, --t-r, --cutoff, --order, --t-start."""
    p.add_argument("--topic", default=None,
                   help=f"sensor_msgs/Imu topic (default {rt.GLINK_IMU}, else the bag's "
                        "only Imu topic)")
    p.add_argument("--axis", choices=sorted(AXES), default="x",
                   help="linear_acceleration component to analyse (default x, bending)")
    p.add_argument("--t-m", dest="t_m_s", default=None,
                   type=finite_number("t_m", low=0.0, inclusive=True, unit="s"),
                   help="motion time t_m in s (default: the trial descriptor's)")
    p.add_argument("--t-r", dest="t_r_s", default=None,
                   type=finite_number("t_r", low=0.0, inclusive=False, unit="s"),
                   help="residual time t_r in s (default: the descriptor's, else 3)")
    p.add_argument("--cutoff", dest="cutoff_hz", default=None,
                   type=finite_number("cutoff", low=0.0, inclusive=False, unit="Hz"),
                   help="Butterworth cut-off in Hz (default: the descriptor's, else 30)")
    p.add_argument("--order", dest="filter_order", default=None,
                   type=integer("order", low=1, high=8),
                   help="Butterworth order 1…8 (default: the descriptor's, else 2)")
    p.add_argument("--t-start", default=None, type=_t_start,
                   help="stamp (s) of the motion start, or 'first' (the first sample); "
                        "default 0, the simulated time of the emulator's bags")


def add_jobs_arguments(p: argparse.ArgumentParser) -> None:
    """--jobs and --quiet."""
    p.add_argument("--jobs", type=integer("jobs", low=1, meaning="1: in this process"),
                   default=None,
                   help="worker processes that analyse a sweep's bags (default: one per CPU, "
                        f"here {default_jobs()}; 1: in this process)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar (it is drawn only when stderr is a terminal)")


def options_from_args(args: argparse.Namespace) -> OfflineOptions:
    t_start = args.t_start
    return OfflineOptions(
        topic=args.topic, axis=args.axis, t_m_s=args.t_m_s, t_r_s=args.t_r_s,
        cutoff_hz=args.cutoff_hz, filter_order=args.filter_order,
        t_start_ns=(None if t_start in (None, "first")
                    else decimal_seconds_to_ns(t_start, name="t_start")),
        start_at_first=t_start == "first")


def write_json(path: str, doc: dict[str, Any], stdout: TextIO) -> None:
    """``--json PATH`` of the tools: the document, indented, to PATH (its folder made) or to
    stdout for ``-``."""
    text = json.dumps(doc, indent=2, allow_nan=False) + "\n"
    if path == "-":
        stdout.write(text)
    else:
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text, encoding="utf-8")


__all__ = ["add_jobs_arguments", "add_recording_arguments", "options_from_args", "write_json"]
