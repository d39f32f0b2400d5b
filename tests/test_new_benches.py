"""Issue 25: three benches a new user brings, without a controller section, run end to end.

A 160/90 mm 25 MPa press, a 25/12 mm 21 MPa miniature rig and a 63/36 mm 5 MPa rig with long
hoses (``tests/data/bench_*.yaml``): each runs to a report whose controller was designed from
the bench, with its margins shown.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from hydrocli import artefacts
from hydrocli.cli import app

pytestmark = pytest.mark.slow  # three run-alls, about a minute each on a loaded machine

DATA = Path(__file__).parent / "data"


@pytest.mark.parametrize("name", ["press", "miniature", "long_hose"])
def test_a_bench_without_a_controller_runs_to_a_report_with_its_designed_pid(name, tmp_path):
    out = tmp_path / "out"
    res = CliRunner().invoke(
        app,
        ["run-all", str(DATA / f"bench_{name}.yaml"), "--output", str(out), "-q"],
        catch_exceptions=False,
    )
    assert res.exit_code == 0, res.output
    for stage in ("pressure_sweep", "orthogonal", "datagen", "identify", "tune", "bench"):
        c = artefacts.read(out / f"{stage}.h5").results["controller"]
        assert c["source"] == "designed"
        assert c["margins"]["phase_margin_deg"] >= 50.0 - 1e-6
        assert c["margins"]["gain_margin_db"] is None or c["margins"]["gain_margin_db"] >= 8.0
    sweep = artefacts.read(out / "pressure_sweep.h5").results
    assert sweep["unstable_pressures"] == []
    assert (
        sweep["operating_pressure"]
        <= 1.06
        * artefacts.read(out / "sizing.h5").results["requirements"]["rated_pressure"]["value"]
    )
    html = (out / "report.html").read_text()
    assert "designed from the bench" in html and "phase margin" in html


def test_a_bench_with_a_tiny_valve_identifies_instead_of_crashing(tmp_path):
    """0.3 L/min on the long-hose rig: the loop crossover alone gave 83 samples 2 s apart."""
    doc = yaml.safe_load((DATA / "bench_long_hose.yaml").read_text())
    doc["bench"]["valve"]["rated_flow"] = "0.3 L/min"
    doc["stages"] = {
        "datagen": {"writes": "datagen", "noise_std": "6 N"},
        "identify": {"reads": ["datagen"], "writes": "identify", "parameters": ["K_q", "omega_r"]},
    }
    doc["artefacts"] = {"datagen": "datagen.h5", "identify": "identify.h5"}
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(doc))
    res = CliRunner().invoke(app, ["run-all", str(path), "-o", str(tmp_path / "o"), "-q"])
    assert res.exit_code == 0, res.output
    dg = artefacts.read(tmp_path / "o" / "datagen.h5").results
    assert dg["samples"] >= 2000 and "record_has_enough_samples" not in dg["checks_failed"]
    assert artefacts.read(tmp_path / "o" / "identify.h5").results["fit_percent_final"]
