"""How the pressure sweep's cost grows with the grid, on each executor.

Each scenario is one cell of the sweep: a step force command at one relief-valve setting,
simulated in closed loop on the nonlinear plant (numba RK4, the manifest's PID) and reduced to
the sweep's error measure inside the batch, so only a few numbers per scenario travel back.

    python benchmarks/scaling.py                 # the README table (~2-3 min on 2 cores)
    python benchmarks/scaling.py --sizes 10 100 --executors serial-1 processes

Executors compared (2 workers where it applies, each pinned to 1 numba thread):

* ``serial-1``   this process, numba pinned to 1 thread -- the single-core baseline;
* ``serial``     this process, numba ``prange`` over all cores (the default executor);
* ``processes``  ProcessPoolExecutor, forkserver, one worker per core;
* ``dask``       a ``distributed.LocalCluster`` (2 worker processes x 1 thread) over TCP.

Wall times exclude starting the engine (reported separately), include everything else:
batching, pickling, scheduling, simulating, gathering.  The best of ``--repeat`` runs is kept.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hydrocli import executors  # noqa: E402
from hydrocli.manifest import Bench, Controller  # noqa: E402
from hydrocli.plant import nonlinear  # noqa: E402
from hydrocli.plant.params import from_bench  # noqa: E402

#: Batch size the executors use unless told otherwise: enough scenarios to amortise the
#: per-batch overhead, few enough that a batch's recorded signals (9 x 8 B per sample per
#: scenario) stay in the tens of MB.
BATCH = 256


def sweep_batch(params, controller, n_samples: int, batch: np.ndarray) -> np.ndarray:
    """IAE [N s] and final error [N] of force steps; one ``(p_relief, force)`` per row."""
    ref = np.repeat(batch[:, 1:2], n_samples, axis=1)
    res = nonlinear.simulate_closed_loop(params, controller, ref, p_relief=batch[:, 0])
    err = np.abs(res.force - ref)
    return np.column_stack([err.sum(axis=1) * controller.sample_time, err[:, -1]])


def grid(n: int) -> np.ndarray:
    """About ``n`` scenarios: relief pressures 4.25-6.4 MPa x step forces 1-10 kN."""
    n_p = max(2, round(math.sqrt(n / 2)))
    n_f = max(1, round(n / n_p))
    P, F = np.meshgrid(np.linspace(4.25e6, 6.4e6, n_p), np.linspace(1e3, 1e4, n_f),
                       indexing="ij")
    return np.column_stack([P.ravel(), F.ravel()])


def make(kind: str, workers: int, cluster) -> executors.Executor:
    opts = {
        "serial-1": {"kind": "serial", "threads": 1},
        "serial": {"kind": "serial"},
        "processes": {"kind": "processes", "workers": workers},
        "dask": {"kind": "dask", "scheduler": getattr(cluster, "scheduler_address", None)},
    }[kind]
    return executors.get_executor({"executor": opts})


def timed(fn) -> tuple[float, object]:
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def sweep(ex: executors.Executor, fn, items: np.ndarray, batch: int) -> tuple[float, np.ndarray]:
    t = time.perf_counter()
    out = np.concatenate(ex.map_batches(fn, items, batch))
    return time.perf_counter() - t, out


def per_batch_overhead(ex: executors.Executor, n_batches: int = 200) -> float:
    """Wall time per batch of a no-op batch function (scheduling + pickling round trip)."""
    items = np.zeros(n_batches)
    ex.map_batches(np.sum, items[:10], batch_size=1)  # warm
    dt, _ = timed(lambda: ex.map_batches(np.sum, items, batch_size=1))
    return dt / n_batches


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000])
    ap.add_argument("--executors", nargs="+", default=["serial-1", "serial", "processes", "dask"])
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds per step")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--batch", type=int, default=BATCH)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)

    controller = Controller()
    n_samples = round(args.duration / controller.sample_time)
    fn = partial(sweep_batch, from_bench(Bench()), controller, n_samples)
    cluster = None
    if "dask" in args.executors:
        from distributed import LocalCluster

        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=50)
        print(f"LocalCluster start: {time.perf_counter() - t0:.2f} s")
    fn(grid(2)[:2])  # compile / load the numba cache in this process

    times: dict[str, dict[int, float]] = {}
    reference: dict[int, bytes] = {}
    for kind in args.executors:
        ex = make(kind, args.workers, cluster)
        start, _ = timed(lambda ex=ex: ex.map_batches(fn, grid(2), batch_size=1))
        print(f"{kind}: engine start + first batch {start:.2f} s")
        times[kind] = {}
        for n in args.sizes:
            items = grid(n)
            best = math.inf
            for _ in range(args.repeat):
                dt, out = sweep(ex, fn, items, args.batch)
                best = min(best, dt)
            digest = out.tobytes()
            if reference.setdefault(n, digest) != digest:
                raise SystemExit(f"{kind}: results for {n} scenarios differ from the first run")
            times[kind][n] = best
            print(f"  {len(items):6d} scenarios: {best:8.3f} s  "
                  f"({1e3 * best / len(items):.3f} ms/scenario)", flush=True)

    _table(times, args.sizes, {n: len(grid(n)) for n in args.sizes}, args.duration)
    for kind in ("processes", "dask"):
        if kind in args.executors:
            ex = make(kind, args.workers, cluster)
            print(f"{kind}: per-batch overhead {1e3 * per_batch_overhead(ex):.2f} ms "
                  f"(no-op batches, {args.workers} workers)")
    executors.shutdown()
    if cluster is not None:
        cluster.close()
    return 0


def _table(times: dict, sizes: list[int], actual: dict[int, int], duration: float) -> None:
    base = "serial-1" if "serial-1" in times else next(iter(times))
    print(f"\nWall time [s] of {duration:g} s closed-loop steps (best of runs); "
          f"speed-up vs {base} in brackets")
    print("| scenarios | " + " | ".join(times) + " |")
    print("|---:|" + "---:|" * len(times))
    for n in sizes:
        cells = []
        for kind in times:
            t = times[kind][n]
            cells.append(f"{t:.3f} ({times[base][n] / t:.2f}x)")
        print(f"| {actual[n]} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    raise SystemExit(main())
