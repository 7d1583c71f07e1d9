"""The comparison's report from its summary.json data: Markdown and CSV tables, the robustness
figure (PNG) and report.html, drawn with the sweep report's machinery (mbc_daq.report: its
page style, tables, figure rendering and legends).

Files (docs/COMPARE.md): ``tables/<arm>-families.md|csv`` (one row per family and design
role, best and recommended), ``tables/<arm>-shortest.md|csv``, ``figures/<arm>-robustness.png``
and ``report.html`` (self-contained: inline CSS, the figures as data URIs).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from html import escape
from pathlib import Path
from typing import Any

from matplotlib import colormaps

from mbc_daq.report.figure_base import (
    REFERENCE_COLOUR,
    FigureImage,
    constrained_figure,
    figure_legend,
    render_figure,
)
from mbc_daq.report.page import anchor, figure_html, href, html_document, table_html
from mbc_daq.report.tables import MISSING

FAMILY_HEADER = ("family", "design", "trial", "reduction (%)", "worst ±10 % (%)",
                 "worst ±20 % (%)", "band ≥ 98 % (f1 ×)", "band ≥ 99.5 % (f1 ×)",
                 "residual RMS (m/s²)", "peak command (V)", "peak motor torque (N·m)",
                 "settling time (s)", "within noise")
SHORTEST_HEADER = ("search", "bound", "shortest t_m (s)", "worst reduction (%)",
                   "peak command (V)", "trial", "checks")
NUMERIC_FAMILY = (3, 4, 5, 8, 9, 10, 11)


def _pct(x: float | None) -> str:
    return MISSING if x is None else f"{x:.3f}"


def _num(x: float | None, digits: int = 4) -> str:
    return MISSING if x is None else f"{x:.{digits}g}"


def _band(b: Mapping[str, Any] | None) -> str:
    if b is None:
        return MISSING
    lo = ("≤ " if b["open_low"] else "") + f"{b['low_scale']:.3f}"
    hi = ("≥ " if b["open_high"] else "") + f"{b['high_scale']:.3f}"
    return f"{lo} … {hi} (width {b['width']:.3f})"


def family_rows(arm: Mapping[str, Any]) -> list[list[str]]:
    """One row per family and role (best, recommended; one row when they are the same)."""
    rows: list[list[str]] = []
    for f in arm["families"]:
        best, rec = f["best"], f["recommended"]
        if best is None:
            rows.append([f["family"], "none", "; ".join(f["reasons"])] + [MISSING] * 10)
            continue
        roles = [("best", best)]
        if rec is not None and rec["trial_id"] != best["trial_id"]:
            roles.append(("recommended", rec))
        else:
            roles = [("best = recommended", best)]
        for role, d in roles:
            rows.append([f["family"], role, d["trial_id"], _pct(d["reduction_percent"]),
                         _pct(d["worst_percent"]["10"]), _pct(d["worst_percent"]["20"]),
                         _band(d["bands"]["98"]), _band(d["bands"]["99.5"]),
                         _num(d["rms_mps2"]), _num(d["peak_command_v"]),
                         _num(d["peak_motor_torque_nm"]), _num(d["settling_time_s"]),
                         "yes" if d["within_noise"] else "no"])
    return rows


def shortest_rows(arm: Mapping[str, Any]) -> list[list[str]]:
    rows: list[list[str]] = []
    for m in arm["shortest"]:
        offsets = m["f1_offsets"]
        bound = (f"≥ {m['reduction_percent_bound']:g} % nominal" if offsets == [0.0] else
                 f"≥ {m['reduction_percent_bound']:g} % worst over f1 × (1 ± "
                 f"{max(abs(o) for o in offsets):g})")
        rows.append([m["label"], bound, _num(m["t_m_s"]), _pct(m["worst_reduction_percent"]),
                     _num(m["peak_command_v"]), m["trial_id"] or "not met within the range",
                     str(len(m["checks"]))])
    return rows


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"
    return "\n".join([line(header), line(["---"] * len(header)), *(line(r) for r in rows)]) + "\n"


def csv_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buf.getvalue()


def robustness_figure(arm: Mapping[str, Any]) -> FigureImage:
    """Residual RMS of each family's best design vs the plant-f1 offset (log axis), with the
    98 % line (2 % of each plant's reference RMS) and the sensor floor (its mean, and the
    'within noise' limit) marked."""
    fig = constrained_figure((11.0, 6.0))
    ax = fig.add_subplot()
    cmap = colormaps["tab20"]
    families = [f for f in arm["families"] if f["best"] is not None]
    reference_curve: Mapping[str, Any] | None = None
    for i, f in enumerate(families):
        c = f["best"]["curve"]
        x = [100.0 * (s - 1.0) for s in c["f1_scale"]]
        y = [float("nan") if v is None else v for v in c["rms_mps2"]]
        ax.plot(x, y, marker=".", lw=1.3, color=cmap(i % 20), label=f["family"])
        reference_curve = c
    if reference_curve is not None:
        x = [100.0 * (s - 1.0) for s in reference_curve["f1_scale"]]
        ax.plot(x, [0.02 * r for r in reference_curve["reference_mps2"]], ls="--", lw=1.6,
                color=REFERENCE_COLOUR, label="98 % reduction (2 % of the reference)")
    floor = arm["sensor_floor"]
    ax.axhline(floor["mean_mps2"], color="#555555", lw=1.2, ls=":",
               label=f"sensor floor ({floor['mean_mps2']:.4f} m/s²)")
    ax.axhline(floor["noise_limit_mps2"], color="#999999", lw=1.0, ls="-.",
               label="within noise below (2 × floor)")
    ax.set_yscale("log")
    ax.set_xlabel("plant f1 offset from the nominal plant (%)")
    ax.set_ylabel("residual RMS (m/s²)")
    ax.grid(True, which="both", alpha=0.3)
    figure_legend(fig, [ax])
    name = f"{arm['arm']}-robustness"
    return render_figure(
        fig, name=name, title=f"{arm['arm']}: residual RMS vs plant f1 (designs fixed)",
        caption=(f"Each family's best design (lowest nominal RMS), designed for "
                 f"{arm['design_f1_hz']:.4g} Hz, run on plants of mode 1 = "
                 f"{arm['plant_f1_hz']:.4g} Hz × (1 + offset); the dashed line is 98 % "
                 "reduction against the reference run on the same plant."))


@dataclass(frozen=True)
class CompareReportFiles:
    html: Path
    tables: tuple[Path, ...]
    figures: tuple[Path, ...]


def _write(path: Path, data: str | bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data, encoding="utf-8")
    return path


def _e(text: object) -> str:
    return escape(str(text), quote=True)


def _links(paths: tuple[str, str]) -> str:
    md, cv = paths
    return (f'<p class="note">Tables: <a href="{href(md)}">Markdown</a>, '
            f'<a href="{href(cv)}">CSV</a></p>')


def write_compare_report(summary: Mapping[str, Any], out_dir: Path) -> CompareReportFiles:
    """Every table, the figures and report.html into out_dir (from summary.json's data)."""
    tables: list[Path] = []
    figures: list[Path] = []
    sections: list[str] = []
    nav = ["<nav><h2>Contents</h2><ul>"]
    for arm in summary["arms"]:
        key = arm["arm"]
        fam_rows, short_rows = family_rows(arm), shortest_rows(arm)
        links: dict[str, tuple[str, str]] = {}
        for stem, header, rows in ((f"{key}-families", FAMILY_HEADER, fam_rows),
                                   (f"{key}-shortest", SHORTEST_HEADER, short_rows)):
            md = _write(out_dir / "tables" / f"{stem}.md", markdown_table(header, rows))
            cv = _write(out_dir / "tables" / f"{stem}.csv", csv_table(header, rows))
            tables += [md, cv]
            links[stem] = (f"tables/{stem}.md", f"tables/{stem}.csv")
        fig = robustness_figure(arm)
        figures.append(_write(out_dir / "figures" / f"{fig.name}.png", fig.png))
        floor = arm["sensor_floor"]
        nav.append(f'<li><a href="#arm-{_e(anchor(key))}">{_e(key)}</a></li>')

        sections.append("\n".join([
            f'<section id="arm-{_e(anchor(key))}"><h2>{_e(key)}</h2>',
            f"<p>θ_m = {arm['theta_m_deg']:g}°, t_m = {arm['t_m_s']:g} s, t_r = "
            f"{arm['t_r_s']:g} s; designs for f1 = {arm['design_f1_hz']:.4g} Hz, nominal "
            f"plant f1 = {arm['plant_f1_hz']:.4g} Hz; reference RMS "
            f"{arm['reference_rms_mps2']:.4g} m/s²; sensor floor {floor['mean_mps2']:.4g} ± "
            f"{floor['spread_mps2']:.2g} m/s² over {len(floor['seeds'])} noise seeds "
            f"(rankings below {floor['noise_limit_mps2']:.4g} m/s² are within noise); "
            "Modification-3's best cell's peak command (the OPT families' cap): "
            f"{_num(arm['m3_peak_command_v'])} V.</p>",
            "<h3>Families: best and recommended designs</h3>",
            table_html(FAMILY_HEADER, fam_rows, numeric=NUMERIC_FAMILY, css_class="family"),
            _links(links[f"{key}-families"]),
            figure_html(fig),
            "<h3>Shortest moves</h3>",
            table_html(SHORTEST_HEADER, short_rows, numeric=[2, 3, 4]),
            _links(links[f"{key}-shortest"]),
            "</section>"]))
    nav.append("</ul></nav>")
    s = summary["settings"]
    head = (f"<p>Engine <b>{_e(summary['engine'])}</b>, {len(summary['arms'])} arm(s), "
            f"{summary['wall_time_s']:.1f} s. Best: lowest nominal RMS; recommended: highest "
            f"worst-case reduction over plant f1 × (1 ± {s['recommend_half_width']:g}); "
            "bands are the plant-f1 scales around 1 over which the reduction stays at or "
            "above the threshold. docs/COMPARE.md defines every column.</p>")
    settings_rows = [[k, str(v)] for k, v in s.items() if k != "f1_scales"]
    body = ["<h1>mbc-rig comparison: profiles beyond the paper</h1>", "\n".join(nav), head,
            table_html(("setting", "value"), settings_rows, css_class="settings"), *sections]
    html = _write(out_dir / "report.html",
                  html_document("mbc-rig comparison", body))
    return CompareReportFiles(html=html, tables=tuple(tables), figures=tuple(figures))
