"""Rebuild only what changed: a no-op run-all touches no file; figures and the report are
remade only when what they show changed (or they are missing)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from hydrocli import manifest, report


def snapshot(out: Path) -> dict[str, int]:
    """mtime (ns) of every file but the output lock's own (taken by every run)."""
    return {
        str(p.relative_to(out)): p.stat().st_mtime_ns
        for p in sorted(out.rglob("*"))
        if p.is_file() and not p.name.startswith(".hydrocli.lock")
    }


def test_a_no_op_run_all_touches_no_file(cli, quick_run, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(quick_run.out, out)
    first = cli("run-all", "quick", "--output", str(out))  # the report names the new folder
    assert first.exit_code == 0, first.output
    before = snapshot(out)
    assert "report.html" in before and any(k.startswith("figures/") for k in before)
    again = cli("run-all", "quick", "--output", str(out))
    assert again.exit_code == 0 and "report:" in again.output
    assert snapshot(out) == before


def test_report_is_rewritten_when_what_it_shows_changes(quick_run, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(quick_run.out, out)
    m = manifest.load("quick").with_output(out)
    assert report.build(m).rebuilt  # another folder: the report shows its paths
    assert not report.build(m).rebuilt
    html = (out / report.HTML_NAME).read_text(encoding="utf-8")
    fig = next((out / "figures").rglob("*.png"))
    shutil.copyfile(next(p for p in (out / "figures").rglob("*.png") if p != fig), fig)
    built = report.build(m)
    assert built.rebuilt and built.stages_run
    assert (out / report.HTML_NAME).read_text(encoding="utf-8") != html
    stamp = report.inputs_digest(m)
    assert stamp in (out / report.MD_NAME).read_text(encoding="utf-8")
    assert report.build(m, force=True).rebuilt


def test_missing_figures_are_made_again_by_the_next_run(cli, quick_run, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(quick_run.out, out)
    folder = next(p for p in (out / "figures").iterdir() if p.is_dir())
    names = sorted(p.name for p in folder.glob("*.png"))
    shutil.rmtree(folder)
    res = cli("run-all", "quick", "--output", str(out), "--json")
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in folder.glob("*.png")) == names
    assert {s["action"] for s in json.loads(res.stdout)["stages"]} == {"skipped"}
