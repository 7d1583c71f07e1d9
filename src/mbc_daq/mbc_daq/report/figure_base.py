"""What every report figure shares: the PNG it becomes, its layout, legends and hotspots.

Figures are drawn on their own matplotlib ``Figure`` objects with the Agg canvas (no display,
no pyplot global state), rendered by :func:`render_figure` into a :class:`FigureImage`: the
PNG bytes (no software metadata, so the same data give the same bytes), its title and caption,
its hover :class:`Hotspot` boxes for report.html, and the :func:`legend_clashes` found in the
drawn figure (every legend sits outside the data; a test requires none).
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.axis import XAxis, YAxis
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.ticker import FuncFormatter, NullFormatter

from mbc_daq.report.histories import TrialHistory

DPI = 100
"""Pixels per inch of every figure: sizes in pixels are 100 × the sizes in inches."""

WINDOW_COLOUR = "#f2c14e"
RAW_COLOUR = "#8fb3d9"
FILTERED_COLOUR = "#1f4e79"
REFERENCE_COLOUR = "#c0392b"
INFEASIBLE_COLOUR = "#7f7f7f"


@dataclass(frozen=True)
class Hotspot:
    """A rectangle of a figure with a text shown on hover in report.html (fractions of the
    image's width and height, from its top-left corner)."""

    left: float
    top: float
    width: float
    height: float
    text: str


@dataclass(frozen=True)
class FigureImage:
    """One rendered figure."""

    name: str
    """File stem, e.g. 'L363-history-L363-M1-rz1-z0.1-rc0'."""
    title: str
    caption: str
    png: bytes
    width_px: int
    height_px: int
    hotspots: tuple[Hotspot, ...] = ()
    legend_clashes: tuple[str, ...] = ()
    """Plotted points a legend box covers (:func:`legend_clashes`); empty when none."""
    labels: tuple[str, ...] = ()
    """Every axis label of the figure (colour bars included), in drawing order."""


def axis_labels(fig: Figure) -> tuple[str, ...]:
    """The non-empty x and y labels of every axes of a figure."""
    return tuple(text for ax in fig.axes for text in (ax.get_xlabel(), ax.get_ylabel())
                 if text)


def legend_clashes(fig: Figure) -> tuple[str, ...]:
    """Where a legend box covers data: for every legend of a drawn figure, the lines (and
    markers) of any axes with a visible point inside the legend's window extent."""
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    legends: list[Legend] = list(fig.legends)
    legends += [lg for ax in fig.axes if (lg := ax.get_legend()) is not None]
    boxes = [lg.get_window_extent(renderer) for lg in legends]
    out = []
    for ax in fig.axes:
        area = ax.get_window_extent(renderer)
        for line in ax.get_lines():
            xy = np.asarray(line.get_xydata(), dtype=np.float64)
            if not (line.get_visible() and xy.size):
                continue
            pts = line.get_transform().transform(xy)
            pts = pts[np.all(np.isfinite(pts), axis=1)]
            shown = ((pts[:, 0] >= area.x0) & (pts[:, 0] <= area.x1)
                     & (pts[:, 1] >= area.y0) & (pts[:, 1] <= area.y1))
            pts = pts[shown]
            for box in boxes:
                covered = int(np.count_nonzero(
                    (pts[:, 0] >= box.x0) & (pts[:, 0] <= box.x1)
                    & (pts[:, 1] >= box.y0) & (pts[:, 1] <= box.y1)))
                if covered:
                    out.append(f"{ax.get_ylabel() or 'axes'}: a legend covers {covered} "
                               f"points of {line.get_label()!r}")
    return tuple(out)


def render_figure(fig: Figure, *, name: str, title: str, caption: str,
            hotspots: Callable[[Figure], Sequence[Hotspot]] | None = None) -> FigureImage:
    canvas = FigureCanvasAgg(fig)
    buf = io.BytesIO()
    canvas.print_png(buf, metadata={"Software": None})
    width, height = canvas.get_width_height()
    return FigureImage(name=name, title=title, caption=caption, png=buf.getvalue(),
                       width_px=int(width), height_px=int(height),
                       hotspots=tuple(hotspots(fig)) if hotspots is not None else (),
                       legend_clashes=legend_clashes(fig), labels=axis_labels(fig))


def data_hotspot(fig: Figure, ax: Axes, *, x0: float, y0: float, x1: float, y1: float,
                 text: str) -> Hotspot:
    """The hotspot of a data-coordinate rectangle of ax (after the figure was drawn)."""
    (px0, py0), (px1, py1) = ax.transData.transform([(x0, y0), (x1, y1)])
    width, height = fig.canvas.get_width_height()
    left, right = sorted((float(px0), float(px1)))
    bottom, top = sorted((float(py0), float(py1)))
    return Hotspot(left=left / width, top=1.0 - top / height, width=(right - left) / width,
                   height=(top - bottom) / height, text=text)


def outside_legend(ax: Axes) -> Legend:
    """A legend to the right of the axes, outside the plotting area (never covers data)."""
    return ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                     fontsize=8)


LegendLoc = Literal["upper left", "outside right upper", "outside lower center"]
"""Where figure_legend puts a legend: 'upper left' at an anchor in a fixed_figure's margin,
the others outside the axes of a constrained layout."""


def figure_legend(fig: Figure, axes: Sequence[Axes], *, loc: LegendLoc = "outside right upper",
                  ncol: int = 1, anchor: tuple[float, float] | None = None) -> Legend | None:
    """One legend for several axes, outside them (default: at the figure's right; None: no
    labels). ``anchor``: the point (figure fraction) ``loc`` is placed at, for figures laid
    out by :func:`fixed_figure` (which leave a margin for it)."""
    handles: list[Artist] = []
    labels: list[str] = []
    for ax in axes:
        for handle, text in zip(*ax.get_legend_handles_labels(), strict=True):
            if text not in labels:  # the same trial drawn on several axes: once
                handles.append(handle)
                labels.append(text)
    if not handles:
        return None
    if anchor is not None:
        return fig.legend(handles, labels, loc=loc, bbox_to_anchor=anchor, fontsize=8,
                          ncol=ncol, borderaxespad=0.0)
    return fig.legend(handles, labels, loc=loc, fontsize=8, ncol=ncol)


@dataclass(frozen=True)
class Margins:
    """A fixed layout: margins in inches (legend_in: a right margin kept for a legend)."""

    left_in: float = 0.8
    right_in: float = 0.25
    top_in: float = 0.7
    bottom_in: float = 0.55
    hspace: float = 0.3
    wspace: float = 0.3
    legend_in: float = 0.0


def fixed_figure(size_in: tuple[float, float], *, margins: Margins) -> Figure:
    """A figure with a fixed layout (no layout engine: a constrained layout costs about half
    of a many-axes figure's drawing time); the axes added afterwards fill the rest."""
    width, height = size_in
    fig = Figure(figsize=size_in, dpi=DPI)
    fig.subplots_adjust(left=margins.left_in / width,
                        right=1.0 - (margins.right_in + margins.legend_in) / width,
                        bottom=margins.bottom_in / height, top=1.0 - margins.top_in / height,
                        hspace=margins.hspace, wspace=margins.wspace)
    return fig


def legend_anchor(fig: Figure, *, margins: Margins) -> tuple[float, float]:
    """Where a figure legend starts in the right margin of a fixed_figure ('upper left')."""
    width, height = fig.get_size_inches()
    return (1.0 - (margins.legend_in - 0.1) / width, 1.0 - margins.top_in / height)


def constrained_figure(size_in: tuple[float, float]) -> Figure:
    return Figure(figsize=size_in, dpi=DPI, layout="constrained")


def not_recorded(ax: Axes, what: str) -> None:
    ax.text(0.5, 0.5, f"{what}: not recorded", transform=ax.transAxes, ha="center",
            va="center", color=INFEASIBLE_COLOUR)


def mark_window(ax: Axes, h: TrialHistory, *, label: str | None = None) -> None:
    """A light marker of the residual window: a strip along the top, dotted edges."""
    ax.axvspan(h.t_m_s, h.t_end_s, ymin=0.97, ymax=1.0, color=WINDOW_COLOUR, alpha=0.9, lw=0,
               label=label)
    for edge in (h.t_m_s, h.t_end_s):
        ax.axvline(edge, color=INFEASIBLE_COLOUR, lw=0.7, ls=":")


def integrate(t_s: npt.NDArray[np.float64], v: npt.NDArray[np.float64]
              ) -> npt.NDArray[np.float64]:
    """∫ v dt from t_s[0] (trapezoids): the commanded angle from the commanded speed."""
    if t_s.size == 0:
        return np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t_s))])


def plain_log_axis(axis: XAxis | YAxis, *, minor_labels: bool = True) -> None:
    """Plain-number tick labels on a log axis (0.2, 1, 5; no 10^n: mathtext is slow to lay
    out), the 2× and 5× minor ticks labelled too unless minor_labels is False."""
    axis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    axis.set_minor_formatter(FuncFormatter(minor_log_label) if minor_labels
                             else NullFormatter())


def minor_log_label(value: float, _pos: object) -> str:
    """Label the 2× and 5× minor ticks of a log axis (plain numbers, no powers of ten)."""
    if not (math.isfinite(value) and value > 0.0):
        return ""
    mantissa = value / 10.0 ** math.floor(math.log10(value) + 1e-12)
    return f"{value:g}" if round(mantissa) in (2, 5) else ""


__all__ = [
    "DPI",
    "FILTERED_COLOUR",
    "INFEASIBLE_COLOUR",
    "RAW_COLOUR",
    "REFERENCE_COLOUR",
    "WINDOW_COLOUR",
    "FigureImage",
    "Hotspot",
    "Margins",
    "axis_labels",
    "constrained_figure",
    "data_hotspot",
    "figure_legend",
    "fixed_figure",
    "integrate",
    "legend_anchor",
    "legend_clashes",
    "mark_window",
    "minor_log_label",
    "not_recorded",
    "outside_legend",
    "plain_log_axis",
    "render_figure",
]
