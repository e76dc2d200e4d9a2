"""The report page (report.html, report.txt; issue 26 item 9): the scene's parameters, units, formatted
numbers, the figure at its full width, a plain-text twin, and a real browser that loads it.

Most tests read a run directory written here the way the co-driver writes one (scene.toml, macro.csv,
consolidation.csv, results.h5 attributes and /summary), so they need no engine. The browser tests
drive Debian's Chromium through selenium and are skipped, with the reason, where either is missing
(``scripts/setup.sh`` installs both where it can); one of them reports a real engine run.
"""

from __future__ import annotations

import base64
import os
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import liggchem as lc
from conftest import HAVE_LIGGGHTS
from liggchem import fieldref, report, testtypes

MONOLAYER = testtypes.get("biaxial").cell.layout

SLOW_FIXTURES = ("engine_run",)
SUMMARY = {"peak_q_Pa": 1.19541e6, "eps_axial_at_peak": 0.0271, "friction_angle_deg": 21.06,
           "peak_source": "engine", "sampled_peak_q_Pa": 1.1901e6, "final_q_Pa": 0.627e6, "final_eps_axial": 0.05,
           "final_eps_vol": -0.0196, "min_eps_vol": -0.0196, "worst_sigma3_deviation": 0.0077,
           "rms_sigma3_deviation": 0.0022, "finished": 1}
ATTRS = {"status": "finished", "scene_name": "default", "n_grains": 400, "timestep_s": 2.25e-7,
         "inertial_number": 1e-3, "strain_rate_per_s": 21.0, "wall_clock_s": 6.04, "chemistry_model": "none",
         "time_acceleration": 0.0, "liggchem_version": lc.__version__, "liggghts_version": "LIGGGHTS-PUBLIC 3.8.0",
         "started_utc": "2026-12-22T07:49:44.786626+00:00"}


def write_run(path: Path) -> Path:
    """A finished run directory without the engine: a made-up macro curve (q rising to a peak of
    SUMMARY's value, then softening), a stage-1 history, the scene and the attributes."""
    import h5py

    path.mkdir(parents=True)
    scene = lc.Scene.load("default")
    (path / "scene.toml").write_text(scene.to_toml())
    eps = np.linspace(0.0, 0.05, 41)
    q = SUMMARY["peak_q_Pa"] * (eps / 0.0271) * np.exp(1 - eps / 0.0271)
    s3 = 1e6 * (1 + 0.005 * np.sin(40 * eps))
    curve = pd.DataFrame({"step": np.arange(41) * 500, "time_mech_s": np.arange(41) * 500 * 2.25e-7,
                          "time_chem_s": 0.0, "eps_axial": eps, "eps_vol": -0.4 * eps, "sigma1_Pa": s3 + q,
                          "sigma3_Pa": s3, "q_Pa": q, "porosity": 0.16 + 0.2 * eps, "coordination": 3.6 - 4 * eps})
    curve[list(MONOLAYER.macro_columns)].to_csv(path / "macro.csv", index=False)
    t = np.arange(10) * 1e-4
    stage1 = pd.DataFrame({"step": np.arange(10) * 2000, "time_mech_s": t, "width_m": 0.0186, "height_m": 0.0372,
                           **{f"sigma_{w}_Pa": 1e6 * (1 - np.exp(-t / 2e-4)) for w in ("left", "right", "bottom", "top")},
                           "porosity": 0.35 - 0.19 * (1 - np.exp(-t / 2e-4)), "coordination": 3.5, "v_rms_m_s": 1e-3})
    stage1[list(MONOLAYER.consolidation_columns)].to_csv(path / "consolidation.csv", index=False)
    with h5py.File(path / "results.h5", "w") as f:
        f.attrs.update(ATTRS)
        f.create_group("summary").attrs.update(SUMMARY)
    return path


@pytest.fixture(scope="module")
def made_run(tmp_path_factory):
    run_dir = write_run(tmp_path_factory.mktemp("page") / "run-1")
    written = report.write_report(lc.Run.open(run_dir))
    assert written == [run_dir / report.PNG, run_dir / report.HTML, run_dir / report.TEXT]
    return run_dir


class Page(HTMLParser):
    """The page's text by element, its images and its title; fails on unbalanced tags."""

    VOID = {"meta", "img", "br", "hr", "link", "input"}

    def __init__(self):
        super().__init__()
        self.stack, self.text, self.images, self.title, self.h1 = [], [], [], "", ""
        self.rows: list[list[str]] = []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs))
        if tag == "tr":
            self.rows.append([])
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, f"</{tag}> closes {self.stack[-1:]}"
        self.stack.pop()

    def handle_data(self, data):
        if "style" in self.stack:
            return
        self.text.append(data)
        if self.stack and self.stack[-1] == "title":
            self.title += data
        if "h1" in self.stack:
            self.h1 += data
        if "tr" in self.stack and data.strip():
            self.rows[-1].append(data.strip())


def read_page(path: Path) -> Page:
    page = Page()
    page.feed(path.read_text(encoding="utf-8"))
    page.close()
    assert not page.stack, f"unclosed: {page.stack}"
    return page


def first_rows(page: Page) -> dict[str, list[str]]:
    """Table rows by their first cell (the first row of that name: the parameters come last)."""
    rows: dict[str, list[str]] = {}
    for r in page.rows:
        if len(r) >= 2:
            rows.setdefault(r[0], r[1:])
    return rows


def test_the_page_names_the_scene_and_shows_numbers_with_units(made_run):
    page = read_page(made_run / report.HTML)
    assert page.h1 == "default" and page.title == "default \u2014 liggchem run run-1"  # was the directory name
    rows = first_rows(page)
    assert rows["peak q"] == ["1.195 MPa", "peak_q_Pa"]  # was 1.19541e+06
    assert rows["ε_a at peak"] == ["2.71 %", "eps_axial_at_peak"]
    assert rows["mobilised friction angle"] == ["21.1°", "friction_angle_deg"]
    assert rows["finished"] == ["yes", "finished"]  # was 'finished 1'
    assert rows["final ε_v (compression +)"][0] == "-1.96 %"
    assert rows["confining σ₃"] == ["1 MPa"] and rows["test"] == ["biaxial"]
    assert rows["time step"] == ["2.25×10⁻⁷ s"] and rows["started"] == ["2026-12-22 07:49 UTC"]
    text = " ".join(page.text)
    assert "e+0" not in text and "nan" not in text.split()


def test_the_page_carries_every_parameter_of_the_scene(made_run):
    page = read_page(made_run / report.HTML)
    sections = [r[0] for r in page.rows if len(r) == 1 and r[0].startswith("[")]
    expected = [f"[{s.path or 'scene'}]" for s in fieldref.sections(models=[]) if s.path != "creep"]
    assert sections == expected  # no [creep] outside the oedometer tests, no chemistry section without one
    names = [r[0] for r in page.rows if len(r) >= 2 and r[0] not in ("peak q",)]
    fields = [f.path.rsplit(".", 1)[-1] for f in fieldref.fields(models=[]) if f.section != "creep"]
    start = names.index(fields[0])
    assert names[start:start + len(fields)] == fields
    rows = {r[0]: r[1:] for r in page.rows[-len(fields) - len(expected):] if len(r) >= 2}
    assert rows["d_min"][:2] == ["0.75 mm", "smallest diameter (m)"] and rows["n_grains"][0] == "400"
    assert rows["confining_stress"][0] == "1 MPa" and rows["density"][0] == "2650 kg/m^3"


def test_the_figure_is_embedded_at_its_full_size(made_run):
    page = read_page(made_run / report.HTML)
    (img,) = page.images
    png = (made_run / report.PNG).read_bytes()
    assert img["src"] == "data:image/png;base64," + base64.b64encode(png).decode()  # self-contained
    width = round(report.WIDTH_IN * report.DPI)
    height = round((report.HEADER_IN + 3 * report.PANEL_HEIGHT_IN) * report.DPI)  # three rows of panels
    assert (img["width"], img["height"]) == (str(width), str(height))  # 11 in wide at 100 dpi
    assert "peak q 1.195 MPa" in img["alt"]


def test_the_plain_text_twin_has_the_same_numbers(made_run):
    text = (made_run / report.TEXT).read_text(encoding="utf-8")
    assert text.startswith("default\n=======\n")
    lines = text.splitlines()
    peak = next(line for line in lines if line.startswith("peak q "))
    assert peak.split() == ["peak", "q", "1.195", "MPa"]
    assert re.search(r"^confining σ₃ +1 MPa$", text, re.MULTILINE)
    assert re.search(r"^finished +yes$", text, re.MULTILINE)
    results = lines[lines.index("Results") + 2: lines.index("Scene") - 1]
    assert len(results) == len(SUMMARY) and len({line.index(line.split()[-1]) for line in results[:1]}) == 1
    columns = {len(re.match(r"^(.*?\S)\s{2,}", line).group(0)) for line in results}
    assert len(columns) == 1, "values start in one column"


def test_a_hand_run_header_reads_deck_json(tmp_path):
    """A deck rendered and run by hand has no results.h5: the figure's header takes the grains and
    the time step from deck.json (it read '? grains dt nan s')."""
    deck = lc.render(lc.Scene.load("default", set={"cell.n_grains": 60}), tmp_path / "job")
    (deck / "scene.toml").unlink(missing_ok=True)
    write_run(tmp_path / "made")
    shutil.copy(tmp_path / "made" / "macro.csv", deck / "macro.csv")
    fig = report.report_figure(lc.Run.open(deck))
    header = fig.texts[0].get_text()
    assert "60 grains" in header and "dt 2.25e-07 s" in header and "?" not in header.split("\n")[0].split("(")[0]


# -- in a browser ------------------------------------------------------------------------------------


def _browser() -> tuple[str, str]:
    """(chromium, chromedriver) paths, or skip with the reason."""
    pytest.importorskip("selenium", reason="selenium is not installed (pip install -e '.[test]')")
    chromium = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
    driver = shutil.which("chromedriver")
    if chromium is None or driver is None:
        pytest.skip("no Chromium and ChromeDriver on PATH (as root: apt-get install chromium chromium-driver; "
                    "scripts/setup.sh does it)")
    return chromium, driver


def load(path: Path) -> dict:
    """Open ``path`` in headless Chromium: its images (loaded?, natural and shown width), the
    console's messages, the body text and the page's width."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    chromium, driver_path = _browser()
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1280,1000",
                "--allow-file-access-from-files"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(executable_path=driver_path), options=options)
    try:
        driver.set_page_load_timeout(60)
        driver.get(path.resolve().as_uri())
        images = driver.execute_script(
            "return Array.from(document.images).map(i => ({complete: i.complete, natural: i.naturalWidth, "
            "shown: i.getBoundingClientRect().width}))")
        text = driver.execute_script("return document.body.innerText")
        scroll = driver.execute_script("return document.documentElement.scrollWidth")
        console = driver.get_log("browser")
    finally:
        driver.quit()
    return {"images": images, "text": text, "console": console, "scroll_width": scroll}


def check_page(seen: dict, width: int) -> None:
    errors = [m for m in seen["console"] if m.get("level") in ("SEVERE", "ERROR")]
    assert not errors, errors
    assert len(seen["images"]) == 1
    (img,) = seen["images"]
    assert img["complete"] and img["natural"] == width  # decoded: the data URI is a whole PNG
    assert img["shown"] >= 0.8 * width  # shown near its own size in a 1280 px window
    assert seen["scroll_width"] <= 1280  # no sideways scrolling


def test_a_browser_loads_the_page_with_its_image_and_no_console_error(made_run):
    seen = load(made_run / report.HTML)
    check_page(seen, round(report.WIDTH_IN * report.DPI))
    assert "peak q\t1.195 MPa" in seen["text"] or "peak q 1.195 MPa" in seen["text"].replace("\t", " ")


def test_the_browser_check_sees_a_broken_page(tmp_path):
    """The same checks on a page with a missing image and a script error: both are caught."""
    page = tmp_path / "broken.html"
    page.write_text("<!doctype html><title>x</title><img src='missing.png' alt='x'>"
                    "<script>console.error('boom')</script>")
    seen = load(page)
    assert [i["natural"] for i in seen["images"]] == [0]
    assert any("boom" in m["message"] for m in seen["console"] if m["level"] == "SEVERE")
    with pytest.raises(AssertionError):
        check_page(seen, 100)


@pytest.fixture(scope="module")
def engine_run(tmp_path_factory):
    if not HAVE_LIGGGHTS:
        pytest.skip("LIGGGHTS binary 'liggghts' not on PATH (apt-get install --no-install-recommends liggghts)")
    scene = lc.Scene.load("dissolution_calcite_stress", set={
        "cell.n_grains": 80, "shear.axial_strain_end": 0.005, "shear.chunk_steps": 250, "consolidation.check_every": 1000,
        "consolidation.tolerance": 0.02, "consolidation.rest_ratio": 1e-3, "output.sample_every": 100,
        "output.min_samples": 0, "output.checkpoint_every": 0})
    return lc.run(scene, tmp_path_factory.mktemp("engine") / "calcite")


@pytest.mark.engine
def test_a_real_runs_page_in_a_browser(engine_run):
    """A co-driven calcite run (plots on: the co-driver writes the report itself)."""
    page = engine_run.path / report.HTML
    assert page.exists() and (engine_run.path / report.TEXT).exists()
    rows = first_rows(read_page(page))
    assert rows["chemistry"][0].startswith("dissolution (mineral calcite")
    assert rows["peak q"][0].endswith(("kPa", "MPa")) and rows["finished"][0] == "yes"
    seen = load(page)
    check_page(seen, round(report.WIDTH_IN * report.DPI))
    assert os.path.getsize(page) > os.path.getsize(engine_run.path / report.PNG)
