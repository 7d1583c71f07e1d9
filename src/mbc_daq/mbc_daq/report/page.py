"""report.html: one self-contained page (inline CSS, figures as PNG data URIs, no scripts).

The page refers to nothing outside itself but the sweep's own files, by relative links (each
trial's bag, the CSV/Markdown tables), so it opens from disk in any browser with no server
and no network.
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from html import escape
from typing import Any
from urllib.parse import quote

from mbc_daq.core.results import ArmSummary, SweepSummary
from mbc_daq.report.figures import FigureImage
from mbc_daq.report.from_bags import Provenance
from mbc_daq.report.metric_columns import METRIC_HEADERS, metric_cells
from mbc_daq.report.modal import MODAL_HEADER
from mbc_daq.report.tables import (
    OVERVIEW_HEADER,
    ArmOverview,
    FamilyTable,
    extremes_text,
    family_header,
    format_param,
    format_pct,
    format_rms,
    overview_rows,
    overview_sentence,
    reference_text,
    row_marks,
    row_note,
)

CSS = """
body { font-family: "DejaVu Sans", Arial, sans-serif; margin: 1.5em auto; max-width: 1250px;
       color: #1d1d1d; line-height: 1.35; padding: 0 1em; }
h1 { font-size: 1.6em; border-bottom: 2px solid #1f4e79; padding-bottom: .2em; }
h2 { font-size: 1.3em; margin-top: 2em; border-bottom: 1px solid #bbb; }
h3 { font-size: 1.1em; margin-top: 1.5em; }
table { border-collapse: collapse; margin: .6em 0; font-size: .85em; }
th, td { border: 1px solid #c8c8c8; padding: .2em .5em; text-align: left; vertical-align: top; }
th { background: #e8eef5; }
table.family td:first-child, table.overview td, table.bags td { white-space: nowrap; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tr.reference td { background: #fdecea; font-weight: bold; }
tr.best td { background: #e6f4ea; }
tr.worst td { background: #fff4e0; }
tr.infeasible td, tr.failed td { color: #6b6b6b; background: #f4f4f4; }
figure { margin: 1em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figure div.hotmap { position: relative; display: inline-block; max-width: 100%; }
figure div.hotmap img { display: block; border: 0; outline: 1px solid #ddd; }
div.hotmap span.hot { position: absolute; }
div.hotmap span.hot:hover { outline: 2px solid #1d1d1d; }
figcaption { font-size: .85em; color: #444; max-width: 1000px; }
p.note { font-size: .85em; color: #444; }
nav ul { columns: 2; font-size: .9em; }
.warning { color: #8a4b00; }
"""


@dataclass(frozen=True)
class ArmSection:
    """What one arm's section shows."""

    overview: ArmOverview
    history_figures: tuple[FigureImage, ...]
    voltage_figure: FigureImage | None
    family_figures: Mapping[str, tuple[FigureImage, ...]]
    table_links: Mapping[str, tuple[str, str]]
    """family (or 'overview') → (Markdown path, CSV path), relative to report.html."""
    residual_figures: tuple[FigureImage, ...] = ()
    """The overlay/envelope and residual spectrum figures of the arm."""
    mismatch_figure: FigureImage | None = None
    """The mismatch map (mbc_daq.report.mismatch) of an arm swept over plant f1 scales."""


def _e(value: object) -> str:
    return escape(str(value), quote=True)


def href(path: str) -> str:
    """A relative link to a file of the sweep, percent-encoded (never a URL with a scheme)."""
    return quote(path, safe="/._-~")


def anchor(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in text)


def table_html(header: Sequence[str], rows: Sequence[Sequence[str]], *,
               numeric: Sequence[int] = (), row_classes: Sequence[str] | None = None,
               css_class: str = "") -> str:
    cls = f' class="{_e(css_class)}"' if css_class else ""
    out = [f"<table{cls}>", "<thead><tr>" + "".join(f"<th>{_e(h)}</th>" for h in header)
           + "</tr></thead>", "<tbody>"]
    for i, row in enumerate(rows):
        rc = row_classes[i] if row_classes is not None and row_classes[i] else ""
        tr = f'<tr class="{_e(rc)}">' if rc else "<tr>"
        cells = "".join(f'<td class="num">{_e(c)}</td>' if j in numeric else f"<td>{_e(c)}</td>"
                        for j, c in enumerate(row))
        out.append(tr + cells + "</tr>")
    out += ["</tbody>", "</table>"]
    return "\n".join(out)


def _percent(value: float) -> str:
    return f"{100.0 * value:.3f}%"


def figure_html(fig: FigureImage) -> str:
    """The figure as a data-URI image; its hotspots as transparent boxes placed in percent
    of the image (so they follow it when the page scales it) that show a title on hover."""
    data = base64.b64encode(fig.png).decode("ascii")
    img = (f'<img src="data:image/png;base64,{data}" alt="{_e(fig.title)}" '
           f'width="{fig.width_px}" height="{fig.height_px}">')
    if fig.hotspots:
        spots = "".join(
            f'<span class="hot" title="{_e(h.text)}" style="left:{_percent(h.left)};'
            f'top:{_percent(h.top)};width:{_percent(h.width)};height:{_percent(h.height)}">'
            "</span>" for h in fig.hotspots)
        img = f'<div class="hotmap">{img}{spots}</div>'
    return (f'<figure id="fig-{_e(anchor(fig.name))}">{img}'
            f"<figcaption>{_e(fig.caption)}</figcaption></figure>")


# -- settings ---------------------------------------------------------------------------------

SETTING_LABELS: dict[str, tuple[str, str]] = {
    "t_r_s": ("residual time t_r (one for every trial)", "s"),
    "control_rate_hz": ("control rate (myRIO loop, speed command)", "Hz"),
    "daq_rate_hz": ("accelerometer rate (G-Link)", "Hz"),
    "noise_rms_mg": ("accelerometer white noise", "mg rms"),
    "noise_seed": ("noise seed of the sweep", ""),
    "daq_start_offset_s": ("G-Link clock start offset", "s"),
    "daq_clock_drift_ppm": ("G-Link clock drift", "ppm"),
    "daq_anti_alias_hz": ("G-Link anti-aliasing pole", "Hz"),
    "daq_range_g": ("accelerometer range", "± g"),
    "daq_bits": ("accelerometer ADC", "bit"),
    "filter_cutoff_hz": ("post-processing Butterworth cut-off", "Hz"),
    "filter_order": ("post-processing Butterworth order (zero-phase)", ""),
    "calibrate_plant": ("plant mode 1 calibrated", ""),
    "plant_f1_hz": ("calibration targets overridden", "Hz"),
    "n_modes": ("plant modes kept", ""),
    "n_elements": ("beam finite elements", ""),
    "speed_loop_bandwidth_hz": ("servo speed-loop bandwidth", "Hz"),
    "speed_loop_rate_hz": ("servo speed-loop rate", "Hz"),
    "vcm_rpm": ("servo VCM (speed at 10 V)", "r/min"),
    "gear_ratio": ("harmonic drive ratio", ""),
    "joint_stiffness_nm_per_rad": ("joint stiffness K_m", "N·m/rad"),
    "acceleration_topic": ("acceleration topic", ""),
    "acceleration_axis": ("acceleration axis", ""),
}


def setting_text(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.10g}"
    if isinstance(value, Mapping) and not value:
        return "none"
    if isinstance(value, Mapping | list | tuple):
        return json.dumps(value, sort_keys=True)
    return str(value)


def settings_rows(settings: Mapping[str, Any]) -> list[list[str]]:
    rows = []
    for key, value in settings.items():
        label, unit = SETTING_LABELS.get(key, (key, ""))
        rows.append([label, setting_text(value), unit])
    return rows


def _hz(value: float | None) -> str:
    return "not recorded" if value is None or not math.isfinite(value) else f"{value:.3f}"


ARM_HEADER = ("arm", "L (mm)", "θ_m (°)", "t_m (s)", "design f1 (Hz)", "plant f1 as run (Hz)",
              "plant f1 uncalibrated (Hz)", "plant f1 calibrated (Hz)", "stiffness scale",
              "reference trial", "reference RMS (m/s²)")


def arm_rows(arms: Sequence[ArmSummary]) -> list[list[str]]:
    rows = []
    for a in arms:
        rows.append([
            a.arm, "not recorded" if a.length_mm is None else str(a.length_mm),
            "not recorded" if a.theta_m_deg is None else f"{a.theta_m_deg:.4g}",
            "not recorded" if a.t_m_s is None else f"{a.t_m_s:g}",
            _hz(a.design_f1_hz), _hz(a.plant_f1_hz), _hz(a.plant_f1_uncalibrated_hz),
            "not calibrated" if a.plant_f1_calibrated_hz is None and a.plant_f1_hz is not None
            else _hz(a.plant_f1_calibrated_hz),
            "not recorded" if a.stiffness_scale is None else f"{a.stiffness_scale:.4f}",
            a.reference_trial_id or "none", format_rms(a.reference_rms_mps2)])
    return rows


# -- tables -----------------------------------------------------------------------------------

def family_table_html(table: FamilyTable) -> str:
    header = family_header(table)
    n_params = len(table.param_names)
    rows, classes = [], []
    for t in table.rows:
        marks = row_marks(t, table)
        rows.append([t.trial_id, *(format_param(t.params.get(p)) for p in table.param_names),
                     format_rms(t.rms_mps2), format_pct(t.reduction_pct), *metric_cells(t),
                     ", ".join(marks),
                     row_note(t)])
        cls: list[str] = [m for m in ("reference", "best", "worst") if m in marks]
        if t.status != "ok":
            cls.append(t.status)
        classes.append(" ".join(cls))
    numeric = list(range(1, n_params + 3 + len(METRIC_HEADERS)))
    return table_html(header, rows, numeric=numeric, row_classes=classes,
                  css_class=f"family family-{table.family}")


def modal_section(comparisons: Sequence[tuple[str, str, Sequence[Sequence[str]]]]) -> str:

    if not comparisons:
        return ""
    out = ['<section id="modal"><h2>Modal model vs Table 2</h2>',
           '<p class="note">The planar plant keeps only the in-plane bending modes (planar '
           "motion excites them); the other modes of the beam model are listed to identify "
           "the paper's modes 2 and 3.</p>"]
    for arm, caption, rows in comparisons:
        out.append(f'<h3 id="modal-{_e(anchor(arm))}">{_e(arm)}</h3>')
        out.append(f'<p class="note">{_e(caption)}</p>')
        out.append(table_html(MODAL_HEADER, rows, numeric=[2, 3, 5, 6, 7], css_class="modal"))
    out.append("</section>")
    return "\n".join(out)


def _links(paths: tuple[str, str] | None) -> str:
    if paths is None:
        return ""
    md, csv = paths
    return (f'<p class="note">Files: <a href="{href(md)}">{_e(md)}</a>, '
            f'<a href="{href(csv)}">{_e(csv)}</a></p>')


def arm_section_html(section: ArmSection) -> str:
    ov = section.overview
    arm = ov.arm.arm
    out = [f'<section class="arm" id="arm-{_e(anchor(arm))}">',
           f"<h2>{_e(arm)}" + (f" (L = {ov.arm.length_mm} mm)" if ov.arm.length_mm else "")
           + "</h2>", f"<p>{_e(reference_text(ov))}</p>",
           table_html(OVERVIEW_HEADER, overview_rows(ov), numeric=[1, 2, 3, 5, 6, 8, 9],
                  css_class="overview"),
           f"<p>{_e(overview_sentence(ov))}</p>", _links(section.table_links.get("overview"))]
    if section.mismatch_figure is not None:
        out.append("<h3>Mismatch map: which conclusions hold if the arm's f1 is off</h3>")
        out.append(figure_html(section.mismatch_figure))
    if section.history_figures:
        out.append("<h3>Time histories: the reference and the best trial of each family</h3>")
        out += [figure_html(f) for f in section.history_figures]
    if section.residual_figures:
        out.append("<h3>Residual vibration: the best trials against the reference</h3>")
        out += [figure_html(f) for f in section.residual_figures]
    for table in ov.families:
        out.append(f'<h3 id="table-{_e(anchor(table.stem))}">{_e(table.title)}</h3>')
        out.append(family_table_html(table))
        out.append(f"<p>{_e(extremes_text(table.extremes))}</p>")
        out.append(_links(section.table_links.get(table.family)))
        out += [figure_html(f) for f in section.family_figures.get(table.family, ())]
    if section.voltage_figure is not None:
        out.append("<h3>Speed command</h3>")
        out.append(figure_html(section.voltage_figure))
    out.append("</section>")
    return "\n".join(out)


def bags_section(data: SweepSummary, bag_links: Sequence[tuple[str, str | None]]) -> str:
    out = ['<section id="bags"><h2>Recordings</h2>']
    recorded = [(t, b) for t, b in bag_links if b is not None]
    if not recorded:
        out.append("<p>This sweep recorded no bags"
                   + (" (the batch engine runs the numeric cores on whole arrays and records "
                      "nothing); its time histories are re-runs of the trials in batch, with "
                      "the same objects and noise seeds." if data.engine == "batch" else ".")
                   + "</p>")
    else:
        out.append(f"<p>{len(recorded)} trial bags (rosbag2, MCAP storage), relative to this "
                   "page; open one with <code>ros2 bag info</code>, Foxglove or the "
                   "<code>mcap</code> CLI, or re-analyse the sweep with <code>ros2 run mbc_daq "
                   "analyze &lt;sweep-dir&gt; --report</code>.</p>")
        out.append("<table class=\"bags\"><thead><tr><th>trial</th><th>bag</th>"
                   "<th>metadata</th></tr></thead><tbody>")
        for trial_id, bag in recorded:
            assert bag is not None
            folder = bag.rstrip("/") + "/"
            out.append(f"<tr><td>{_e(trial_id)}</td><td><a href=\"{href(folder)}\">"
                       f"{_e(folder)}</a></td><td><a href=\"{href(folder + 'metadata.yaml')}\">"
                       "metadata.yaml</a></td></tr>")
        out.append("</tbody></table>")
    out.append("</section>")
    return "\n".join(out)


def page_html(data: SweepSummary, *, provenance: Provenance, sections: Sequence[ArmSection],
              modal: Sequence[tuple[str, str, Sequence[Sequence[str]]]],
              bag_links: Sequence[tuple[str, str | None]], warnings: Sequence[str],
              generated: str) -> str:
    """The whole report page."""
    title = f"mbc-rig sweep {data.sweep_id}"
    nav = ['<nav><h2>Contents</h2><ul>', '<li><a href="#settings">Settings</a></li>']
    for s in sections:
        arm = s.overview.arm.arm
        nav.append(f'<li><a href="#arm-{_e(anchor(arm))}">{_e(arm)}: reference, tables, '
                   "figures</a></li>")
    if modal:
        nav.append('<li><a href="#modal">Modal model vs Table 2</a></li>')
    nav.append('<li><a href="#bags">Recordings</a></li>')
    if warnings:
        nav.append('<li><a href="#warnings">Warnings</a></li>')
    nav.append("</ul></nav>")
    complete = ("complete" if data.complete
                else f"INCOMPLETE: {len(data.missing_trials)} trials missing")
    settings = [
        '<section id="settings"><h2>Settings</h2>',
        f"<p>Engine <b>{_e(data.engine or 'unknown')}</b>, {len(data.trials)} trials, "
        f"{_e(complete)}; report built from <b>{_e(provenance.source)}</b>. {_e(generated)}</p>",
        table_html(("setting", "value", "unit"), settings_rows(data.settings), numeric=[1],
               css_class="settings"),
        "<h3>Arms: design frequency vs plant</h3>",
        table_html(ARM_HEADER, arm_rows(data.arms), numeric=[1, 2, 3, 4, 5, 6, 7, 8, 10],
               css_class="arms"),
        "<h3>Software</h3>",
        table_html(("package", "version"), sorted([k, v] for k, v in data.software.items())
               or [["not recorded", ""]], css_class="software"),
    ]
    settings += [f'<p class="note">{_e(n)}</p>' for n in provenance.notes]
    if data.missing_trials:
        settings.append(f'<p class="warning">Missing trials: '
                        f'{_e(", ".join(data.missing_trials))}</p>')
    settings.append("</section>")
    warn = ""
    if warnings:
        warn = ('<section id="warnings"><h2>Warnings</h2><ul>'
                + "".join(f'<li class="warning">{_e(w)}</li>' for w in warnings)
                + "</ul></section>")
    body = [f"<h1>{_e(title)}</h1>", "\n".join(nav), "\n".join(settings),
            *(arm_section_html(s) for s in sections), modal_section(modal),
            bags_section(data, bag_links), warn]
    return html_document(title, body)


def html_document(title: str, body: Sequence[str]) -> str:
    """A self-contained page: the report's CSS inline, the non-empty body parts in order."""
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{_e(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
            + "\n".join(b for b in body if b) + "\n</body>\n</html>\n")


__all__ = ["ArmSection", "anchor", "figure_html", "href", "html_document", "page_html",
           "setting_text", "settings_rows", "table_html"]
