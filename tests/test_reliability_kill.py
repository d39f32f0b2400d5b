"""Kills: a SIGKILL between a stage's figures/summary and its artefact leaves the stage to
rerun whole; SIGKILLs of run-all at random moments always resume to the same bytes."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from hydrocli import artefacts, manifest, runner, staleness

DIE_AFTER_SUMMARY = r"""
import os, signal, sys
from pathlib import Path
from hydrocli import artefacts, manifest, runner, staleness
real = artefacts.write_text
def write_then_die(path, text):
    real(path, text)
    if Path(path).suffix == ".md":  # the summary is written: die before anything else
        os.kill(os.getpid(), signal.SIGKILL)
artefacts.write_text = write_then_die
runner.run(manifest.load(sys.argv[1]))
"""


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(Path(artefacts.__file__).resolve().parents[2])}


def test_kill_after_the_summary_leaves_the_stage_to_rerun(write_manifest):
    path = write_manifest()
    proc = subprocess.run([sys.executable, "-c", DIE_AFTER_SUMMARY, str(path)], env=_env())
    assert proc.returncode == -signal.SIGKILL
    m = manifest.load(path)
    assert (m.output_dir / "sizing.md").exists()
    assert staleness.status(m)[0].state != staleness.UP_TO_DATE  # never up to date without figures
    runner.run(m)
    assert staleness.status(m)[0].state == staleness.UP_TO_DATE
    assert (runner.figure_dir(m, "sizing") / "checks.png").exists()


def _tree(folder: Path) -> dict[str, bytes]:
    """Every artefact, figure and summary (not run records, reports or recordings)."""
    keep = (".h5", ".png", ".md")
    skip = {"report.md", runner.RUN_RECORD}
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
        and p.suffix in keep
        and p.name not in skip
        and not p.name.endswith(".recording.h5")
    }


def _run_all(manifest_path: Path, out: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "hydrocli", "run-all", str(manifest_path), "-q", "-o", str(out)]
    return subprocess.Popen(cmd, env=_env(), stderr=subprocess.DEVNULL)


@pytest.mark.slow
def test_sigkill_anywhere_then_rerun_reproduces_the_uninterrupted_bytes(tmp_path, quick_run):
    """The uninterrupted bytes are the session's quick run (byte-reproducible: the same
    artefacts, figures and summaries as any other run of the quick manifest); each kill
    lands at a random moment within as long as that run took (at least 1 s)."""
    expected = _tree(quick_run.out)
    assert any(k.endswith(".png") for k in expected) and "sizing.h5" in expected
    rng = random.Random(17)
    out = tmp_path / "killed"
    for _ in range(4):
        proc = _run_all(manifest.builtin_path("quick"), out)
        try:  # a run that ends before its moment comes is not killed (nothing left to hit)
            proc.wait(timeout=rng.uniform(0.5, max(1.0, quick_run.seconds)))
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
    assert _run_all(manifest.builtin_path("quick"), out).wait() == 0
    assert _tree(out) == expected
    assert not list(out.rglob(artefacts.TMP_GLOB))
