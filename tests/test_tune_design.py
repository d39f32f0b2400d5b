"""tune: the optimised PID's stated constraints, the computation delay, margins over the
identified covariance."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PAPER_GAINS

from hydrocli.errors import InputError
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant.linear import from_physical
from hydrocli.stages.base import StageContext
from hydrocli.stages.physics import from_bench
from hydrocli.stages.tune import stage as tune

SMALL = {
    "model": "nominal",
    "duration": 0.3,
    "controllers": ["pid", "optimised"],
    "optimiser": {"maxiter": 5, "popsize": 5},
    "scenarios": [{"name": "unit_step"}],
}


def _ctx(inputs=None):
    return StageContext("tune", Bench(), ControllerConfig(**PAPER_GAINS), 7, inputs=inputs or {})


@pytest.fixture(scope="module")
def out():
    return tune.run(tune.Params.model_validate(SMALL), _ctx())


def test_optimised_pid_is_no_noisier_and_no_harder_than_the_manifest_pid(out):
    c = out.results["controllers"]
    lim = c["optimised"]["optimiser"]["constraints"]
    assert lim["noise_gain_max"] == pytest.approx(c["pid"]["noise_gain"])
    assert "manifest PID's peak |u|" in lim["basis"]["effort_max"]
    assert c["optimised"]["noise_gain"] <= 1.02 * lim["noise_gain_max"]
    peak = np.abs(out.datasets["unit_step/optimised/u"].data).max()
    assert peak <= 1.02 * lim["effort_max"]
    assert lim["effort_max"] == pytest.approx(np.abs(out.datasets["unit_step/pid/u"].data).max())
    lo, hi = lim["derivative_filter_range"]
    assert lo <= c["optimised"]["derivative_filter"] <= hi  # searched, within its range
    assert c["optimised"]["hf_gain"] > 0


def test_unconstrained_search_is_noisier(out):
    free = tune.run(
        tune.Params.model_validate(
            {
                **SMALL,
                "optimiser": {
                    "maxiter": 5,
                    "popsize": 5,
                    "noise_gain_max": 1e3,
                    "effort_max": "24 V",
                    "filter_samples": None,
                },
            }
        ),
        _ctx(),
    ).results["controllers"]["optimised"]
    assert free["noise_gain"] > out.results["controllers"]["optimised"]["noise_gain"]


def test_computation_delay_reaches_every_controller_and_the_margins():
    p = {**SMALL, "controllers": ["pid", "bppid"], "bppid": {"credit_seeds": 2}}
    now = tune.run(tune.Params.model_validate(p), _ctx())
    late = tune.run(tune.Params.model_validate({**p, "computation_delay": 1}), _ctx())
    assert late.results["computation_delay"] == 1
    for name in ("pid", "bppid"):
        u = late.datasets[f"unit_step/{name}/u"].data
        assert u[0] == 0.0 and now.datasets[f"unit_step/{name}/u"].data[0] != 0.0
    pm = lambda o: o.results["controllers"]["pid"]["margins"]["phase_margin_deg"]  # noqa: E731
    assert pm(late) < pm(now) - 5.0  # a sample of delay costs phase at crossover
    from hydrocli.control.store import from_settings

    s = late.datasets["controllers/bppid/settings"].data
    import json

    assert from_settings(json.loads(s)).delay == 1


class _FakeIdentify:
    """An identify artefact with a structured model and the OE estimator's covariance."""

    def __init__(self, lm, rel=(0.05, 0.1), rho=0.4):
        num, den = lm.num_den()
        self.data = {"model/num": num, "model/den": den}
        se = {"K_ce": rel[0] * lm.K_ce, "omega_r": rel[1] * lm.omega_r}
        self.results = {
            "model": lm.as_dict(),
            "model_source": "oe_nls",
            "valve_time_constant": lm.tau_v,
            "estimators": {
                "oe_nls": {
                    "parameters": {"K_ce": lm.K_ce, "omega_r": lm.omega_r},
                    "std_error": se,
                    "correlation": [[1.0, rho], [rho, 1.0]],
                }
            },
        }

    def __getitem__(self, k):
        return self.data[k]


def test_robustness_draws_from_the_identified_covariance_and_reports_margins():
    lm = from_physical(from_bench(Bench()), valve_lag=True)
    art = _FakeIdentify(lm)
    art.results["model"]["tau_v"] = 0.0  # as identify stores it: the lag is in num/den only
    p = tune.Params.model_validate(
        {**SMALL, "model": "identified", "controllers": ["pid"], "robustness": {"draws": 40}}
    )
    out = tune.run(p, _ctx({"identify": art}))
    rob = out.results["robustness"]
    assert rob["drawn_from"] == "covariance of the identified parameters"
    assert rob["parameters"] == ["K_ce", "omega_r"] and rob["spreads"] is None
    f = out.datasets["robustness/factors"].data
    assert f.shape == (40, 2)
    assert np.std(f[:, 1]) == pytest.approx(0.1, rel=0.35)
    assert np.corrcoef(f.T)[0, 1] == pytest.approx(0.4, abs=0.3)
    gm = rob["margins"]["pid"]["gain_margin_db"]
    assert gm[0] <= gm[1] <= gm[2]
    for key in ("gain_margin_db", "phase_margin_deg"):  # the draws are around the tuned model
        lo, _, hi = rob["margins"]["pid"][key]
        nominal = out.results["controllers"]["pid"]["margins"][key]
        assert lo - 0.05 * abs(nominal) <= nominal <= hi + 0.05 * abs(nominal), key
    spreads = tune.run(
        tune.Params.model_validate(
            {**p.model_dump(), "robustness": {"draws": 5, "draw": "spreads"}}
        ),
        _ctx({"identify": art}),
    ).results["robustness"]
    assert spreads["drawn_from"] == "spreads" and spreads["spreads"]


def test_covariance_asked_for_but_missing_is_an_input_error():
    lm = from_physical(from_bench(Bench()))
    art = _FakeIdentify(lm)
    art.results["estimators"] = {}
    p = tune.Params.model_validate(
        {
            **SMALL,
            "model": "identified",
            "controllers": ["pid"],
            "robustness": {"draws": 4, "draw": "covariance"},
        }
    )
    with pytest.raises(InputError, match="no\\s+finite covariance"):
        tune.run(p, _ctx({"identify": art}))


def test_bppid_ranges_default_to_twice_the_manifest_pid():
    p = tune.Params.model_validate(
        {**SMALL, "controllers": ["bppid"], "bppid": {"credit_seeds": 2}}
    )
    out = tune.run(p, _ctx())
    import json

    from hydrocli.control.store import load_controllers  # noqa: F401

    s = json.loads(out.datasets["controllers/bppid/settings"].data)
    assert s["kp_range"] == [0.0, 18.0] and s["ki_range"] == [0.0, 1.8]
    assert s["kd_range"] == pytest.approx([0.0, 0.4])


def test_a_zero_manifest_gain_still_gets_a_range():
    from hydrocli.stages.tune.params import BPPIDSettings

    assert BPPIDSettings().ranges((0.65, 0.003, 0.0))[2] == pytest.approx((0.0, 0.13))
    with pytest.raises(ValueError, match="kp is 0"):
        BPPIDSettings().ranges((0.0, 0.1, 0.1))
