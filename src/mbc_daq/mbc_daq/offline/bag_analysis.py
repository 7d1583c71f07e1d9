"""One bag's residual RMS, recomputed from the bag alone, and everything it came from.

Time: every sample's time is its header stamp relative to ``t_start`` (default 0: the graph's
simulated time starts at the motion start), see :mod:`mbc_daq.offline.imu`. The window and
filter come from the trial descriptor unless the caller overrides them (a bag without a
descriptor needs t_m from the caller); the sample rate is the descriptor's, else estimated
from the stamps (mbc_daq.core.recording). The RMS itself is
:func:`mbc_daq.core.analysis.residual_rms` (its window, ``residual_window``, then its RMS,
``window_rms``): nothing here re-implements a figure of merit.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mbc_daq.bag import BagMetadata, check_bag, read_bag_metadata
from mbc_daq.bag.errors import BagError
from mbc_daq.bag.metadata import METADATA_FILENAME
from mbc_daq.core.analysis import (
    DEFAULT_RESIDUAL_TIME_S,
    AnalysisError,
    ReferenceRule,
    ResidualRms,
    ResidualWindow,
    TrialMeasurement,
    residual_window,
    rule_from_json,
    window_rms,
)
from mbc_daq.core.filters import POSTPROCESS_CUTOFF_HZ, POSTPROCESS_ORDER, FilterConfigError
from mbc_daq.core.recording import (
    RATE_SNAP_TOLERANCE,
    RateEstimate,
    RecordingError,
    estimate_sample_rate,
    rail_count,
)
from mbc_daq.offline.descriptor import (
    DESCRIPTOR_KEY,
    live_rms,
    live_saturation_count,
    read_descriptor,
)
from mbc_daq.offline.errors import OfflineAnalysisError
from mbc_daq.offline.imu import AXES, Axis, read_imu_series
from mbc_daq.offline.topics import choose_imu_topic
from mbc_plant import rig_topics as rt
from mbc_plant.trial_descriptor import TrialDescriptor


@dataclass(frozen=True)
class OfflineOptions:
    """What the caller overrides; None = from the descriptor, else the default."""

    topic: str | None = None
    axis: Axis = "x"
    t_m_s: float | None = None
    t_r_s: float | None = None
    cutoff_hz: float | None = None
    filter_order: int | None = None
    t_start_ns: int | None = None
    """Stamp (ns) of the motion start; None = 0 (simulated time), see also start_at_first."""
    start_at_first: bool = False
    """Take the first sample's stamp as the motion start (overrides t_start_ns)."""

    def __post_init__(self) -> None:
        if self.axis not in AXES:
            raise OfflineAnalysisError(f"axis = {self.axis!r} must be one of x, y, z")
        if self.t_m_s is not None and not (math.isfinite(self.t_m_s) and self.t_m_s >= 0.0):
            raise OfflineAnalysisError(f"t_m = {self.t_m_s!r} must be finite and ≥ 0 s")
        if self.t_r_s is not None and not (math.isfinite(self.t_r_s) and self.t_r_s > 0.0):
            raise OfflineAnalysisError(f"t_r = {self.t_r_s!r} must be finite and > 0 s")
        if self.cutoff_hz is not None and not (math.isfinite(self.cutoff_hz)
                                               and self.cutoff_hz > 0.0):
            raise OfflineAnalysisError(f"cutoff = {self.cutoff_hz!r} must be finite and > 0 Hz")
        if self.filter_order is not None and not 1 <= self.filter_order <= 8:
            raise OfflineAnalysisError(f"order = {self.filter_order!r} must be in [1, 8]")


@dataclass(frozen=True)
class BagAnalysis:
    """One bag's recomputed residual RMS and everything it was computed from."""

    bag: str
    descriptor: TrialDescriptor | None
    descriptor_source: str
    topic: str
    axis: str
    n_samples: int
    sample_rate_hz: float
    sample_rate_source: str
    """'descriptor', 'stamps (snapped)' or 'stamps'."""
    sample_rate_estimate_hz: float | None
    t_start_ns: int
    t_m_s: float
    t_m_source: str
    t_r_s: float
    t_r_source: str
    cutoff_hz: float
    filter_order: int
    residual: ResidualRms
    rail_count: int
    live_rms_mps2: float | None
    live_saturation_count: int | None
    window: ResidualWindow | None = field(default=None, compare=False, repr=False)
    """The residual window's samples (kept when analyze_bag is asked to keep them)."""

    @property
    def trial_id(self) -> str:
        return self.descriptor.trial_id if self.descriptor is not None else Path(self.bag).name

    @property
    def rms_mps2(self) -> float:
        return self.residual.rms_mps2

    @property
    def live_match(self) -> bool | None:
        """True when the live RMS in the bag equals the recomputed one exactly."""
        return None if self.live_rms_mps2 is None else self.live_rms_mps2 == self.rms_mps2

    def sample_rate_text(self) -> str:
        rate = f"{self.sample_rate_hz:g} Hz"
        if self.sample_rate_source == "descriptor":
            return f"{rate} (from the trial descriptor)"
        assert self.sample_rate_estimate_hz is not None
        est = f"{self.sample_rate_estimate_hz:.6g} Hz"
        if self.sample_rate_source == "stamps (snapped)":
            return (f"{rate} (estimated from the stamps: median interval gives {est}, "
                    f"snapped to the G-Link rate)")
        return (f"{est} (estimated from the stamps; not within "
                f"{RATE_SNAP_TOLERANCE:.1%} of a G-Link rate, used as is)")

    @property
    def reference_rule(self) -> ReferenceRule | None:
        """The rule of the trial's arm's reference as the descriptor carries it (the sweep's:
        its task file's r_z, ζ, reference:=none or a named trial); None without one."""
        return None if self.descriptor is None else descriptor_rule(self.descriptor,
                                                                    bag=self.bag)

    def measurement(self) -> TrialMeasurement | None:
        """The TrialLike row for reduction_table (None without a descriptor)."""
        d = self.descriptor
        if d is None:
            return None
        return TrialMeasurement(trial_id=d.trial_id, arm=d.arm, family=d.family,
                                params=dict(d.params), rms_mps2=self.rms_mps2,
                                saturation_count=self.rail_count)

    def to_dict(self) -> dict[str, Any]:
        d = self.descriptor
        r = self.residual
        return {
            "bag": self.bag, "trial_id": self.trial_id,
            "arm": None if d is None else d.arm, "family": None if d is None else d.family,
            "params": None if d is None else dict(d.params),
            "descriptor_source": self.descriptor_source, "topic": self.topic,
            "axis": self.axis, "n_samples": self.n_samples,
            "sample_rate_hz": self.sample_rate_hz,
            "sample_rate_source": self.sample_rate_source,
            "sample_rate_estimate_hz": self.sample_rate_estimate_hz,
            "t_start_ns": self.t_start_ns,
            "t_m_s": self.t_m_s, "t_m_source": self.t_m_source,
            "t_r_s": self.t_r_s, "t_r_source": self.t_r_source,
            "cutoff_hz": self.cutoff_hz, "filter_order": self.filter_order,
            "rms_mps2": r.rms_mps2, "n_record": r.n_record, "n_window": r.n_window,
            "window_first_s": r.window_first_s, "window_last_s": r.window_last_s,
            "rail_count": self.rail_count,
            "live_rms_mps2": self.live_rms_mps2, "live_match": self.live_match,
            "live_saturation_count": self.live_saturation_count,
        }


def descriptor_rule(descriptor: TrialDescriptor, *, bag: str) -> ReferenceRule:
    """The descriptor's reference rule (OfflineAnalysisError naming the bag if it is bad)."""
    try:
        return rule_from_json(descriptor.reference_rule,
                              where=f"{bag}: trial {descriptor.trial_id} reference_rule")
    except AnalysisError as err:
        raise OfflineAnalysisError(str(err)) from None


def _pick(option: Any, from_descriptor: Any, default: Any) -> tuple[Any, str]:
    if option is not None:
        return option, "option"
    if from_descriptor is not None:
        return from_descriptor, "descriptor"
    return default, "default"


def analyze_bag(bag_dir: str | os.PathLike[str], *,
                options: OfflineOptions | None = None,
                metadata: BagMetadata | None = None, keep_window: bool = False) -> BagAnalysis:
    """Recompute one bag's residual RMS (raises OfflineAnalysisError/BagError, actionable).

    ``metadata``: the bag's parsed metadata.yaml when the caller has read it;
    ``keep_window``: keep the residual window's samples in the result (``window``)."""
    opts = options if options is not None else OfflineOptions()
    bag = str(bag_dir)
    metadata = _complete_bag_metadata(bag_dir, metadata)
    topic = choose_imu_topic(metadata, topic=opts.topic, bag=bag)
    descriptor, descriptor_source = read_descriptor(bag_dir, metadata)
    if descriptor is not None:
        descriptor_rule(descriptor, bag=bag)  # a bad rule makes the bag a problem, not the sweep
    series = read_imu_series(bag_dir, topic=topic, metadata=metadata)
    if len(series) == 0:
        raise OfflineAnalysisError(f"{bag}: topic {topic} holds no messages")

    if opts.t_m_s is not None:
        t_m_s, t_m_source = opts.t_m_s, "option"
    elif descriptor is not None:
        t_m_s, t_m_source = descriptor.t_m_s, "descriptor"
    else:
        raise OfflineAnalysisError(
            f"{bag}: no trial descriptor ({rt.TRIAL} message or custom_data "
            f"'{DESCRIPTOR_KEY}'), so t_m is unknown: give it with --t-m")
    t_r_s, t_r_source = _pick(opts.t_r_s, None if descriptor is None else descriptor.t_r_s,
                              DEFAULT_RESIDUAL_TIME_S)
    cutoff_hz, _ = _pick(opts.cutoff_hz, None if descriptor is None else descriptor.cutoff_hz,
                         POSTPROCESS_CUTOFF_HZ)
    order, _ = _pick(opts.filter_order,
                     None if descriptor is None else descriptor.filter_order, POSTPROCESS_ORDER)

    estimate: RateEstimate | None = None
    if descriptor is not None:
        rate_hz, rate_source = descriptor.daq_rate_hz, "descriptor"
    else:
        try:
            estimate = estimate_sample_rate(series.stamps_ns)
        except RecordingError as err:
            raise OfflineAnalysisError(f"{bag}: {err}") from None
        rate_hz = estimate.rate_hz
        rate_source = "stamps (snapped)" if estimate.snapped else "stamps"

    if opts.start_at_first:
        t_start_ns = int(series.stamps_ns[0])
    else:
        t_start_ns = 0 if opts.t_start_ns is None else opts.t_start_ns
    t_s = series.times_s(t_start_ns=t_start_ns)
    column = series.accel_mps2[:, AXES[opts.axis]]
    try:
        window = residual_window(t_s, column, t_m_s=t_m_s, sample_rate_hz=rate_hz,
                                 t_r_s=t_r_s, cutoff_hz=cutoff_hz, order=order)
    except (AnalysisError, FilterConfigError) as err:
        raise OfflineAnalysisError(f"{bag}: {err}") from None

    return BagAnalysis(
        bag=bag, descriptor=descriptor, descriptor_source=descriptor_source, topic=topic,
        axis=opts.axis, n_samples=len(series), sample_rate_hz=float(rate_hz),
        sample_rate_source=rate_source,
        sample_rate_estimate_hz=None if estimate is None else estimate.estimate_hz,
        t_start_ns=t_start_ns, t_m_s=float(t_m_s), t_m_source=t_m_source,
        t_r_s=float(t_r_s), t_r_source=t_r_source, cutoff_hz=float(cutoff_hz),
        filter_order=int(order), residual=window_rms(window), rail_count=rail_count(column),
        live_rms_mps2=live_rms(metadata, bag=bag),
        live_saturation_count=live_saturation_count(metadata, bag=bag),
        window=window if keep_window else None)


def _complete_bag_metadata(bag_dir: str | os.PathLike[str],
                           metadata: BagMetadata | None) -> BagMetadata:
    """The metadata.yaml of a complete bag (parsed once); OfflineAnalysisError otherwise."""
    meta_path = Path(bag_dir) / METADATA_FILENAME
    if metadata is None and meta_path.is_file():
        try:
            metadata = read_bag_metadata(bag_dir)
        except (BagError, OSError, UnicodeDecodeError):
            metadata = None  # check_bag says why, in its words
    status = check_bag(bag_dir, metadata=metadata)
    if not status:
        raise OfflineAnalysisError(f"{bag_dir}: incomplete bag: {status.reason}")
    assert metadata is not None
    return metadata


__all__ = ["BagAnalysis", "OfflineOptions", "analyze_bag"]
