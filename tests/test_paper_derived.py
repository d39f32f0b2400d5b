"""``paper-derived``: the paper's bench with every stage's experiment derived from the bench,
run end to end (issue 23).  About 40 s on one core: the bench-derived defaults are short."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hydrocli import artefacts, manifest
from hydrocli.cli import app
from hydrocli.manifest import builtin_path
from hydrocli.outputs import CAUSES
from hydrocli.stages import ORDER

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[Path, int, str]:
    out = tmp_path_factory.mktemp("paper_derived") / "out"
    res = CliRunner().invoke(
        app,
        ["run-all", str(builtin_path("paper-derived")), "--output", str(out), "-q"],
        catch_exceptions=False,
    )
    return out, res.exit_code, res.output


def _results(out: Path, stage: str) -> dict:
    return artefacts.read(out / f"{stage}.h5", stage).results


def test_the_manifest_is_the_papers_bench_with_no_experiment_keys():
    derived, printed = manifest.load("paper-derived"), manifest.load("paper")
    assert derived.model.reference == "paper"
    assert derived.bench == printed.bench and derived.controller == printed.controller
    sweep = derived.stages["pressure_sweep"]
    assert sweep.pressures is None and sweep.forces is None  # the bench decides
    assert derived.stages["datagen"].duration is None


def test_runs_end_to_end_and_reports_against_the_paper(run):
    out, code, output = run
    assert code == 0, output
    for stage in ORDER:
        assert (out / f"{stage}.h5").is_file(), stage
    text = (out / "report.md").read_text()
    assert "Paper comparison" in text and (out / "claims.json").is_file()
    # every failed check is grouped under a declared cause
    for stage in ORDER:
        for c in _results(out, stage).get("checks", []):
            assert c["cause"] in CAUSES, (stage, c["name"])


def test_the_bench_derived_experiment_answers_the_papers_questions(run):
    out, code, _ = run
    assert code == 0
    sweep = _results(out, "pressure_sweep")
    # the trade-off's pick is interior; the 2/3 rule may raise it, never past the range
    assert sweep["recommendations"]["within_best"]["edge"] == ""
    assert "operating_pressure_inside_swept_range" not in sweep["checks_failed"]
    # the record is designed from the bench: long enough and sampled above crossover
    datagen = _results(out, "datagen")
    assert datagen["checks_failed"] == [], [c["message"] for c in datagen["checks"]]
    claims = json.loads((out / "claims.json").read_text())
    assert len(claims) > 50
