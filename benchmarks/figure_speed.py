"""How long the paper run's figures take: built and drawn (every PNG, the zoomable SVGs).

    python benchmarks/figure_speed.py                  # ~1-2 min on 2 cores
    python benchmarks/figure_speed.py --tree /work/wt/old --repeat 5
    python benchmarks/figure_speed.py --smoke         # the quick run's figures, once

Each measurement is a fresh process that reads a forced paper run's artefacts (made first,
in a temporary folder), then builds and draws all its figures as the runner does:

* ``alone``: in that process only (``figure_helper.ENABLED = False``);
* ``helper``: with :mod:`hydrocli.figure_helper`'s helper process, started and ready first
  (the runner starts it while a stage computes), whatever the load average;
* ``--tree PATH``: also ``alone`` with another checkout's code (an older commit's worktree),
  for a before/after on the same artefacts.

Modes alternate, so a change of the machine's load hits them alike; the table gives the
median wall time and this process's CPU time (the helper's own CPU beside it), as a ratio to
the yardstick measured in the same run (:mod:`yardstick`), with the machine and the date.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from yardstick import ROOT, YARDSTICK, machine, yardstick

DRAW = r"""
import os, sys, time
from pathlib import Path
from hydrocli import artefacts, stages
from hydrocli.stages.plotting import ZOOMABLE
try:
    from hydrocli.stages.registry import STAGES
    module = STAGES.__getitem__
except ImportError:  # an older checkout (--tree)
    module = stages.module
out, mode = Path(sys.argv[1]), sys.argv[2]
names = ("sizing", "pressure_sweep", "orthogonal", "datagen", "identify", "tune", "bench")
arts = {st: (module(st), artefacts.read(out / f"{st}.h5", st)) for st in names}
import matplotlib.figure  # noqa: F401 - loaded before the clock starts, as in a run
helper = None
if mode == "helper":
    from hydrocli import figure_helper
    figure_helper.idle_core = lambda: True
    figure_helper.start()
    helper = figure_helper._HELPERS[0]
    while not helper.ready():
        time.sleep(0.01)
def helper_cpu():
    if helper is None:
        return 0.0
    f = open(f"/proc/{helper.proc.pid}/stat").read().split()
    return (int(f[13]) + int(f[14])) / os.sysconf("SC_CLK_TCK")
h, c, t = helper_cpu(), time.process_time(), time.perf_counter()
for st, (mod, art) in arts.items():
    figs = mod.figures(art)
    wanted = {n: ("png",) + (("svg",) if n in ZOOMABLE.get(st, ()) else ()) for n in figs}
    if mode == "helper":
        figure_helper.render(figs, wanted)
    else:  # the plain loop (works on older code too)
        for n, f in figs.items():
            for fmt in wanted[n]:
                artefacts.figure_bytes(f, fmt, salt=n)
print(time.perf_counter() - t, time.process_time() - c, helper_cpu() - h)
"""


def measure(tree: Path, out: Path, mode: str) -> tuple[float, float, float]:
    """(wall, main CPU, helper CPU) [s] of drawing every figure once, in a fresh process."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    res = subprocess.run(
        [sys.executable, "-c", DRAW, str(out), mode],
        env=env, cwd=tree, check=True, capture_output=True, text=True,
    )  # fmt: skip
    wall, cpu, helper = (float(v) for v in res.stdout.split())
    return wall, cpu, helper


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--tree", type=Path, help="another checkout, measured 'alone' too")
    ap.add_argument("--manifest", default="paper", help="whose run's figures")
    ap.add_argument("--smoke", action="store_true", help="the quick run's figures, once")
    args = ap.parse_args()
    if args.smoke:
        args.manifest, args.repeat = "quick", 1
    runs = [("alone", ROOT, "alone"), ("helper", ROOT, "helper")]
    if args.tree:
        runs.insert(0, (f"alone, {args.tree}", args.tree.resolve(), "alone"))
    loads = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        run = [sys.executable, "-m", "hydrocli", "run-all", args.manifest, "--force", "-q"]
        subprocess.run(
            [*run, "-o", str(out)],
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            cwd=ROOT,
            check=True,
        )
        rows: dict[str, list[tuple[float, float, float]]] = {name: [] for name, _, _ in runs}
        for r in range(args.repeat):
            for name, tree, mode in runs if r % 2 == 0 else runs[::-1]:
                rows[name].append(measure(tree, out, mode))
                loads.append(os.getloadavg()[0])
        stick = yardstick(args.repeat, {**os.environ, "PYTHONPATH": str(ROOT)})
    print(f"machine: {machine()}; {args.manifest} run's figures, median of {args.repeat}")
    print(f'yardstick: `python -c "{YARDSTICK}"` = {stick:.2f} s CPU\n')
    print("| figures drawn | wall [s] | this process CPU [s] | / yardstick | helper CPU [s] |")
    print("|---|---:|---:|---:|---:|")
    for name, values in rows.items():
        wall, cpu, helper = (statistics.median(v[i] for v in values) for i in range(3))
        print(f"| {name} | {wall:.2f} | {cpu:.2f} | {cpu / stick:.1f} | {helper:.2f} |")
    print(f"\nload average (1 min) {min(loads):.2f}-{max(loads):.2f}")


if __name__ == "__main__":
    main()
