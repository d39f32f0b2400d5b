"""What an engineer sees (issue 18): units in every table, honest paper columns, trimmed and
zoomable figures, figure formats."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from matplotlib.figure import Figure

from hydrocli import artefacts, manifest, rows, runner
from hydrocli.artefacts import figures as figure_files
from hydrocli.report import collect
from hydrocli.report.paper_rows import PAPER, compare
from hydrocli.stages.plotting import active_end, whole_and_zoom, zoom_window
from hydrocli.stages.registry import STAGES


@pytest.fixture(scope="module")
def sections_of(quick_run):
    m = manifest.load("quick").with_output(quick_run.out)
    return {s.name: s for s in collect.collect(m).sections}


def test_design_checks_in_engineering_units(sections_of):
    table = next(t for t in sections_of["sizing"].tables if t.title == "Design checks")
    pressure = next(r for r in table.rows if "pressure" in r[0])
    assert pressure[1].endswith(" MPa") and pressure[2].endswith(" MPa"), pressure
    assert float(pressure[1].split()[0]) < 100  # 4.64, not 4640085.8
    assert any(r[1].endswith("L/min") for r in table.rows)
    assert any(r[1].endswith("kW") for r in table.rows)


def test_step_metric_tables_have_units(sections_of):
    for stage, title in (("tune", "Step metrics"), ("bench", "Bench step")):
        table = next(t for t in sections_of[stage].tables if t.title.startswith(title))
        assert "settling time 2 % [s]" in table.header and "overshoot [%]" in table.header
    assert rows.header("iae", {"iae": "V·s"}) == "iae [V·s]"


def test_bppid_final_gains_are_not_marked_as_differing():
    row = next(r for r in PAPER["tune"].rows if r.label == "BP-PID final Kp")
    results = {"controllers": {"bppid": {"final_gains": [13.8, 1.0, 0.1]}}}
    c = compare("tune", row, results, ran=True)
    assert c.verdict == "not comparable" and c.delta == "—"


def test_paper_column_never_says_not_settled():
    assert rows.cell("paper", None) == "— (not in the paper)"
    assert rows.cell("settling_time_2", float("nan")) == "not settled"


def test_unstable_run_is_named_by_number_and_cut_where_it_leaves_the_plot():
    row = next(r for r in STAGES["orthogonal"].report.rows if "unstable" in r.label)
    assert row.key({"flags": {"unstable": [16]}}) == "#16"
    assert row.key({"flags": {"unstable": []}}) == "none"
    t = np.linspace(0, 1, 1001)
    y = np.exp(20 * t) * np.sin(200 * t)  # divergent oscillation
    ax = Figure().subplots()
    figs = importlib.import_module("hydrocli.stages.orthogonal.figures")  # the module
    figs._unstable_run(ax, t, y, 16, -0.2, 1.8)
    line = ax.get_lines()[0]
    assert line.get_label().startswith("unstable run #16")
    assert len(line.get_xdata()) < 50  # only until it leaves the window, no hatching
    assert any("unstable run #16" in txt.get_text() for txt in ax.texts)


def test_active_end_trims_to_the_transient():
    t = np.arange(0, 1.0, 1e-3)
    y = 1 - np.exp(-t / 0.02)  # over by ~0.12 s
    end = active_end(t, [y, np.ones_like(t)])
    assert 0.1 < end < 0.25
    assert active_end(t, [np.sin(10 * t)]) == pytest.approx(t[-1])  # never settles: all of it
    a, b = zoom_window(np.arange(0, 10, 1e-3))
    assert b - a == pytest.approx(1.0, abs=1e-3) and 0 < a < 10


def test_whole_and_zoom_shows_the_whole_record_and_a_window():
    t = np.arange(0, 10, 1e-3)
    fig = whole_and_zoom([(lambda ax: ax.plot(t, np.sin(t)), "y [V]")], t, "record")
    whole, near = fig.axes[:2]
    assert whole.get_xlim()[1] >= 9.9 and near.get_xlim() == pytest.approx(zoom_window(t))


def test_pressure_sweep_colour_scale_ignores_unreachable_cells(quick_run):
    art = artefacts.read(quick_run.out / "pressure_sweep.h5")
    fig = STAGES["pressure_sweep"].figures(art)["error_surface"]
    mesh = fig.axes[0].collections[0]
    crit = art.results["criterion"]
    e = np.asarray(art[f"error/{crit}"], dtype=float)
    reach = e[~art["unreachable"].astype(bool)]
    assert mesh.get_clim()[1] == pytest.approx(reach.max())


def test_figure_formats_are_written_and_reproducible(tmp_path, write_manifest, cli):
    path = write_manifest()  # quick, sizing only
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        res = cli("sizing", str(path), "-o", str(out), "--figure-format", "svg")
        assert res.exit_code == 0, res.output
        res = cli("run-all", str(path), "-o", str(out), "--figure-format", "pdf", "--quiet")
        assert res.exit_code == 0, res.output  # up to date: only the missing format is drawn
    for fmt in ("png", "svg", "pdf"):
        files = sorted((outs[0] / "figures" / "sizing").glob(f"*.{fmt}"))
        assert files, fmt
        for f in files:
            other = outs[1] / "figures" / "sizing" / f.name
            assert f.read_bytes() == other.read_bytes(), f.name
    assert b"<svg" in files[0].with_suffix(".svg").read_bytes()
    bad = cli("sizing", str(path), "-o", str(outs[0]), "--figure-format", "bmp")
    assert bad.exit_code == 2 and "png, svg, pdf" in bad.stderr
    assert runner.FIGURE_FORMATS == ("png", "svg", "pdf")


def test_zoomable_figures_are_written_as_svg_beside_the_png(quick_run):
    """The runner writes the report's zoomable figures as SVG, so a report rebuild reads
    them instead of drawing every figure again."""
    tune = quick_run.out / "figures" / "tune"
    assert (tune / "step_responses.svg").is_file() and (tune / "step_responses.png").is_file()
    assert not (tune / "control_effort.svg").exists()  # not a zoomable figure: PNG only
    assert b"<svg" in (tune / "step_responses.svg").read_bytes()


def _laid_out_figure() -> Figure:
    """A figure whose layout matters: two panels, labels, a legend and a title."""
    fig = Figure(figsize=(6, 3), layout="constrained")
    axes = fig.subplots(1, 2)
    t = np.linspace(0, 1, 200)
    for i, ax in enumerate(axes):
        ax.plot(t, np.sin(2 * np.pi * (i + 1) * t), label=f"mode {i + 1}")
        ax.set_ylabel("force [kN]")
        ax.set_xlabel("time [s]")
    axes[1].legend()
    fig.suptitle("two panels")
    return fig


def test_a_figure_is_laid_out_once_and_drawn_once_per_format(monkeypatch):
    """savefig with a layout engine dry-runs the whole figure before drawing it, for every
    format; laid out once beforehand, the PNG has the same pixels and each save is one draw."""
    import io

    plain = io.BytesIO()  # matplotlib's own constrained-layout save
    _laid_out_figure().savefig(
        plain, format="png", dpi=110, metadata=figure_files.FIGURE_METADATA["png"]
    )
    draws: list[object] = []
    real_draw = Figure.draw
    monkeypatch.setattr(Figure, "draw", lambda self, r: draws.append(r) or real_draw(self, r))
    fig = _laid_out_figure()
    png = figure_files.figure_bytes(fig, "png")
    assert fig.get_layout_engine() is None and len(draws) == 1
    assert png == plain.getvalue()  # the same layout, the same bytes
    assert b"<svg" in figure_files.figure_bytes(fig, "svg") and len(draws) == 2
    assert figure_files.figure_bytes(fig, "png") == png  # nothing moved in between
