"""The report: built by run-all from the quick manifest, self-contained, every section, stages
that have not run shown as such, deterministic, tolerant of changed results -- and it loads in
headless Chromium with no console errors and every image rendered."""

from __future__ import annotations

import base64
import dataclasses
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from hydrocli import artefacts, manifest, report, rows, stages
from hydrocli import docgen as docs
from hydrocli.report import collect, markdown, paper_rows
from hydrocli.report import html as html_report
from hydrocli.stages.plotting import ZOOMABLE
from hydrocli.stages.registry import STAGES
from tests.conftest import load_builtin

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    "--disable-dev-shm-usage",
]  # containers often have a tiny /dev/shm


@pytest.fixture(scope="module")
def quick(quick_run):
    """The session's run-all of the built-in quick manifest (the report is its last step)."""
    out = quick_run.out
    return {
        "out": out,
        "stdout": quick_run.stdout,
        "manifest": manifest.load("quick").with_output(out),
    }


@pytest.fixture
def quick_paper(quick_paper_report):
    """The same artefacts, reported for the quick manifest plus ``reference: paper`` (the
    session's, read only)."""
    out = quick_paper_report.out
    m = manifest.load(quick_paper_report.manifest_path).with_output(out)
    return {"out": out, "manifest": m, "comparisons": quick_paper_report.comparisons}


def _html(quick) -> str:
    return (quick["out"] / report.HTML_NAME).read_text(encoding="utf-8")


def test_run_all_ends_with_the_report_path(quick):
    html_path = quick["out"] / report.HTML_NAME
    assert f"report: {html_path}" in quick["stdout"]
    assert html_path.exists() and (quick["out"] / report.MD_NAME).exists()


def test_every_stage_has_a_section_and_every_paper_number_is_listed(quick_paper):
    html = _html(quick_paper)
    md = (quick_paper["out"] / report.MD_NAME).read_text(encoding="utf-8")
    for name in stages.ORDER:
        assert f'id="stage-{name}"' in html
        assert f"(`{stages.cli_name(name)}`)" in md
    for part in paper_rows.PAPER.values():
        for row in part.rows:
            assert row.label in md, row.label
    for printed in (
        "4.250 MPa",
        "6.375 MPa",
        "5.580 MPa",
        "45.7 %",
        "78.4 %",
        "3.78e-05",
        "0.277",
        "0.9 s",
        "0.02 s",
        "0.53",
        "0.49",
        "0.39",
        "0.8 s",
        "0.4 s",
    ):
        assert printed in md, printed
    m = quick_paper["manifest"]
    for name in m.stages:  # every stage of the quick manifest ran, so none is "not run"
        assert f"## {STAGES[name].report.title} (`{stages.cli_name(name)}`): up-to-date" in md
    assert "## Paper comparison" in md and 'id="paper"' in html
    assert "Paper Table 4 (overshoot, as printed)" in md
    assert quick_paper["comparisons"]  # verdict counts for run-all --json


def test_without_reference_the_report_has_no_paper_rows_or_wording(quick):
    """The quick manifest asks for no reference: its report is about its own bench only."""
    md = (quick["out"] / report.MD_NAME).read_text(encoding="utf-8")
    html = _html(quick)
    manifest_text = re.search(r"<pre><code>.*?</code></pre>", html, re.S)
    page = html.replace(manifest_text.group(0), "") if manifest_text else html
    for text in (md, page):  # the user's own manifest (its comments) may say "paper"
        text = text.replace(str(quick["manifest"].path), "").replace(str(ROOT), "")
        assert "paper" not in text.lower(), [
            ln for ln in text.splitlines() if "paper" in ln.lower()
        ][:5]
    rep = collect.collect(quick["manifest"])
    assert rep.reference is None and not rep.comparisons
    for printed in ("4.250 MPa", "5.580 MPa", "45.7 %", "78.4 %", "3.78e-05"):
        assert printed not in md, printed


def test_provenance_names_manifest_seed_version_and_digests(quick):
    html = _html(quick)
    m = quick["manifest"]
    assert artefacts.digest(m.path) in html
    assert str(m.seed) in html and "hydrocli version" in html
    for name in m.stages:
        digest = artefacts.digest(m.artefact_path(m.writes(name)))
        assert digest[:16] in html
        art = artefacts.read(m.artefact_path(m.writes(name)), name)
        for d in art.provenance["inputs"].values():
            assert d[:16] in html


def test_html_is_self_contained(quick):
    html = _html(quick)
    assert "<link" not in html and "@import" not in html
    assert not re.search(r"""(src|href)=["'](https?:|//|file:)""", html)
    srcs = re.findall(r'<img [^>]*src="([^"]+)"', html)
    figures = sorted((quick["out"] / "figures").rglob("*.png"))
    assert figures and len(srcs) == len(figures)
    svgs = 0
    for src in srcs:
        data = base64.b64decode(src.split(",", 1)[1])
        if src.startswith("data:image/svg+xml;base64,"):  # a zoomable time-series figure
            svgs += 1
            assert b"<svg" in data and not re.search(rb"""href=["'](https?:|//|file:)""", data)
        else:
            assert src.startswith("data:image/png;base64,")
            assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert svgs >= 5


def test_report_is_deterministic(quick):
    m = quick["manifest"]
    first = _html(quick)
    assert report.build(m, force=True).rebuilt
    assert _html(quick) == first


def test_missing_artefacts_are_shown_as_not_run(quick_paper, tmp_path):
    out = tmp_path / "partial"
    shutil.copytree(quick_paper["out"], out)
    m = quick_paper["manifest"].with_output(out)
    removed = m.artefact_path(m.writes("identify"))
    removed.unlink()
    rep = collect.collect(m)
    by = {s.name: s for s in rep.sections}
    assert not by["identify"].ran and by["identify"].state == "missing"
    assert by["sizing"].ran
    assert {c.verdict for c in by["identify"].comparisons} == {"not run"}
    built = report.build(m)
    assert "identify" in built.stages_not_run
    md = built.markdown.read_text(encoding="utf-8")
    assert "## Identification (`identify`): not run" in md


def test_stale_stages_are_shown_with_the_reason(quick, tmp_path):
    out = tmp_path / "stale"
    shutil.copytree(quick["out"], out)
    data = load_builtin()
    data["bench"]["load"]["mass"] = "200 kg"
    path = tmp_path / "changed.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    rep = collect.collect(manifest.load(path).with_output(out))
    states = {s.name: s.state for s in rep.sections if s.ran}
    assert states and set(states.values()) == {"stale"}
    md = markdown.render(rep)
    assert "Stale: parameter bench.load.mass changed" in md


def test_report_on_a_manifest_that_never_ran(cli, write_manifest):
    data = load_builtin()
    path = write_manifest(data)
    res = cli("report", str(path), "--json")
    assert res.exit_code == 0, res.output
    html = (path.parent / "out" / report.HTML_NAME).read_text(encoding="utf-8")
    assert html.count("Not run:") == len(stages.ORDER)


def test_a_row_declared_only_on_its_stage_appears_in_the_report(quick, monkeypatch):
    """A new reported number touches the stage's own package only: a row and a table added to
    the Stage's ``report`` (nothing in report/) show in both renderers, in their units."""
    stage = STAGES["sizing"]
    extra = rows.Row("bore", "bore in centimetres (a new row)", "cm", 1e2, ".3f")

    def rod_table(r: dict) -> rows.Table:
        return rows.Table("A new table", ["what", "value"], [["rod", rows.fmt(r["rod"], 1e3)]])

    shown = dataclasses.replace(
        stage.report, rows=(*stage.report.rows, extra), tables=(*stage.report.tables, rod_table)
    )
    monkeypatch.setitem(STAGES, "sizing", dataclasses.replace(stage, report=shown))
    m = quick["manifest"]
    results = artefacts.read(m.artefact_path(m.writes("sizing")), "sizing").results
    rep = collect.collect(m)
    md, page = markdown.render(rep), html_report.render(rep)
    value = f"{100 * results['bore']:.3f} cm"
    assert f"| bore in centimetres (a new row) | {value} |" in md
    assert f'<td>bore in centimetres (a new row)</td><td class="num">{value}</td>' in page
    assert "A new table" in md and "A new table" in page
    assert f"| rod | {rows.fmt(results['rod'], 1e3)} |" in md
    monkeypatch.undo()  # the registry's own declaration: no such row
    assert "a new row" not in markdown.render(collect.collect(m))


def test_sections_tolerate_absent_and_odd_results():
    odd = {
        "fits": {"2": {}},
        "checks": [{}],
        "responses": {"overshoot": {"R": {"a": None}}},
        "rank_by": "overshoot",
        "metrics": {},
        "controllers": {"pid": 3},
        "table": [{"x": 1}],
        "fit_percent": {"m": {"validation": {"estimated": 1.0}}},
    }
    for name, stage in STAGES.items():
        beside = paper_rows.PAPER[name]
        for results in ({}, odd):
            for row in stage.report.rows:
                rows.fmt(rows.lookup(results, row.key))
            for row in beside.rows:
                c = paper_rows.compare(name, row, results, ran=True)
                assert c.verdict in ("agrees", "differs", "not comparable", "not reported")
            for make in stage.report.tables + beside.tables:
                try:
                    make(results)
                except (KeyError, TypeError):  # collect() records these as problems
                    pass
    assert paper_rows.compare("x", paper_rows.PAPER["sizing"].rows[0], {}, True).ours == rows.DASH


def test_comparison_verdicts():
    row = paper_rows.PaperRow("p", "v", "pid_settling_time", unit="s", tol=0.05, note="why")
    assert row.printed == 0.9  # from hydrocli.paper, not from the stage's results
    assert paper_rows.compare("s", row, {"v": 0.92}, True).verdict == "agrees"
    c = paper_rows.compare("s", row, {"v": 1.2, "paper": {"v": 1.1}}, True)
    assert (c.verdict, c.paper, c.delta, c.note) == ("differs", "0.9 s", "+33 %", "why")
    assert paper_rows.compare("s", row, None, False).verdict == "not run"
    sets = paper_rows.PaperRow("sel", "sel", "identified_parameters")
    assert paper_rows.compare("s", sets, {"sel": ["omega_r", "K_q"]}, True).verdict == "agrees"
    assert paper_rows.compare("s", sets, {"sel": ["K_ce", "K_q"]}, True).verdict == "differs"
    gain = paper_rows.PaperRow("kd", "g", "bppid_final_gains", index=2)
    assert gain.printed == 0.39


def test_every_result_key_is_documented_once(quick):
    """docs/artefacts.md lists every key a stage writes, with its unit and meaning."""
    from hydrocli.stages.registry import STAGES

    m = quick["manifest"]
    for name in m.stages:
        art = artefacts.read(m.artefact_path(m.writes(name)), name)
        assert not STAGES[name].undocumented(art.results), name
        for key, k in STAGES[name].result_keys.items():
            assert k.meaning, (name, key)
            assert not re.search(r"_(s|N|V|Pa)$", key), f"unit in the key: {name}.{key}"
    committed = (ROOT / "docs" / docs.ARTEFACTS_DOC).read_text(encoding="utf-8")
    assert "| `sample_time` | s | record sample time |" in committed
    assert STAGES["tune"].undocumented({"comparison": [], "sample_time": 1}) == ["comparison"]


def test_artefact_docs_match_a_quick_run(quick):
    """docs/artefacts.md is generated from a quick run; regenerate with `hydrocli docs`."""
    committed = (ROOT / "docs" / docs.ARTEFACTS_DOC).read_text(encoding="utf-8")
    assert docs.artefact_reference(quick["out"]) == committed, (
        "docs/artefacts.md is out of date: run `hydrocli docs`"
    )


# --------------------------------------------------------------------------- browser
def _chromium() -> str | None:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None and os.environ.get("CI") == "true":
        pytest.fail("chromium is required in CI (.ci/run installs Debian's chromium package)")
    if found is None:
        pytest.skip("no chromium on this machine")
    return found


def _browser(exe: str, profile: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args],
        capture_output=True,
        text=True,
        timeout=90,
        check=False,
    )


def test_report_renders_in_headless_chromium(quick, tmp_path):
    exe = _chromium()
    page = (quick["out"] / report.HTML_NAME).resolve().as_uri()
    n_images = len(list((quick["out"] / "figures").rglob("*.png")))
    dom = _browser(
        exe,
        tmp_path / "p1",
        "--enable-logging=stderr",
        "--v=0",
        "--virtual-time-budget=5000",
        "--dump-dom",
        page,
    )
    assert dom.returncode == 0, dom.stderr[-2000:]
    mark = re.search(r'data-report-check="([^"]*)"', dom.stdout)
    assert mark, "the page's load check did not run"
    zoomable = sum(
        1
        for stage, names in ZOOMABLE.items()
        for n in names
        if (quick["out"] / "figures" / stage / f"{n}.png").is_file()
    )
    assert zoomable >= 5  # the time-series figures: SVG with wheel zoom and drag pan
    assert mark.group(1) == f"images={n_images};broken=0;errors=0;zoomable={zoomable}"
    console = [ln for ln in dom.stderr.splitlines() if "CONSOLE" in ln]
    assert not console, console
    # wheel over a clicked figure zooms it (scale 1.25 about the cursor); double-click resets
    zoom = _browser(
        exe, tmp_path / "pz", "--virtual-time-budget=5000", "--dump-dom", page + "#zoom-selftest"
    )
    check = re.search(r'data-zoom-check="([^"]*)"', zoom.stdout)
    assert check, zoom.stderr[-2000:]
    zoomed, reset = check.group(1).split("|")
    assert "scale(1.25)" in zoomed and "scale(1)" in reset, check.group(1)
    shot = tmp_path / "report.png"
    res = _browser(exe, tmp_path / "p2", "--window-size=1200,2400", f"--screenshot={shot}", page)
    assert res.returncode == 0 and shot.exists(), res.stderr[-2000:]
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000
    keep = os.environ.get("HYDROCLI_SCREENSHOT")
    if keep:  # for a human to look at
        shutil.copy(shot, keep)


def test_report_prints_as_a_clean_a4_document(quick_paper, tmp_path):
    """Chromium's print layout: A4 pages, nothing past the right margin (no clipped table),
    the widest tables' last columns present, no zoom controls or navigation printed."""
    exe = _chromium()
    if not (shutil.which("pdfinfo") and shutil.which("pdftotext")):
        pytest.skip("poppler-utils (pdfinfo, pdftotext) not installed")
    page = (quick_paper["out"] / report.HTML_NAME).resolve().as_uri()
    pdf = tmp_path / "report.pdf"
    res = _browser(
        exe,
        tmp_path / "p3",
        "--no-pdf-header-footer",
        "--virtual-time-budget=5000",
        f"--print-to-pdf={pdf}",
        page,
    )
    assert res.returncode == 0 and pdf.is_file(), res.stderr[-2000:]
    info = subprocess.run(["pdfinfo", str(pdf)], capture_output=True, text=True).stdout
    assert re.search(r"Page size:\s+59[45]\.\d+ x 84[12]\.\d+ pts \(A4\)", info), info
    pages = int(re.search(r"Pages:\s+(\d+)", info).group(1))
    assert pages >= 5
    bbox = subprocess.run(
        ["pdftotext", "-bbox", str(pdf), "-"], capture_output=True, text=True
    ).stdout
    widths = [float(w) for w in re.findall(r'<page width="([\d.]+)"', bbox)]
    right = [float(x) for x in re.findall(r'xMax="([\d.]+)"', bbox)]
    assert widths and right
    margin = 12 / 25.4 * 72  # the print style sheet's right margin, 12 mm [pt]
    assert max(right) <= widths[0] - margin + 1.0, "text beyond the right margin: clipped"
    text = subprocess.run(["pdftotext", str(pdf), "-"], capture_output=True, text=True).stdout
    flat = " ".join(text.split())
    for words in ("why they differ", "input digests (sha256)", "settling time 2 % [s]"):
        assert words in flat, words
    assert "double-click resets" not in flat  # zoom controls are screen-only
    keep = os.environ.get("HYDROCLI_SCREENSHOT")
    if keep and shutil.which("pdftoppm"):  # for a human to look at: the first pages
        subprocess.run(
            ["pdftoppm", "-png", "-r", "60", "-f", "1", "-l", "4", str(pdf), f"{keep}-print"],
            check=False,
        )
