"""The mismatch map (issue 13 item 4): each family's design against plant f1 / design f1.

A sweep with plant variants (``summary.extra["plant_variants"]``, mbc_plant.core.plant_variant)
runs every design of an arm, held fixed, on plants of scaled mode-1 frequency. Per nominal
arm, this figure draws for each family the design that is best on the nominal plant (lowest
comparable RMS) and its reduction on every variant of damping scale 1, against
ρ = plant f1 / design f1 (read from each variant's ArmSummary). A reduction on a shifted plant
is against the reference run on that same plant (the sweep's per-arm reference). The y axis
is 100 % − reduction on a log scale (the residual as a percentage of that reference), so
98 %, 99.5 % and 99.9 % are evenly readable.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from matplotlib import colormaps

from mbc_daq.core.analysis import REST_FAMILY
from mbc_daq.core.results import PLANT_VARIANTS_KEY, SweepSummary, TrialRecord
from mbc_daq.report.figure_base import (
    REFERENCE_COLOUR,
    FigureImage,
    constrained_figure,
    figure_legend,
    render_figure,
)


@dataclass(frozen=True)
class MismatchPoint:
    arm: str
    """The variant arm (or the nominal arm itself)."""
    ratio: float
    """plant f1 / design f1 of that arm."""
    record: TrialRecord


@dataclass(frozen=True)
class MismatchCurve:
    family: str
    design_id: str
    """The design's trial id on the nominal arm."""
    points: tuple[MismatchPoint, ...]


def f1_variants(data: SweepSummary, arm: str) -> list[str]:
    """The nominal arm and its variants of damping scale 1 (sorted by f1 scale)."""
    variants: Mapping[str, Any] = data.extra.get(PLANT_VARIANTS_KEY) or {}
    mine = [(float(v["f1_scale"]), key) for key, v in variants.items()
            if v.get("arm") == arm and float(v.get("damping_scale", 1.0)) == 1.0]
    return [key for _, key in sorted([(1.0, arm), *mine])]


def mismatch_curves(data: SweepSummary, arm: str) -> tuple[MismatchCurve, ...]:
    """Per family of the nominal arm, its nominal-best design over the arm's f1 variants."""
    keys = f1_variants(data, arm)
    if len(keys) < 2:
        return ()
    records = {t.trial_id: t for t in data.trials}
    curves = []
    for family in data.families(arm):
        if family == REST_FAMILY:
            continue
        pool = [t for t in data.arm_trials(arm)
                if t.family == family and t.comparable and t.rms_mps2 is not None]
        if not pool:
            continue
        best = min(pool, key=lambda t: float(t.rms_mps2 or 0.0))
        points = []
        for key in keys:
            info = data.arm(key)
            rec = records.get(key + best.trial_id[len(arm):])
            if rec is None or rec.reduction_pct is None or info.plant_f1_hz is None \
                    or not info.design_f1_hz:
                continue
            points.append(MismatchPoint(arm=key, ratio=info.plant_f1_hz / info.design_f1_hz,
                                        record=rec))
        curves.append(MismatchCurve(family=family, design_id=best.trial_id,
                                    points=tuple(points)))
    return tuple(curves)


def mismatch_figure(arm: str, curves: Sequence[MismatchCurve], *, name: str) -> FigureImage:
    """The map of one arm (module docstring)."""
    fig = constrained_figure((11.0, 6.0))
    ax = fig.add_subplot()
    cmap = colormaps["tab20"]
    for i, c in enumerate(curves):
        x = [p.ratio for p in c.points]
        y = [max(100.0 - float(p.record.reduction_pct or 0.0), 1e-4) for p in c.points]
        ax.plot(x, y, marker="o", lw=1.3, color=cmap(i % 20), label=c.design_id)
    for level, style in ((98.0, "--"), (99.5, ":")):
        ax.axhline(100.0 - level, color=REFERENCE_COLOUR, lw=1.2, ls=style,
                   label=f"{level:g} % reduction")
    ax.axvline(1.0, color="#999999", lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel("plant f1 / design f1")
    ax.set_ylabel("100 % − reduction (%), log")
    ax.grid(True, which="both", alpha=0.3)
    figure_legend(fig, [ax])
    return render_figure(
        fig, name=name, title=f"{arm}: mismatch map — reduction vs plant f1 / design f1",
        caption=("Each family's best design on the nominal plant, held fixed, run on the "
                 "sweep's plants of scaled f1 (plant_f1_scales). Each reduction is against "
                 "the reference run on that same plant, so the reference's own loss at a "
                 "wrong f1 is not counted as the design's gain; lower is better."))


__all__ = ["MismatchCurve", "MismatchPoint", "f1_variants", "mismatch_curves",
           "mismatch_figure"]
