"""Regenerate ``recording_closed_loop.csv`` and ``recording_open_loop.csv`` (from the repo root).

A plant that is *not* hydrocli's model structure: a force servo with a first-order valve lag
(5 ms), a linearised orifice (K_q, K_ce), one compressible chamber pair, a mass-spring-damper
load and Coulomb friction on the piston (200 N, smoothed over 1 mm/s), integrated with 50 us
Euler steps.  ``closed_loop``: a sampled PI (1 ms, kp 0.5, ki 0.01 per sample) drives the
valve from the measured force (20 N rms sensor noise, fed back), the command random steps of
2-8 kN held 0.1 s; recorded at 2 ms with the command column.  ``open_loop``: the same plant
driven by random valve-command steps of +-0.5 V held 20 ms.  The plant's static gain, valve
command [V] -> sensor [V], is K_a K_q A_p K_fF / (i_n K_ce) = ``STATIC_GAIN`` (friction aside).
"""

from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
A_p, V_t, beta, m, B, K = 2.155e-3, 6.57e-4, 3e8, 159.0, 1.55e4, 1e6
K_q, K_ce, tau_v, F_c, v_s = 3.19e-4, 1e-11, 5e-3, 200.0, 1e-3
K_a, i_n, K_fF = 0.03375, 0.81, 1e-3
STATIC_GAIN = K_a * K_q * A_p * K_fF / (i_n * K_ce)
SUB, TS, REC = 5e-5, 1e-3, 2e-3


def simulate(u_of, seconds: float, rng: np.random.Generator, noise: float):
    """Integrate the plant; ``u_of(k, force_measured)`` gives the valve command each 1 ms."""
    x = np.zeros(4)  # spool opening, load pressure, piston position, velocity
    out = []
    per = int(round(TS / SUB))
    u = 0.0
    for k in range(int(round(seconds / TS))):
        f_meas = A_p * x[1] + rng.normal(0.0, noise)
        u = u_of(k, f_meas)
        if k % int(round(REC / TS)) == 0:
            out.append((k * TS, u, f_meas))
        for _ in range(per):
            xv, pL, xp, v = x
            dxv = (K_a * u / i_n - xv) / tau_v
            dpL = 4 * beta / V_t * (K_q * xv - K_ce * pL - A_p * v)
            dv = (A_p * pL - B * v - K * xp - F_c * np.tanh(v / v_s)) / m
            x = x + SUB * np.array([dxv, dpL, v, dv])
    return np.array(out)


def closed_loop(seconds: float = 6.0) -> np.ndarray:
    rng = np.random.default_rng(11)
    hold = int(round(0.1 / TS))
    levels = rng.uniform(2e3, 8e3, int(seconds / 0.1) + 1)
    state = {"u": 0.0, "e": 0.0}
    commands = []

    def pi(k: int, f: float) -> float:
        r = levels[k // hold]
        commands.append(r)
        e = K_fF * (r - f)
        state["u"] = float(np.clip(state["u"] + 0.5 * (e - state["e"]) + 0.01 * e, -24, 24))
        state["e"] = e
        return state["u"]

    rec = simulate(pi, seconds, rng, 20.0)
    cmd = np.array(commands)[:: int(round(REC / TS))]
    return np.column_stack([rec, cmd[: len(rec)]])


def open_loop(seconds: float = 6.0) -> np.ndarray:
    rng = np.random.default_rng(12)
    hold = int(round(0.02 / TS))
    levels = rng.uniform(-0.5, 0.5, int(seconds / 0.02) + 1)
    return simulate(lambda k, f: float(levels[k // hold]), seconds, rng, 20.0)


def main() -> None:
    c = closed_loop()
    rows = [f"{t:.3f},{u:.6f},{f:.3f},{r:.3f}" for t, u, f, r in c]
    (HERE / "recording_closed_loop.csv").write_text(
        "time_s,valve_V,force_N,command_N\n" + "\n".join(rows) + "\n"
    )
    o = open_loop()
    rows = [f"{t:.3f},{u:.6f},{f:.3f}" for t, u, f in o]
    (HERE / "recording_open_loop.csv").write_text(
        "time_s,valve_V,force_N\n" + "\n".join(rows) + "\n"
    )
    print(f"static gain {STATIC_GAIN:.4g} V/V")


if __name__ == "__main__":
    main()
