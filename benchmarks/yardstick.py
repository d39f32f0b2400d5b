"""What every benchmark here prints beside its numbers: the machine, the date, and a yardstick
measured in the same run, so that a figure reads as a ratio that holds on another machine.

The yardstick is the CPU time (user + system) of a fresh interpreter importing the numerical
stack the pipeline stands on::

    python -c "import numpy, scipy.signal, h5py, pandas, matplotlib"

CPU time, not wall time: on a shared machine it moves less with the load.
"""

from __future__ import annotations

import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
YARDSTICK = "import numpy, scipy.signal, h5py, pandas, matplotlib"


def children_cpu() -> float:
    """CPU time (user + system) of the finished child processes so far [s]."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def cpu_times(
    cmd: list[str], repeat: int, env: dict | None = None, cwd: Path = ROOT
) -> tuple[list[float], list[float]]:
    """Wall and CPU time of each of ``repeat`` runs of ``cmd`` [s] (it must succeed)."""
    walls, cpus = [], []
    for _ in range(repeat):
        c, t = children_cpu(), time.perf_counter()
        subprocess.run(cmd, env=env, cwd=cwd, check=True, capture_output=True)
        walls.append(time.perf_counter() - t)
        cpus.append(children_cpu() - c)
    return walls, cpus


def run_cpu(
    cmd: list[str], repeat: int, env: dict | None = None, cwd: Path = ROOT
) -> tuple[float, float]:
    """Median wall and median CPU time of ``cmd`` [s] over ``repeat`` runs (it must succeed)."""
    walls, cpus = cpu_times(cmd, repeat, env, cwd)
    return statistics.median(walls), statistics.median(cpus)


def yardstick(repeat: int, env: dict | None = None) -> float:
    """CPU time of the yardstick import [s] (median of ``repeat`` fresh interpreters)."""
    return run_cpu([sys.executable, "-c", YARDSTICK], repeat, env)[1]


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> str:
    """One line: CPU, cores, Python, load average and the date (UTC)."""
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    now = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    return (
        f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"load average {load}, {now}"
    )
