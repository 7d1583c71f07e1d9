"""One bag's mode 1 (and next visible mode): its residual window identified (issue #13).

The window is the one :func:`mbc_daq.offline.bag_analysis.analyze_bag` computes the RMS over
(mbc_daq.core.analysis.residual_window, same options, same samples); its modes are
:func:`mbc_daq.core.modal_id.identify_window`'s. The design f1 and the plant f1 come from the
bag's trial descriptor: ``design_f1_hz`` (what the profile was designed for) and
``plant_calibrate_f1_hz`` (the mode-1 frequency the twin's plant was calibrated to; None for an
uncalibrated plant, and both None for a bag without a descriptor).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field

from mbc_daq.bag import BagMetadata
from mbc_daq.core.analysis import ResidualWindow
from mbc_daq.core.modal_id import WindowIdentification, identify_window
from mbc_daq.core.modal_psd import MAX_MODES, MIN_SNR_DB
from mbc_daq.core.modal_window import CONFIDENCE, ModalIdError, t_quantile
from mbc_daq.offline.bag_analysis import BagAnalysis, OfflineOptions, analyze_bag
from mbc_daq.offline.errors import OfflineAnalysisError


@dataclass(frozen=True)
class IdentifyOptions:
    """How windows are identified (mbc_daq.core.modal_id.identify_window)."""

    min_snr_db: float = MIN_SNR_DB
    max_modes: int = MAX_MODES
    confidence: float = CONFIDENCE

    def __post_init__(self) -> None:
        if not 1 <= self.max_modes <= MAX_MODES:
            raise OfflineAnalysisError(f"max_modes = {self.max_modes!r} must be in "
                                       f"[1, {MAX_MODES}]")
        try:
            t_quantile(confidence=self.confidence, dof=1)
        except ModalIdError as err:
            raise OfflineAnalysisError(str(err)) from None


@dataclass(frozen=True)
class BagIdentification:
    """One bag's residual window, identified."""

    analysis: BagAnalysis
    identification: WindowIdentification
    window: ResidualWindow | None = field(default=None, compare=False, repr=False)
    """The window's samples, when asked for (the figure draws them)."""

    @property
    def trial_id(self) -> str:
        return self.analysis.trial_id

    @property
    def bag(self) -> str:
        return self.analysis.bag

    @property
    def arm(self) -> str | None:
        d = self.analysis.descriptor
        return None if d is None else d.arm

    @property
    def family(self) -> str | None:
        d = self.analysis.descriptor
        return None if d is None else d.family

    @property
    def design_f1_hz(self) -> float | None:
        d = self.analysis.descriptor
        return None if d is None else d.design_f1_hz

    @property
    def plant_f1_hz(self) -> float | None:
        """The plant's mode-1 calibration target recorded in the descriptor."""
        d = self.analysis.descriptor
        return None if d is None else d.plant_calibrate_f1_hz


def identify_bag(bag_dir: str | os.PathLike[str], *, options: OfflineOptions | None = None,
                 identify: IdentifyOptions | None = None, metadata: BagMetadata | None = None,
                 keep_window: bool = False) -> BagIdentification:
    """The modes of one bag's residual window (OfflineAnalysisError/BagError if the bag cannot
    be analysed or its window cannot be a residual window)."""
    how = identify if identify is not None else IdentifyOptions()
    analysis = analyze_bag(bag_dir, options=options, metadata=metadata, keep_window=True)
    window = analysis.window
    assert window is not None
    try:
        result = identify_window(t_s=window.t_s, y=window.y, min_snr_db=how.min_snr_db,
                                 max_modes=how.max_modes, confidence=how.confidence)
    except ModalIdError as err:
        raise OfflineAnalysisError(f"{bag_dir}: the residual window cannot be identified: "
                                   f"{err}") from None
    slim = dataclasses.replace(analysis, window=None)
    return BagIdentification(analysis=slim, identification=result,
                             window=window if keep_window else None)


__all__ = ["BagIdentification", "IdentifyOptions", "identify_bag"]
