"""The pipeline's speed, measured side by side in one run (issue 15's table).

    python benchmarks/pipeline_speed.py              # ~1-2 min on 2 idle cores
    python benchmarks/pipeline_speed.py --repeat 5 --manifest quick
    python benchmarks/pipeline_speed.py --smoke      # the smallest run: does it still work?

What is measured (wall clock, the median of ``--repeat`` runs unless noted):

* each compiled closed loop against its readable Python reference as the peer, per sample
  and as a ratio: the Eq. 19 PID and the 4-12-3 BP-PID (learning, frozen) on the identified
  ZOH model (a forced run's ``identify`` artefact, the paper manifest's tune settings), and
  the bench's simulator target (nonlinear RK4 plant, interlocks) with PID and BP-PID;
* the robustness Monte Carlo: 1,000 draws x the tuned controllers, compiled, serial;
* the tune stage's design kernels (:mod:`hydrocli.control.design_kernels`) against their
  readable references as the peer: the draws' step metrics, grid margins and ZOH
  discretisation, and one evaluation of the optimiser's cost;
* a forced ``run-all`` into an empty output folder (every figure drawn) and over its own
  output (the same artefacts: their figures are kept): total wall and CPU time and each
  stage's own time (its ``--json`` output, figures included).

* a no-op ``run-all`` (everything up to date).  The CLI's start is benchmarks/startup.py's.

Every compiled figure has its reference beside it; the whole-run rows are also given as a
ratio to the yardstick measured in the same run (:mod:`yardstick`), with the machine and
the date, since on a shared machine the numbers move with the load.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import control
import numpy as np
from yardstick import ROOT, YARDSTICK, children_cpu, machine, run_cpu, yardstick

sys.path.insert(0, str(ROOT))

from hydrocli import artefacts  # noqa: E402
from hydrocli.control import design as control_design  # noqa: E402
from hydrocli.control import kernels as control_kernels  # noqa: E402
from hydrocli.control import robustness as rb  # noqa: E402
from hydrocli.control.bppid import BPPID  # noqa: E402
from hydrocli.control.closed_loop import simulate_loop  # noqa: E402
from hydrocli.control.design_kernels import step_metrics_rows  # noqa: E402
from hydrocli.control.metrics import step_metrics  # noqa: E402
from hydrocli.control.pid import PID, discretise_models, discretise_plant  # noqa: E402
from hydrocli.control.store import load_controllers  # noqa: E402
from hydrocli.daq import protocol as P  # noqa: E402
from hydrocli.daq.loop import Interlocks, run_loop  # noqa: E402
from hydrocli.daq.target import SimulatorTarget  # noqa: E402
from hydrocli.manifest import Bench  # noqa: E402
from hydrocli.plant.linear import LinearModel  # noqa: E402
from hydrocli.plant.nonlinear import NonlinearPlant  # noqa: E402
from hydrocli.stages.physics import from_bench  # noqa: E402
from hydrocli.stages.tune.params import RobustnessSettings  # noqa: E402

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
    """Median time of ``fn()`` per step [us], after one untimed call (numba's compile or
    cache load is not a step)."""
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times) / n_steps * 1e6


def kernels(out: Path, repeat: int) -> list[tuple[str, float, float]]:
    """(what, compiled us/step, reference us/step) for each closed loop."""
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
    centre = artefacts.read(out / "identify.h5", "identify").results["model"]
    tune = artefacts.read(out / "tune.h5", "tune")
    ctrls = load_controllers(tune)
    ts = next(iter(ctrls.values())).sample_time
    s = RobustnessSettings(draws=draws)
    factors = rb.draw_factors(s, np.random.default_rng(0))
    r = np.full(int(round(1.0 / ts)) + 1, 1.0)
    t = time.perf_counter()
    rb.evaluate_batch(centre, tuple(s.spreads), ctrls, r, ts, factors)
    return time.perf_counter() - t


def per_call(fn, repeat: int) -> float:
    """Median wall time of ``fn()`` [s], after one untimed call."""
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def design_kernels(out: Path, draws: int, repeat: int) -> list[tuple[str, float, float]]:
    """(what, compiled [s], Python reference [s]) for the tune stage's design kernels:
    the Monte Carlo's step metrics and grid margins, and the optimiser's cost."""
    centre = artefacts.read(out / "identify.h5", "identify").results["model"]
    tune = artefacts.read(out / "tune.h5", "tune")
    ctrls = load_controllers(tune)
    pids = [c for c in ctrls.values() if type(c) is PID]
    ts = pids[0].sample_time
    s = RobustnessSettings(draws=draws)
    factors = rb.draw_factors(s, np.random.default_rng(0))
    base = LinearModel(**centre)
    models = [
        base.with_(**{k: centre[k] * float(f) for k, f in zip(s.spreads, row, strict=True)})
        for row in factors
    ]
    plants = discretise_models(models, ts)
    r = np.full(int(round(1.0 / ts)) + 1, 1.0)
    t = np.arange(r.size) * ts
    sim = control_kernels.simulate_batch(plants, pids[0], r)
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
            per_call(lambda: control_design.margins_on_grid_many(plants, pids), repeat),
            per_call(
                lambda: control_design.margins_on_grid_many(plants, pids, compiled=False), repeat
            ),
        ),
        (
            f"ZOH discretisation of {draws} drawn plants (bit for bit)",
            per_call(lambda: discretise_models(models, ts), repeat),
            per_call(lambda: [discretise_plant(m, ts) for m in models], repeat),
        ),
        (
            "optimiser cost, one evaluation (bit for bit)",
            per_call(lambda: control_design.step_cost(plants[0], pids[0], **kw), 20 * repeat),
            per_call(lambda: control_design.step_cost(plants[0], ref_pid, **kw), 5 * repeat),
        ),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--manifest", default="paper")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--draws", type=int, default=1000)
    ap.add_argument("--smoke", action="store_true", help="the smallest run: quick, once, 20 draws")
    args = ap.parse_args()
    if args.smoke:
        args.manifest, args.repeat, args.draws = "quick", 1, 20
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
        noop = run_cpu([*hydro, "run-all", args.manifest, "--output", str(out)], args.repeat, ENV)
        loops = kernels(out, args.repeat)
        mc = robustness(out, args.draws)
        design = design_kernels(out, args.draws, args.repeat)
        stick = yardstick(args.repeat, ENV)
    print(f"machine: {machine()}; median of {args.repeat} runs")
    print(f'yardstick: `python -c "{YARDSTICK}"` = {stick:.2f} s CPU')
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
    print("| what | wall [s] | CPU [s] | CPU / yardstick |")
    print("|---|---:|---:|---:|")
    print(f"| robustness Monte Carlo, {args.draws} draws x 3 controllers, serial | {mc:.2f} | | |")
    rows = [
        (f"`hydrocli run-all --force` ({args.manifest}), into an empty folder", total, total_cpu),
        ("the same over its own output (figures kept)", *over),
        ("`hydrocli run-all` (everything up to date)", *noop),
    ]
    for name, s, c in rows:
        print(f"| {name} | {s:.2f} | {c:.2f} | {c / stick:.1f} |")
    for stage, s in stage_s.items():
        print(f"| stage {stage} (forced, into an empty folder; figures included) | {s:.2f} | | |")
    print()
    print(f"load average after: {load()}")
    shutil.rmtree(_TMP, ignore_errors=True)


if __name__ == "__main__":
    main()
