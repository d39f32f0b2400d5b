"""Identifiability on the experiment itself (issue 23): sensitivities, their correlation, the
Fisher information, the groups that act as one; the orthogonal stage names them too."""

from __future__ import annotations

import numpy as np
import pytest

from hydrocli.ident import identifiability as idf
from hydrocli.manifest import Bench
from hydrocli.outputs import collect_warnings
from hydrocli.plant.linear import from_physical
from hydrocli.stages.base import StageContext
from hydrocli.stages.orthogonal import stage as orthogonal
from hydrocli.stages.physics import from_bench
from tests import test_identify as tid
from tests.conftest import PAPER_PID

record = tid.record  # the 4 s closed-loop record of the nonlinear plant (a fixture)
NOMINAL = from_physical(from_bench(Bench()), valve_lag=True)
CANDIDATES = ["K_q", "K_ce", "omega_r", "omega_h", "xi_h"]


def _steps(duration: float, dt: float = 1e-3, hold: float = 0.05) -> np.ndarray:
    rng = np.random.default_rng(0)
    n, k = int(round(duration / dt)), int(round(hold / dt))
    return np.repeat(rng.uniform(-0.5, 0.5, n // k + 1), k)[:n]


def test_correlation_and_groups_by_hand():
    S = np.column_stack([[1.0, 2.0, 3.0], [-2.0, -4.0, -6.0], [1.0, 0.0, 0.0]])
    C = idf.correlation(S)
    assert C[0, 1] == pytest.approx(-1.0) and C[0, 2] == pytest.approx(1 / np.sqrt(14))
    assert idf.acting_as_one(["a", "b", "c"], C) == [["a", "b"]]


def test_the_gain_product_acts_as_one_and_the_hydraulic_pair_is_estimable():
    a = idf.analyse_model(NOMINAL, CANDIDATES, _steps(2.0), 1e-3, sigma=1e-3)
    assert ["K_q", "K_ce"] in [g[:2] for g in a.acting_as_one]
    assert {"omega_h", "xi_h"} <= set(a.estimable)
    assert sum(n in a.estimable for n in ("K_q", "K_ce")) == 1  # one stands for the gain
    assert a.relative_std_bound["K_q"] is None  # the full Fisher information is singular
    kept, dropped = idf.decide(a, ["K_q", "K_ce"])
    assert len(kept) == 1 and "acts as one" in dropped[0]


def test_a_record_short_against_the_slow_pole_cannot_separate_it_from_the_gain():
    """Above its corner omega_r enters only as K omega_r: a record much shorter than
    1/omega_r sees the product; one several time constants long separates the two."""
    tau = 1.0 / NOMINAL.omega_r
    short = idf.analyse_model(NOMINAL, ["K_q", "omega_r"], _steps(0.05 * tau), 1e-3, 1e-3)
    long = idf.analyse_model(
        NOMINAL, ["K_q", "omega_r"], _steps(5 * tau, dt=0.01, hold=0.5 * tau), 1e-2, 1e-3
    )
    assert abs(short.correlation[0][1]) > abs(long.correlation[0][1])
    assert short.acting_as_one == [["K_q", "omega_r"]]
    assert long.acting_as_one == [] and set(long.estimable) == {"K_q", "omega_r"}


def test_orthogonal_names_factors_that_act_as_one():
    """gain x2 with omega_r x1/2 gives the same overshoot: the stage says so."""
    factors = {
        "K_q": {"scale": [0.8, 1.2]},
        "omega_r": {"scale": [0.8, 1.2]},
        "xi_h": {"scale": [0.8, 1.2]},
    }
    params = orthogonal.Params.model_validate({"factors": factors, "duration": "0.4 s"})
    r = orthogonal.STAGE.execute(params, StageContext("orthogonal", Bench(), PAPER_PID, 0)).results
    assert r["sensitivity"]["acting_as_one"] == [["K_q", "omega_r"]]
    assert any("K_q and omega_r act as one" in w for w in r["warnings"])


def test_identify_reports_the_analysis_of_its_estimation_window(record):  # noqa: F811
    with collect_warnings() as warned:
        r = tid.identify.run(tid.params(parameters=["K_q", "omega_r"]), tid.ctx(record)).results
    a = r["identifiability"]
    assert a["free"] == r["free"] == ["K_q", "omega_r"]  # advisory: nothing fixed
    assert ["K_q", "omega_r", "K_ce"] in a["acting_as_one"]  # 2 s against tau = 1/omega_r
    assert a["free_estimable"] == ["K_q"]
    assert any("identifiability at nominal" in w and "omega_r" in w for w in warned)
    (c,) = [c for c in r["checks"] if c["name"] == "free_parameters_estimable"]
    assert not c["passed"] and c["value"] == 1.0 and "not omega_r: acts as one" in c["message"]
