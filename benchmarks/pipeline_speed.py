"""The pipeline's speed, measured side by side in one run (issue 15's table).

    python benchmarks/pipeline_speed.py              # ~1-2 min on 2 idle cores
    python benchmarks/pipeline_speed.py --repeat 5 --manifest quick

What is measured (wall clock, the median of ``--repeat`` runs unless noted):

* each compiled closed loop against its readable Python reference as the peer, per sample
  and as a ratio: the Eq. 19 PID and the 4-12-3 BP-PID (learning, frozen) on the identified
  ZOH model (a forced run's ``identify`` artefact, the paper manifest's tune settings), and
  the bench's simulator target (nonlinear RK4 plant, interlocks) with PID and BP-PID;
* the robustness Monte Carlo: 1,000 draws x the tuned controllers, compiled, serial;
* the tune stage's design kernels (:mod:`hydrocli.control.design_kernels`) against their
  readable references as the peer: the draws' step metrics, grid margins and ZOH
  discretisation, and one evaluation of the optimiser's cost;
* ``python -X importtime -c "import hydrocli.cli"`` (self-reported total) and the wall time of
  the bare interpreter, that import, ``hydrocli --help``, ``status`` (every artefact opened
  and verified, every source file hashed), ``validate`` and a no-op ``run-all``, each with
  its CPU time (user + system: it moves less with the load), bytecode cached as for an
  installed CLI;
* a forced ``run-all`` into an empty output folder (every figure drawn) and over its own
  output (the same artefacts: their figures are kept): total wall and CPU time and each
  stage's own time (its ``--json`` output, figures included).

The load average is printed before and after: on a shared machine the numbers move with it.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
#: The children run as an installed CLI does: bytecode cached (pip compiles it; a
#: PYTHONDONTWRITEBYTECODE environment would recompile hydrocli's modules on every start),
#: in a folder of the run's own.
_TMP = tempfile.mkdtemp(prefix="pipeline_speed-")
ENV = {
    **{k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"},
    "PYTHONPATH": str(ROOT),
    "PYTHONPYCACHEPREFIX": str(Path(_TMP) / "pycache"),
}


def load() -> str:
    a, b, c = os.getloadavg()
    return f"{a:.2f} {b:.2f} {c:.2f}"


def children_cpu() -> float:
    """CPU time (user + system) of the finished child processes so far [s]."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def wall(cmd: list[str], repeat: int) -> tuple[float, float]:
    """Median wall time and median CPU time of a command [s] (it must succeed).

    The CPU time moves less with the machine's load than the wall time does.
    """
    times, cpu = [], []
    for _ in range(repeat):
        c, t = children_cpu(), time.perf_counter()
        subprocess.run(cmd, env=ENV, cwd=ROOT, check=True, capture_output=True)
        times.append(time.perf_counter() - t)
        cpu.append(children_cpu() - c)
    return statistics.median(times), statistics.median(cpu)


def import_time_self() -> float:
    """What ``-X importtime`` reports for ``import hydrocli.cli`` (cumulative, [s])."""
    cmd = [sys.executable, "-X", "importtime", "-c", "import hydrocli.cli"]
    err = subprocess.run(cmd, env=ENV, cwd=ROOT, check=True, capture_output=True, text=True).stderr
    rows = [r for r in err.splitlines() if r.rstrip().endswith(" hydrocli.cli")]
    return int(re.split(r"\s*\|\s*", rows[-1])[1]) / 1e6


def forced_run(manifest: str, out: Path, fresh: bool = True) -> tuple[float, float, dict]:
    """Wall and CPU time of a forced ``run-all`` [s], and each stage's own wall time.

    ``fresh``: into an empty folder (every figure drawn), else over the folder's artefacts.
    """
    hydro = [sys.executable, "-m", "hydrocli"]
    if fresh:
        shutil.rmtree(out, ignore_errors=True)
    c, t = children_cpu(), time.perf_counter()
    res = subprocess.run(
        [*hydro, "run-all", manifest, "--force", "--json", "--output", str(out)],
        env=ENV, cwd=ROOT, check=True, capture_output=True, text=True,
    )  # fmt: skip
    total = time.perf_counter() - t
    stages = {s["stage"]: s["seconds"] for s in json.loads(res.stdout)["stages"]}
    return total, children_cpu() - c, stages


def per_step(fn, n_steps: int, repeat: int) -> float:
    """Median time of ``fn()`` per step [us]."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times) / n_steps * 1e6


def kernels(out: Path, repeat: int) -> list[tuple[str, float, float]]:
    """(what, compiled us/step, reference us/step) for each closed loop."""
    import control

    from hydrocli import artefacts
    from hydrocli.control.closed_loop import simulate_loop
    from hydrocli.control.pid import discretise_plant
    from hydrocli.control.store import load_controllers

    ident = artefacts.read(out / "identify.h5", "identify")
    tune = load_controllers(artefacts.read(out / "tune.h5", "tune"))
    pid, bp = tune["pid"], tune["bppid"]
    ts = pid.sample_time
    num, den = (np.asarray(ident[k], dtype=float).ravel() for k in ("model/num", "model/den"))
    plant = discretise_plant(control.tf(num, den), ts)
    r = np.full(int(round(1.0 / ts)) + 1, 1.0)
    n = r.size
    rows = []
    frozen = bp.copy()
    frozen.learning = False
    learning = bp.copy()
    learning.learning = True
    for name, c in (("PID (Eq. 19), linear ZOH plant", pid), (
        f"BP-PID 4-{bp.hidden}-3 learning, linear ZOH plant", learning), (
        f"BP-PID 4-{bp.hidden}-3 frozen, linear ZOH plant", frozen)):  # fmt: skip
        fast = per_step(lambda c=c: simulate_loop(plant, copy.deepcopy(c), r, ts), n, repeat)
        ref = per_step(
            lambda c=c: simulate_loop(plant, copy.deepcopy(c), r, ts, compiled=False),
            n,
            max(1, repeat // 2),
        )
        rows.append((name, fast, ref))
    rows += bench_rows(pid, learning, repeat)
    return rows


def bench_rows(pid, bp, repeat: int) -> list[tuple[str, float, float]]:
    from hydrocli.control.bppid import BPPID
    from hydrocli.control.pid import PID
    from hydrocli.daq import protocol as P
    from hydrocli.daq.loop import Interlocks, run_loop
    from hydrocli.daq.target import SimulatorTarget
    from hydrocli.manifest import Bench
    from hydrocli.plant.nonlinear import NonlinearPlant
    from hydrocli.stages.physics import from_bench

    class RefPID(PID):  # a subclass runs the per-sample Python loop
        pass

    class RefBPPID(BPPID):
        pass

    rate = 1.0 / pid.sample_time
    command = np.r_[np.zeros(100), np.full(1500, 5000.0), np.full(1000, 2000.0)]
    lock = Interlocks(1.05e4, 9e6, 1e4, 0.25)

    def run(c):
        t = SimulatorTarget(NonlinearPlant(from_bench(Bench())), np.random.default_rng(0), 10.0)
        t.configure(P.Configure(rate, valve_limit=24.0))
        t.start()
        run_loop(t, c, command, K_fF=1e-3, interlocks=lock, host_timing=False)

    ref_pid = RefPID(pid.kp, pid.ki, pid.kd, pid.sample_time, pid.output_limit)
    ref_bp = RefBPPID.from_state(bp.state_dict())
    n = command.size
    return [
        (
            "bench simulator target (nonlinear RK4 plant), PID",
            per_step(lambda: run(copy.deepcopy(pid)), n, repeat),
            per_step(lambda: run(ref_pid), n, max(1, repeat // 2)),
        ),
        (
            f"bench simulator target, BP-PID 4-{bp.hidden}-3 learning",
            per_step(lambda: run(copy.deepcopy(bp)), n, repeat),
            per_step(lambda: run(copy.deepcopy(ref_bp)), n, max(1, repeat // 2)),
        ),
    ]


def robustness(out: Path, draws: int) -> float:
    """Wall time [s] of ``draws`` Monte Carlo plants x the tuned controllers (serial)."""
    from hydrocli import artefacts
    from hydrocli.control import robustness as rb
    from hydrocli.control.store import load_controllers

    centre = artefacts.read(out / "identify.h5", "identify").results["model"]
    tune = artefacts.read(out / "tune.h5", "tune")
    ctrls = load_controllers(tune)
    ts = next(iter(ctrls.values())).sample_time
    s = rb.RobustnessSettings(draws=draws)
    factors = rb.draw_factors(s, np.random.default_rng(0))
    r = np.full(int(round(1.0 / ts)) + 1, 1.0)
    t = time.perf_counter()
    rb.evaluate_batch(centre, tuple(s.spreads), ctrls, r, ts, factors)
    return time.perf_counter() - t


def per_call(fn, repeat: int) -> float:
    """Median wall time of ``fn()`` [s]."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def design_kernels(out: Path, draws: int, repeat: int) -> list[tuple[str, float, float]]:
    """(what, compiled [s], Python reference [s]) for the tune stage's design kernels:
    the Monte Carlo's step metrics and grid margins, and the optimiser's cost."""
    from hydrocli import artefacts
    from hydrocli.control import design, kernels
    from hydrocli.control import robustness as rb
    from hydrocli.control.design_kernels import step_metrics_rows
    from hydrocli.control.metrics import step_metrics
    from hydrocli.control.pid import PID, discretise_models, discretise_plant
    from hydrocli.control.store import load_controllers
    from hydrocli.plant.linear import LinearModel

    centre = artefacts.read(out / "identify.h5", "identify").results["model"]
    tune = artefacts.read(out / "tune.h5", "tune")
    ctrls = load_controllers(tune)
    pids = [c for c in ctrls.values() if type(c) is PID]
    ts = pids[0].sample_time
    s = rb.RobustnessSettings(draws=draws)
    factors = rb.draw_factors(s, np.random.default_rng(0))
    base = LinearModel(**centre)
    models = [
        base.with_(**{k: centre[k] * float(f) for k, f in zip(s.spreads, row, strict=True)})
        for row in factors
    ]
    plants = discretise_models(models, ts)
    r = np.full(int(round(1.0 / ts)) + 1, 1.0)
    t = np.arange(r.size) * ts
    sim = kernels.simulate_batch(plants, pids[0], r)
    c = tune.results["controllers"]["optimised"]["optimiser"]["constraints"]
    kw = {
        "duration": 1.0,
        "amplitude": c["amplitude"],
        "overshoot_max": c["overshoot_max"],
        "effort_max": c["effort_max"],
        "damping_min": c["damping_min"],
        "noise_gain_max": c["noise_gain_max"],
    }

    class RefPID(PID):  # a subclass: the per-sample Python loop and step_metrics
        pass

    ref_pid = RefPID(*pids[0].gains, ts, pids[0].output_limit, pids[0].derivative_filter)
    return [
        (
            f"step metrics of {draws} responses (bit for bit)",
            per_call(lambda: step_metrics_rows(t, sim["y"], r, sim["u"]), repeat),
            per_call(
                lambda: [step_metrics(t, sim["y"][i], r=r, u=sim["u"][i]) for i in range(draws)],
                repeat,
            ),
        ),
        (
            f"grid margins of {draws} plants x {len(pids)} PIDs (to ~1e-15)",
            per_call(lambda: design.margins_on_grid_many(plants, pids), repeat),
            per_call(lambda: design.margins_on_grid_many(plants, pids, compiled=False), repeat),
        ),
        (
            f"ZOH discretisation of {draws} drawn plants (bit for bit)",
            per_call(lambda: discretise_models(models, ts), repeat),
            per_call(lambda: [discretise_plant(m, ts) for m in models], repeat),
        ),
        (
            "optimiser cost, one evaluation (bit for bit)",
            per_call(lambda: design.step_cost(plants[0], pids[0], **kw), 20 * repeat),
            per_call(lambda: design.step_cost(plants[0], ref_pid, **kw), 5 * repeat),
        ),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--manifest", default="paper")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--draws", type=int, default=1000)
    args = ap.parse_args()
    hydro = [sys.executable, "-m", "hydrocli"]
    print(f"load average before: {load()}  (cores: {os.cpu_count()})")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        forced_run(args.manifest, out)  # warm-up: numba caches, OS file cache
        runs: dict[bool, list] = {True: [], False: []}
        for _ in range(args.repeat):  # interleaved: a change of the load hits them alike
            for fresh in runs:
                runs[fresh].append(forced_run(args.manifest, out, fresh))
        forced = runs[True]
        total = statistics.median(f[0] for f in forced)
        total_cpu = statistics.median(f[1] for f in forced)
        stage_s = {k: statistics.median(f[2][k] for f in forced) for k in forced[0][2]}
        over = (
            statistics.median(f[0] for f in runs[False]),
            statistics.median(f[1] for f in runs[False]),
        )
        m = [args.manifest, "--output", str(out)]
        cli = {
            "python -X importtime -c 'import hydrocli.cli' (self-reported)": (
                import_time_self(),
                math.nan,
            ),
            "python -c pass (the interpreter alone)": wall(
                [sys.executable, "-c", "pass"], args.repeat
            ),
            "python -c 'import hydrocli.cli'": wall(
                [sys.executable, "-c", "import hydrocli.cli"], args.repeat
            ),
            "hydrocli --help": wall([*hydro, "--help"], args.repeat),
            "hydrocli status": wall([*hydro, "status", *m], args.repeat),
            "hydrocli validate": wall([*hydro, "validate", args.manifest], args.repeat),
            "hydrocli run-all (everything up to date)": wall([*hydro, "run-all", *m], args.repeat),
        }
        loops = kernels(out, args.repeat)
        mc = robustness(out, args.draws)
        design = design_kernels(out, args.draws, args.repeat)
    print()
    print("| closed loop | compiled [us/sample] | Python reference [us/sample] | speed-up |")
    print("|---|---:|---:|---:|")
    for name, fast, ref in loops:
        print(f"| {name} | {fast:.2f} | {ref:.1f} | {ref / fast:.0f}x |")
    print()
    print("| tune design kernel | compiled [ms] | Python reference [ms] | speed-up |")
    print("|---|---:|---:|---:|")
    for name, fast, ref in design:
        print(f"| {name} | {1e3 * fast:.2f} | {1e3 * ref:.1f} | {ref / fast:.0f}x |")
    print()
    print("| what | wall [s] | CPU [s] |")
    print("|---|---:|---:|")
    print(f"| robustness Monte Carlo, {args.draws} draws x 3 controllers, serial | {mc:.2f} | |")
    for name, (s, c) in cli.items():
        print(f"| `{name}` | {s:.2f} | {'' if math.isnan(c) else f'{c:.2f}'} |")
    print(
        f"| `hydrocli run-all --force` ({args.manifest}), total | {total:.2f} | {total_cpu:.2f} |"
    )
    print(f"| the same over its own output (figures kept) | {over[0]:.2f} | {over[1]:.2f} |")
    for stage, s in stage_s.items():
        print(f"| stage {stage} (forced, into an empty folder; figures included) | {s:.2f} | |")
    print()
    print(f"load average after: {load()}; median of {args.repeat} runs")
    shutil.rmtree(_TMP, ignore_errors=True)


if __name__ == "__main__":
    main()
