"""The loop drawn: Bode and Nyquist with margins and the validated band; one colour per
controller in tune's and bench's figures; the prediction beside the bench in the report."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import to_hex
from matplotlib.patches import Polygon, Rectangle

from hydrocli import artefacts
from hydrocli.stages.bench import figures as bench_figures
from hydrocli.stages.bench.summary import summary_markdown
from hydrocli.stages.plotting import CONTROLLER_COLOURS, controller_colour
from hydrocli.stages.tune import figures as tune_figures


def _colours(fig, names):
    """Controller -> the colours of the lines labelled with its name, over every axis."""
    out: dict[str, set[str]] = {n: set() for n in names}
    for ax in fig.axes:
        for line in ax.get_lines():
            label = str(line.get_label()).split(" ")[0].rstrip(":")
            if label in out:
                out[label].add(to_hex(line.get_color()))
    return out


def test_one_colour_per_controller_in_tune_and_bench_figures(quick_run):
    tune = artefacts.read(quick_run.out / "tune.h5")
    bench = artefacts.read(quick_run.out / "bench.h5")
    names = tune.results["controller_order"]
    figs = [
        *tune_figures.figures(tune).values(),
        *bench_figures.figures(bench).values(),
    ]
    seen: dict[str, set[str]] = {n: set() for n in names}
    for fig in figs:
        for n, cs in _colours(fig, names).items():
            seen[n] |= cs
    for n in names:
        assert seen[n] == {controller_colour(n).lower()}, (n, seen[n])
    assert len(set(CONTROLLER_COLOURS.values())) == len(CONTROLLER_COLOURS)
    assert controller_colour("mine") == controller_colour("mine")  # stable for other names


def test_loop_bode_marks_the_margins_and_shades_the_validated_band(quick_run):
    tune = artefacts.read(quick_run.out / "tune.h5")
    figs = tune_figures.loop_figures(tune)
    assert set(figs) == {"loop_bode", "loop_nyquist"}
    bode = figs["loop_bode"]
    names = tune.results["controller_order"]
    assert len(bode.axes) == 2 * len(names)
    band = tune.results["loop"]["validated_band"]
    lo, hi = band
    for ax in bode.axes:
        spans = [p for p in ax.patches if isinstance(p, Polygon | Rectangle)]
        xs = [np.asarray(p.get_xy())[:, 0] if isinstance(p, Polygon) else
              np.array([p.get_x(), p.get_x() + p.get_width()]) for p in spans]  # fmt: skip
        assert any(np.isclose(x.min(), lo) and np.isclose(x.max(), hi) for x in xs)
    # the titles carry each plant's margins, the same numbers tune's results hold
    m = tune.results["controllers"]["pid"]["margins"]
    title = bode.axes[names.index("pid")].get_title()
    assert f"GM {m['gain_margin_db']:.3g} dB" in title
    assert f"PM {m['phase_margin_deg']:.3g}" in title
    assert "lin.:" in title  # the linearisation beside the model (a simulated run)


def test_the_bench_summary_puts_the_prediction_beside_the_bench(quick_run):
    bench = artefacts.read(quick_run.out / "bench.h5")
    md = summary_markdown(bench)
    assert "## Tune's prediction beside the bench (first step)" in md
    for row in bench.results["versus"]:
        assert row["metric"] in ("settling", "overshoot", "iae")
    assert "| pid | settling [s] |" in md and "| pid | iae [N s] |" in md
    report = (quick_run.out / "report.md").read_text("utf-8")
    assert "Tune's prediction beside the bench (first step)" in report
    assert "Tune's loop checks" in report
