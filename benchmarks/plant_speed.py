"""Speed and accuracy of the nonlinear plant simulator against general-purpose peers.

The paper sweep: 11 relief pressures x 10 step forces (1-10 kN), 1 s each, closed loop with the
paper manifest's PID (1 ms sample), the same compiled right-hand side for every method.

* ours: hydrocli.plant.nonlinear.simulate_closed_loop (numba fixed-step RK4, default step);
* scipy: solve_ivp LSODA restarted every sample (the held command jumps there), at the
  loosest tolerance whose max force error stays <= 1 N;
* python-control: an ``nlsys`` integrated by ``input_output_response`` every sample (its
  default RK45 solver), at the loosest tolerance within 1 N.

The reference is the same RK4 at dt = 1e-5 s, itself checked against Radau (rtol 1e-10) on
a few scenarios.  The peers are slow: by default they run all 110 scenarios (~2 min);
``--subset 11`` times them on 11 spread scenarios and scales the time to all 110 (the cost
per scenario does not depend on the others).

Wall times are medians over ``--repeats`` (ours, default 5) and ``--peer-repeats`` (default 1).

Run:  python benchmarks/plant_speed.py [--repeats 5] [--peer-repeats 1] [--subset 11] [--markdown]
      python benchmarks/plant_speed.py --smoke     # the smallest run: does it still work?

The machine, the date and a yardstick measured in the same run (:mod:`yardstick`) are printed
with the table.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numba
import numpy as np
from yardstick import YARDSTICK, machine, yardstick

from hydrocli import manifest
from hydrocli.control import reference
from hydrocli.plant import nonlinear as nl
from hydrocli.stages import params
from hydrocli.stages.physics import from_bench

TOLERANCES = (1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
LIMIT_N = 1.0


def scenarios(paper: manifest.Manifest, duration: float, ts: float):
    """(plant, cracking settings, reference forces (n, N)) of the paper manifest's sweep."""
    sweep = paper.stages["pressure_sweep"]
    plant = from_bench(paper.bench)
    supply = np.repeat(np.asarray(sweep.pressures), len(sweep.forces))
    forces = np.tile(np.asarray(sweep.forces), len(sweep.pressures))
    n = int(round(duration / ts))
    return plant, nl.cracking_for_supply(plant, supply), np.repeat(forces[:, None], n, axis=1)


def timed(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def peer_batch(fn, idx, cracking, ref) -> tuple[float, np.ndarray]:
    t0 = time.perf_counter()
    out = np.stack([fn(ref[i], float(cracking[i])) for i in idx])
    return time.perf_counter() - t0, out


def loosest(fn, idx, cracking, ref, exact) -> tuple[float, float]:
    """Loosest tolerance with max force error <= 1 N on the (hard) scenarios ``idx``."""
    for tol in TOLERANCES:
        _, out = peer_batch(lambda r, c, t=tol: fn(r, c, t), idx, cracking, ref)
        err = float(np.max(np.abs(out - exact[idx])))
        print(f"    tol {tol:.0e}: max error {err:.3g} N")
        if err <= LIMIT_N:
            return tol, err
    return TOLERANCES[-1], err


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="repeats for our timing (median)")
    ap.add_argument(
        "--subset",
        type=int,
        default=0,
        help="time the peers on this many spread scenarios, scaled (0 = all 110)",
    )
    ap.add_argument(
        "--peer-repeats",
        type=int,
        default=1,
        help="repeats for the peers' timing (median; they take minutes each)",
    )
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds per scenario")
    ap.add_argument("--markdown", action="store_true", help="also print a README table")
    ap.add_argument(
        "--smoke", action="store_true", help="the smallest run: 0.05 s, peers on 2 scenarios"
    )
    a = ap.parse_args()
    if a.smoke:
        a.repeats, a.subset, a.duration, a.markdown = 1, 2, 0.05, True

    paper = manifest.load("paper", stages=params)
    ctrl = paper.controller
    ts = float(ctrl.sample_time)
    plant, cracking, ref = scenarios(paper, a.duration, ts)
    n = ref.shape[0]
    print(
        f"paper sweep: {n} scenarios x {a.duration:g} s, sample {ts * 1e3:g} ms, "
        f"numba threads {numba.get_num_threads()}"
    )

    nl.simulate_closed_loop(plant, ctrl, ref[:2], cracking[:2])  # compile / load the cache
    exact = nl.simulate_closed_loop(plant, ctrl, ref, cracking, dt=1e-5).force
    chk = [0, 9, n - 1]  # lowest pressure 1 kN / 10 kN, highest 10 kN
    radau = np.stack(
        [
            reference.closed_loop(
                plant, ctrl, ref[i], float(cracking[i]), method="Radau", rtol=1e-10
            )
            for i in chk
        ]
    )
    print(
        f"reference RK4 dt=1e-5 s vs Radau rtol 1e-10 ({len(chk)} scenarios): "
        f"max {np.max(np.abs(radau - exact[chk])):.2e} N"
    )

    rows = []
    t_ours, res = timed(lambda: nl.simulate_closed_loop(plant, ctrl, ref, cracking), a.repeats)
    h, _ = nl.substeps(ts)
    err_ours = float(np.max(np.abs(res.force - exact)))
    rows.append(
        ("hydrocli numba RK4 (all threads)", f"dt = {h * 1e6:g} us", t_ours, False, err_ours)
    )
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    t_one, _ = timed(lambda: nl.simulate_closed_loop(plant, ctrl, ref, cracking), a.repeats)
    numba.set_num_threads(before)
    rows.append(("hydrocli numba RK4 (1 thread)", f"dt = {h * 1e6:g} us", t_one, False, err_ours))

    idx = (
        np.unique(np.linspace(0, n - 1, a.subset).round().astype(int)) if a.subset else np.arange(n)
    )
    hard = np.array([9, n - 1])  # the 10 kN steps at both ends of the pressure range

    peers = {
        "scipy solve_ivp LSODA": lambda r, c, t: reference.closed_loop(
            plant, ctrl, r, c, method="LSODA", rtol=t, atol=t * reference.state_scale()
        ),
        "python-control nlsys (RK45)": lambda r, c, t: reference.closed_loop_nlsys(
            plant, ctrl, r, c, method="RK45", rtol=t
        ),
    }
    for name, fn in peers.items():
        print(f"{name}: tolerance search on the 10 kN steps at both ends")
        tol, _ = loosest(fn, hard, cracking, ref, exact)
        walls = []
        for _ in range(a.peer_repeats):
            w, out = peer_batch(lambda r, c, f=fn, t=tol: f(r, c, t), idx, cracking, ref)
            walls.append(w)
        wall = statistics.median(walls)
        err = float(np.max(np.abs(out - exact[idx])))
        rows.append((name, f"rtol = {tol:.0e}", wall * n / idx.size, idx.size < n, err))

    print()
    print(
        f"{'method':34s} {'setting':14s} {'sweep [s]':>10s} {'vs ours':>8s} "
        f"{'vs 1 thr':>8s} {'max |dF| [N]':>13s}"
    )
    for name, setting, wall, extrap, err in rows:
        mark = "*" if extrap else " "
        print(
            f"{name:34s} {setting:14s} {wall:9.3f}{mark} {wall / t_ours:7.1f}x "
            f"{wall / t_one:7.1f}x {err:13.3g}"
        )
    if any(r[3] for r in rows):
        print(f"* timed on {idx.size} of {n} scenarios, scaled to {n}")
    if a.markdown:
        print(f"\nmachine: {machine()}")
        print(f'yardstick: `python -c "{YARDSTICK}"` = {yardstick(3):.2f} s CPU')
        print(
            "\n| method | setting | paper sweep wall time [s] | slower than ours "
            "(all threads / 1 thread) | max force error [N] |"
        )
        print("|---|---|---:|---:|---:|")
        for name, setting, wall, extrap, err in rows:
            w = f"{wall:.3f}" + (" (scaled)" if extrap else "")
            print(
                f"| {name} | {setting} | {w} | {wall / t_ours:.1f}x / {wall / t_one:.1f}x "
                f"| {err:.2g} |"
            )


if __name__ == "__main__":
    main()
