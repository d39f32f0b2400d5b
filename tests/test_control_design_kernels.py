"""Compiled design kernels (hydrocli.control.design_kernels) against the readable reference."""

import numpy as np
import pytest

from hydrocli.control import design
from hydrocli.control import design_kernels as dk
from hydrocli.control.closed_loop import step_response
from hydrocli.control.metrics import step_metrics
from hydrocli.control.pid import PID, discretise_models, discretise_plant
from hydrocli.manifest import Bench
from hydrocli.plant.linear import from_physical
from hydrocli.stages.physics import from_bench

TS = 1e-3
#: the bench's linearised plant with its spool lag, and a softer, slower and a stiffer one
BASE = from_physical(from_bench(Bench()), valve_lag=True)
PLANTS = [
    discretise_plant(BASE.with_(**change), TS)
    for change in (
        {},
        {"K_q": 0.6 * BASE.K_q, "omega_h": 0.7 * BASE.omega_h, "xi_h": 0.3 * BASE.xi_h},
        {"K_q": 1.6 * BASE.K_q, "omega_h": 1.3 * BASE.omega_h, "omega_r": 2.0 * BASE.omega_r},
    )
]
#: stable, lightly damped, saturating, unstable, divergent; filter on and off; delay 0 and 1
PIDS = [
    PID(9.0, 0.9, 0.2, TS),
    PID(9.0, 0.9, 0.2, TS, derivative_filter=0.002, delay=1),
    PID(30.0, 0.05, 0.6, TS, output_limit=2.0),
    PID(1.0, 0.01, 0.0, TS, derivative_filter=0.01),
    PID(200.0, 5.0, 0.0, TS),
    PID(5.0, 0.3, 2.0, TS, derivative_filter=0.0005, delay=1),
    PID(400.0, 5.0, 0.0, TS, output_limit=1e308),  # diverges to inf: no metrics
]


def bits(m):
    """A StepMetrics as bytes: equal means bit for bit (NaN where NaN)."""
    return np.array([float(v) for v in m.as_dict().values()]).tobytes()


@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 127, 128, 129, 136, 255, 256, 1000, 1001, 4097])
def test_pairwise_sum_is_numpys_sum_bit_for_bit(n):
    rng = np.random.default_rng(n)
    a = rng.standard_normal(n) * 10.0 ** rng.uniform(-8, 8, n)
    assert dk._pairwise_sum(a, 0, n) == np.sum(a)
    if n > 3:
        assert dk._pairwise_sum(a, 3, n - 3) == np.sum(a[3:])


def responses(n=1001):
    """Step responses of every kind the metrics distinguish."""
    rng = np.random.default_rng(0)
    t = np.arange(n) * TS
    out = []
    for k in range(60):
        y = 1 - np.exp(-t * rng.uniform(1, 50)) * np.cos(t * rng.uniform(0, 200))
        kind = k % 6
        if kind == 1:
            y = 0.5 * y  # never reaches the reference
        elif kind == 2:
            y = np.zeros(n)  # no step at all
        elif kind == 3:
            y = y + 0.05 * np.sin(300 * t)  # never settles
        elif kind == 4:
            y = 0.3 - y  # a step down, from a preload
        elif kind == 5:
            y = y.copy()
            y[n // 2] = np.nan
        out.append(y)
    return t, np.array(out), rng.standard_normal((len(out), n))


@pytest.mark.parametrize("reference", ["unit", "level", "changing"])
def test_step_metrics_rows_are_step_metrics_bit_for_bit(reference):
    t, Y, U = responses()
    r = {
        "unit": np.ones(t.size),
        "level": np.full(t.size, 2.5),
        "changing": np.where(t > 0.3, 1.0, 0.2),
    }[reference]
    rows = dk.step_metrics_rows(t, Y, r, U)
    for i in range(len(Y)):
        assert bits(dk.as_step_metrics(rows[i])) == bits(step_metrics(t, Y[i], r=r, u=U[i]))


def test_step_metrics_rows_refuse_mismatched_times():
    with pytest.raises(ValueError, match="one length"):
        dk.step_metrics_rows(np.arange(5.0), np.zeros((2, 4)), np.ones(4), np.zeros((2, 4)))


@pytest.mark.parametrize("plant", range(len(PLANTS)))
@pytest.mark.parametrize("pid", range(len(PIDS)))
def test_pid_step_metrics_are_those_of_the_step_response(plant, pid):
    p, c = PLANTS[plant], PIDS[pid]
    out = step_response(p, c, amplitude=1.5, duration=0.6)
    got = dk.pid_step_metrics(p, c, 1.5, 0.6)
    if not np.all(np.isfinite(out["y"])):
        assert got is None
        return
    assert got is not None
    assert bits(got) == bits(step_metrics(out["t"], out["y"], r=1.5, u=out["u"]))


def stable_loops():
    for p in PLANTS:
        for c in PIDS:
            M = design.closed_loop_matrix(p, c)
            if np.all(np.abs(np.linalg.eigvals(M)) < 1.0 - 1e-9):
                yield p, c, M


def test_compiled_gramian_agrees_with_the_reference():
    loops = list(stable_loops())
    assert len(loops) >= 8
    for p, c, M in loops:
        Q = np.outer(M[-1], M[-1]) + np.eye(M.shape[0])
        ref = design._gramian(M, Q)
        atol = 1e-12 * np.abs(ref).max()
        np.testing.assert_allclose(dk.gramian(M, Q), ref, rtol=1e-12, atol=atol)
        ng = design._noise_gain(p, c, M, dk.gramian)
        assert ng == pytest.approx(design.noise_gain(p, c), rel=1e-12)
        kp, ki, kd = c.gains
        ce = kp + ki + kd * (1 - c.alpha)
        est = dk.noise_gain_estimate(M, p[1], ce, c.alpha, c.delay)
        assert est == pytest.approx(design.noise_gain(p, c), rel=1e-12)


def reference_cost(model, pid, **kw):
    """step_cost as written before the compiled pieces: the readable Python arithmetic."""
    poles = design.closed_loop_poles(model, pid)
    if not np.all(np.abs(poles) < 1.0 - 1e-9):
        return 1e6
    out = step_response(model, pid, amplitude=kw["amplitude"], duration=kw["duration"])
    if not np.all(np.isfinite(out["y"])):
        return 1e6
    m = step_metrics(out["t"], out["y"], r=kw["amplitude"], u=out["u"])
    cost = m.itae / (abs(kw["amplitude"]) * kw["duration"] ** 2 / 2.0)
    cost += design.PENALTY * max(0.0, m.overshoot - kw["overshoot_max"]) / 100.0
    cost += design.PENALTY * max(0.0, m.control_peak - kw["effort_max"]) / kw["effort_max"]
    if not m.settled:
        cost += design.PENALTY * 0.1
    cost += design.PENALTY * max(0.0, kw["damping_min"] - design.worst_damping(poles, TS))
    ng, lim = design.noise_gain(model, pid), kw["noise_gain_max"]
    return float(cost + design.PENALTY * max(0.0, ng - lim) / lim)


@pytest.mark.parametrize("limit", [0.3, 1.0, 3.0])
def test_step_cost_is_the_reference_cost_bit_for_bit(limit):
    """Noise limits below, near and above the loops' noise gains: every penalty branch."""
    active = 0
    for p, c, _ in stable_loops():
        ng = design.noise_gain(p, c)
        kw = dict(amplitude=1.0, duration=0.6, overshoot_max=5.0, effort_max=8.0)
        kw.update(damping_min=0.3, noise_gain_max=limit * ng)
        assert design.step_cost(p, c, **kw) == reference_cost(p, c, **kw)
        active += limit < 1.0
    for p in PLANTS:  # unstable loops cost the same flat 1e6
        kw = dict(amplitude=1.0, duration=0.6, overshoot_max=5.0, effort_max=8.0)
        kw.update(damping_min=0.3, noise_gain_max=1.0)
        assert design.step_cost(p, PIDS[4], **kw) == reference_cost(p, PIDS[4], **kw)
    assert limit >= 1.0 or active


def test_compiled_grid_margins_agree_with_the_reference():
    """Stable, unstable (NaN), no-crossing (inf) loops; delay 0 and 1; filter on and off."""
    plants = [discretise_plant(BASE.with_(K_q=BASE.K_q * f), TS) for f in (0.05, 0.5, 1.0, 3.0)]
    plants += PLANTS
    pids = PIDS + [PID(1e-3, 1e-7, 0.0, TS), PID(0.3, 40.0, 0.0, TS, delay=1)]
    got = np.array(design.margins_on_grid_many(plants, pids))
    ref = np.array(design.margins_on_grid_many(plants, pids, compiled=False))
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
    np.testing.assert_array_equal(np.isinf(got), np.isinf(ref))
    finite = np.isfinite(ref)
    assert np.isnan(ref).any() and np.isinf(ref).any() and finite.sum() > 20
    np.testing.assert_allclose(got[finite], ref[finite], rtol=1e-12)


def test_compiled_grid_margins_of_a_plant_do_not_depend_on_the_batch():
    many = design.margins_on_grid_many(PLANTS, PIDS[:2])
    for i, p in enumerate(PLANTS):
        one = design.margins_on_grid_many([p], PIDS[:2])
        np.testing.assert_array_equal(np.array([m[i] for m in many]), np.array([m[0] for m in one]))


@pytest.mark.parametrize("pid", range(len(PIDS)))
def test_stacked_closed_loop_matrices_are_each_plants_own(pid):
    plants = PLANTS + [discretise_plant(BASE.with_(K_q=BASE.K_q * f), TS) for f in (0.1, 3.0)]
    M = design._closed_loop_matrices(plants, PIDS[pid])
    for i, p in enumerate(plants):
        assert M[i].tobytes() == design.closed_loop_matrix(p, PIDS[pid]).tobytes()
    eig = np.linalg.eigvals(M)
    assert all(eig[i].tobytes() == np.linalg.eigvals(M[i]).tobytes() for i in range(len(M)))


def drawn_models(count=40):
    rng = np.random.default_rng(5)
    out = []
    for i in range(count):
        f = 1.0 + 0.2 * rng.standard_normal(5)
        m = BASE.with_(
            K_q=BASE.K_q * f[0], omega_r=BASE.omega_r * f[1], omega_h=BASE.omega_h * f[2],
            xi_h=BASE.xi_h * f[3], tau_v=0.0 if i % 3 == 0 else BASE.tau_v * f[4],
        )  # fmt: skip
        out.append(m)
    return out


def test_num_den_is_the_polynomial_product():
    for m in drawn_models():
        num, den = m.num_den()
        ref = np.polymul(
            [1.0 / m.omega_r, 1.0], [1.0 / m.omega_h**2, 2.0 * m.xi_h / m.omega_h, 1.0]
        )
        if m.tau_v > 0:
            ref = np.polymul(ref, [m.tau_v, 1.0])
        assert den.tobytes() == ref.tobytes()


def test_discretised_models_are_each_models_own_bit_for_bit():
    """Two model orders (with and without the spool lag) and a numerator scipy trims."""
    models = drawn_models() + [BASE.with_(K_q=1e-30)]
    with pytest.warns(Warning, match="Badly conditioned"):
        got = discretise_models(models, TS)
    with pytest.warns(Warning, match="Badly conditioned"):
        ref = [discretise_plant(m, TS) for m in models]
    assert len(got) == len(ref)
    for p, q in zip(got, ref, strict=True):
        assert [np.asarray(x).tobytes() for x in p] == [np.asarray(x).tobytes() for x in q]
        assert isinstance(p[3], float) and p[1].ndim == 1 and p[2].ndim == 1


@pytest.mark.parametrize("plant", range(len(PLANTS)))
@pytest.mark.parametrize("pid", range(len(PIDS)))
def test_cost_terms_are_the_loop_matrix_and_the_step_metrics(plant, pid):
    p, c = PLANTS[plant], PIDS[pid]
    M, m = dk.pid_cost_terms(p, c, 1.5, 0.6)
    assert M.tobytes() == design.closed_loop_matrix(p, c).tobytes()
    ref = dk.pid_step_metrics(p, c, 1.5, 0.6)
    assert (m is None) == (ref is None)
    assert m is None or bits(m) == bits(ref)
