"""The runner: skipping up-to-date stages, reruns on change, status, lock, run records."""

from __future__ import annotations

import json
import os
import shutil
import warnings
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np
import pytest
from matplotlib.figure import Figure
from pydantic import Field

from hydrocli import artefacts, manifest, runner, stages, staleness
from hydrocli.artefacts import OutputLock
from hydrocli.errors import HydroWarning, Interrupted, StageError
from hydrocli.manifest import StageConfig
from hydrocli.outputs import Dataset, StageOutput
from hydrocli.report import overview
from hydrocli.stages import params
from hydrocli.stages.base import Stage
from hydrocli.stages.registry import STAGES
from tests.conftest import load_builtin


def test_second_run_all_runs_nothing(cli, write_manifest):
    path = write_manifest()
    first = cli("run-all", str(path), "--json")
    assert first.exit_code == 0, first.output
    actions = {s["stage"]: s["action"] for s in json.loads(first.stdout)["stages"]}
    assert set(actions.values()) == {"ran"}
    second = json.loads(cli("run-all", str(path), "--json").stdout)
    assert {s["action"] for s in second["stages"]} == {"skipped"}


def test_changing_a_parameter_reruns_the_stage_and_says_why(cli, write_manifest):
    data = load_builtin(only=("sizing",))
    path = write_manifest(data)
    assert cli("run-all", str(path), "-q").exit_code == 0
    data["stages"]["sizing"]["requirements"]["max_load"] = "8 kN"
    write_manifest(data)
    st = cli("status", str(path), "--json")
    row = json.loads(st.stdout)["stages"][0]
    assert row["state"] == "stale" and "max_load" in row["reason"]
    again = json.loads(cli("run-all", str(path), "--json").stdout)
    assert again["stages"][0]["action"] == "ran"


def test_bench_change_makes_every_stage_stale(cli, write_manifest):
    data = load_builtin(only=("sizing",))
    path = write_manifest(data)
    cli("run-all", str(path), "-q")
    data["bench"]["load"]["mass"] = "200 kg"
    write_manifest(data)
    rows = json.loads(cli("status", str(path), "--json").stdout)["stages"]
    assert all(r["state"] == "stale" for r in rows)


def test_status_exit_code(cli, write_manifest):
    path = write_manifest()
    assert cli("status", str(path), "--exit-code").exit_code == 1
    cli("run-all", str(path), "-q")
    assert cli("status", str(path), "--exit-code").exit_code == 0


def test_dry_run_writes_nothing(cli, write_manifest):
    path = write_manifest()
    res = cli("run-all", str(path), "--dry-run")
    assert res.exit_code == 0 and "would-run" in res.stdout
    assert not (path.parent / "out").exists()


def test_output_override_and_run_record(cli, write_manifest, tmp_path):
    path = write_manifest()
    out = tmp_path / "dated" / "2026-12-13"
    assert cli("run-all", str(path), "-q", "--output", str(out)).exit_code == 0
    record = json.loads((out / runner.RUN_RECORD).read_text())
    assert record["runs"][0]["stage"] == "sizing" and record["runs"][0]["seconds"] >= 0
    assert (out / "figures" / "sizing" / "checks.png").exists()


def test_concurrent_run_is_refused(cli, write_manifest):
    path = write_manifest()
    m = manifest.load(path)
    with OutputLock(m.output_dir):
        res = cli("run-all", str(path))
    assert res.exit_code == 4 and "another hydrocli run" in res.stderr


def test_unknown_from_stage_is_an_error(cli, write_manifest):
    res = cli("run-all", str(write_manifest()), "--from", "polish")
    assert res.exit_code == 2 and "not a stage of this manifest" in res.stderr


def test_invalid_artefact_is_rerun(cli, write_manifest):
    path = write_manifest()
    cli("run-all", str(path), "-q")
    m = manifest.load(path)
    art = m.artefact_path("sizing")
    art.write_bytes(b"garbage")
    assert staleness.status(m)[0].state == staleness.INVALID
    cli("run-all", str(path), "-q")
    assert artefacts.is_valid(art, "sizing")


def test_an_artefact_tampered_in_place_is_invalid_though_its_size_and_mtime_are_kept(chain):
    """Status reads the file, not a remembered stat signature: one byte changed in place,
    the size the same and the mtime put back, is still seen (a digest cache keyed by the
    signature, with a clock too coarse for ctime, took this file for verified)."""
    fakes, data, write = chain
    m = manifest.load(write(data))
    runner.run(m)
    path = m.artefact_path("a")
    assert staleness.status(m)[0].state == staleness.UP_TO_DATE
    st = path.stat()
    raw = bytearray(path.read_bytes())
    with h5py.File(path, "r") as f:
        offset = f["x"].id.get_offset()  # the stored number itself
    raw[offset] ^= 0x01
    path.write_bytes(bytes(raw))
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert path.stat().st_size == st.st_size and path.stat().st_mtime_ns == st.st_mtime_ns
    states = [s.state for s in staleness.status(m)]
    assert states[0] == staleness.INVALID and "digest" in staleness.status(m)[0].reason


def test_show_prints_datasets_and_results(cli, write_manifest):
    path = write_manifest()
    cli("run-all", str(path), "-q")
    art = manifest.load(path).artefact_path("sizing")
    res = cli("show", str(art))
    assert res.exit_code == 0 and "quantities/annulus_area" in res.stdout and "m^2" in res.stdout
    assert cli("show", str(path)).exit_code == 3


# --------------------------------------------------------------------------- a two-stage chain
class _Fake:
    """A tiny stage declaration: ``alpha`` writes a number, ``beta`` doubles what alpha wrote.

    Mutable (unlike :class:`~hydrocli.stages.base.Stage`), so a test can swap its ``run`` or
    ``figures``; it counts the runs and the figure drawings.
    """

    def __init__(self, name, requires=()):
        class Params(StageConfig):
            gain: float = Field(1.0, gt=0)

        Params.__name__ = f"{name.title()}Params"
        self.name, self.params, self.requires = name, Params, requires
        self.Params, self.REQUIRES = Params, requires
        self.records = self.drives_target = False
        self.closes_loop = False  # no loop: the runner resolves no controller for it
        self.result_keys: dict = {}
        self.calls = self.drawn = 0

    def run(self, params, ctx):
        self.calls += 1
        base = ctx.inputs["alpha"]["x"] if "alpha" in ctx.inputs else 1.0
        return StageOutput({"x": Dataset(np.float64(base * params.gain), "", "")})

    def figures(self, art):
        self.drawn += 1
        return {"f": Figure(figsize=(2, 1))}

    def summary(self, art):
        return f"# {self.name}\n"

    execute = Stage.execute


@pytest.fixture
def chain(monkeypatch, write_manifest):
    fakes = {"alpha": _Fake("alpha"), "beta": _Fake("beta", ("alpha",))}
    monkeypatch.setattr(params, "NAMES", (*stages.NAMES, "alpha", "beta"))
    for name, fake in fakes.items():
        monkeypatch.setitem(params._PARAMS, name, fake)
        monkeypatch.setitem(STAGES, name, fake)
    data = {
        "experiment": "chain",
        "artefacts": {"a": "a.h5", "b": "b.h5"},
        "stages": {"beta": {"reads": ["a"], "writes": "b"}, "alpha": {"writes": "a"}},
    }
    return fakes, data, write_manifest


def test_order_comes_from_reads_and_writes(chain):
    fakes, data, write = chain
    m = manifest.load(write(data))
    assert list(m.stages) == ["alpha", "beta"]


def test_change_reruns_that_stage_and_those_after_it(chain):
    fakes, data, write = chain
    path = write(data)
    runner.run(manifest.load(path))
    assert (fakes["alpha"].calls, fakes["beta"].calls) == (1, 1)
    runner.run(manifest.load(path))
    assert (fakes["alpha"].calls, fakes["beta"].calls) == (1, 1)
    data["stages"]["alpha"]["gain"] = 3.0
    write(data)
    states = [s.state for s in staleness.status(manifest.load(path))]
    assert states == ["stale", "stale"]
    runner.run(manifest.load(path))
    assert (fakes["alpha"].calls, fakes["beta"].calls) == (2, 2)
    b = artefacts.read(manifest.load(path).artefact_path("b"), "beta")
    assert b["x"] == 3.0
    data["stages"]["beta"]["gain"] = 2.0
    write(data)
    runner.run(manifest.load(path))
    assert (fakes["alpha"].calls, fakes["beta"].calls) == (2, 3)


def test_until_and_from(chain):
    fakes, data, write = chain
    m = manifest.load(write(data))
    runner.run(m, until="alpha")
    assert (fakes["alpha"].calls, fakes["beta"].calls) == (1, 0)
    runner.run(m, start="beta")
    assert (fakes["alpha"].calls, fakes["beta"].calls) == (1, 1)


def test_cycle_and_missing_required_input_are_manifest_errors(chain, cli):
    fakes, data, write = chain
    data["stages"]["alpha"]["reads"] = ["b"]
    res = cli("validate", str(write(data)))
    assert res.exit_code == 2 and "cycle" in res.stderr
    data["stages"]["alpha"]["reads"] = []
    data["stages"]["beta"]["reads"] = []
    res = cli("validate", str(write(data)))
    assert res.exit_code == 2 and "needs the artefact written by stage 'alpha'" in res.stderr


def test_failing_stage_leaves_earlier_artefacts(chain, cli):
    fakes, data, write = chain
    path = write(data)

    def boom(params, ctx):
        from hydrocli.errors import StageError

        raise StageError("beta: the plant went unstable")

    fakes["beta"].run = boom
    res = cli("run-all", str(path))
    assert res.exit_code == 1 and "went unstable" in res.stderr
    m = manifest.load(path)
    assert artefacts.is_valid(m.artefact_path("a"), "alpha")
    assert not m.artefact_path("b").exists()


def test_editing_an_imported_recording_reruns_datagen(cli, write_manifest, tmp_path):

    data_dir = Path(__file__).parent / "data"
    rec = tmp_path / "rec.csv"
    rec.write_text((data_dir / "recording.csv").read_text())
    m = {
        "experiment": "imp",
        "output": "out",
        "artefacts": {"datagen": "datagen.h5"},
        "stages": {
            "datagen": {
                "import": {
                    "file": "rec.csv",
                    "time": "time_s",
                    "input": "valve_V",
                    "force": "force_N",
                }
            }
        },
    }
    path = write_manifest(m)
    assert cli("run-all", str(path), "-q").exit_code == 0
    assert cli("status", str(path), "--exit-code").exit_code == 0
    rec.write_text(rec.read_text().replace("\n", "\n", 1) + "\n")  # same data, other bytes
    res = cli("status", str(path), "--json")
    assert json.loads(res.stdout)["stages"][0]["state"] == "stale"


def test_interrupt_while_drawing_figures_leaves_the_stage_to_rerun(chain, monkeypatch):
    fakes, data, write = chain
    m = manifest.load(write(data))

    def interrupted(art):
        raise KeyboardInterrupt

    fakes["alpha"].figures = interrupted
    with pytest.raises(Interrupted):
        runner.run(m)
    assert not m.artefact_path("a").exists()
    assert staleness.status(m)[0].state == staleness.MISSING


def test_each_stage_state_is_checked_once_per_run(quick_run, tmp_path, monkeypatch):
    """A run checks a stage's state when its turn comes, once: rerunning the first stage does
    not make it re-read and re-verify every artefact before each later stage."""

    out = tmp_path / "out"
    shutil.copytree(quick_run.out, out)
    m = manifest.load("quick").with_output(out)
    checked: list[str] = []
    check = staleness.stage_status

    def counting(manifest, stage, *args, **kwargs):
        checked.append(stage)
        return check(manifest, stage, *args, **kwargs)

    monkeypatch.setattr(runner, "stage_status", counting)
    runs = runner.run(m, force={"sizing"})
    assert [r.action for r in runs] == ["ran"] + ["skipped"] * (len(m.stages) - 1)
    assert checked == list(m.stages)  # once each, in order


# --------------------------------------------------------------- figures, in the stage's process
def test_a_later_stage_failing_leaves_the_earlier_artefact_with_its_figures(chain):
    fakes, data, write = chain
    m = manifest.load(write(data))

    def beta_run(params, ctx):
        raise StageError("beta: went unstable")

    fakes["beta"].run = beta_run
    with pytest.raises(StageError):
        runner.run(m)
    assert artefacts.is_valid(m.artefact_path("a"), "alpha")
    assert (runner.figure_dir(m, "alpha") / "f.png").read_bytes()[:4] == b"\x89PNG"
    assert not m.artefact_path("b").exists()
    assert staleness.status(m)[0].state == staleness.UP_TO_DATE
    runs = artefacts.read_json(m.output_dir / runner.RUN_RECORD)["runs"]
    assert [r["outcome"] for r in runs] == ["ran", "failed"]


def test_a_forced_rerun_making_the_same_artefact_keeps_its_figures(chain):
    """Figures are drawn when the artefact's bytes change, not on every run."""
    fakes, data, write = chain
    path = write(data)
    runner.run(manifest.load(path))
    assert (fakes["alpha"].drawn, fakes["beta"].drawn) == (1, 1)
    figure = runner.figure_dir(manifest.load(path), "alpha") / "f.png"
    drawn = figure.read_bytes()
    runner.run(manifest.load(path), force=True)
    assert (fakes["alpha"].calls, fakes["beta"].calls) == (2, 2)  # both ran again ...
    assert (fakes["alpha"].drawn, fakes["beta"].drawn) == (1, 1)  # ... and drew nothing
    assert figure.read_bytes() == drawn
    figure.unlink()  # a figure missing: drawn again though the artefact is the same
    runner.run(manifest.load(path), force={"alpha"})
    assert fakes["alpha"].drawn == 2 and figure.is_file()
    data["stages"]["alpha"]["gain"] = 2.0  # another artefact: its figures are drawn
    runner.run(manifest.load(write(data)))
    assert (fakes["alpha"].drawn, fakes["beta"].drawn) == (3, 2)


def test_an_interrupt_while_drawing_leaves_no_artefact_and_the_earlier_one_in_place(chain):
    fakes, data, write = chain
    m = manifest.load(write(data))

    def interrupted(art):
        raise KeyboardInterrupt

    fakes["beta"].figures = interrupted
    with pytest.raises(Interrupted):
        runner.run(m)
    assert artefacts.is_valid(m.artefact_path("a"), "alpha")
    assert not m.artefact_path("b").exists()
    assert not list(m.output_dir.rglob(artefacts.TMP_GLOB))
    assert [s.state for s in staleness.status(m)] == [staleness.UP_TO_DATE, staleness.MISSING]


# ------------------------------------------------------------------------ non-fatal problems
def test_a_stage_s_hydro_warnings_land_in_its_results_in_order_and_others_pass_on(chain):
    fakes, data, write = chain
    m = manifest.load(write(data))
    alpha = fakes["alpha"].run

    def warning_run(params, ctx):
        warnings.warn("the record is short", HydroWarning, stacklevel=1)
        warnings.warn("numpy says so", RuntimeWarning, stacklevel=1)
        warnings.warn("the record is short", HydroWarning, stacklevel=1)  # kept twice
        warnings.warn("a fit fell back", HydroWarning, stacklevel=1)
        return alpha(params, ctx)

    fakes["alpha"].run = warning_run
    with pytest.warns(RuntimeWarning, match="numpy says so"):
        runs = runner.run(m)
    want = ["the record is short", "the record is short", "a fit fell back"]
    assert runs[0].results["warnings"] == want
    assert artefacts.read(m.artefact_path("a"), "alpha").results["warnings"] == want
    assert "warnings" not in artefacts.read(m.artefact_path("b"), "beta").results  # none


def test_the_report_overview_lists_each_stage_s_recorded_warnings():
    ran = SimpleNamespace(ran=True, cli="identify", results={"warnings": ["a fit fell back"]})
    quiet = SimpleNamespace(ran=True, cli="sizing", results={})
    gone = SimpleNamespace(ran=False, cli="tune", results={"warnings": ["old"]})
    rows = overview.stage_warnings([quiet, ran, gone])  # type: ignore[list-item]
    assert rows == [["identify", "a fit fell back"]]


def test_a_kill_while_a_changed_artefact_s_figures_are_drawn_leaves_no_old_artefact(chain):
    """The old artefact goes before the new summary and figures are written: after the kill
    the stage is missing (it reruns whole), even when the manifest goes back to what made
    the old artefact, which would otherwise look up to date beside the new figures."""
    fakes, data, write = chain
    path = write(data)
    runner.run(manifest.load(path))
    data["stages"]["alpha"]["gain"] = 2.0
    m = manifest.load(write(data))

    def interrupted(art):
        raise KeyboardInterrupt

    drawn = fakes["alpha"].figures
    fakes["alpha"].figures = interrupted
    with pytest.raises(Interrupted):
        runner.run(m)
    del data["stages"]["alpha"]["gain"]  # back to the manifest that made the old artefact
    m = manifest.load(write(data))
    assert staleness.status(m)[0].state == staleness.MISSING
    fakes["alpha"].figures = drawn
    assert [r.action for r in runner.run(m)] == ["ran", "skipped"]  # alpha as it was
