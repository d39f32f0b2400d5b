"""tune robustness: the draws cover the manifest's spreads, the covariance and the audit's
model error; the simulator's linearisation must lie inside the drawn margins (issue 23)."""

from __future__ import annotations

import numpy as np
import pytest

from hydrocli.control import robustness as rb
from hydrocli.manifest import Bench
from hydrocli.plant.linear import from_physical
from hydrocli.stages.base import StageContext
from hydrocli.stages.physics import from_bench
from hydrocli.stages.tune import stage as tune
from hydrocli.stages.tune.robustness import CHECKS
from tests.conftest import PAPER_PID

BASE = {
    "duration": 0.3,
    "controllers": ["pid"],
    "scenarios": [{"name": "unit_step"}],
}
#: The paper run's audit (hydrocli run-all paper, this round): 1.74 dB RMS magnitude error,
#: static gain 32x low, crossover 433 rad/s above the validated 279 rad/s.
AUDIT = {
    "errors": {"rms_magnitude_error_db": 1.74},
    "dc_gain": {"ratio": 0.0311},
    "band": {"high": 278.6},
    "crossover": {"model": 433.3, "linearisation": 429.6},
}


class _Identify:
    """An identify artefact: a structured model, its covariance, an audit of a simulated run."""

    def __init__(self, lm, audit=None):
        num, den = lm.num_den()
        self.data = {"model/num": num, "model/den": den}
        self.results = {
            "model": lm.as_dict(),
            "model_source": "oe_nls",
            "valve_time_constant": lm.tau_v,
            "audit": audit if audit is not None else AUDIT,
            "estimators": {
                "oe_nls": {
                    "parameters": {"K_ce": lm.K_ce, "omega_r": lm.omega_r},
                    "std_error": {"K_ce": 0.01 * lm.K_ce, "omega_r": 0.02 * lm.omega_r},
                    "correlation": [[1.0, 0.4], [0.4, 1.0]],
                }
            },
        }

    def __getitem__(self, k):
        return self.data[k]


def _run(lm, robustness, audit=None):
    p = tune.Params.model_validate({**BASE, "model": "identified", "robustness": robustness})
    ctx = StageContext("tune", Bench(), PAPER_PID, 3, inputs={"identify": _Identify(lm, audit)})
    return tune.run(p, ctx)


def _checks(out):
    return {c["name"]: c for c in out.results["checks"]}


def test_model_error_factors_cover_gain_static_gain_and_the_unvalidated_band():
    names, f, why = rb.model_error_factors(AUDIT, 4000, np.random.default_rng(0), 0.2)
    assert names == ["K_q", "K_ce", "omega_r", "omega_h", "xi_h", "tau_v"]
    assert np.std(np.log(f[:, 0])) == pytest.approx(1.74 * np.log(10) / 20, rel=0.05)
    # K_ce and omega_r move together (the gain above omega_r stays), over 1 .. 1/32
    np.testing.assert_array_equal(f[:, 1], f[:, 2])
    assert f[:, 1].min() == pytest.approx(0.0311, rel=0.05) and f[:, 1].max() <= 1.0
    assert np.std(f[:, 3]) == pytest.approx(0.2, rel=0.05)
    assert "unvalidated band" in why["omega_h"]
    # a loop crossing over inside the validated band adds no unvalidated spread
    inside = {**AUDIT, "crossover": {"model": 100.0}}
    assert "omega_h" not in rb.model_error_factors(inside, 10, np.random.default_rng(0), 0.2)[0]


def test_union_multiplies_what_two_sources_share():
    names, f = rb.union(
        2, [(["a", "b"], np.array([[2.0, 3.0]] * 2)), (["b"], np.full((2, 1), 5.0))]
    )
    assert names == ["a", "b"] and f.tolist() == [[2.0, 15.0]] * 2


def test_auto_draws_the_union_and_says_where_each_spread_came_from():
    lm = from_physical(from_bench(Bench()), valve_lag=True)
    out = _run(lm, {"draws": 60})
    rob = out.results["robustness"]
    assert rob["drawn_from"] == (
        "manifest spreads + covariance of the identified parameters + model error the "
        "identify audit measured"
    )
    assert set(rob["parameters"]) == {"K_q", "omega_r", "omega_h", "xi_h", "K_ce", "tau_v"}
    assert len(rob["sources"]["omega_r"]) == 3  # manifest, covariance, static gain
    assert set(CHECKS[:2]) <= set(_checks(out))  # the two margin checks of the family


def test_linearisation_outside_a_narrow_family_fails_the_check():
    """A model whose gain is 2x the plant's, with only its covariance drawn: the family is
    tight around the wrong loop and the simulator's margins lie outside it."""
    lm = from_physical(from_bench(Bench()), valve_lag=True)
    wrong = lm.with_(K_q=2.0 * lm.K_q)
    out = _run(wrong, {"draws": 40, "draw": "covariance"})
    c = _checks(out)
    assert not c["linearisation_gain_margin_inside_family"]["passed"]
    assert "OUTSIDE" in c["linearisation_gain_margin_inside_family"]["message"]
    assert "linearisation_gain_margin_inside_family" in out.results["checks_failed"]
    truth = out.results["robustness"]["linearisation_margins"]
    assert truth and truth[0]["force"] == 0.0
    # the union of what is known (the audit names the 2x gain error as 6 dB RMS) covers it
    audit = {**AUDIT, "errors": {"rms_magnitude_error_db": 6.0}, "dc_gain": {}}
    covered = _run(wrong, {"draws": 200}, audit)
    assert _checks(covered)["linearisation_gain_margin_inside_family"]["passed"]
