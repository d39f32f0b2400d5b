"""How long the paper run's figures take: built and drawn (every PNG, the zoomable SVGs).

    python benchmarks/figure_speed.py                  # ~1 min on 2 cores
    python benchmarks/figure_speed.py --tree /work/wt/old --repeat 5

Each measurement is a fresh process that reads a forced paper run's artefacts (made first,
in a temporary folder), then builds and draws all its figures as the runner does; with
``--tree PATH`` also with another checkout's code (an older commit's worktree), for a
before/after on the same artefacts.  Trees alternate, so a change of the machine's load hits
them alike; the table gives the median wall and CPU time, and the load average.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

DRAW = r"""
import sys, time
from pathlib import Path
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
            artefacts.figure_bytes(f, fmt, salt=n)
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
    args = ap.parse_args()
    runs = [("this tree", ROOT)]
    if args.tree:
        runs.insert(0, (str(args.tree), args.tree.resolve()))
    loads = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        subprocess.run(
            [sys.executable, "-m", "hydrocli", "run-all", "paper", "--force", "-q", "-o", str(out)],
            env={**os.environ, "PYTHONPATH": str(ROOT)}, cwd=ROOT, check=True,
        )  # fmt: skip
        rows: dict[str, list[tuple[float, float]]] = {name: [] for name, _ in runs}
        for r in range(args.repeat):
            for name, tree in runs if r % 2 == 0 else runs[::-1]:
                rows[name].append(measure(tree, out))
                loads.append(os.getloadavg()[0])
    print("| figures drawn by | wall [s] | CPU [s] |")
    print("|---|---:|---:|")
    for name, values in rows.items():
        wall, cpu = (statistics.median(v[i] for v in values) for i in range(2))
        print(f"| {name} | {wall:.2f} | {cpu:.2f} |")
    print(f"\nload average (1 min) {min(loads):.2f}-{max(loads):.2f}; median of {args.repeat}")


if __name__ == "__main__":
    main()
