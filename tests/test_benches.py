"""The six bench manifests of experiments/ run end to end and every stage holds up on each.

One ``run-all`` per bench for the whole session (quick-sized stage parameters: about 15 s
each).  For each bench:

- every orthogonal run is stable, or the stage says why not ("no conclusion" with a reason);
- identification's validation fit reaches the stage's trust threshold, 70 % (NRMSE fit):
  below it the model explains too little of the validation record to tune a controller on;
- the identified static gain is compared with the simulator's linearisation (the
  ``dc_gain_factor`` check is evaluated, not skipped) and lies within its 1.5x factor;
- the tuned and the bench-simulator overshoot of each controller agree within 5 percentage
  points on the same half-range step (tune simulates the identified linear model, bench the
  nonlinear plant: a larger gap means the tuning's prediction cannot be trusted on this bench),
  and so does the bench's own check (the BP-PID as exported, its default learning rate
  normalised by the bench's sensitivity, gain range and sensor scale);
- no interlock trips in the simulator bench (a trip ends run-all with exit 5, and every
  controller's run is recorded);
- the report carries no paper value or wording (these manifests ask for no paper reference);
- the operating pressure flows from the sweep into every later stage.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hydrocli import artefacts
from hydrocli.cli import app
from hydrocli.manifest import builtin_path
from tests.conftest import shared_folder

#: six full run-alls (~2 min on 2 cores): CI runs them (python -m pytest); -m 'not slow' skips
pytestmark = pytest.mark.slow

BENCHES = ("small", "large", "low-pressure", "stiff-load", "soft-load", "slow-valve")
#: identification's trust threshold (the identify stage's validation_fit check) [%]
FIT_THRESHOLD = 70.0
#: largest tune vs bench-simulator overshoot difference [percentage points]
OVERSHOOT_TOLERANCE = 5.0
#: paper wording and the paper's signature numbers, none of which a bench of its own shows
PAPER_MARKS = (
    "paper",
    "Fang",
    "Table 1",
    "Table 2",
    "Table 3",
    "Table 4",
    "Eq. ",
    "Fig. ",
    "5.58 MPa",
    "4.25 MPa",
    "6.375 MPa",
    "244 rad/s",
    "Kp=0.53",
)

#: identify's static-gain factor limit (the dc_gain_factor check) [x]
DC_GAIN_FACTOR = 1.5


@pytest.fixture(scope="session")
def bench_runs(tmp_path_factory):
    """``name -> (output folder, exit code, output)``, each bench run once per session (by
    whichever pytest-xdist worker asks first: the others read its folder)."""

    def get(name: str) -> tuple[Path, int, str]:
        def make(folder: Path) -> None:
            res = CliRunner().invoke(
                app,
                ["run-all", str(builtin_path(name)), "--output", str(folder / "out"), "-q"],
                catch_exceptions=False,
            )
            (folder / "run.json").write_text(json.dumps([res.exit_code, res.output]))

        folder = shared_folder(tmp_path_factory, f"bench_{name}", make)
        code, output = json.loads((folder / "run.json").read_text())
        return folder / "out", code, output

    return get


def results(out: Path, stage: str) -> dict:
    return artefacts.read(out / f"{stage}.h5", stage).results


@pytest.mark.parametrize("name", BENCHES)
def test_runs_end_to_end_without_interlock_trip(bench_runs, name):
    out, code, output = bench_runs(name)
    assert code == 0, output  # a trip is exit 5
    bench = results(out, "bench")
    assert set(bench["controllers"]) == {"pid", "optimised", "bppid"}
    assert (out / "report.html").is_file()


@pytest.mark.parametrize("name", BENCHES)
def test_orthogonal_runs_stable_or_the_stage_says_why(bench_runs, name):
    out, code, _ = bench_runs(name)
    assert code == 0
    r = results(out, "orthogonal")
    if r["flags"]["unstable"]:
        assert r["conclusion"] == "no conclusion" and r.get("conclusion_reason"), r["flags"]
    assert r["conclusion"] in ("ranked", "no conclusion")


@pytest.mark.parametrize("name", BENCHES)
def test_identification_fit_is_trustworthy(bench_runs, name):
    out, code, _ = bench_runs(name)
    assert code == 0
    fit = next(c for c in results(out, "identify")["checks"] if c["name"] == "validation_fit")
    assert fit["limit"] == FIT_THRESHOLD
    assert fit["value"] is not None and fit["value"] >= FIT_THRESHOLD, fit["message"]


@pytest.mark.parametrize("name", BENCHES)
def test_identified_static_gain_matches_the_linearisation(bench_runs, name):
    out, code, _ = bench_runs(name)
    assert code == 0
    r = results(out, "identify")
    assert not any(c["name"] == "dc_gain_factor" for c in r["checks_not_evaluated"])
    dc = next(c for c in r["checks"] if c["name"] == "dc_gain_factor")
    assert dc["limit"] == DC_GAIN_FACTOR
    assert dc["passed"] and dc["value"] <= DC_GAIN_FACTOR, dc["message"]
    # the check's number is the audit's ratio of the model to the simulator's linearisation
    ratio = r["audit"]["dc_gain"]["ratio"]
    assert math.isclose(dc["value"], max(ratio, 1 / ratio))
    assert math.isclose(ratio, r["dc_gain"] / r["audit"]["dc_gain"]["linearisation"])
    # the record the bench derives sees the slowest pole (datagen's design rule)
    rec = r["audit"]["record"]
    assert rec["duration"] >= 0.9 * rec["record_needed"]


def _tune_overshoot(tune: dict, controller: str) -> float:
    row = next(
        r
        for r in tune["table"]
        if r["scenario"] == "force_half"
        and r["controller"] == controller
        and r["segment"] == "step"
    )
    return float(row["overshoot"])


@pytest.mark.parametrize("name", BENCHES)
def test_tuned_and_bench_overshoot_agree(bench_runs, name):
    out, code, _ = bench_runs(name)
    assert code == 0
    tune, bench = results(out, "tune"), results(out, "bench")
    gaps = {}
    for row in bench["table"]:
        c = row["controller"]
        gaps[c] = abs(_tune_overshoot(tune, c) - float(row["overshoot"]))
    bad = {c: round(g, 1) for c, g in gaps.items() if not (g <= OVERSHOOT_TOLERANCE)}
    assert not bad, gaps
    # the bench's own check compares like with like (the controller as tune exported it, the
    # BP-PID's trained network included, on tune's model and on the plant): it passes too
    checks = {c["name"]: c for c in bench["checks"]}
    for c in gaps:
        check = checks[f"{c}_overshoot_vs_tune"]
        assert check["limit"] == OVERSHOOT_TOLERANCE
        assert check["passed"], check["message"]


@pytest.mark.parametrize("name", BENCHES)
def test_report_has_no_paper_value_or_wording(bench_runs, name):
    out, code, _ = bench_runs(name)
    assert code == 0
    for f in ("report.md", "report.html", *(p.name for p in out.glob("*.md"))):
        # the text a reader sees: embedded figures (base64) are no wording
        text = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "", (out / f).read_text("utf-8"))
        found = [m for m in PAPER_MARKS if m in text or m == "paper" and "Paper" in text]
        assert not found, f"{f}: {found}"


@pytest.mark.parametrize("name", BENCHES)
def test_the_sweep_pressure_flows_into_every_later_stage(bench_runs, name):
    out, code, _ = bench_runs(name)
    assert code == 0
    sweep = results(out, "pressure_sweep")
    req = results(out, "sizing")["requirements"]
    assert all(v["from"] != "manifest" for v in req.values())  # all derived from the bench
    lo, hi = (
        min(artefacts.read(out / "pressure_sweep.h5", "pressure_sweep")["pressures"]),
        max(artefacts.read(out / "pressure_sweep.h5", "pressure_sweep")["pressures"]),
    )
    assert lo <= sweep["operating_pressure"] <= hi
    assert lo > req["max_load"]["value"] / results(out, "sizing")["annulus_area"]
    for stage in ("datagen", "identify", "tune", "bench"):
        r = results(out, stage)
        assert r["operating_pressure_source"] == "pressure_sweep"
        assert math.isclose(r["operating_pressure"], sweep["operating_pressure"])
