"""render_report: a sweep's tables, figures and self-contained report.html, in its directory.

Files written into ``<sweep_dir>``:

- ``report.html``: everything below in one page (figures embedded), opens with no server;
- ``report.md``: the same tables (and links to the figure files) for a lab notebook;
- ``tables/<arm>-<family>.md|.csv``, ``tables/<arm>-overview.md|.csv``,
  ``tables/modal-<arm>.md``;
- ``figures/*.png``.

Files of an earlier report that this one does not write again (``tables/*.md|csv``,
``figures/*.png``) are removed, so the directory always holds exactly one report.
A trial whose history cannot be had (no bag, no source, or it fails) loses its figure, with
a warning on the page; it never stops the report.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mbc_daq.core.results import ResultsSchemaError, SweepSummary, TrialRecord, load_summary
from mbc_daq.report.figures import (
    FigureImage,
    history_figure,
    rms_vs_param_figure,
    voltage_figure,
)
from mbc_daq.report.figures_grid import family_overview_figure
from mbc_daq.report.figures_residual import arm_residual_figures
from mbc_daq.report.from_bags import SOURCE_BAGS, Provenance, summary_from_bags
from mbc_daq.report.histories import HistorySource, TrialHistory, history_from_bag
from mbc_daq.report.mismatch import mismatch_curves, mismatch_figure
from mbc_daq.report.modal import modal_comparisons, modal_rows
from mbc_daq.report.page import ArmSection, page_html, settings_rows
from mbc_daq.report.tables import (
    ArmOverview,
    overview_csv,
    overview_markdown,
    overviews,
    table_csv,
    table_markdown,
)
from mbc_plant.core.table2 import ModalComparison, render_markdown

if TYPE_CHECKING:
    from mbc_daq.offline.bag_analysis import BagAnalysis, OfflineOptions
    from mbc_daq.offline.sweep_analysis import SweepAnalysis

REPORT_HTML = "report.html"
REPORT_MD = "report.md"
TABLES_DIR = "tables"
FIGURES_DIR = "figures"
SUMMARY_JSON = "summary.json"

FILE_MODE = 0o644

_OWN_SUFFIXES = {TABLES_DIR: (".md", ".csv"), FIGURES_DIR: (".png",)}


class ReportError(ValueError):
    """A report cannot be written as asked; the message says what to change."""


@dataclass(frozen=True)
class ReportFiles:
    """What render_report wrote."""

    sweep_dir: Path
    html: Path
    markdown: Path
    tables: tuple[Path, ...]
    figures: tuple[Path, ...]
    warnings: tuple[str, ...]


def _write_atomic(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.chmod(tmp, FILE_MODE)  # mkstemp makes it private; a report is for reading
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _software_now() -> str:
    try:
        version = metadata.version("mbc_daq")
    except metadata.PackageNotFoundError:
        version = "unknown"
    stamp = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    return f"Report written {stamp} by mbc_daq {version}."


# -- histories --------------------------------------------------------------------------------

def resolve_bag(sweep_dir: Path, bag: str) -> Path | None:
    """Where a trial's recorded bag path points: relative to the sweep directory (as the
    schema says), else as given (relative to the working directory), else the trial's folder
    of that name in the sweep directory; None when none of these is a directory."""
    path = Path(bag)
    candidates = [path] if path.is_absolute() else [sweep_dir / path, path,
                                                     sweep_dir / path.name]
    return next((c for c in candidates if c.is_dir()), None)


def bag_link(sweep_dir: Path, bag: str) -> str:
    """The bag's path relative to the sweep directory (report.html's folder), POSIX form."""
    found = resolve_bag(sweep_dir, bag)
    if found is None:
        return Path(bag).as_posix()
    return Path(os.path.relpath(found.resolve(), sweep_dir.resolve())).as_posix()


def get_history(trial: TrialRecord, *, sweep_dir: Path, histories: HistorySource | None,
                bag_options: OfflineOptions | None, warnings: list[str],
                analysis: BagAnalysis | None = None) -> TrialHistory | None:
    """The trial's history from its bag, else from `histories`; None (and a warning) if none.

    ``analysis``: the bag's offline analysis when the caller has it (saves a pass).
    """
    errors = []
    if trial.bag is not None:
        path = resolve_bag(sweep_dir, trial.bag)
        if path is not None:
            try:
                return history_from_bag(path, options=bag_options, analysis=analysis)
            except Exception as err:  # a bad bag costs its figure, never the report
                errors.append(f"its bag {trial.bag} could not be read ({err})")
        else:
            errors.append(f"its bag {trial.bag} does not exist")
    if histories is not None:
        try:
            return histories(trial.trial_id)
        except Exception as err:  # the caller's source is not ours to trust
            errors.append(f"the history source failed ({type(err).__name__}: {err})")
    elif trial.bag is None:
        errors.append("the sweep recorded no bag and no history source was given")
    warnings.append(f"no time history of {trial.trial_id}: " + "; ".join(errors))
    return None


def _plotted_trials(ov: ArmOverview) -> list[tuple[str, TrialRecord]]:
    """The reference, then the best trial of each family (each trial once)."""
    chosen: list[tuple[str, TrialRecord]] = []
    if ov.reference is not None:
        chosen.append(("reference", ov.reference))
    for table in ov.families:
        best = table.extremes.best
        if best is None:
            continue
        if any(t.trial_id == best.trial_id for _, t in chosen):
            continue
        chosen.append((f"best {table.family}", best))
    return chosen


# -- the report -------------------------------------------------------------------------------

def _modal_caption(c: ModalComparison, settings: Mapping[str, Any]) -> str:
    targets = settings.get("plant_f1_hz")
    target = targets.get(c.arm.key) if isinstance(targets, Mapping) else None
    f1 = c.target_f1_hz if target is None else float(target)
    ran = "calibrated" if settings.get("calibrate_plant", True) else "first-principles"
    return (f"{c.arm.key} (L = {c.arm.length_mm} mm): calibrated bending stiffness × "
            f"{c.stiffness_scale:.4f} puts mode 1 at {f1:g} Hz; the sweep ran the {ran} "
            "plant.")


def render_report(sweep_dir: str | os.PathLike[str], summary: SweepSummary, *,
                  provenance: Provenance | None = None,
                  histories: HistorySource | None = None,
                  bag_options: OfflineOptions | None = None,
                  bag_analyses: Mapping[str, BagAnalysis] | None = None,
                  modal_table: bool = True) -> ReportFiles:
    """Write the sweep's report into sweep_dir (see the module doc) and say what was written.

    ``summary``: the sweep's results (its own, :func:`load_summary` of its summary.json, or
    :func:`summary_from_bags` with its ``provenance``; default: from summary.json).
    ``histories``: where time histories come
    from for trials without a bag (the batch sweep re-runs them). ``bag_options``: the
    offline options the bags are read with (topic, axis, t_start...), as for the analysis;
    ``bag_analyses`` (trial id → :class:`mbc_daq.offline.bag_analysis.BagAnalysis` with those
    options)
    spares re-analysing the bags whose figures are drawn.
    """
    base = Path(sweep_dir)
    if base.exists() and not base.is_dir():
        raise ReportError(f"sweep_dir {base} is not a directory")
    if not isinstance(summary, SweepSummary):
        raise TypeError(f"render_report: summary must be a SweepSummary (load_summary(path) "
                        f"reads a summary.json), not {type(summary).__name__}")
    data = summary
    origin = provenance if provenance is not None else Provenance()
    warnings: list[str] = []
    tables: dict[str, bytes] = {}
    figures: list[FigureImage] = []
    sections: list[ArmSection] = []
    md_parts = [f"# mbc-rig sweep {data.sweep_id}", "",
                f"Engine {data.engine or 'unknown'}, {len(data.trials)} trials; built from "
                f"{origin.source}.", "", "## Settings", "", "| setting | value | unit |",
                "|---|---:|---|"]
    md_parts += [f"| {a} | {b} | {c} |" for a, b, c in settings_rows(data.settings)]
    md_parts += ["", *origin.notes, ""]

    for ov in overviews(data):
        arm = ov.arm.arm
        links: dict[str, tuple[str, str]] = {}
        stem = f"{TABLES_DIR}/{ov.stem}"
        tables[f"{stem}.md"] = overview_markdown(ov).encode()
        tables[f"{stem}.csv"] = overview_csv(ov).encode()
        links["overview"] = (f"{stem}.md", f"{stem}.csv")
        md_parts += ["## " + arm, "", overview_markdown(ov)]
        family_figs: dict[str, tuple[FigureImage, ...]] = {}
        for table in ov.families:
            stem = f"{TABLES_DIR}/{table.stem}"
            tables[f"{stem}.md"] = table_markdown(table).encode()
            tables[f"{stem}.csv"] = table_csv(table).encode()
            links[table.family] = (f"{stem}.md", f"{stem}.csv")
            md_parts += [table_markdown(table)]
            figs = []
            if table.param_names:
                figs.append(rms_vs_param_figure(
                    table, reference_rms_mps2=ov.arm.reference_rms_mps2,
                    name=f"{table.stem}-rms"))
            figs.append(family_overview_figure(
                table, reference_rms_mps2=ov.arm.reference_rms_mps2,
                name=f"{table.stem}-reduction"))
            family_figs[table.family] = tuple(figs)
            figures += figs
        history_figs: list[FigureImage] = []
        plotted: list[tuple[str, TrialHistory]] = []
        for label, trial in _plotted_trials(ov):
            h = get_history(trial, sweep_dir=base, histories=histories,
                            bag_options=bag_options, warnings=warnings,
                            analysis=(bag_analyses or {}).get(trial.trial_id))
            if h is None:
                continue
            try:
                history_figs.append(history_figure(h, label=f"{arm} {label}",
                                                   name=f"{arm}-history-{trial.trial_id}"))
            except ValueError as err:
                warnings.append(f"no time-history figure of {trial.trial_id}: {err}")
                continue
            plotted.append((label, h))
        voltage = (voltage_figure(plotted, arm=arm, name=f"{arm}-command-voltage")
                   if plotted else None)
        residual_figs = arm_residual_figures(ov, plotted)
        curves = mismatch_curves(data, arm)
        mismatch = (mismatch_figure(arm, curves, name=f"{arm}-mismatch-map") if curves
                    else None)
        figures += history_figs + residual_figs + ([voltage] if voltage is not None else []) \
            + ([mismatch] if mismatch is not None else [])
        sections.append(ArmSection(overview=ov, history_figures=tuple(history_figs),
                                   voltage_figure=voltage, family_figures=family_figs,
                                   table_links=links, residual_figures=tuple(residual_figs),
                                   mismatch_figure=mismatch))

    modal: list[tuple[str, str, list[list[str]]]] = []
    if modal_table:
        md_parts += ["## Modal model vs Table 2", ""]
        for c in modal_comparisons(tuple(a.arm for a in data.arms), settings=data.settings):
            tables[f"{TABLES_DIR}/modal-{c.arm.key}.md"] = (render_markdown(c) + "\n").encode()
            modal.append((c.arm.key, _modal_caption(c, data.settings), modal_rows(c)))
            md_parts += [render_markdown(c), ""]

    warnings += [f"figure {f.name}: {clash}" for f in figures for clash in f.legend_clashes]
    md_parts += ["## Figures", ""]
    md_parts += [f"![{f.title}]({FIGURES_DIR}/{f.name}.png)" for f in figures]
    if warnings:
        md_parts += ["", "## Warnings", ""] + [f"- {w}" for w in warnings]
    bag_links = [(t.trial_id, None if t.bag is None else bag_link(base, t.bag))
                 for t in data.trials]
    page = page_html(data, provenance=origin, sections=sections, modal=modal, bag_links=bag_links,
                     warnings=warnings, generated=_software_now())

    base.mkdir(parents=True, exist_ok=True)
    written_tables = []
    for rel, content in tables.items():
        _write_atomic(base / rel, content)
        written_tables.append(base / rel)
    written_figures = []
    for fig in figures:
        path = base / FIGURES_DIR / f"{fig.name}.png"
        _write_atomic(path, fig.png)
        written_figures.append(path)
    _remove_stale(base, keep={*written_tables, *written_figures})
    md_path = base / REPORT_MD
    _write_atomic(md_path, ("\n".join(md_parts) + "\n").encode())
    html_path = base / REPORT_HTML
    _write_atomic(html_path, page.encode())
    return ReportFiles(sweep_dir=base, html=html_path, markdown=md_path,
                       tables=tuple(written_tables), figures=tuple(written_figures),
                       warnings=tuple(warnings))


def _remove_stale(base: Path, *, keep: set[Path]) -> None:
    for sub, suffixes in _OWN_SUFFIXES.items():
        folder = base / sub
        if not folder.is_dir():
            continue
        for path in folder.iterdir():
            if path.is_file() and path.suffix in suffixes and path not in keep:
                path.unlink()


# -- from bags alone --------------------------------------------------------------------------

def load_summary_if_any(sweep_dir: str | os.PathLike[str]) -> SweepSummary | None:
    """The sweep's summary.json when it has one, else None."""
    path = Path(sweep_dir) / SUMMARY_JSON
    if not path.is_file():
        return None
    try:
        return load_summary(path)
    except (OSError, ResultsSchemaError) as err:
        raise ReportError(f"{path} is unreadable ({err}); move it away to build the report "
                          "from the bags alone") from None


def render_report_from_analysis(sweep_dir: str | os.PathLike[str], analysis: SweepAnalysis, *,
                                options: OfflineOptions | None = None,
                                output_dir: str | os.PathLike[str] | None = None,
                                use_summary: bool = True) -> ReportFiles:
    """The report of a sweep recomputed from its bags (`analyze <sweep-dir> --report`).

    ``analysis`` is :func:`mbc_daq.offline.sweep_analysis.analyze_sweep` of sweep_dir with
    ``options``.
    The sweep's summary.json, if any and if ``use_summary``, only supplies what bags do not
    record (see :mod:`mbc_daq.report.from_bags`). Written into output_dir (default: sweep_dir).
    """
    summary = load_summary_if_any(sweep_dir) if use_summary else None
    data, provenance = summary_from_bags(analysis, sweep_dir=sweep_dir, summary=summary)
    out = Path(sweep_dir) if output_dir is None else Path(output_dir)
    if out.resolve() != Path(sweep_dir).resolve():
        # bag links and bag paths stay relative to the sweep directory: make them absolute
        data = _absolute_bags(data, Path(sweep_dir))
    return render_report(out, data, provenance=provenance, bag_options=options,
                         bag_analyses={a.trial_id: a for a in analysis.described})


def render_report_from_bags(sweep_dir: str | os.PathLike[str], *,
                            options: OfflineOptions | None = None,
                            output_dir: str | os.PathLike[str] | None = None,
                            use_summary: bool = True) -> ReportFiles:
    """analyze_sweep + render_report_from_analysis in one call."""
    from mbc_daq.offline.sweep_analysis import analyze_sweep

    analysis = analyze_sweep(sweep_dir, options=options)
    return render_report_from_analysis(sweep_dir, analysis, options=options,
                                       output_dir=output_dir, use_summary=use_summary)


def _absolute_bags(data: SweepSummary, sweep_dir: Path) -> SweepSummary:
    def absolute(bag: str) -> str:
        found = resolve_bag(sweep_dir, bag)
        return (found if found is not None else sweep_dir / bag).resolve().as_posix()

    trials = tuple(t if t.bag is None else dataclasses.replace(t, bag=absolute(t.bag))
                   for t in data.trials)
    return dataclasses.replace(data, trials=trials)


def summary_paths(files: ReportFiles) -> Sequence[str]:
    """Lines a sweep prints when its report is written."""
    lines = [f"report: {files.html} ({len(files.tables)} tables in {TABLES_DIR}/, "
             f"{len(files.figures)} figures in {FIGURES_DIR}/)"]
    lines += [f"report warning: {w}" for w in files.warnings]
    return lines


__all__ = [
    "FIGURES_DIR",
    "REPORT_HTML",
    "REPORT_MD",
    "SOURCE_BAGS",
    "TABLES_DIR",
    "ReportError",
    "ReportFiles",
    "get_history",
    "load_summary_if_any",
    "render_report",
    "render_report_from_analysis",
    "render_report_from_bags",
    "summary_paths",
]
