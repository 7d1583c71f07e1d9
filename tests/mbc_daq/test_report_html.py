"""report.html: self-contained, complete, and rendered by a real headless browser.

The browser is Debian's chromium (`make browser` installs it; under `make test` a missing
browser fails these tests, elsewhere they are skipped). Its screenshot must not be blank and
must show the page's tables and figures; its DOM (--dump-dom, after parsing) must hold every
table and image the report wrote.
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from matplotlib.image import imread

from mbc_daq.core.results import SweepSummary
from mbc_daq.report import ReportFiles, TrialHistory, render_report
from mbc_daq.report.figures import FILTERED_COLOUR
from mbc_daq.report.figures_grid import BEST_OUTLINE, HATCH_FACE
from mbc_daq.report.tables import family_tables
from tests.mbc_daq.test_report_figures import count_colour, hex_rgb, synthetic_history
from tests.mbc_daq.test_report_tables import INFEASIBLE_REASON, hand_summary

REPO = Path(__file__).resolve().parents[2]
HEADER_COLOUR = (0xE8, 0xEE, 0xF5)  # th background in the page's CSS
WINDOW = (1280, 16000)  # the whole page of the hand-made report (about 12 000 px tall)
NO_HISTORY = "L363-M2-rn0.5"  # its history source fails: the report must go on
NEW_FIGURES = ("L363-M1-reduction", "L363-M2-reduction", "L363-M3-reduction", "L363-overlay",
               "L363-spectrum", "L500-M2-reduction")
# L363: 3 families × (RMS, reduction), 3 histories (reference, best M1, best M3; best M2 has
# none), overlay, spectrum, voltage; L500 (no reference, so ranked by RMS alone): M2's two
# figures, the best M2's history, spectrum and voltage (no overlay: no reference to overlay).
EXPECTED_FIGURES = 3 * 2 + 3 + 3 + 2 + 3
# hover boxes: every trial in each panel of the heatmaps (M1: 4 × 2, M3: 2 × 2) and lines
# (L363 M2: 3 × 2, L500 M2: 2 × 2)
EXPECTED_HOTSPOTS = 8 + 4 + 6 + 4


def histories(trial_id: str) -> TrialHistory:
    if trial_id == NO_HISTORY:
        raise RuntimeError("this trial cannot be re-run")
    return synthetic_history(trial_id, amp=1.0 + len(trial_id) % 5)


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> ReportFiles:
    sweep = tmp_path_factory.mktemp("sweep")
    (sweep / "figures").mkdir()
    (sweep / "figures" / "stale-from-an-earlier-report.png").write_bytes(b"old")
    (sweep / "figures" / "notes.txt").write_text("not the report's")
    return render_report(sweep, SweepSummary.from_mapping(hand_summary()), histories=histories)


class Dom(HTMLParser):
    """Tags, attributes and text of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str]]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, {k: v or "" for k, v in attrs}))

    def handle_data(self, data: str) -> None:
        self.text.append(data)

    def all(self, tag: str) -> list[dict[str, str]]:
        return [a for t, a in self.tags if t == tag]


def parse(text: str) -> Dom:
    dom = Dom()
    dom.feed(text)
    return dom


def test_files_of_the_report(report: ReportFiles) -> None:
    base = report.sweep_dir
    assert report.html == base / "report.html" and report.html.is_file()
    assert report.markdown.is_file()
    names = {p.name for p in report.tables}
    for stem in ("L363-M1", "L363-M2", "L363-M3", "L363-overview", "L500-M2",
                 "L500-overview"):
        assert {f"{stem}.md", f"{stem}.csv"} <= names
    assert {"modal-L363.md", "modal-L500.md"} <= names
    figures = {p.name for p in report.figures}
    assert {"L363-M1-rms.png", "L363-M1-reduction.png", "L363-M2-rms.png",
            "L363-command-voltage.png", "L363-history-L363-M1-rz1-z0.1-rc2.png",
            "L500-M2-reduction.png"} <= figures
    # The stale figure of an earlier report is gone; files that are not the report's stay.
    assert not (base / "figures" / "stale-from-an-earlier-report.png").exists()
    assert (base / "figures" / "notes.txt").exists()
    assert all(p.stat().st_mode & 0o044 == 0o044 for p in (report.html, *report.figures))
    # The failing history source costs that trial's figure and is reported.
    assert f"L363-history-{NO_HISTORY}.png" not in figures
    assert any(NO_HISTORY in w and "cannot be re-run" in w for w in report.warnings)


def test_html_is_self_contained(report: ReportFiles) -> None:
    text = report.html.read_text(encoding="utf-8")
    assert not re.search(r"https?:", text, flags=re.I), "the page names a web address"
    assert "<script" not in text.lower() and "<link" not in text.lower()
    assert "url(" not in text and "@import" not in text
    dom = parse(text)
    images = dom.all("img")
    assert len(images) == len(report.figures)
    for img in images:
        prefix = "data:image/png;base64,"
        assert img["src"].startswith(prefix)
        png = base64.b64decode(img["src"][len(prefix):], validate=True)
        rgba = imread(io.BytesIO(png), format="png")
        assert rgba.shape[:2] == (int(img["height"]), int(img["width"]))
    for a in dom.all("a"):
        link = a["href"]
        assert not re.match(r"^[a-z][a-z0-9+.-]*:", link, flags=re.I), link
        if not link.startswith("#"):
            assert (report.sweep_dir / link).exists(), f"dangling relative link {link}"
    ids = {a["id"] for _, a in dom.tags if "id" in a}
    assert all(a["href"][1:] in ids for a in dom.all("a") if a["href"].startswith("#"))


def test_page_shows_settings_tables_and_marks(report: ReportFiles) -> None:
    dom = parse(report.html.read_text(encoding="utf-8"))
    text = " ".join(dom.text)
    for expected in ("residual time t_r (one for every trial)", "6.839", "noise seed",
                     "infeasible: t_a = -0.01 s ≤ 0: t_d | t_c too long; lower r_z",
                     "failed: RuntimeError: plant diverged", "reduced by 12.0 times",
                     "Reference: none", "This sweep recorded no bags", "Modal model vs Table 2",
                     "cannot be re-run"):
        assert expected in text, expected
    data = SweepSummary.from_mapping(hand_summary())
    n_family_tables = sum(len(family_tables(data, a.arm)) for a in data.arms)
    tables = dom.all("table")
    assert sum("family" in t.get("class", "").split() for t in tables) == n_family_tables
    assert sum(t.get("class") == "modal" for t in tables) == 2
    reference_rows = [a for t, a in dom.tags if t == "tr" and "reference" in a.get("class", "")]
    assert len(reference_rows) == 1


# -- in a real browser ------------------------------------------------------------------------

def chromium() -> str:
    name = os.environ.get("MBC_CHROMIUM") or "chromium"
    found = shutil.which(name)
    if found is None:
        message = (f"{name} is not installed: run `make browser` (Debian's chromium) for the "
                   "report's headless-browser test")
        if os.environ.get("MBC_REQUIRE_VENV") == "1":
            pytest.fail(message)
        pytest.skip(message)
    return found


def run_chromium(tmp: Path, *args: str) -> subprocess.CompletedProcess[str]:
    command = [chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
               "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync", "--hide-scrollbars",
               f"--user-data-dir={tmp / 'profile'}", *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=120, check=False,
                          env={**os.environ, "HOME": str(tmp)})


@pytest.mark.slow
def test_chromium_renders_the_page(report: ReportFiles, tmp_path: Path) -> None:
    shot = tmp_path / "page.png"
    done = run_chromium(tmp_path, f"--screenshot={shot}",
                        f"--window-size={WINDOW[0]},{WINDOW[1]}", report.html.as_uri())
    assert done.returncode == 0 and shot.is_file(), done.stderr[-2000:]
    rgba = imread(shot)
    px: npt.NDArray[np.uint8] = np.asarray(np.rint(rgba[..., :3] * 255), dtype=np.uint8)
    assert px.shape == (WINDOW[1], WINDOW[0], 3)
    assert float(px.std()) > 20.0, "the screenshot is blank"
    ink_rows = np.flatnonzero(np.any(px < 128, axis=(1, 2)))
    assert ink_rows.size > 0.3 * WINDOW[1] / 10  # text and lines all down the page
    assert count_colour(px, HEADER_COLOUR, tol=3) > 20_000  # table header cells
    # A time-history figure: its filtered-acceleration trace, drawn by the browser.
    assert count_colour(px, hex_rgb(FILTERED_COLOUR), tol=10) > 1500
    # The heatmaps and r_n lines: the best cells' outlines / rings, the hatched infeasible
    # cells (M1 of L363, both panels) and value (M2 of L363, r_n = 1 failed).
    assert count_colour(px, hex_rgb(BEST_OUTLINE), tol=40) > 1500
    assert count_colour(px, hex_rgb(HATCH_FACE), tol=3) > 5000


@pytest.mark.slow
def test_chromium_dom_holds_every_table_and_image(report: ReportFiles, tmp_path: Path) -> None:
    done = run_chromium(tmp_path, "--dump-dom", report.html.as_uri())
    assert done.returncode == 0, done.stderr[-2000:]
    dom = parse(done.stdout)
    source = parse(report.html.read_text(encoding="utf-8"))
    # settings, arms, software; per arm an overview; 3 + 1 family tables; 2 modal tables
    assert len(dom.all("table")) == len(source.all("table")) == 3 + 2 + 4 + 2
    assert [t.get("class") for t in dom.all("table")] == [
        t.get("class") for t in source.all("table")]
    images = dom.all("img")
    assert len(images) == len(report.figures) == EXPECTED_FIGURES
    prefix = "data:image/png;base64,"
    assert all(img["src"].startswith(prefix) for img in images)
    for img in images:  # every figure the browser holds is a real, non-blank image
        rgba = imread(io.BytesIO(base64.b64decode(img["src"][len(prefix):])), format="png")
        assert float(np.std(rgba[..., :3])) > 0.04, img["alt"]
    assert any("L363-M1-rz1-z0.1-rc2" in t for t in dom.text)
    figure_ids = {a["id"] for t, a in dom.tags if t == "figure"}
    assert {f"fig-{name}" for name in NEW_FIGURES} <= figure_ids
    hot = [a for t, a in dom.tags if t == "span" and a.get("class") == "hot"]
    assert len(hot) == EXPECTED_HOTSPOTS
    assert any(a["title"] == f"L363-M1-rz2-z0.2-rc0: infeasible: {INFEASIBLE_REASON}"
               for a in hot)


def test_summary_report_imports_no_ros(tmp_path: Path) -> None:
    code = (
        "import sys\n"
        "from mbc_daq.core.results import SweepSummary\n"
        "from mbc_daq.report import render_report\n"
        f"render_report({str(tmp_path)!r}, SweepSummary.from_json(sys.stdin.read()),\n"
        "              modal_table=False)\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'sensor_msgs')]\n"
        "assert not bad, bad\n")
    done = subprocess.run([sys.executable, "-c", code], input=json.dumps(hand_summary()),
                          capture_output=True, text=True, timeout=120, check=False, cwd=REPO)
    assert done.returncode == 0, done.stderr[-3000:]
    assert (tmp_path / "report.html").is_file()
