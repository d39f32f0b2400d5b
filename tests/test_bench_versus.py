"""bench against tune's prediction: settling, overshoot and IAE, each failure with its cause."""

import math

import control
import numpy as np
import pytest

from hydrocli import artefacts, sources
from hydrocli.control.pid import PID
from hydrocli.control.store import to_datasets
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant.linear import from_physical
from hydrocli.sources import RunOptions
from hydrocli.stages import settling
from hydrocli.stages.base import StageContext, StageOutput
from hydrocli.stages.bench import stage as bench
from hydrocli.stages.physics import from_bench
from tests.conftest import PAPER_GAINS

TS = 0.002
PROFILE = [{"force": 0, "duration": 0.1}, {"force": 5000, "duration": 0.6}]
#: little integral action: settles on the bench only as fast as the plant's slow pole lets it
SLOW_I = PID(9.0, 0.05, 0.2, TS)


def _tune(tmp_path, model, controllers, source="identified"):
    num, den = (
        np.asarray(a, dtype=float).ravel().tolist() for a in (model.num[0][0], model.den[0][0])
    )
    ds = {}
    for name, c in controllers.items():
        ds.update(to_datasets(name, c))
    path = tmp_path / "tune.h5"
    results = {"model": {"source": source, "num": num, "den": den}}
    artefacts.write(path, "tune", StageOutput(ds, results), {"seed": 0})
    return artefacts.read(path, "tune")


def _run(tune, **params):
    p = bench.Params(profile=PROFILE, **params)
    cfg = ControllerConfig(**PAPER_GAINS, sample_time=TS)
    c = StageContext("bench", Bench(), cfg, 7, inputs={"tune": tune})
    c.target = sources.bench_target(p, c.bench, c.inputs, c.rng("noise"), RunOptions())
    return bench.run(p, c)


def _checks(out):
    return {c["name"]: c for c in out.results["checks"]}


def _truth():
    return from_physical(from_bench(Bench()), valve_lag=True).tf()


def test_a_model_whose_static_gain_is_too_small_fails_the_settling_check(tmp_path):
    """The identified-model case: its slow pole too fast (DC gain ~6 % of the plant's), so it
    predicts a 4x faster settling than the bench shows; the linearisation predicts the bench."""
    G = _truth()
    s = control.tf("s")
    slow = -float(np.real(G.poles()).max())
    model = G * (s + slow) / (s + 1.0)  # the same above ~1 rad/s, not below
    out = _run(_tune(tmp_path, model, {"slowi": SLOW_I}))
    c = _checks(out)["slowi_settling_vs_tune"]
    assert not c["passed"] and c["value"] > 100.0
    assert c["cause"] == "model limits" and "model static gain" in c["message"]
    p = out.results["predicted"]["slowi"]
    bench_ts = out.results["controllers"]["slowi"]["step"]["settling_time"]
    assert p["linearised"]["settling_time"] == pytest.approx(bench_ts, rel=0.3)
    assert p["model"]["settling_time"] < bench_ts / 2
    # the prediction-vs-bench table carries the same numbers, with the difference
    row = next(r for r in out.results["versus"] if r["metric"] == "settling")
    assert row["difference"] == pytest.approx(bench_ts - p["model"]["settling_time"])


def test_the_true_model_passes_settling_overshoot_and_iae(tmp_path):
    G = from_physical(from_bench(Bench()), p_L=5000.0 / from_bench(Bench()).A_p,
                      valve_lag=True).tf()  # fmt: skip
    out = _run(_tune(tmp_path, G, {"slowi": SLOW_I, "pid": PID(9.0, 0.9, 0.2, TS)}))
    for name in ("slowi", "pid"):
        for metric in ("settling", "overshoot", "iae"):
            c = _checks(out)[f"{name}_{metric}_vs_tune"]
            assert c["passed"], c["message"]
    assert out.results["checks_failed"] == []


def test_a_valve_clamped_below_the_controllers_limit_is_named_saturation(tmp_path):
    """The bench's device clamps the valve at 2 V; tune's loop saturates at the controller's
    24 V: the bench is slower, and the check says why."""
    out = _run(_tune(tmp_path, _truth(), {"pid": PID(9.0, 0.9, 0.2, TS)}), valve_limit=2.0)
    c = _checks(out)["pid_settling_vs_tune"]
    step = out.results["controllers"]["pid"]["step"]
    assert step["saturated"] > out.results["predicted"]["pid"]["linearised"]["saturated"] + 0.05
    assert not c["passed"]
    assert c["cause"] == "bench design" and "saturation" in c["message"]


def test_the_bench_against_its_own_linearisation_is_unmodelled_dynamics(tmp_path):
    """tune's model is the linearisation at the step's load itself, so a difference (with no
    tolerance) can only come from the bench's nonlinearity."""
    A_p = from_bench(Bench()).A_p
    G = from_physical(from_bench(Bench()), p_L=5000.0 / A_p, valve_lag=True).tf()
    out = _run(_tune(tmp_path, G, {"pid": PID(9.0, 0.9, 0.2, TS)}), iae_tolerance=0.0)
    c = _checks(out)["pid_iae_vs_tune"]
    assert not c["passed"] and c["value"] > 0.0
    assert c["cause"] == "model limits" and "unmodelled dynamics" in c["message"]


def test_settling_on_a_band_noise_cannot_cross():
    """A settled output with noise of 1.2 % of the step: the 2 % band is crossed by the noise
    to the end (the 2 % "settling time" is the noise's), the noise band is not."""
    rng = np.random.default_rng(0)
    t = np.arange(2000) * 1e-3
    y = 1.0 - np.exp(-t / 0.02) + rng.normal(0.0, 0.012, t.size)
    sigma = settling.noise_sigma(y)
    assert sigma == pytest.approx(0.012, rel=0.1)
    on_2 = settling.band_settling(t, y, 0.0, 1.0, 0.02)
    w = settling.band(1.0, sigma, 5.0)
    on_noise = settling.band_settling(t, y, 0.0, 1.0, w)
    assert on_2 > 1.0 or math.isnan(on_2)
    assert w > 0.05 and on_noise < 0.1
    assert settling.band(1.0, 1e-6, 5.0) == settling.BASE_BAND  # noiseless: the usual 2 %


def test_a_loop_that_settles_neither_predicted_nor_on_the_bench_agrees(tmp_path):
    """No settling anywhere is agreement (tune's own settling check fails on it); a bench
    that settles where tune's model does not is a disagreement."""
    lazy = PID(0.3, 1e-5, 0.0, TS)
    out = _run(_tune(tmp_path, _truth(), {"lazy": lazy}))
    c = _checks(out)["lazy_settling_vs_tune"]
    assert c["passed"] and "neither settles" in c["message"]
    G = _truth()
    s = control.tf("s")
    slow = -float(np.real(G.poles()).max())
    small_dc = G * (s + slow) / (s + 2.5)
    out = _run(_tune(tmp_path, small_dc, {"slowi": PID(9.0, 0.01, 0.2, TS)}))
    c = _checks(out)["slowi_settling_vs_tune"]
    assert math.isnan(out.results["predicted"]["slowi"]["model"]["settling_time"])
    assert out.results["controllers"]["slowi"]["step"]["settling_time"] < 0.2
    assert not c["passed"] and c["value"] is None and "model static gain" in c["message"]


def test_a_noisy_bench_settles_on_a_band_its_noise_does_not_cross(tmp_path):
    """Sensor noise of 0.8 % of the step: the 2 % band (2.5 sigma) is the noise's (its 2 %
    settling time 0.55 s), so the bench measures the scatter at rest and widens the band (0.12
    s on it, as predicted on the same band)."""
    A_p = from_bench(Bench()).A_p
    G = from_physical(from_bench(Bench()), p_L=5000.0 / A_p, valve_lag=True).tf()
    out = _run(_tune(tmp_path, G, {"pid": PID(9.0, 0.9, 0.2, TS)}), force_noise=40.0)
    step = out.results["controllers"]["pid"]["step"]
    assert step["noise_sigma"] == pytest.approx(40.0, rel=0.5)
    assert step["settling_band"] == pytest.approx(5 * step["noise_sigma"] / 5000.0)
    assert math.isnan(step["settling_time_2"]) or step["settling_time_2"] > step["settling_time"]
    p = out.results["predicted"]["pid"]["model"]
    assert p["settling_band"] == step["settling_band"]
    c = _checks(out)["pid_settling_vs_tune"]
    assert c["passed"], c["message"]
    assert f"on a {100 * step['settling_band']:.3g} % band" in c["message"]
