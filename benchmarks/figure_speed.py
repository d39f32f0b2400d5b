"""How long the paper run's figures take: built and drawn (every PNG, the zoomable SVGs).

    python benchmarks/figure_speed.py                  # ~1 min on 2 cores
    python benchmarks/figure_speed.py --tree /work/wt/old --repeat 5
    python benchmarks/figure_speed.py --smoke         # the quick run's figures, once

Each measurement is a fresh process that reads a forced paper run's artefacts (made first,
in a temporary folder), then builds and draws all its figures as the runner does; with
``--tree PATH`` also with another checkout's code (an older commit's worktree), for a
before/after on the same artefacts.  Trees alternate, so a change of the machine's load hits
them alike; the table gives the median wall and CPU time, the CPU time as a ratio to the
yardstick measured in the same run (:mod:`yardstick`), the machine and the date.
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
import sys, time
from pathlib import Path
from hydrocli.artefacts import figures as figure_files
from hydrocli import artefacts
from hydrocli.stages.plotting import ZOOMABLE
from hydrocli.stages.registry import STAGES
out = Path(sys.argv[1])
arts = {st: artefacts.read(out / f"{st}.h5", st) for st in STAGES}
import matplotlib.figure  # noqa: F401 - loaded before the clock starts, as in a run
c, t = time.process_time(), time.perf_counter()
for st, art in arts.items():
    figs = STAGES[st].figures(art)
    for n, f in figs.items():
        for fmt in ("png",) + (("svg",) if n in ZOOMABLE.get(st, ()) else ()):
            figure_files.figure_bytes(f, fmt, salt=n)
print(time.perf_counter() - t, time.process_time() - c)
"""


def measure(tree: Path, out: Path) -> tuple[float, float]:
    """(wall, CPU) [s] of drawing every figure once, in a fresh process with ``tree``'s code."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    res = subprocess.run(
        [sys.executable, "-c", DRAW, str(out)],
        env=env, cwd=tree, check=True, capture_output=True, text=True,
    )  # fmt: skip
    wall, cpu = (float(v) for v in res.stdout.split())
    return wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--tree", type=Path, help="another checkout, measured 'alone' too")
    ap.add_argument("--manifest", default="paper", help="whose run's figures")
    ap.add_argument("--smoke", action="store_true", help="the quick run's figures, once")
    args = ap.parse_args()
    if args.smoke:
        args.manifest, args.repeat = "quick", 1
    runs = [("this tree", ROOT)]
    if args.tree:
        runs.insert(0, (str(args.tree), args.tree.resolve()))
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
        rows: dict[str, list[tuple[float, float]]] = {name: [] for name, _ in runs}
        for r in range(args.repeat):
            for name, tree in runs if r % 2 == 0 else runs[::-1]:
                rows[name].append(measure(tree, out))
                loads.append(os.getloadavg()[0])
        stick = yardstick(args.repeat, {**os.environ, "PYTHONPATH": str(ROOT)})
    print(f"machine: {machine()}; {args.manifest} run's figures, median of {args.repeat}")
    print(f'yardstick: `python -c "{YARDSTICK}"` = {stick:.2f} s CPU\n')
    print("| figures drawn by | wall [s] | CPU [s] | CPU / yardstick |")
    print("|---|---:|---:|---:|")
    for name, values in rows.items():
        wall, cpu = (statistics.median(v[i] for v in values) for i in range(2))
        print(f"| {name} | {wall:.2f} | {cpu:.2f} | {cpu / stick:.1f} |")
    print(f"\nload average (1 min) {min(loads):.2f}-{max(loads):.2f}")


if __name__ == "__main__":
    main()
