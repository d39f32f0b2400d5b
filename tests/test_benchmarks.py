"""Every script in benchmarks/ still runs: each with its smallest option (``--smoke``), to the
end, printing the machine and the yardstick its figures are ratios to.  No timing is
asserted (speed lives in the scripts' output, not in a test)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(p.name for p in (ROOT / "benchmarks").glob("*.py") if p.name != "yardstick.py")


def test_every_script_has_a_smoke_option():
    for name in SCRIPTS:
        assert '"--smoke"' in (ROOT / "benchmarks" / name).read_text(), name


@pytest.mark.slow  # each one runs the pipeline or its kernels: 20 s to a few minutes
@pytest.mark.parametrize("name", SCRIPTS)
def test_a_benchmark_runs_to_the_end(name, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    res = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / name), "--smoke"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=1800,  # a hang guard only
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert "Traceback" not in res.stderr
    assert "machine: " in res.stdout and "yardstick: " in res.stdout, res.stdout[-2000:]
