"""Bench-loop performance: the closed loop against the DAQ emulator over a real pty.

Not a test.  Starts ``hydrocli daq-emulator --pty`` in a subprocess (its own process, like a
device), runs a PID on a force step through the serial driver at 100 Hz and 1 kHz, and reports
the host loop period (p50/p99/max), its jitter, the host latency (sample received -> command
sent) and the overruns (commands the device received after its next tick, counted exactly
from the SAMPLE's ``cmd_seq``).  Then the per-step cost of each controller, and of one whole
loop step on the simulator target (plant included).

    python benchmarks/bench_loop.py              # ~30 s
    python benchmarks/bench_loop.py --rt 50      # host and emulator under SCHED_FIFO 50
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np

from hydrocli.control.bppid import BPPID
from hydrocli.control.pid import PID
from hydrocli.daq import protocol as P
from hydrocli.daq.loop import Interlocks, run_loop, timing_stats
from hydrocli.daq.serial_target import SerialTarget
from hydrocli.daq.target import SimulatorTarget
from hydrocli.manifest import Bench
from hydrocli.plant.nonlinear import NonlinearPlant
from hydrocli.stages.physics import from_bench

#: Gains that keep the nonlinear plant stable at each rate (per-sample gains of Eq. 19).
GAINS = {100.0: (1.0, 0.3, 0.0), 1000.0: (2.0, 0.1, 0.0)}  # robust to late commands


def start_emulator() -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "hydrocli", "daq-emulator", "--pty"],
        stdout=subprocess.PIPE,
        text=True,
    )
    line = proc.stdout.readline().strip()
    if not line:
        proc.kill()
        raise SystemExit("the emulator did not start")
    return proc, line


def serial_run(port: str, rate: float, seconds: float) -> dict:
    target = SerialTarget(port)
    target.open()
    try:
        target.configure(P.Configure(rate, valve_limit=24.0, watchdog=0.5))
        target.start()
        n = int(seconds * rate)
        command = np.r_[np.zeros(n // 20), np.full(n - n // 20, 3000.0)]
        lock = Interlocks(1.05e4, 9e6, 1e4, sample_timeout=0.5)
        res = run_loop(target, PID(*GAINS[rate], 1 / rate), command, K_fF=1e-3, interlocks=lock)
        target.stop()
    finally:
        target.close()
    stats = timing_stats(res.data, 1 / rate)
    stats["missed"] = res.missed
    return stats


def per_step_cost(n: int = 20000) -> dict[str, float]:
    """Mean wall time of one ``update`` [s], and of one whole simulated loop step."""
    rng = np.random.default_rng(0)
    y = rng.normal(5.0, 0.01, n)
    out = {}
    for name, ctrl in (
        ("PID (Eq. 19)", PID(9.0, 0.9, 0.2, 1e-3)),
        ("BP-PID 4-12-3, learning", BPPID(1e-3, rng=np.random.default_rng(1))),
        ("BP-PID 4-12-3, frozen", BPPID(1e-3, rng=np.random.default_rng(1), learning=False)),
    ):
        t0 = time.perf_counter()
        for v in y:
            ctrl.update(5.0, v)
        out[name] = (time.perf_counter() - t0) / n
    sim = SimulatorTarget(NonlinearPlant(from_bench(Bench())), rng, 10.0)
    sim.configure(P.Configure(1000.0, valve_limit=24.0))
    lock = Interlocks(1.05e4, 9e6, 1e4, sample_timeout=0.2)
    sim.start()
    run_loop(
        sim,
        PID(9.0, 0.9, 0.2, 1e-3),
        np.full(100, 3000.0),
        K_fF=1e-3,  # load the
        interlocks=lock,
        host_timing=False,
    )  # numba cache
    sim.start()
    t0 = time.perf_counter()
    run_loop(
        sim,
        PID(9.0, 0.9, 0.2, 1e-3),
        np.full(n // 4, 3000.0),
        K_fF=1e-3,
        interlocks=lock,
        host_timing=False,
    )
    out["whole loop step, simulator target (PID + plant + checks + record)"] = (
        time.perf_counter() - t0
    ) / (n // 4)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="device time per rate")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument(
        "--rt",
        type=int,
        default=0,
        metavar="PRIO",
        help="run host and emulator under SCHED_FIFO at this priority (Linux)",
    )
    args = ap.parse_args()
    load = os.getloadavg()
    proc, port = start_emulator()
    if args.rt:  # what a lab PC would do for a 1 kHz loop (needs CAP_SYS_NICE)
        for pid in (0, proc.pid):
            os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(args.rt))
    try:
        runs = {rate: serial_run(port, rate, args.seconds) for rate in GAINS}
    finally:
        proc.terminate()
        proc.wait(10)
    costs = per_step_cost()
    ms = 1e3
    print(
        f"load average before: {load[0]:.1f} (1 min), after: {os.getloadavg()[0]:.1f}; "
        f"{os.cpu_count()} CPUs; scheduling: "
        f"{f'SCHED_FIFO {args.rt}' if args.rt else 'default (SCHED_OTHER)'}"
    )
    print()
    print(
        "| rate | samples | period p50 / p99 / max [ms] | jitter p50 / p99 / max [ms] "
        "| latency p50 / p99 / max [ms] | overruns | lost |"
    )
    print("|---:|---:|---|---|---|---:|---:|")
    for rate, s in runs.items():
        print(
            f"| {rate:g} Hz | {s['samples']} | {s['period_p50'] * ms:.3f} / "
            f"{s['period_p99'] * ms:.3f} / {s['period_max'] * ms:.2f} | "
            f"{s['jitter_p50'] * ms:.3f} / {s['jitter_p99'] * ms:.3f} / "
            f"{s['jitter_max'] * ms:.2f} | {s['latency_p50'] * ms:.3f} / "
            f"{s['latency_p99'] * ms:.3f} / {s['latency_max'] * ms:.2f} | "
            f"{s['overruns']} ({100 * s['overruns'] / s['samples']:.1f} %) | {s['missed']} |"
        )
    print()
    print("| per step | mean [us] |")
    print("|---|---:|")
    for name, t in costs.items():
        print(f"| {name} | {t * 1e6:.1f} |")


if __name__ == "__main__":
    main()
