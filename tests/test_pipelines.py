"""The shell pipelines, run with bash as cron or CI would run them.

The scripts run on a copy of the quick manifest cut down to the sizing stage (the fastest), so
each hydrocli call costs little more than its start-up; the baseline for the nightly run is
made in-process.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import load_builtin

from hydrocli import artefacts, manifest, runner, runs
from hydrocli.stages.base import Dataset, StageOutput

PIPELINES = Path(__file__).resolve().parents[1] / "pipelines"
SCRIPTS = ("reproduce-paper.sh", "nightly.sh")


def bash(script: str, *args: str, cwd: Path, env: dict | None = None) -> Any:
    full_env = {**os.environ, **(env or {})}
    return subprocess.run(
        ["bash", str(PIPELINES / script), *args],
        cwd=cwd,
        env=full_env,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture
def small(write_manifest) -> Path:
    data = load_builtin("quick")
    data["stages"] = {"sizing": data["stages"]["sizing"]}
    data["artefacts"] = {"sizing": data["artefacts"]["sizing"]}
    return write_manifest(data, name="small.yaml")


def altered_copy(src: Path, dst: Path, key: str, factor: float) -> None:
    """Copy an output folder, scaling one result of its sizing artefact (a fake old baseline)."""
    shutil.copytree(src, dst)
    art = artefacts.read(dst / "sizing.h5")
    ds = {n: Dataset(v, art.units[n], art.descriptions[n]) for n, v in art.data.items()}
    results = {**art.results, key: art.results[key] * factor}
    prov = {
        "params": art.provenance["params"],
        "seed": art.provenance["seed"],
        "inputs": art.provenance["inputs"],
    }
    artefacts.write(dst / "sizing.h5", "sizing", StageOutput(ds, results), prov)


FAKE = r"""#!/usr/bin/env bash
# A stand-in hydrocli: logs its arguments; FAKE_RC_<command> sets its exit code.
cmd="$1"; shift
echo "$cmd $*" >>"$FAKE_CALLS"
case "$cmd" in
    validate) echo '{"stages": ["sizing", "pressure-sweep"]}' ;;
    run-all) echo '{"stages": [{"stage": "sizing", "action": "ran", "reason": "r", "seconds": 0}]}'
             out="$(sed -n 's/.*--output \([^ ]*\).*/\1/p' <<<"$*")"; touch "$out/sizing.h5" ;;
    compare) echo '{"ok": true, "artefacts": ["sizing.h5"], "compared_keys": 1, "ignored_keys": 0,
             "differences": [], "only_in_b": []}' ;;
    report) [[ -n "${FAKE_NO_REPORT:-}" ]] && { echo "No such command 'report'." >&2; exit 2; } ;;
esac
var="FAKE_RC_${cmd//-/_}"
exit "${!var:-0}"
"""


@pytest.fixture
def fake(tmp_path):
    """Run a script against the stand-in hydrocli; returns (result, list of calls)."""
    exe = tmp_path / "fake-hydrocli"
    exe.write_text(FAKE)
    exe.chmod(0o755)
    calls = tmp_path / "calls.txt"

    def run(script: str, *args: str, **rcs: str):
        calls.write_text("")
        env = {"HYDROCLI": str(exe), "FAKE_CALLS": str(calls), **rcs}
        res = bash(script, *args, cwd=tmp_path, env=env)
        return res, [c.split()[0] for c in calls.read_text().splitlines()]

    return run


def test_reproduce_logic(fake):
    res, calls = fake("reproduce-paper.sh", "m.yaml", "-o", "out")
    assert res.returncode == 0 and calls == ["validate", "sizing", "pressure-sweep", "report"]
    res, calls = fake("reproduce-paper.sh", "m.yaml", FAKE_RC_pressure_sweep="1")
    assert res.returncode == 1 and calls == ["validate", "sizing", "pressure-sweep"]
    res, calls = fake("reproduce-paper.sh", FAKE_RC_validate="2")
    assert res.returncode == 2 and calls == ["validate"]
    res, _ = fake("reproduce-paper.sh", FAKE_NO_REPORT="1")
    assert res.returncode == 0 and "skipping the report" in res.stdout
    res, _ = fake("reproduce-paper.sh", FAKE_RC_report="3")
    assert res.returncode == 3


def test_nightly_logic(fake, tmp_path):
    root = tmp_path / "nightly"
    # first night: no baseline yet, the run becomes it; a dated folder and a 'latest' link
    res, calls = fake("nightly.sh", "-r", str(root), "--force")
    assert res.returncode == 0 and calls == ["run-all", "status", "runs"]  # runs: the trend
    dated = sorted(p.name for p in root.iterdir())
    assert dated[0].startswith("20") and set(dated[1:]) == {"baseline", "latest"}
    assert (root / "baseline" / "sizing.h5").exists()
    assert "--force" in (tmp_path / "calls.txt").read_text()
    # later nights compare; each failure keeps its exit code
    res, calls = fake("nightly.sh", "-r", str(root))
    assert res.returncode == 0 and calls == ["run-all", "status", "runs", "compare"]
    res, calls = fake("nightly.sh", "-r", str(root), "--datasets", "--report")
    assert res.returncode == 0 and calls == ["run-all", "status", "report", "runs", "compare"]
    assert "--datasets" in (tmp_path / "calls.txt").read_text()
    # a failing trend is logged, never fatal
    res, calls = fake("nightly.sh", "-r", str(root), FAKE_RC_runs="2")
    assert res.returncode == 0 and "trend not drawn" in res.stdout and "compare" in calls
    assert fake("nightly.sh", "-r", str(root), "--report", FAKE_RC_report="3")[0].returncode == 3
    assert fake("nightly.sh", "-r", str(root), FAKE_RC_compare="1")[0].returncode == 1
    assert fake("nightly.sh", "-r", str(root), FAKE_RC_compare="3")[0].returncode == 3
    res, calls = fake("nightly.sh", "-r", str(root), FAKE_RC_status="1")
    assert res.returncode == 1 and "not up to date" in res.stdout and "compare" not in calls
    res, calls = fake("nightly.sh", "-r", str(root), FAKE_RC_run_all="4")
    assert res.returncode == 4 and calls == ["run-all"]
    # accepting a deliberate change: logged, baseline replaced, exit 0
    (root / "baseline" / "marker").write_text("old")
    res, _ = fake("nightly.sh", "-r", str(root), "--update-baseline", FAKE_RC_compare="1")
    assert res.returncode == 0 and "accepted" in res.stdout
    assert not (root / "baseline" / "marker").exists()
    # a missing tolerance file is a bad input
    assert fake("nightly.sh", "-r", str(root), "-t", "nope.yaml")[0].returncode == 2


def test_a_failing_night_is_latest(fake, tmp_path):
    """The cron line mails 'see ROOT/latest/nightly.log': on a night whose run fails, latest
    must already be that night's folder, not the previous night's."""
    root = tmp_path / "nightly"
    (root / "2020-01-01").mkdir(parents=True)
    (root / "latest").symlink_to("2020-01-01")
    res, calls = fake("nightly.sh", "-r", str(root), "-q", FAKE_RC_run_all="4")
    assert res.returncode == 4 and calls == ["run-all"]
    latest = (root / "latest").resolve()
    assert latest.name != "2020-01-01" and latest.parent == root.resolve()
    assert "FAILED: run-all exited with 4" in (latest / "nightly.log").read_text()


def test_the_baseline_names_the_run_it_copies(fake, tmp_path):
    """``hydrocli runs ROOT/*`` shows the baseline once (runs.BASELINE_MARKER)."""
    root = tmp_path / "nightly"
    res, _ = fake("nightly.sh", "-r", str(root))
    assert res.returncode == 0, res.stdout + res.stderr
    marker = root / "baseline" / runs.BASELINE_MARKER
    assert Path(marker.read_text().strip()) == (root / "latest").resolve()


def test_ci_saves_the_baseline_only_when_it_is_new():
    """The first night (no baseline restored) or an accepted update: not every good night."""
    ci = yaml.safe_load((PIPELINES / "ci-workflow.example.yml").read_text())
    steps = ci["jobs"]["nightly"]["steps"]
    restore = next(s for s in steps if "cache/restore" in s.get("uses", ""))
    save = next(s for s in steps if "cache/save" in s.get("uses", ""))
    cond = save["if"]
    assert f"steps.{restore['id']}.outputs.cache-matched-key == ''" in cond
    assert "inputs.update_baseline" in cond and "success()" in cond
    assert cond != "success()"


@pytest.mark.parametrize("script", SCRIPTS)
def test_scripts_parse_and_help(script, tmp_path):
    assert subprocess.run(["bash", "-n", str(PIPELINES / script)]).returncode == 0
    text = (PIPELINES / script).read_text()
    assert text.startswith("#!/usr/bin/env bash") and "set -euo pipefail" in text
    assert os.access(PIPELINES / script, os.X_OK)
    res = bash(script, "--help", cwd=tmp_path)
    assert res.returncode == 0 and "Usage:" in res.stdout and "Exit codes" in res.stdout
    assert bash(script, "--bogus", cwd=tmp_path).returncode == 2


def test_examples_parse():
    ci = yaml.safe_load((PIPELINES / "ci-workflow.example.yml").read_text())
    assert {"test", "reproduce", "nightly"} <= set(ci["jobs"])
    steps = json.dumps(ci["jobs"])
    assert "pipelines/nightly.sh" in steps and "pipelines/reproduce-paper.sh" in steps
    tol = yaml.safe_load((PIPELINES / "tolerances.example.yaml").read_text())
    from hydrocli.compare import load_tolerances

    assert load_tolerances(PIPELINES / "tolerances.example.yaml").ignored("sizing.paper.x")
    assert tol["default"]["rtol"] > 0
    cron = [
        ln
        for ln in (PIPELINES / "crontab.example").read_text().splitlines()
        if ln.strip() and not ln.startswith("#") and "=" not in ln.split()[0]
    ]
    assert cron and all(len(ln.split()) > 5 for ln in cron)
    assert any("pipelines/nightly.sh" in ln for ln in cron)


@pytest.mark.slow  # long end-to-end run: CI runs it (python -m pytest), -m 'not slow' skips
def test_reproduce_runs_each_stage_then_the_report(small, tmp_path):
    res = bash("reproduce-paper.sh", str(small), "--output", str(tmp_path / "out"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "== sizing" in res.stdout and "done (1 stage(s))" in res.stdout
    assert artefacts.is_valid(tmp_path / "out" / "sizing.h5", "sizing")
    assert "== report" in res.stdout


@pytest.mark.slow  # long end-to-end run: CI runs it (python -m pytest), -m 'not slow' skips
def test_nightly_passes_unchanged_and_catches_a_regression(small, tmp_path):
    baseline = tmp_path / "baseline"
    runner.run(manifest.load(small).with_output(baseline))
    out, log = tmp_path / "night", tmp_path / "logs" / "nightly.log"
    args = ("-m", str(small), "-o", str(out), "-l", str(log))

    # an unchanged rerun passes
    res = bash("nightly.sh", *args, "-b", str(baseline), cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "OK: no regression" in log.read_text()
    report = json.loads((out / "compare.json").read_text())
    assert report["ok"] and report["compared_keys"] > 10
    assert json.loads((out / "run-all.json").read_text())["stages"][0]["action"] == "ran"

    # a baseline whose omega_h was 1 % lower: the same run is now a regression (exit 1)
    altered_copy(baseline, tmp_path / "old-baseline", "omega_h", 0.99)
    res = bash("nightly.sh", *args, "-b", str(tmp_path / "old-baseline"), "-q", cwd=tmp_path)
    assert res.returncode == 1
    assert res.stdout == ""  # --quiet: the log only
    text = log.read_text()
    assert "REGRESSION" in text and "sizing.omega_h" in text
    assert "up to date" in json.dumps(json.loads((out / "run-all.json").read_text()))
    report = json.loads((out / "compare.json").read_text())
    assert [d["key"] for d in report["differences"]] == ["sizing.omega_h"]
