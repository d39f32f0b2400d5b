"""Bench-loop performance: host-run and device-run loops against the DAQ emulator over a pty,
with the host stalled.

Not a test.  Starts ``hydrocli daq-emulator --pty`` in a subprocess (its own process, like a
device) and runs a PID on a square-wave force command through the serial driver at 100 Hz and
1 kHz, in both modes side by side:

* host-run: the host answers every SAMPLE with a VALVE (late commands counted exactly from
  the SAMPLE's ``cmd_seq``: commands the device received after its next tick);
* device-run (protocol v2): the PID and the profile are downloaded, the device closes the loop
  on its own clock and the host records from the buffered DSAMPLE stream.

In both modes three timings are kept apart, all measured in the same run: the device's
**overruns** (ticks whose computation took longer than the period: DSAMPLE, and the
emulator's per-run report), the **device clock** (period and jitter from the device's own
timestamps, read at each tick, as the host records them), and the **emulator host's
scheduling latency** (how late the emulator process woke for each tick, from its per-run
report) -- a firmware device has no such latency, so when the clock jitter matches it, the
jitter is the emulator's OS, not the device model.

During each run a helper process stops the host (SIGSTOP) for ``--stall`` seconds, ``--stalls``
times, evenly spread.  The host-run device watchdog is set longer than the stall (2 s) so the
run shows what a stalled host does to the loop instead of ending at the first stall; the
device-run supervisor watchdog is 3 s.  Then the per-step cost of each controller, and of one
whole loop step on the simulator target (plant included).

    python benchmarks/bench_loop.py                   # 60 s per run, 4 runs: ~5 min
    python benchmarks/bench_loop.py --seconds 20      # shorter
    python benchmarks/bench_loop.py --rt 50           # host and emulator under SCHED_FIFO 50
    python benchmarks/bench_loop.py --device-rt 50    # only the emulator (the device) real-time
    python benchmarks/bench_loop.py --smoke           # 2 s at 100 Hz each way: does it work?

The machine, the date and a yardstick measured in the same run (:mod:`yardstick`) head the
tables.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time

import numpy as np
from yardstick import YARDSTICK, machine, yardstick

from hydrocli.control.bppid import BPPID
from hydrocli.control.pid import PID
from hydrocli.daq import protocol as P
from hydrocli.daq.loop import Interlocks, run_loop
from hydrocli.daq.recording import timing_stats
from hydrocli.daq.serial_target import SerialTarget, start_on_device
from hydrocli.daq.target import SimulatorTarget
from hydrocli.errors import DAQError
from hydrocli.manifest import Bench
from hydrocli.plant.nonlinear import NonlinearPlant
from hydrocli.stages.physics import from_bench

#: Gains that keep the nonlinear plant stable at each rate (per-sample gains of Eq. 19).
GAINS = {100.0: (1.0, 0.3, 0.0), 1000.0: (2.0, 0.1, 0.0)}  # robust to late commands
WATCHDOG = {"host": 2.0, "device": 3.0}  # [s]: longer than the stalls (see the docstring)

STALLER = """
import os, signal, sys, time
pid, stall, at = int(sys.argv[1]), float(sys.argv[2]), [float(t) for t in sys.argv[3:]]
t0 = time.monotonic()
for t in at:
    time.sleep(max(0.0, t0 + t - time.monotonic()))
    os.kill(pid, signal.SIGSTOP)
    time.sleep(stall)
    os.kill(pid, signal.SIGCONT)
"""


EMULATOR = """
import json, sys
from hydrocli.daq.emulator_link import run_emulator
from hydrocli.manifest import Bench
from hydrocli.stages.physics import plant_params
report = lambda s: print("RUN " + json.dumps(s), file=sys.stderr, flush=True)
run_emulator(plant_params(Bench()), pty=True, report=report)
"""


def start_emulator() -> tuple[subprocess.Popen, str, queue.Queue]:
    """The emulator in its own process; its per-run timing reports arrive on the queue."""
    proc = subprocess.Popen(
        [sys.executable, "-c", EMULATOR],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = proc.stdout.readline().strip()
    if not line:
        proc.kill()
        raise SystemExit(f"the emulator did not start: {proc.stderr.read()}")
    reports: queue.Queue = queue.Queue()

    def read() -> None:
        for text in proc.stderr:
            if text.startswith("RUN "):
                reports.put(json.loads(text[4:]))

    threading.Thread(target=read, daemon=True).start()
    return proc, line, reports


def square_wave(n: int, rate: float, every: float = 1.6) -> np.ndarray:
    """Force command [N]: 0 for 0.5 s, then 2000 / 4000 N alternating every ``every`` seconds
    (1.6 s puts a step inside each 1 s stall of a 60 s run with two stalls)."""
    k = np.arange(n) / rate
    return np.where(k < 0.5, 0.0, np.where((k // every) % 2 == 0, 2000.0, 4000.0))


def stall_host(seconds: float, stall: float, count: int) -> subprocess.Popen:
    """A helper process that SIGSTOPs this process ``count`` times for ``stall`` seconds."""
    at = [seconds * (i + 1) / (count + 1) for i in range(count)]
    args = [str(os.getpid()), str(stall), *map(str, at)]
    return subprocess.Popen([sys.executable, "-c", STALLER, *args])


def serial_run(
    port: str,
    rate: float,
    seconds: float,
    mode: str,
    stall: float,
    stalls: int,
    reports: queue.Queue,
) -> dict:
    """One run of ``mode`` (``host`` or ``device``) with the host stalled; its statistics,
    with the emulator's report of the run under ``emulator``."""
    target = SerialTarget(port)
    target.open()
    n = int(seconds * rate)
    command = square_wave(n, rate)
    pid = PID(*GAINS[rate], 1 / rate)
    lock = Interlocks(1.05e4, 9e6, 1e4, sample_timeout=WATCHDOG[mode] + 1.0)
    out: dict = {"mode": mode, "rate": rate}
    staller = None
    try:
        target.configure(P.Configure(rate, valve_limit=24.0, watchdog=WATCHDOG[mode]))
        if mode == "device":
            start_on_device(target, pid, command, 1e-3)
        else:
            target.start()
        staller = stall_host(seconds, stall, stalls)
        t0 = time.perf_counter()
        res = run_loop(
            target,
            None if mode == "device" else pid,
            command,
            K_fF=1e-3,
            interlocks=lock,
            device_run=mode == "device",
        )
        out["wall"] = time.perf_counter() - t0
        target.stop()
        out.update(timing_stats(res.data, 1 / rate))
        out["missed"], out["expected"] = res.missed, res.expected
        err = res.data["error"][int(0.5 * rate) :]
        out["rms_error"] = float(np.sqrt(np.mean(err**2)))
    except DAQError as exc:
        out["aborted"] = exc.message
    finally:
        if staller is not None:
            staller.wait(seconds + 10)
            os.kill(os.getpid(), signal.SIGCONT)  # never leave the host stopped
        target.close()
    try:  # the emulator reports every run when it stops (STOP, or the safe state's STOP)
        out["emulator"] = reports.get(timeout=10)
    except queue.Empty:
        out["emulator"] = {}
    return out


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
    ap.add_argument("--seconds", type=float, default=60.0, help="device time per run [s]")
    ap.add_argument("--stall", type=float, default=1.0, help="each host stall [s]")
    ap.add_argument("--stalls", type=int, default=2, help="host stalls per run")
    ap.add_argument("--modes", default="host,device", help="comma-separated: host, device")
    ap.add_argument("--rates", default="100,1000", help="comma-separated rates [Hz]")
    ap.add_argument("--no-costs", action="store_true", help="skip the per-step costs")
    ap.add_argument(
        "--rt",
        type=int,
        default=0,
        metavar="PRIO",
        help="run host and emulator under SCHED_FIFO at this priority (Linux)",
    )
    ap.add_argument(
        "--device-rt",
        type=int,
        default=0,
        metavar="PRIO",
        help="run only the emulator (the device) under SCHED_FIFO: a dedicated controller "
        "board beside a general-purpose host",
    )
    ap.add_argument("--smoke", action="store_true", help="2 s per run, 100 Hz, one short stall")
    args = ap.parse_args()
    if args.smoke:
        args.seconds, args.stall, args.stalls, args.rates = 2.0, 0.2, 1, "100"
    load = os.getloadavg()
    proc, port, reports = start_emulator()
    if args.rt:  # what a lab PC would do for a 1 kHz loop (needs CAP_SYS_NICE)
        for pid in (0, proc.pid):
            os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(args.rt))
    if args.device_rt:
        os.sched_setscheduler(proc.pid, os.SCHED_FIFO, os.sched_param(args.device_rt))
    runs = []
    try:
        for rate in (float(r) for r in args.rates.split(",")):
            for mode in args.modes.split(","):
                runs.append(
                    serial_run(port, rate, args.seconds, mode, args.stall, args.stalls, reports)
                )
                print(f"  done: {mode}-run {rate:g} Hz", file=sys.stderr, flush=True)
    finally:
        proc.terminate()
        proc.wait(10)
    print(f"machine: {machine()}")
    print(f'yardstick: `python -c "{YARDSTICK}"` = {yardstick(1 if args.smoke else 3):.2f} s CPU')
    print(
        f"load average before: {load[0]:.1f} (1 min), after: {os.getloadavg()[0]:.1f}; "
        f"{os.cpu_count()} CPUs; scheduling: "
        f"{_scheduling(args)}; "
        f"{args.seconds:g} s per run, host stopped {args.stalls} x {args.stall:g} s"
    )
    print()
    _table(runs)
    print()
    print(
        "lost: samples missing from the recording. late cmds: host-run commands that reached "
        "the device after its next tick (from cmd_seq; the loop ran open for those ticks). "
        "device overruns: ticks whose computation took longer than the period, also when "
        "re-timed (DSAMPLE / the emulator's report; CPU time, so the emulator being "
        "descheduled is not one; 'once only': over the period at first but not re-timed, CPU "
        "time the machine charged to the emulator thread). device "
        "clock: period p50 and |period - nominal| p99 / max from the device's timestamps. "
        "emulator wake-up: how late the emulator process woke for a tick (its OS's scheduling "
        "latency, measured by the emulator in the same run), and the ticks it woke more than "
        "a period late and caught up."
    )
    if args.no_costs:
        return
    costs = per_step_cost()
    print()
    print("| per step | mean [us] |")
    print("|---|---:|")
    for name, t in costs.items():
        print(f"| {name} | {t * 1e6:.1f} |")


def _table(runs: list[dict]) -> None:
    ms = 1e3
    print(
        "| mode | rate | samples | lost | late cmds | device overruns (computation p99 / max "
        "[ms]; ticks over the period once only) | device clock p50 / "
        "jitter p99 / max [ms] | emulator wake-up p99 / max [ms], late ticks | longest host "
        "gap [s] | rms error [N] |"
    )
    print("|---|---:|---:|---:|---:|---:|---|---|---:|---:|")
    for s in runs:
        head = f"| {s['mode']}-run | {s['rate']:g} Hz |"
        emu = s.get("emulator") or {}
        wake = (
            f"{emu['latency_p99'] * ms:.2f} / {emu['latency_max'] * ms:.1f}, {emu['late_ticks']}"
            if emu
            else "n/a"
        )
        over = (
            f"{emu['overruns']} ({emu['compute_p99'] * ms:.3f} / {emu['compute_max'] * ms:.2f}; "
            f"{emu['interfered']} once only)"
            if emu
            else "n/a"
        )
        if "aborted" in s:
            print(f"{head} aborted: {s['aborted']} | | | {over} | | {wake} | | |")
            continue
        late = "" if s["mode"] == "device" else f"{s['overruns']}"
        late += f" ({100 * s['overruns'] / s['samples']:.1f} %)" if late else "-"
        clock = (
            f"{s['device_period_p50'] * ms:.3f} / {s['device_jitter_p99'] * ms:.3f} / "
            f"{s['device_jitter_max'] * ms:.1f}"
        )
        print(
            f"{head} {s['samples']} | {s['missed']} | {late} | {over} | {clock} | {wake} | "
            f"{s['period_max']:.2f} | {s['rms_error']:.1f} |"
        )


def _scheduling(args: argparse.Namespace) -> str:
    if args.rt:
        return f"host and emulator SCHED_FIFO {args.rt}"
    if args.device_rt:
        return f"emulator SCHED_FIFO {args.device_rt}, host default (SCHED_OTHER)"
    return "default (SCHED_OTHER)"


if __name__ == "__main__":
    main()
