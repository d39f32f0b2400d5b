"""Compiled closed loops (hydrocli.control.kernels) against the readable Python reference."""

import control
import numpy as np
import pytest

from hydrocli.control import kernels
from hydrocli.control.bppid import BPPID, init_weights, model_jacobian
from hydrocli.control.closed_loop import simulate_loop
from hydrocli.control.pid import PID, discretise_plant
from hydrocli.daq import protocol as P
from hydrocli.daq.loop import Interlocks, run_loop
from hydrocli.daq.target import SimulatorTarget
from hydrocli.errors import DAQError
from hydrocli.manifest import Bench
from hydrocli.plant.nonlinear import NonlinearPlant
from hydrocli.stages.physics import from_bench

TS = 1e-3
N = 800
# a third-order force loop like the identified one (V -> V): slow leakage pole, hydraulic pair
TF = control.tf([1.6e6], [1.0, 140.0, 1.2e5, 1.5e6])
PLANT = discretise_plant(TF, TS)
RTOL = 1e-12


def rel(a, b):
    """Largest difference relative to the reference signal's largest magnitude."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def scenario(kind):
    rng = np.random.default_rng(7)
    r = np.full(N, 1.0)
    noise = dist = change = None
    if kind == "steps":
        r[N // 3 :], r[2 * N // 3 :] = 3.0, -2.0
    elif kind == "noise":
        noise = 0.02 * rng.normal(size=N)
        dist = np.where(np.arange(N) > N // 2, 0.5, 0.0)
    elif kind == "plant_change":
        change = (N // 2 * TS, discretise_plant(0.5 * TF, TS))
    elif kind == "saturation":  # far beyond what the output limit can reach, then back
        r[: N // 2], r[N // 2 :] = 40.0, 0.5
    return r, noise, dist, change


KINDS = ("steps", "noise", "plant_change", "saturation")


def bppid(sensitivity, learning, limit=24.0):
    w = init_weights(12, np.random.default_rng(3), 0.5)
    sens = model_jacobian(PLANT, TS) if sensitivity == "model" else "sign"
    return BPPID(
        TS, 12, (0, 20), (0, 2), (0, 1), 5.0, 0.05, sens, limit, 0.002, 10.0,
        weights=w, learning=learning,
    )  # fmt: skip


def both(make, kind):
    r, noise, dist, change = scenario(kind)
    fast, ref = make(), make()
    a = simulate_loop(PLANT, fast, r, TS, noise, dist, change)
    b = simulate_loop(PLANT, ref, r, TS, noise, dist, change, compiled=False)
    return a, b, fast, ref


@pytest.mark.parametrize("kind", KINDS)
def test_pid_kernel_matches_the_reference(kind):
    a, b, fast, ref = both(lambda: PID(9.0, 0.9, 0.2, TS, 24.0, 0.002), kind)
    for k in ("y", "u", "e", "gains"):
        assert rel(a[k], b[k]) <= RTOL, k
    assert np.allclose(fast.state(), ref.state(), rtol=RTOL, atol=1e-15)
    if kind == "saturation":  # the limit and the conditional integration were exercised
        assert np.sum(np.abs(b["u"]) == 24.0) > 10


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("sensitivity", ["model", "sign"])
@pytest.mark.parametrize("learning", [True, False])
def test_bppid_kernel_matches_the_reference(kind, sensitivity, learning):
    a, b, fast, ref = both(lambda: bppid(sensitivity, learning), kind)
    for k in ("y", "u", "e", "gains"):
        assert rel(a[k], b[k]) <= RTOL, k
    for k in ref.weights:
        assert rel(fast.weights[k], ref.weights[k]) <= RTOL, k
        # the momentum term is the last (tiny) weight increment: compared on the weights' scale
        scale = np.max(np.abs(ref.weights[k]))
        assert np.max(np.abs(fast.velocity[k] - ref.velocity[k])) <= RTOL * scale, k
    moved = not np.array_equal(ref.weights["W1"], bppid(sensitivity, learning).weights["W1"])
    assert moved == learning  # frozen weights stay, learning ones move
    if kind == "saturation":
        assert np.sum(np.abs(b["u"]) == 24.0) > 10


def test_unpacked_state_continues_like_the_reference():
    """After a compiled half-run, the unpacked controller carries on as the reference does."""
    r = scenario("steps")[0][: N // 2]
    fast, ref = bppid("sign", True), bppid("sign", True)
    out = kernels.simulate_batch([PLANT], fast, r)
    kernels.unpack(fast, *(a[0] for a in out["state"]))
    simulate_loop(PLANT, ref, r, TS, compiled=False)
    assert rel(fast.gains, ref.gains) <= RTOL
    for y in (0.9, 1.1, 1.05, 0.2):  # learning needs the cached pass, y(k-1), u(k-2)
        assert fast.update(3.0, y) == pytest.approx(ref.update(3.0, y), rel=RTOL)
    assert rel(fast.weights["W1"], ref.weights["W1"]) <= RTOL


def test_batch_rows_are_independent_and_start_from_the_same_state():
    plants = [discretise_plant(g * TF, TS) for g in (0.7, 1.0, 1.3)]
    r = np.array([np.full(N, a) for a in (1.0, 2.0, 0.5)])
    batch = kernels.simulate_batch(plants, bppid("model", True), r)
    for i, p in enumerate(plants):
        one = simulate_loop(p, bppid("model", True), r[i], TS)
        for k in ("y", "u", "gains"):
            np.testing.assert_array_equal(batch[k][i], one[k])
    assert not np.allclose(batch["y"][0], batch["y"][2])
    with pytest.raises(ValueError, match="one state size"):
        kernels.simulate_batch(
            [PLANT, discretise_plant(control.tf([1.0], [1.0, 1.0]), TS)],
            PID(1.0, 0.1, 0.0, TS),
            np.ones(5),
        )


# --------------------------------------------------------------------------- bench target
RATE = 1000.0


class _RefPID(PID):
    """Forces the per-sample Python loop (no kernel for a subclass)."""


class _RefBPPID(BPPID):
    pass


def simulator(noise=5.0):
    t = SimulatorTarget(NonlinearPlant(from_bench(Bench())), np.random.default_rng(4), noise, 100.0)
    t.configure(P.Configure(RATE, valve_limit=24.0))
    t.start()
    return t


def profile():
    return np.r_[np.zeros(50), np.full(300, 5000.0), np.full(250, 2000.0)]


def locks(force_limit=1.05e4):
    return Interlocks(force_limit, 9e6, 1e4, 0.05, stuck_samples=50, stuck_error=200.0)


def bench_pair(fast, ref, lock):
    out = []
    for c in (fast, ref):
        target = simulator()
        try:
            res = run_loop(target, c, profile(), K_fF=1e-3, interlocks=lock, host_timing=False)
            out.append((res.data, None))
        except DAQError as exc:
            out.append((None, str(exc)))
    return out


def test_bench_kernel_pid_equals_the_python_loop_exactly():
    (a, _), (b, _) = bench_pair(
        PID(9.0, 0.9, 0.2, 1 / RATE), _RefPID(9.0, 0.9, 0.2, 1 / RATE), locks()
    )
    assert set(a) == set(b) and len(a["seq"]) == 600
    for k in a:  # same arithmetic in the same order: identical
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_bench_kernel_bppid_matches_the_python_loop():
    w = init_weights(12, np.random.default_rng(3), 0.5)
    kw = dict(weights=w, learning=True, sensitivity=0.5, learning_rate=1.0, signal_scale=10.0)
    (a, _), (b, _) = bench_pair(BPPID(1 / RATE, **kw), _RefBPPID(1 / RATE, **kw), locks())
    for k in a:
        assert rel(a[k], b[k]) <= RTOL, k
    assert np.ptp(b["kp"]) > 0


def test_bench_kernel_trips_like_the_python_loop():
    (a, ea), (b, eb) = bench_pair(
        PID(9.0, 0.9, 0.2, 1 / RATE), _RefPID(9.0, 0.9, 0.2, 1 / RATE), locks(3000.0)
    )
    assert a is None and b is None
    assert ea == eb and "interlock: force" in ea and "beyond the +/-3000 N" in ea


def test_structured_model_discretises_to_the_same_numbers_as_python_control():
    """The direct scipy ZOH of a LinearModel (one per Monte Carlo draw) is python-control's."""
    from hydrocli.plant.linear import LinearModel, zoh

    base = LinearModel(0.03375, 1 / 0.81, 3e-4, 1.5e-11, 2.155e-3, 1e-3, 79.3, 2.4, 244.0, 0.2, 0.6)
    rng = np.random.default_rng(1)
    for f in 1.0 + 0.2 * rng.standard_normal((50, 3)):
        m = base.with_(
            K_q=base.K_q * f[0], omega_r=base.omega_r * f[1], omega_h=base.omega_h * f[2]
        )
        d = zoh(m.tf(), TS)
        fast = discretise_plant(m, TS)
        for a, b in zip(fast[:3], (d.A, d.B[:, 0], d.C[0]), strict=True):
            np.testing.assert_array_equal(a, b)
        assert fast[3] == d.D[0, 0]


# --------------------------------------------------------------------------- computation delay
@pytest.mark.parametrize("kind", KINDS)
def test_pid_kernel_with_a_computation_delay_matches_the_reference(kind):
    a, b, fast, ref = both(lambda: PID(9.0, 0.9, 0.2, TS, 24.0, 0.002, delay=1), kind)
    for k in ("y", "u", "e", "gains"):
        assert rel(a[k], b[k]) <= RTOL, k
    assert fast._held == pytest.approx(ref._held, rel=RTOL, abs=1e-15)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("learning", [True, False])
def test_bppid_kernel_with_a_computation_delay_matches_the_reference(kind, learning):
    def make():
        c = bppid("model", learning)
        c.delay = 1
        return c

    a, b, fast, ref = both(make, kind)
    for k in ("y", "u", "e", "gains"):
        assert rel(a[k], b[k]) <= RTOL, k
    for k in ref.weights:
        assert rel(fast.weights[k], ref.weights[k]) <= RTOL, k


def test_delay_shifts_the_output_by_one_sample():
    """Same controller, same measurements: the delayed output is the undelayed one, a sample
    later (0 V first)."""
    y = np.random.default_rng(1).normal(size=50)
    for make in (lambda d: PID(9.0, 0.9, 0.2, TS, 24.0, 0.002, delay=d),
                 lambda d: BPPID(TS, weights=init_weights(12, np.random.default_rng(3)),
                                 learning=False, delay=d)):  # fmt: skip
        now, late = make(0), make(1)
        u0 = [now.update(1.0, v) for v in y]
        u1 = [late.update(1.0, v) for v in y]
        assert u1[0] == 0.0 and u1[1:] == u0[:-1]


def test_bench_kernel_with_delay_equals_the_python_loop():
    (a, _), (b, _) = bench_pair(
        PID(9.0, 0.9, 0.2, 1 / RATE, delay=1), _RefPID(9.0, 0.9, 0.2, 1 / RATE, delay=1), locks()
    )
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert a["valve"][0] == 0.0 and a["valve"][1] != 0.0


def test_delay_round_trips_through_settings():
    from hydrocli.control.store import from_settings, settings_of

    for c in (PID(1.0, 0.1, 0.0, TS, delay=1), BPPID(TS, delay=1)):
        assert from_settings(settings_of(c)).delay == 1
    with pytest.raises(ValueError, match="0 or 1"):
        PID(1.0, 0.1, 0.0, TS, delay=2)


SPECIALISED = {
    "pid": lambda: PID(9.0, 0.9, 0.2, TS, 24.0, 0.002),
    "pid_delay_saturating": lambda: PID(30.0, 0.9, 0.0, TS, 2.0, 0.0, 1),
    "bppid_sign": lambda: bppid("sign", True),
    "bppid_model_frozen": lambda: bppid("model", False),
    "bppid_model_saturating": lambda: bppid("model", True, limit=2.0),
    "bppid_delay": lambda: _delayed(bppid("sign", True)),
}


def _delayed(c):
    c.delay = 1
    return c


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", list(SPECIALISED))
def test_specialised_rows_are_the_per_sample_loop_bit_for_bit(kind, name, monkeypatch):
    """_pid_rows / _bppid_rows against the loop through controller_step, row by row."""
    r, noise, dist, change = scenario(kind)
    plants = [PLANT, discretise_plant(0.7 * TF, TS)]
    changes = [None, (N // 2, change[1])] if change else None
    if name == "bppid_model_frozen":
        plants.append(discretise_plant(1.3 * TF, TS))
        changes = changes and changes + [None]
    fast = kernels.simulate_batch(plants, SPECIALISED[name](), r, noise, dist, changes)
    monkeypatch.setattr(kernels, "_linear_rows", kernels._generic_rows)
    slow = kernels.simulate_batch(plants, SPECIALISED[name](), r, noise, dist, changes)
    for key in ("y", "u", "e", "gains"):
        assert fast[key].tobytes() == slow[key].tobytes(), key
    for a, b in zip(fast["state"], slow["state"], strict=True):
        assert a.tobytes() == b.tobytes()
    assert np.ptp(fast["gains"][0, :, 0]) > 0 or name.startswith("pid") or "frozen" in name
