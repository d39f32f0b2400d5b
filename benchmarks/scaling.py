"""How the pressure sweep's cost grows with the grid, on each executor.

Each scenario is one cell of the sweep -- a step force command at one relief-valve setting,
simulated in closed loop on the nonlinear plant (numba RK4, the manifest's PID).  The timed
call is the ``pressure_sweep`` stage's own ``run`` (batching, simulation, error measures,
fits), without writing the artefact; the stage batches one pressure row (all forces) at a time.

    python benchmarks/scaling.py                 # the README table (~3 min on 2 idle cores)
    python benchmarks/scaling.py --sizes 10 100 --executors serial-1 processes
    python benchmarks/scaling.py --smoke         # the smallest run: does it still work?

Executors compared (2 workers where it applies, each pinned to 1 numba thread):

* ``serial-1``   this process, numba pinned to 1 thread -- the single-core baseline;
* ``serial``     this process, numba ``prange`` over all cores (the default executor);
* ``processes``  ProcessPoolExecutor, forkserver, one worker per core;
* ``dask``       a ``distributed.LocalCluster`` (2 worker processes x 1 thread) over TCP.

Speed-ups are ratios to ``serial-1`` in the same run; the machine, the date and a yardstick
(:mod:`yardstick`) are printed first.
Wall times exclude starting the engine (reported separately) and include everything else:
batching, pickling, scheduling, simulating, gathering, measuring.  The best of ``--repeat``
runs is kept, and every executor's responses must be byte-identical to the first one's.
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
from distributed import LocalCluster
from yardstick import YARDSTICK, machine, yardstick

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hydrocli import executors  # noqa: E402
from hydrocli.control import robustness as rb  # noqa: E402
from hydrocli.control.bppid import BPPID, init_weights, model_jacobian  # noqa: E402
from hydrocli.control.pid import PID, discretise_plant  # noqa: E402
from hydrocli.manifest import Bench, ControllerConfig  # noqa: E402
from hydrocli.plant.linear import from_physical  # noqa: E402
from hydrocli.stages.base import StageContext  # noqa: E402
from hydrocli.stages.physics import (
    from_bench,  # noqa: E402
    study_controller,
)
from hydrocli.stages.pressure_sweep import stage as ps  # noqa: E402
from hydrocli.stages.pressure_sweep import sweep as ps_sweep  # noqa: E402
from hydrocli.stages.tune.params import RobustnessSettings  # noqa: E402


def grid(n: int, duration: float) -> ps.Params:
    """About ``n`` scenarios: relief pressures 4.25-6.4 MPa x step forces 1-10 kN."""
    n_f = max(1, round(math.sqrt(n))) if n >= 100 else max(1, n // 2)
    n_p = max(2, round(n / n_f))
    return ps.Params(
        pressures=list(np.linspace(4.25e6, 6.4e6, n_p)),
        forces=list(np.linspace(1e3, 1e4, n_f)),
        duration=duration,
        fit_degrees=[1],
        degree=1,
        late_window=min(0.2, duration),
    )


def sweep(params: ps.Params, opts: dict) -> tuple[float, np.ndarray]:
    pid, _ = study_controller(ControllerConfig(), Bench())  # as the runner hands it over
    ctx = StageContext(
        "pressure_sweep", Bench(), pid, seed=0, executor=executors.get_executor(opts)
    )
    t = time.perf_counter()
    out = ps.run(params, ctx)
    return time.perf_counter() - t, out.datasets["response/force"].data


def options(kind: str, workers: int, cluster) -> dict:
    return {
        "executor": {
            "serial-1": {"kind": "serial", "threads": 1},
            "serial": {"kind": "serial"},
            "processes": {"kind": "processes", "workers": workers},
            "dask": {"kind": "dask", "scheduler": getattr(cluster, "scheduler_address", None)},
        }[kind]
    }


def robustness(opts: dict, draws: int) -> tuple[float, bytes]:
    """Wall time of the tune stage's Monte Carlo: PID + BP-PID (python loop) per draw."""
    ts, lm = 1e-3, from_physical(from_bench(Bench()))
    bp = BPPID(
        ts,
        12,
        learning_rate=5.0,
        sensitivity=model_jacobian(discretise_plant(lm, ts), ts),
        weights=init_weights(12, np.random.default_rng(0)),
    )
    ctrls = {
        "pid": PID.from_settings(study_controller(ControllerConfig(), Bench())[0]),
        "bppid": bp,
    }
    t = time.perf_counter()
    _, values = rb.monte_carlo(
        lm.as_dict(),
        ctrls,
        np.ones(501),
        ts,
        RobustnessSettings(draws=draws),
        np.random.default_rng(1),
        executors.get_executor(opts),
    )
    return time.perf_counter() - t, values.tobytes()


def simulator_only(params: ps.Params, opts: dict) -> float:
    """Wall time of just the executor map of the stage's batch function (no stage work)."""
    n = round(params.duration / ControllerConfig().sample_time)
    rows = np.column_stack(
        [
            np.repeat(params.pressures, len(params.forces)),
            np.tile(params.forces, len(params.pressures)),
        ]
    )
    fn = partial(
        ps_sweep.simulate_cells,
        plant=from_bench(Bench()),
        controller=study_controller(ControllerConfig(), Bench())[0],
        n_pre=0,
        n=n,
        preload=0.0,
    )
    t = time.perf_counter()
    executors.get_executor(opts).map_batches(fn, rows, batch_size=len(params.forces))
    return time.perf_counter() - t


def per_batch_overhead(opts: dict, n_batches: int = 200) -> float:
    """Wall time per batch of a no-op batch function (scheduling + pickling round trip)."""
    ex = executors.get_executor(opts)
    items = np.zeros(n_batches)
    ex.map_batches(np.sum, items[:10], batch_size=1)  # warm
    t = time.perf_counter()
    ex.map_batches(np.sum, items, batch_size=1)
    return (time.perf_counter() - t) / n_batches


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000])
    ap.add_argument("--executors", nargs="+", default=["serial-1", "serial", "processes", "dask"])
    ap.add_argument("--duration", type=float, default=0.5, help="simulated seconds per step")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument(
        "--robustness",
        type=int,
        default=64,
        metavar="DRAWS",
        help="also time the tune robustness Monte Carlo (0: skip)",
    )
    ap.add_argument("--smoke", action="store_true", help="the smallest run (4 scenarios)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.sizes, args.executors, args.repeat = [4], ["serial-1", "serial"], 1
        args.duration, args.robustness = 0.05, 4

    print(f"machine: {machine()}")
    print(f'yardstick: `python -c "{YARDSTICK}"` = {yardstick(1 if args.smoke else 3):.2f} s CPU')
    cluster = None
    if "dask" in args.executors:
        t0 = time.perf_counter()
        cluster = LocalCluster(
            n_workers=args.workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=50,
        )
        print(f"LocalCluster start: {time.perf_counter() - t0:.2f} s")
    sweep(grid(2, 0.01), {})  # compile / load the numba cache in this process

    # engines first, then every size on every executor in turn (repeats interleaved), so
    # that a change in the machine's load hits all executors alike
    times: dict[str, dict[int, float]] = {k: {} for k in args.executors}
    for kind in args.executors:
        start, _ = sweep(grid(2, 0.01), options(kind, args.workers, cluster))
        print(f"{kind}: engine start + first sweep {start:.2f} s")
    for n in args.sizes:
        params = grid(n, args.duration)
        reference = None
        for _ in range(args.repeat):
            for kind in args.executors:
                dt, out = sweep(params, options(kind, args.workers, cluster))
                times[kind][n] = min(times[kind].get(n, math.inf), dt)
                reference = out.tobytes() if reference is None else reference
                if out.tobytes() != reference:
                    raise SystemExit(f"{kind}: responses for {n} scenarios differ")
        print(
            f"  {_count(params):6d} scenarios: "
            + ", ".join(f"{k} {times[k][n]:.3f} s" for k in args.executors),
            flush=True,
        )

    _table(times, {n: _count(grid(n, args.duration)) for n in args.sizes}, args.duration)
    big = grid(max(args.sizes), args.duration)
    only: dict[str, float] = {}
    for _ in range(args.repeat):
        for kind in args.executors:
            dt = simulator_only(big, options(kind, args.workers, cluster))
            only[kind] = min(only.get(kind, math.inf), dt)
    base = only[args.executors[0]]
    print(
        f"\nsimulator batches only ({_count(big)} scenarios, no stage work in the parent): "
        + ", ".join(f"{k} {v:.3f} s ({base / v:.2f}x)" for k, v in only.items())
    )
    if args.robustness:
        print(f"\ntune robustness Monte Carlo, {args.robustness} draws x (PID + BP-PID), 0.5 s:")
        robustness(options("serial", args.workers, cluster), 2)  # compile the kernels
        best: dict[str, float] = {}
        digests = set()
        for _ in range(args.repeat):
            for kind in args.executors:
                dt, digest = robustness(options(kind, args.workers, cluster), args.robustness)
                best[kind] = min(best.get(kind, math.inf), dt)
                digests.add(digest)
        if len(digests) != 1:
            raise SystemExit("robustness results differ between executors")
        base = best[args.executors[0]]
        for kind, dt in best.items():
            print(f"  {kind:10} {dt:7.2f} s ({base / dt:.2f}x)", flush=True)
    for kind in ("processes", "dask"):
        if kind in args.executors:
            per = per_batch_overhead(options(kind, args.workers, cluster))
            print(
                f"{kind}: per-batch overhead {1e3 * per:.2f} ms "
                f"(no-op batches, {args.workers} workers)"
            )
    print(f"load average after: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    executors.shutdown()
    if cluster is not None:
        cluster.close()
    return 0


def _count(params: ps.Params) -> int:
    return len(params.pressures) * len(params.forces)


def _table(times: dict, actual: dict[int, int], duration: float) -> None:
    base = "serial-1" if "serial-1" in times else next(iter(times))
    print(
        f"\nWall time [s] of the sweep, {duration:g} s per step (best of runs); "
        f"speed-up vs {base} in brackets"
    )
    print("| scenarios | " + " | ".join(times) + " |")
    print("|---:|" + "---:|" * len(times))
    for n, count in actual.items():
        cells = [f"{times[k][n]:.3f} ({times[base][n] / times[k][n]:.2f}x)" for k in times]
        print(f"| {count} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    raise SystemExit(main())
