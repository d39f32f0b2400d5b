"""The runner: skipping up-to-date stages, reruns on change, status, lock, run records."""

from __future__ import annotations

import json

import pytest

from hydrocli import artefacts, manifest, runner
from hydrocli.artefacts import OutputLock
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
    assert runner.status(m)[0].state == runner.INVALID
    cli("run-all", str(path), "-q")
    assert artefacts.is_valid(art, "sizing")


def test_show_prints_datasets_and_results(cli, write_manifest):
    path = write_manifest()
    cli("run-all", str(path), "-q")
    art = manifest.load(path).artefact_path("sizing")
    res = cli("show", str(art))
    assert res.exit_code == 0 and "quantities/annulus_area" in res.stdout and "m^2" in res.stdout
    assert cli("show", str(path)).exit_code == 3


# --------------------------------------------------------------------------- a two-stage chain
class _Fake:
    """A tiny stage module: ``alpha`` writes a number, ``beta`` doubles what alpha wrote."""

    def __init__(self, name, requires=()):
        import numpy as np
        from pydantic import Field

        from hydrocli.manifest import StageConfig
        from hydrocli.stages.base import Dataset, StageOutput

        class Params(StageConfig):
            gain: float = Field(1.0, gt=0)

        Params.__name__ = f"{name.title()}Params"
        self.Params, self.REQUIRES, self.calls = Params, requires, 0
        self._np, self._Dataset, self._Out = np, Dataset, StageOutput
        self.__doc__ = f"fake stage {name}"

    def run(self, params, ctx):
        self.calls += 1
        base = ctx.inputs["alpha"]["x"] if "alpha" in ctx.inputs else 1.0
        return self._Out({"x": self._Dataset(self._np.float64(base * params.gain), "", "")})


@pytest.fixture
def chain(monkeypatch, write_manifest):
    from hydrocli import stages
    from hydrocli.stages import params, registry
    from hydrocli.stages.base import Stage

    fakes = {"alpha": _Fake("alpha"), "beta": _Fake("beta", ("alpha",))}
    monkeypatch.setattr(params, "NAMES", (*stages.NAMES, "alpha", "beta"))
    for name, fake in fakes.items():
        monkeypatch.setitem(params._PARAMS, name, fake)
        declared = Stage(  # late-bound: a test replaces a fake's run or figures
            name,
            fake.Params,
            fake.REQUIRES,
            lambda params, ctx, f=fake: f.run(params, ctx),
            lambda art, f=fake: f.figures(art) if hasattr(f, "figures") else {},
            lambda art, f=fake: f.summary_markdown(art) if hasattr(f, "summary_markdown") else "",
            {},
        )
        monkeypatch.setitem(registry.STAGES, name, declared)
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
    states = [s.state for s in runner.status(manifest.load(path))]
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
    from pathlib import Path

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
    from hydrocli.errors import Interrupted

    with pytest.raises(Interrupted):
        runner.run(m)
    assert not m.artefact_path("a").exists()
    assert runner.status(m)[0].state == runner.MISSING


def test_each_stage_state_is_checked_once_per_run(quick_run, tmp_path, monkeypatch):
    """A run checks a stage's state when its turn comes, once: rerunning the first stage does
    not make it re-read and re-verify every artefact before each later stage."""
    import shutil

    out = tmp_path / "out"
    shutil.copytree(quick_run.out, out)
    m = manifest.load("quick").with_output(out)
    checked: list[str] = []
    check = runner._stage_status

    def counting(manifest, stage, *args, **kwargs):
        checked.append(stage)
        return check(manifest, stage, *args, **kwargs)

    monkeypatch.setattr(runner, "_stage_status", counting)
    runs = runner.run(m, force={"sizing"})
    assert [r.action for r in runs] == ["ran"] + ["skipped"] * (len(m.stages) - 1)
    assert checked == list(m.stages)  # once each, in order


# ------------------------------------------- figures drawn by the helper while the next stage runs
class _Job:
    """A stage job of the figure helper, finished by the test (``finish``)."""

    def __init__(self, jobs: list) -> None:
        import threading

        self.done, self.files = threading.Event(), None
        jobs.append(self)

    def finish(self, files: dict | None) -> None:
        self.files = files
        self.done.set()

    def take_back(self) -> bool:
        return False  # the helper has it

    def result(self):
        self.done.wait(timeout=60)  # hang guard only: every test finishes its jobs
        return self.files


@pytest.fixture
def helper_jobs(chain, monkeypatch):
    """alpha's figures go to a (fake) helper job; beta gets a stage function of its own."""
    from hydrocli import figure_helper

    fakes, data, write = chain
    fakes["alpha"].figures = lambda art: {}
    jobs: list[_Job] = []
    monkeypatch.setattr(runner, "_helper_can_make", lambda stage, mod: stage == "alpha")
    monkeypatch.setattr(figure_helper, "submit", lambda *args: _Job(jobs))
    return fakes, manifest.load(write(data)), jobs


def test_the_next_stage_runs_while_the_figures_are_drawn_and_the_artefact_waits_for_them(
    helper_jobs,
):
    fakes, m, jobs = helper_jobs
    seen = {}
    beta = fakes["beta"].run

    def beta_run(params, ctx):
        seen["alpha in place"] = m.artefact_path("a").exists()
        jobs[0].finish({"f": {"png": b"drawn by the helper"}})
        return beta(params, ctx)

    fakes["beta"].run = beta_run
    runs = runner.run(m)
    assert [r.action for r in runs] == ["ran", "ran"]
    assert seen == {"alpha in place": False}  # beta read alpha's artefact from its temporary file
    assert (runner.figure_dir(m, "alpha") / "f.png").read_bytes() == b"drawn by the helper"
    assert artefacts.read(m.artefact_path("b"), "beta")["x"] == 1.0
    # beta recorded the digest of the file alpha's artefact became: both are up to date
    assert [s.state for s in runner.status(m)] == [runner.UP_TO_DATE] * 2
    assert not list(m.output_dir.rglob(artefacts.TMP_GLOB))


def test_figures_the_helper_did_not_draw_are_drawn_here(helper_jobs):
    from matplotlib.figure import Figure

    fakes, m, jobs = helper_jobs
    fakes["alpha"].figures = lambda art: {"f": Figure(figsize=(2, 1))}
    beta = fakes["beta"].run

    def beta_run(params, ctx):
        jobs[0].finish(None)  # the helper failed
        return beta(params, ctx)

    fakes["beta"].run = beta_run
    runner.run(m)
    assert (runner.figure_dir(m, "alpha") / "f.png").read_bytes()[:4] == b"\x89PNG"
    assert [s.state for s in runner.status(m)] == [runner.UP_TO_DATE] * 2


def test_an_interrupt_while_the_helper_draws_leaves_no_artefact_without_its_figures(helper_jobs):
    from hydrocli.errors import Interrupted

    fakes, m, jobs = helper_jobs

    def beta_run(params, ctx):
        raise KeyboardInterrupt

    fakes["beta"].run = beta_run
    with pytest.raises(Interrupted):
        runner.run(m)
    assert not m.artefact_path("a").exists() and not m.artefact_path("b").exists()
    assert not list(m.output_dir.rglob(artefacts.TMP_GLOB))
    outcomes = {
        r["stage"]: r["outcome"]
        for r in artefacts.read_json(m.output_dir / runner.RUN_RECORD)["runs"]
    }
    assert outcomes == {"alpha": "interrupted", "beta": "interrupted"}
    jobs[0].finish(None)


def test_a_later_stage_failing_leaves_the_earlier_artefact_with_its_figures(helper_jobs):
    from hydrocli.errors import StageError

    fakes, m, jobs = helper_jobs

    def beta_run(params, ctx):
        jobs[0].finish({"f": {"png": b"drawn"}})
        raise StageError("beta: went unstable")

    fakes["beta"].run = beta_run
    with pytest.raises(StageError):
        runner.run(m)
    assert artefacts.is_valid(m.artefact_path("a"), "alpha")
    assert (runner.figure_dir(m, "alpha") / "f.png").read_bytes() == b"drawn"
    assert not m.artefact_path("b").exists()
    assert runner.status(m)[0].state == runner.UP_TO_DATE


def test_while_the_helper_has_a_stage_waiting_the_next_stage_draws_its_own(
    helper_jobs, monkeypatch
):
    from matplotlib.figure import Figure

    from hydrocli import figure_helper

    fakes, m, jobs = helper_jobs
    fakes["beta"].figures = lambda art: {"g": Figure(figsize=(2, 1))}
    monkeypatch.setattr(runner, "_helper_can_make", lambda stage, mod: True)
    monkeypatch.setattr(figure_helper, "backlog", lambda: sum(not j.done.is_set() for j in jobs))

    def result(job=None):  # the helper finishes alpha's when it is waited for
        jobs[0].finish({"f": {"png": b"drawn by the helper"}})
        return jobs[0].files

    monkeypatch.setattr(_Job, "result", lambda self: result())
    runner.run(m)
    assert len(jobs) == 1  # alpha's went to the helper; beta's were drawn here meanwhile
    assert (runner.figure_dir(m, "alpha") / "f.png").read_bytes() == b"drawn by the helper"
    assert (runner.figure_dir(m, "beta") / "g.png").read_bytes()[:4] == b"\x89PNG"
    assert [s.state for s in runner.status(m)] == [runner.UP_TO_DATE] * 2
