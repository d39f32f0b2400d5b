"""CLI start-up: CPU time of ``--help``, ``validate`` and ``status`` as ratios to a yardstick.

    python benchmarks/startup.py              # ~1 min: a quick run, then 5 of each
    python benchmarks/startup.py --smoke      # one of each: does it still work?

Each command runs as the installed one does (a fresh ``python -m hydrocli``, bytecode
cached), ``status`` on the quick manifest after a quick run into a folder of this run's own.
Printed: a Markdown table of each command's least and median CPU time (user + system; on a
shared machine the least is the one the load disturbed least), the median's ratio to the
yardstick measured in the same run (:mod:`yardstick`: importing numpy, scipy.signal, h5py,
pandas and matplotlib), the target, and the machine and date.  Targets are what a person
notices: ``--help`` <= 0.3 s, ``validate`` <= 0.6 s, ``status`` <= 0.8 s of CPU.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from yardstick import ROOT, YARDSTICK, cpu_times, machine, run_cpu, yardstick

#: (label, arguments after ``hydrocli``, target CPU [s])
COMMANDS = (
    ("`hydrocli --help`", ["--help"], 0.3),
    ("`hydrocli validate quick`", ["validate", "quick"], 0.6),
    ("`hydrocli validate paper`", ["validate", "paper"], 0.6),
    ("`hydrocli status quick` (after a quick run)", ["status", "quick", "-o", "{out}"], 0.8),
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs of each (median)")
    ap.add_argument("--smoke", action="store_true", help="one run of each")
    args = ap.parse_args(argv)
    repeat = 1 if args.smoke else args.repeat
    with tempfile.TemporaryDirectory(prefix="startup-") as tmp:
        env = {
            **{k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"},
            "PYTHONPATH": str(ROOT),
            "PYTHONPYCACHEPREFIX": str(Path(tmp) / "pycache"),
        }
        out = Path(tmp) / "quick"
        hydro = [sys.executable, "-m", "hydrocli"]
        subprocess.run(
            [*hydro, "run-all", "quick", "-q", "-o", str(out)], env=env, cwd=ROOT, check=True
        )
        base = [sys.executable, "-c", "pass"]
        run_cpu(base, 1, env)  # the bytecode cache filled, the files in the OS's cache
        rows = []
        for label, cmd, target in COMMANDS:
            full = [*hydro, *(a.format(out=out) for a in cmd)]
            run_cpu(full, 1, env)  # warm: bytecode written
            cpus = cpu_times(full, repeat, env)[1]
            rows.append((label, min(cpus), statistics.median(cpus), target))
        stick = yardstick(repeat, env)
        bare = run_cpu(base, repeat, env)[1]
    print(f"machine: {machine()}; median of {repeat}")
    print(f'yardstick: `python -c "{YARDSTICK}"` = {stick:.2f} s CPU\n')
    print("| command | least CPU [s] | median CPU [s] | median / yardstick | target CPU [s] |")
    print("|---|---:|---:|---:|---:|")
    print(f"| `python -c pass` (the interpreter alone) | | {bare:.2f} | {bare / stick:.2f} | |")
    for label, least, cpu, target in rows:
        mark = "" if cpu <= target else " (over)"
        print(f"| {label} | {least:.2f} | {cpu:.2f} | {cpu / stick:.2f} | {target:.1f}{mark} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
