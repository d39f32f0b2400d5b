"""The runner: skipping up-to-date stages, reruns on change, status, lock, run records."""

from __future__ import annotations

import json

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
    data = load_builtin()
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
    data = load_builtin()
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
    assert res.exit_code == 1 and "not a stage of this manifest" in res.stderr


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
