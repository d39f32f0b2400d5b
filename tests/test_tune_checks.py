"""tune checks its loops: settling, margins (model and linearisation), noise gain, effort."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from hydrocli import artefacts
from hydrocli.manifest import Bench
from hydrocli.plant.linear import from_physical
from hydrocli.stages.base import Dataset, StageContext, StageOutput
from hydrocli.stages.physics import from_bench
from hydrocli.stages.tune import stage as tune
from hydrocli.stages.tune.checks import settling_limit
from tests.conftest import PAPER_PID

BASE = {
    "model": "nominal",
    "duration": 0.5,
    "controllers": ["pid"],
    "scenarios": [{"name": "unit_step"}, {"name": "force_5kN", "force": "5 kN"}],
}
SOFT = {"kp": 5.0, "ki": 0.5, "kd": 0.1}  # well inside the margins on the default bench


def _run(**keys):
    params = tune.Params.model_validate({**BASE, **keys})
    ctx = StageContext("tune", Bench(), PAPER_PID, 7)
    return tune.run(params, ctx).results


def _checks(r):
    return {c["name"]: c for c in r["checks"]}


@pytest.fixture(scope="module")
def soft():
    return _run(pid=SOFT)


def test_a_well_tuned_loop_passes_settling_and_margins_on_model_and_linearisation(soft):
    c = _checks(soft)
    for key in ("settling", "gain_margin", "phase_margin"):
        for sfx in ("", "_linearised"):
            assert c[f"pid_{key}{sfx}"]["passed"], c[f"pid_{key}{sfx}"]["message"]
    assert soft["checks_failed"] == []
    assert soft["loop"]["linearised"] is True  # no identify artefact: a simulated run
    assert [x["scenario"] for x in soft["loop"]["linearisations"]] == ["unit_step", "force_5kN"]
    assert soft["loop"]["linearisations"][1]["force"] == pytest.approx(5000.0)
    # the limits and their units are stated
    assert c["pid_settling"]["unit"] == "s" and c["pid_gain_margin"]["unit"] == "dB"
    assert c["pid_phase_margin"]["unit"] == "deg"
    # the PID the noise and effort limits derive from is not checked against itself
    assert "pid_noise_gain" not in c and "pid_effort" not in c


def test_the_default_settling_limit_follows_the_bench():
    params = tune.Params.model_validate(BASE)
    stiff = Bench.model_validate({"load": {"stiffness": "400 MN/m"}})
    lim, basis = settling_limit(params, StageContext("tune", Bench(), PAPER_PID, 7))
    lim_stiff, b_stiff = settling_limit(params, StageContext("tune", stiff, PAPER_PID, 7))
    assert "hydraulic natural period" in basis and lim_stiff < lim
    # a load so stiff that the spool is the slower: its period sets the limit
    assert "spool period" in b_stiff
    tau_v = from_physical(from_bench(stiff), valve_lag=True).tau_v
    assert lim_stiff == pytest.approx(10 * 2 * math.pi * tau_v)
    given = tune.Params.model_validate({**BASE, "limits": {"settling_time_max": 0.2}})
    assert settling_limit(given, StageContext("tune", Bench(), PAPER_PID, 7)) == (
        0.2,
        "given",
    )


def test_a_loop_that_never_settles_fails_the_settling_check():
    r = _run(pid={"kp": 0.2, "ki": 1e-5, "kd": 0.0})
    c = _checks(r)["pid_settling"]
    assert not c["passed"] and c["value"] is None
    assert "does not settle in unit_step, force_5kN" in c["message"]
    assert c["cause"] == "manifest assumption"
    assert "pid_settling" in r["checks_failed"]


def test_a_loop_too_slow_for_the_stated_time_fails(soft):
    t = soft["loop"]["controllers"]["pid"]["model"]["settling"]["unit_step"]
    r = _run(pid=SOFT, limits={"settling_time_max": t / 2})
    c = _checks(r)["pid_settling"]
    slowest = max(soft["loop"]["controllers"]["pid"]["model"]["settling"].values())
    assert not c["passed"] and c["value"] == pytest.approx(slowest)


def test_a_record_shorter_than_the_limit_is_not_judged():
    """A segment that ends before the limit could be reached says nothing either way."""
    r = _run(
        pid=SOFT,
        duration=0.1,
        scenarios=[{"name": "unit_step"}],
        limits={"settling_time_max": 0.2, "gain_margin_min": 0.0, "phase_margin_min": 0.0},
    )
    c = _checks(r)["pid_settling"]
    assert "not judged" in c["message"]


def test_a_loop_near_instability_fails_the_margin_checks():
    r = _run(pid={"kp": 25.0, "ki": 0.9, "kd": 0.2})
    c = _checks(r)
    gm, pm = c["pid_gain_margin"], c["pid_phase_margin"]
    assert not gm["passed"] and gm["value"] < 6.0 and "least gain margin" in gm["message"]
    assert not pm["passed"] and pm["value"] < 30.0 and "least phase margin" in pm["message"]


def _identified(tmp_path, scale, source="simulated", model=None):
    """An identify artefact whose model is the bench's linearisation x ``scale`` (or
    ``model``)."""
    num, den = from_physical(from_bench(Bench()), valve_lag=True).num_den()
    if model is not None:
        num, den = model.num[0][0], model.den[0][0]
    ds = {
        "model/num": Dataset(scale * np.asarray(num, dtype=float)),
        "model/den": Dataset(np.asarray(den, dtype=float)),
    }
    results = {"experiment": {"source": source}, "audit": {"band": {"low": 5.0, "high": 300.0}}}
    path = tmp_path / "identify.h5"
    artefacts.write(path, "identify", StageOutput(ds, results), {"seed": 0})
    return artefacts.read(path, "identify")


def _run_on(ident, **keys):
    params = tune.Params.model_validate({**BASE, "model": "identified", **keys})
    ctx = StageContext("tune", Bench(), PAPER_PID, 7, inputs={"identify": ident})
    return tune.run(params, ctx).results


def test_a_margin_lost_only_on_the_linearisation_is_the_models_limit(tmp_path):
    """A model with half the plant's gain: the loop looks gentle on it and is not on the
    bench's physics; only the linearised checks fail, and the cause is the model's."""
    r = _run_on(_identified(tmp_path, 0.5), pid={"kp": 22.0, "ki": 0.9, "kd": 0.2})
    c = _checks(r)
    assert c["pid_gain_margin"]["passed"], c["pid_gain_margin"]["message"]
    lin = c["pid_gain_margin_linearised"]
    assert not lin["passed"] and lin["cause"] == "model limits"
    assert "does not predict the bench" in lin["message"]
    assert r["loop"]["validated_band"] == [5.0, 300.0]


def test_a_model_whose_static_gain_is_too_small_settles_only_on_paper(tmp_path):
    """The identified-model case: the slow pole placed too fast (DC gain ~6 % of the plant's);
    a PID with little integral action settles in 0.09 s on it and in 0.43 s on the bench's
    physics: the linearised settling check fails, and names the model."""
    G = from_physical(from_bench(Bench()), valve_lag=True).tf()
    s = control.tf("s")
    slow = -float(np.real(G.poles()).max())
    model = G * (s + slow) / (s + 1.0)
    r = _run_on(_identified(tmp_path, 1.0, model=model), pid={"kp": 9.0, "ki": 0.02, "kd": 0.2})
    c = _checks(r)
    assert c["pid_settling"]["passed"] and c["pid_settling"]["value"] < 0.15
    lin = c["pid_settling_linearised"]
    assert not lin["passed"] and lin["value"] > 0.3 and lin["cause"] == "model limits"


def test_an_imported_record_is_not_checked_on_the_linearisation(tmp_path):
    """On measured data the linearisation is no truth: only the model is checked."""
    r = _run_on(_identified(tmp_path, 1.0, source="imported"), pid=SOFT)
    assert r["loop"]["linearised"] is False
    assert not any(n.endswith("_linearised") for n in _checks(r))


def test_every_controller_is_held_to_the_stated_noise_gain_and_effort():
    r = _run(pid=SOFT, optimiser={"noise_gain_max": 1.0, "effort_max": "1 V"})
    c = _checks(r)
    ng, ef = c["pid_noise_gain"], c["pid_effort"]  # given limits: the PID is checked too
    assert not ng["passed"] and ng["unit"] == "V/V" and ng["value"] > 1.0
    assert not ef["passed"] and ef["unit"] == "V" and ef["value"] > 1.0
    ok = _run(pid=SOFT, optimiser={"noise_gain_max": 1e3, "effort_max": "24 V"})
    assert _checks(ok)["pid_noise_gain"]["passed"] and _checks(ok)["pid_effort"]["passed"]


def test_a_bppid_above_the_pids_noise_gain_fails(soft):
    r = _run(pid=SOFT, controllers=["pid", "bppid"], bppid={"kp_range": [0.0, 30.0]})
    c = _checks(r)["bppid_noise_gain"]
    assert not c["passed"] and "worst over its gain sets" in c["message"]
    assert c["cause"] == "hydrocli choice"
    assert c["limit"] == pytest.approx(
        1.01 * r["loop"]["limits"]["noise_gain_max"]
    )  # the manifest PID's noise gain, 1 % numerical slack
    ranges = {"kp_range": [0.0, 5.0], "ki_range": [0.0, 0.5], "kd_range": [0, 0.1]}
    narrow = _run(pid=SOFT, controllers=["pid", "bppid"], bppid=ranges)
    assert _checks(narrow)["bppid_noise_gain"]["passed"]


def test_settling_in_noise_is_measured_on_a_band_the_noise_does_not_cross():
    r = _run(
        pid=SOFT,
        scenarios=[{"name": "unit_step"}, {"name": "noise", "noise": "40 N"}],
    )
    quiet = r["metrics"]["unit_step"]["pid"]["step"]
    noisy = r["metrics"]["noise"]["pid"]["step"]
    assert quiet["settling_band"] == 0.02 and quiet["settling_time"] == quiet["settling_time_2"]
    assert noisy["settling_band"] > 0.02 and math.isnan(noisy["settling_time_2"])
    assert np.isfinite(noisy["settling_time"])
    assert noisy["settling_time"] == pytest.approx(quiet["settling_time"], rel=0.5)
