"""The residual compared across trials: overlays, log-|a| envelopes and spectra per arm.

- :func:`overlay_figure` (``<arm>-overlay.png``): left, the filtered bending acceleration of
  the reference and of each family's best trial on one axis (one y-scale); right, their
  amplitude envelopes (peak-hold max |a| over 0.25 s of the filtered record) on a log scale with the
  settling threshold dotted, so a 98 % reduction is a visible factor of 50.
- :func:`spectrum_figure` (``<arm>-spectrum.png``): the Welch PSD of the residual window
  (:func:`mbc_daq.core.residual_metrics.residual_psd`) of the reference and the best trials,
  with the design f1 (dashed) and the plant's f1 (dotted) marked.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mbc_daq.core.residual_metrics import SETTLING_THRESHOLD_MPS2, envelope, residual_psd
from mbc_daq.report.figure_base import (
    FILTERED_COLOUR,
    INFEASIBLE_COLOUR,
    REFERENCE_COLOUR,
    FigureImage,
    Margins,
    figure_legend,
    fixed_figure,
    legend_anchor,
    mark_window,
    plain_log_axis,
    render_figure,
)
from mbc_daq.report.histories import TrialHistory
from mbc_daq.report.tables import ArmOverview

OVERLAY_SIZE_IN = (10.0, 4.8)
SPECTRUM_SIZE_IN = (10.0, 4.5)
RESIDUAL_MARGINS = Margins(left_in=0.85, top_in=0.6, bottom_in=0.55, wspace=0.3,
                           legend_in=2.9)
ENVELOPE_WINDOW_S = 0.25
"""Peak-hold window of the envelope: one period of a 4 Hz mode (both arms' f1 are above)."""
ENVELOPE_FLOOR_MPS2 = 1e-3
"""Lower limit of the envelope axis (below the filtered G-Link noise)."""
BEST_COLOURS = (FILTERED_COLOUR, "#2e8b57", "#8e44ad", "#d35400")


def overlay_figure(reference: TrialHistory, bests: Sequence[tuple[str, TrialHistory]], *,
                   arm: str, name: str) -> FigureImage:
    """The reference and the best trials on one axis, and their log envelopes (module doc)."""
    fig = fixed_figure(OVERLAY_SIZE_IN, margins=RESIDUAL_MARGINS)
    ax_lin, ax_log = fig.subplots(1, 2, sharex=True)
    top = 0.0
    drawn = [("reference", reference), *[(lbl, h) for lbl, h in bests if h is not reference]]
    for k, (label, h) in enumerate(drawn):
        t, y = h.filtered_record()
        top = max(top, float(np.max(np.abs(y))))
        is_ref = h is reference
        colour = REFERENCE_COLOUR if is_ref else BEST_COLOURS[(k - 1) % len(BEST_COLOURS)]
        ax_lin.plot(t, y, color=colour, lw=0.8 if is_ref else 1.0, zorder=1 if is_ref else 2,
                    label=f"{label}: {h.trial_id}")
        window = max(1, round(ENVELOPE_WINDOW_S * h.sample_rate_hz))
        ax_log.plot(t, np.maximum(envelope(y, window_samples=window), ENVELOPE_FLOOR_MPS2),
                    color=colour, lw=1.0)
    ax_lin.set_ylim(-1.05 * top, 1.05 * top)
    ax_log.set_yscale("log")
    plain_log_axis(ax_log.yaxis, minor_labels=False)
    ax_log.set_ylim(ENVELOPE_FLOOR_MPS2, 2.0 * top)
    ax_log.axhline(SETTLING_THRESHOLD_MPS2, color=INFEASIBLE_COLOUR, lw=0.8, ls=":",
                   label=f"settling threshold {SETTLING_THRESHOLD_MPS2:g} m/s²")
    ax_lin.set_ylabel("filtered bending acceleration (m/s²)")
    ax_log.set_ylabel("amplitude envelope |a| (m/s², log)")
    ax_lin.set_title("one y-scale for every trial", fontsize=9)
    ax_log.set_title("envelope on a log scale", fontsize=9)
    for ax in (ax_lin, ax_log):
        mark_window(ax, reference, label="residual window" if ax is ax_lin else None)
        ax.grid(True, which="both", alpha=0.3)
        ax.set_xlabel("time from motion start (s)")
    figure_legend(fig, (ax_lin, ax_log), loc="upper left",
                  anchor=legend_anchor(fig, margins=RESIDUAL_MARGINS))
    title = f"{arm}: residual vibration of the best trials against the reference"
    fig.suptitle(title)
    caption = (f"{arm}: the bending acceleration after the {reference.cutoff_hz:g} Hz "
               f"zero-phase filter of the reference ({reference.trial_id}, red) and of each "
               "family's best trial on one y-scale (left; the strip marks the residual "
               "window); right: their amplitude envelopes (max |a| over 0.25 s) on a log scale, "
               f"dotted: the {SETTLING_THRESHOLD_MPS2:g} m/s² settling threshold, so a 98 % "
               "reduction shows as a factor of 50.")
    return render_figure(fig, name=name, title=title, caption=caption)


def spectrum_figure(items: Sequence[tuple[str, TrialHistory]], *, arm: str,
                    design_f1_hz: float | None, plant_f1_hz: float | None, name: str
                    ) -> FigureImage:
    """Welch PSD of the residual window of each trial, design and plant f1 marked."""
    fig = fixed_figure(SPECTRUM_SIZE_IN, margins=RESIDUAL_MARGINS)
    ax = fig.subplots()
    f_max = 0.0
    k_best = 0
    for label, h in items:
        _, y = h.residual_window()
        f, p = residual_psd(y, sample_rate_hz=h.sample_rate_hz)
        if label == "reference":
            colour = REFERENCE_COLOUR
        else:
            colour = BEST_COLOURS[k_best % len(BEST_COLOURS)]
            k_best += 1
        shown = (f > 0.0) & (f <= 1.5 * h.cutoff_hz)
        ax.plot(f[shown], np.maximum(p[shown], 1e-12), color=colour, lw=1.1,
                label=f"{label}: {h.trial_id}")
        f_max = max(f_max, 1.5 * h.cutoff_hz)
    ax.set_yscale("log")
    plain_log_axis(ax.yaxis, minor_labels=False)
    for value, style, what in ((design_f1_hz, "--", "design f1"), (plant_f1_hz, ":",
                                                                    "plant f1")):
        if value is not None and math.isfinite(value):
            ax.axvline(value, color="k", lw=1.0, ls=style, label=f"{what} {value:.3f} Hz")
    ax.set_xlim(0.0, f_max or 45.0)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("PSD of the residual ((m/s²)²/Hz)")
    ax.grid(True, which="both", alpha=0.3)
    figure_legend(fig, (ax,), loc="upper left",
                  anchor=legend_anchor(fig, margins=RESIDUAL_MARGINS))
    title = f"{arm}: spectrum of the residual vibration"
    fig.suptitle(title)
    caption = (f"{arm}: Welch power spectral density of the filtered residual window "
               "(Hann segments of up to 1024 samples, 50 % overlap) of the reference and of "
               "each family's best trial; dashed: the design f1 the profiles were built for, "
               "dotted: the plant's mode-1 frequency as run.")
    return render_figure(fig, name=name, title=title, caption=caption)


def arm_residual_figures(ov: ArmOverview, plotted: Sequence[tuple[str, TrialHistory]]
                         ) -> list[FigureImage]:
    """The arm's overlay (when its reference was plotted) and residual spectrum."""
    if not plotted:
        return []
    arm = ov.arm.arm
    out = []
    reference = next((h for label, h in plotted if label == "reference"), None)
    if reference is not None:
        bests = [(label, h) for label, h in plotted if label != "reference"]
        out.append(overlay_figure(reference, bests, arm=arm, name=f"{arm}-overlay"))
    out.append(spectrum_figure(plotted, arm=arm, design_f1_hz=ov.arm.design_f1_hz,
                               plant_f1_hz=ov.arm.plant_f1_hz, name=f"{arm}-spectrum"))
    return out


__all__ = ["OVERLAY_SIZE_IN", "SPECTRUM_SIZE_IN", "arm_residual_figures", "overlay_figure",
           "spectrum_figure"]
