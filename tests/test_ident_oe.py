"""Output-error NLS: recovers known parameters within their standard errors; reports failure."""

import numpy as np
import pytest

from hydrocli import signals
from hydrocli.ident.model import PlainTF, Structured, simulate
from hydrocli.ident.oe import OutputErrorNLS
from hydrocli.manifest import Bench
from hydrocli.plant.linear import from_physical
from hydrocli.stages.physics import from_bench

DT = 0.01


@pytest.fixture(scope="module")
def case():
    """Data of a known model (K_q x0.8, omega_r x30 of nominal) with white output noise."""
    nominal = from_physical(from_bench(Bench()))
    true = nominal.with_(K_q=0.8 * nominal.K_q, omega_r=30 * nominal.omega_r)
    t = np.arange(1000) * DT
    rng = np.random.default_rng(11)
    u = signals.random_steps(t, 200, 10.0, -0.5, 0.5, rng)
    y0 = simulate(*true.num_den(), u, DT)
    sigma = 0.02 * y0.std()
    y = y0 + rng.normal(0.0, sigma, y0.size)
    return nominal, true, u, y, sigma


@pytest.mark.parametrize("initial", ["zero", "estimated"])
def test_recovers_known_parameters(case, initial):
    nominal, true, u, y, sigma = case
    s = Structured(nominal, ("K_q", "omega_r"))
    oe = OutputErrorNLS(s, initial=initial).fit(u, y, DT, s.theta0)  # start far off (x1.25, /30)
    e = oe.estimate_
    assert e.converged
    truth = np.array([true.K_q, true.omega_r])
    # Tolerance from the estimator's own standard errors: 4 sigma (a 1e-4 chance per parameter
    # for a correct estimator); the data are fixed by the seed, so this is deterministic.
    assert np.all(np.abs(e.values - truth) < 4 * e.std_error)
    assert np.all(e.std_error / truth < 0.05)  # and the data pin them down to a few %
    assert np.all((e.ci95[:, 0] < truth) & (truth < e.ci95[:, 1]))
    # residual std matches the noise that was added
    assert np.sqrt(2 * e.cost / e.dof) == pytest.approx(sigma, rel=0.1)


def test_plain_tf_fit(case):
    nominal, true, u, y, _ = case
    p = PlainTF(2, 3)
    start = p.theta_of(*true.with_(K_q=1.1 * true.K_q, omega_h=0.95 * true.omega_h).num_den())
    oe = OutputErrorNLS(p, initial="zero").fit(u, y, DT, start)
    assert oe.estimate_.converged
    dc_true = true.num_den()[0][-1]
    assert oe.num_[-1] == pytest.approx(dc_true, rel=0.05)


def test_non_convergence_is_reported(case):
    nominal, _, u, y, _ = case
    s = Structured(nominal, ("K_q", "omega_r"))
    e = OutputErrorNLS(s, initial="zero", max_nfev=2).fit(u, y, DT, s.theta0).estimate_
    assert not e.converged
    assert e.status == 0 and "evaluations" in e.message
    assert e.as_dict()["converged"] is False


def test_unidentifiable_reported(case):
    """A zero input carries no information: the standard errors are infinite, not small."""
    nominal, _, u, y, _ = case
    s = Structured(nominal, ("K_q", "omega_r"))
    e = OutputErrorNLS(s, initial="zero").fit(np.zeros_like(u), y * 0, DT, s.theta0).estimate_
    assert not np.all(np.isfinite(e.std_error))
    assert any("not identifiable" in n for n in e.notes)
    assert e.as_dict()["std_error"]["K_q"] is None


def test_start_must_be_positive(case):
    nominal, _, u, y, _ = case
    s = Structured(nominal, ("K_q",))
    with pytest.raises(ValueError, match="positive"):
        OutputErrorNLS(s).fit(u, y, DT, np.array([-1.0]))
