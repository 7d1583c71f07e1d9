"""The figure of `identify --figure FILE.png`: each arm's residual spectrum with its modes.

One panel per arm (or for the bags without a descriptor): the one-sided periodogram density
of the arm's trial with the strongest mode 1 (the residual window as identified: checked and
trimmed, mbc_daq.core.modal_window), with the combined estimates of each estimator and their
intervals (shaded), the next mode where one was combined, the design f1 (dashed) and the
plant f1 (dotted) the descriptors record. Drawn on its own Figure with the Agg canvas.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mbc_daq.core.filters import POSTPROCESS_CUTOFF_HZ
from mbc_daq.core.modal_id import ESTIMATORS
from mbc_daq.core.modal_window import modal_window, periodogram
from mbc_daq.offline.bag_identify import BagIdentification

if TYPE_CHECKING:
    from mbc_daq.identify import ArmResult, IdentifyResult

ESTIMATOR_COLOURS = {"psd": "#1f77b4", "time-fit": "#d62728"}
DESIGN_COLOUR = "#2ca02c"
PLANT_COLOUR = "#7f3fbf"


def strongest_trial(arm: ArmResult) -> BagIdentification | None:
    """The arm's trial whose mode 1 has the highest SNR and whose window was kept."""
    best: tuple[float, BagIdentification] | None = None
    for t in arm.trials:
        est = t.identification.estimate(estimator=ESTIMATORS[1]) or \
            t.identification.estimate(estimator=ESTIMATORS[0])
        if est is None or t.window is None:
            continue
        if best is None or est.snr_db > best[0]:
            best = (est.snr_db, t)
    return None if best is None else best[1]


ZOOM = 0.08
"""The right panel spans the combined mode 1 ± 8 % (where design and plant f1 differ)."""


def _marks(ax: Axes, arm: ArmResult, *, label: bool) -> None:
    for c in arm.combined:
        colour = ESTIMATOR_COLOURS.get(c.estimator, "#000000")
        lo, hi = c.f_hz.ci
        ax.axvspan(lo, hi, color=colour, alpha=0.25)
        ax.axvline(c.f_hz.value, color=colour, lw=1.0,
                   label=(f"mode {c.mode}, {c.estimator}: {c.f_hz.value:.3f} Hz "
                          f"[{lo:.3f}, {hi:.3f}], ζ {c.zeta.value:.4f} "
                          f"({len(c.trial_ids)} trials)") if label else None)
    for f1 in arm.design_f1_hz:
        ax.axvline(f1, color=DESIGN_COLOUR, ls="--", lw=1.2,
                   label=f"design f1 {f1:.3f} Hz" if label else None)
    for f1 in arm.plant_f1_hz:
        ax.axvline(f1, color=PLANT_COLOUR, ls=":", lw=1.5,
                   label=f"plant f1 {f1:.3f} Hz (descriptor)" if label else None)


def _row(full: Axes, zoom: Axes, arm: ArmResult) -> None:
    trial = strongest_trial(arm)
    if trial is None or trial.window is None:
        for ax in (full, zoom):
            ax.text(0.5, 0.5, "no trial with a visible mode", ha="center", va="center",
                    transform=ax.transAxes)
        full.set_title(arm.arm)
        return
    window = modal_window(trial.window.t_s, trial.window.y)
    pg = periodogram(window)
    density = 2.0 * pg.power / (float(np.sum(pg.taper**2)) * window.sample_rate_hz)
    keep = (pg.f_hz > 0.0) & (pg.f_hz <= POSTPROCESS_CUTOFF_HZ * 1.5)
    for ax in (full, zoom):
        ax.semilogy(pg.f_hz[keep], density[keep], color="#444444", lw=0.8,
                    label=f"residual spectrum of {trial.trial_id}" if ax is zoom else None)
        ax.set_xlabel("frequency (Hz)")
        ax.grid(True, which="both", alpha=0.3)
    _marks(full, arm, label=False)
    _marks(zoom, arm, label=True)
    mode1 = arm.mode(estimator=ESTIMATORS[1]) or arm.mode(estimator=ESTIMATORS[0])
    centre = mode1.f_hz.value if mode1 is not None else float(pg.f_hz[np.argmax(density)])
    zoom.set_xlim(centre * (1.0 - ZOOM), centre * (1.0 + ZOOM))
    near = keep & (np.abs(pg.f_hz - centre) <= ZOOM * centre)
    if near.any():
        zoom.set_ylim(float(np.min(density[near])) * 0.5, float(np.max(density[near])) * 3.0)
    full.set_ylabel("PSD ((m/s²)²/Hz)")
    full.set_title(f"{arm.arm}: residual spectrum")
    zoom.set_title(f"{arm.arm}: mode 1 ± {ZOOM:.0%}")
    zoom.legend(loc="upper left", bbox_to_anchor=(1.03, 1.0), fontsize=8, frameon=False)


def write_identify_figure(path: Path, result: IdentifyResult) -> None:
    """Draw the figure of the module doc into the PNG file ``path``."""
    n = len(result.arms)
    height = 3.6 * n
    fig = Figure(figsize=(14.0, height), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 2, squeeze=False)
    for (full, zoom), arm in zip(axes, result.arms, strict=True):
        _row(full, zoom, arm)
    fig.subplots_adjust(left=0.06, right=0.62, top=1.0 - 0.45 / height,
                        bottom=0.65 / height, wspace=0.25, hspace=0.5)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", metadata={"Software": None})


__all__ = ["strongest_trial", "write_identify_figure"]
