"""`hydrocli runs` (key results across output folders) and `run-all --inputs-from`."""

from __future__ import annotations

import csv
import io
import json
import math
import shutil

import pytest

from hydrocli import artefacts, manifest, runner, runs, staleness
from hydrocli.errors import InputError


@pytest.fixture(scope="module")
def two_runs(quick_run, tmp_path_factory):
    """Two nightly-like folders: the quick run, and a copy whose sizing says otherwise."""
    root = tmp_path_factory.mktemp("nightly")
    a, b = root / "2026-12-14", root / "2026-12-15"
    shutil.copytree(quick_run.out, a)
    shutil.copytree(quick_run.out, b)
    return a, b


def test_table_rows_are_runs_and_columns_keys(two_runs, cli):
    a, b = two_runs
    key = "tune.metrics.unit_step.*.step.settling_time_2"
    res = cli("runs", str(a), str(b), "--key", key, "--key", "sizing.bore", "--json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert [r["run"] for r in data["runs"]] == [str(a), str(b)]
    cols = data["keys"]
    assert cols[-1] == "sizing.bore" and len(cols) >= 3  # the glob: one column per controller
    assert all(c.startswith("tune.metrics.unit_step.") for c in cols[:-1])
    art = artefacts.read(a / "tune.h5")
    pid = art.results["metrics"]["unit_step"]["pid"]["step"]["settling_time_2"]
    got = data["runs"][0]["results"]["tune.metrics.unit_step.pid.step.settling_time_2"]
    assert got == pid or (got is None and math.isnan(pid))  # not settled: null in JSON
    assert (
        data["runs"][1]["results"]["sizing.bore"] == artefacts.read(b / "sizing.h5").results["bore"]
    )
    text = cli("runs", str(a), str(b), "-k", "sizing.bore").stdout.splitlines()
    assert text[0].split() == ["run", "sizing.bore", "[m]"] and len(text) == 3
    assert data["units"]["sizing.bore"] == "m"
    assert data["units"]["tune.metrics.unit_step.pid.step.settling_time_2"] == "s"


def test_units_of_declared_keys_step_metrics_and_parameters():
    assert runs.unit_of("sizing.max_load_pressure") == "Pa"
    assert runs.unit_of("tune.metrics.unit_step.pid.step.overshoot") == "%"
    assert runs.unit_of("bench.controllers.pid.step.settling_time_2") == "s"
    assert runs.unit_of("identify.parameters.omega_h") == "rad/s"
    assert runs.unit_of("identify.parameters.xi_h") == ""
    assert runs.unit_of("tune.headline") == "" and runs.unit_of("nostage.x") == ""


def test_nightly_links_and_the_baseline_copy_are_one_run_each(two_runs, cli, tmp_path):
    """``hydrocli runs results/nightly/*``: ``latest`` (a link) and ``baseline`` (a copy that
    names its run) are not extra points of the trend."""
    a, b = two_runs
    root = tmp_path / "nightly"
    root.mkdir()
    for night in (a, b):
        (root / night.name).symlink_to(night)
    shutil.copytree(a, root / "baseline")
    (root / "baseline" / runs.BASELINE_MARKER).write_text(f"{a.resolve()}\n")
    (root / "latest").symlink_to(b.name)
    given = [str(p) for p in sorted(root.iterdir())]  # the shell's glob: baseline, latest too
    res = cli("runs", *given, "-k", "sizing.bore", "--json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert [r["run"] for r in data["runs"]] == [str(root / a.name), str(root / b.name)]
    assert len(data["skipped"]) == 2
    assert "the same run as" in res.stderr and "a copy of" in res.stderr
    alone = cli("runs", str(root / "baseline"), "-k", "sizing.bore", "--json")
    assert len(json.loads(alone.stdout)["runs"]) == 1  # its run not given: it is a run


def test_csv_and_trend_figure(two_runs, cli, tmp_path):
    a, b = two_runs
    trend = tmp_path / "trend.png"
    res = cli("runs", str(a), str(b), "--csv", "--trend", str(trend))
    assert res.exit_code == 0, res.output
    rows = list(csv.reader(io.StringIO(res.stdout)))
    assert rows[0][0] == "run" and [r[0] for r in rows[1:]] == [str(a), str(b)]
    assert "sizing.max_load_pressure [Pa]" in rows[0]
    i = rows[0].index("sizing.max_load_pressure [Pa]")
    assert float(rows[1][i]) == artefacts.read(a / "sizing.h5").results["max_load_pressure"]
    assert trend.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_unknown_key_and_empty_folder_are_one_line_exit_2(two_runs, cli, tmp_path):
    a, _ = two_runs
    res = cli("runs", str(a), "--key", "tune.no_such_key")
    assert res.exit_code == 2 and "no run has such a result" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert cli("runs", str(tmp_path)).exit_code == 2
    with pytest.raises(InputError):
        runs.collect([])


def test_from_until_in_a_new_folder_takes_inputs_from_another(quick_run, cli, tmp_path):
    """README's `run-all m.yaml --from identify --until tune --output NEW` example."""
    new = tmp_path / "new"
    res = cli("run-all", "quick", "--from", "identify", "--until", "tune", "-o", str(new))
    assert res.exit_code == 3
    assert "--inputs-from DIR" in res.stderr and "--from datagen" in res.stderr
    res = cli(
        "run-all",
        "quick",
        "--from",
        "identify",
        "--until",
        "tune",
        "-o",
        str(new),
        "--inputs-from",
        str(quick_run.out),
        "--quiet",
    )
    assert res.exit_code == 0, res.output
    m = manifest.load("quick").with_output(new)
    states = {s.stage: s.state for s in staleness.status(m)}
    assert states["datagen"] == states["identify"] == states["tune"] == staleness.UP_TO_DATE
    assert not (new / "bench.h5").exists()  # --until tune
    # same manifest, inputs and code: the same bytes as the run they came from
    for name in ("datagen.h5", "identify.h5", "tune.h5"):
        assert (new / name).read_bytes() == (quick_run.out / name).read_bytes(), name
    assert (new / "figures" / "datagen").is_dir()


def test_inputs_from_refuses_a_different_artefact_already_there(quick_run, tmp_path):
    new = tmp_path / "new"
    m = manifest.load("quick").with_output(new)
    new.mkdir()
    shutil.copy(quick_run.out / "sizing.h5", new / "datagen.h5")  # an artefact, of another stage
    with pytest.raises(Exception, match="datagen"):
        runner.run(m, start="identify", until="identify", inputs_from=quick_run.out)
