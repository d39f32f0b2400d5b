"""bench: defaults from the bench, the interlock trip as a failed check, tune's prediction."""

import numpy as np
import pytest
from conftest import PAPER_GAINS

from hydrocli import artefacts, sources
from hydrocli.control.pid import PID
from hydrocli.control.store import to_datasets
from hydrocli.errors import DAQError
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant.linear import from_physical
from hydrocli.sources import RunOptions
from hydrocli.stages.base import StageContext, StageOutput
from hydrocli.stages.bench import stage as bench
from hydrocli.stages.physics import from_bench, reference_force

TS = 0.002
PROFILE = [{"force": 0, "duration": 0.02}, {"force": 5000, "duration": 0.4}]


@pytest.fixture(scope="module")
def tune(tmp_path_factory):
    """A tune artefact with two PIDs and the model tune used (the bench's linearisation)."""
    num, den = from_physical(from_bench(Bench()), valve_lag=True).num_den()
    ds = {
        **to_datasets("pid", PID(9.0, 0.9, 0.2, TS)),
        **to_datasets("soft", PID(3.0, 0.3, 0.0, TS)),
    }
    model = {"source": "nominal", "num": list(num), "den": list(den)}
    path = tmp_path_factory.mktemp("tune") / "tune.h5"
    artefacts.write(path, "tune", StageOutput(ds, {"model": model}), {"seed": 0})
    return artefacts.read(path, "tune")


def _ctx(tune, params, bench_=None):
    c = StageContext(
        "bench",
        bench_ or Bench(),
        ControllerConfig(**PAPER_GAINS, sample_time=TS),
        7,
        inputs={"tune": tune},
    )
    c.target = sources.bench_target(params, c.bench, c.inputs, c.rng("noise"), RunOptions())
    return c


def test_prediction_agrees_and_the_checks_pass(tune):
    p = bench.Params(profile=PROFILE)
    r = bench.run(p, _ctx(tune, p)).results
    assert r["checks_failed"] == []
    names = [c["name"] for c in r["checks"]]
    assert names == [f"{c}_{k}" for c in ("pid", "soft")
                     for k in ("interlock", "settling_vs_tune", "overshoot_vs_tune",
                               "iae_vs_tune")]  # fmt: skip
    for name in ("pid", "soft"):
        bench_ov = r["controllers"][name]["step"]["overshoot"]
        assert abs(bench_ov - r["predicted"][name]["model"]["overshoot"]) <= 5.0
        # tune's model here is the linearisation at p_L = 0; the check's own at the final load
        assert r["predicted"][name]["linearised"]["overshoot"] == pytest.approx(bench_ov, abs=5.0)


def test_a_tolerance_of_zero_fails_the_overshoot_check(tune):
    p = bench.Params(profile=PROFILE, overshoot_tolerance=0.0, controllers=["pid"])
    r = bench.run(p, _ctx(tune, p)).results
    assert "pid_overshoot_vs_tune" in r["checks_failed"]
    bad = next(c for c in r["checks"] if c["name"] == "pid_overshoot_vs_tune")
    assert "predicted by tune's nominal model" in bad["message"] and bad["limit"] == 0.0


def test_an_interlock_trip_is_a_failed_check_not_an_exception(tune, tmp_path):
    p = bench.Params(profile=PROFILE, force_limit=3000.0)
    out = bench.run(p, _ctx(tune, p))
    r = out.results
    assert r["checks_failed"] == ["pid_interlock", "soft_interlock"]
    assert "interlock: force" in r["controllers"]["pid"]["tripped"]
    assert "pid/t" not in out.datasets
    path = tmp_path / "bench.h5"
    artefacts.write(path, "bench", out, {"seed": 7})
    art = artefacts.read(path, "bench")
    md = bench.summary_markdown(art)
    assert "| pid_interlock | NO |" in md and "tripped" in md
    assert bench.figures(art) is not None


def test_a_trip_on_a_real_bench_still_stops_the_run(tune, monkeypatch):
    """Only the simulator turns a trip into a check; the serial target raises (safety)."""
    p = bench.Params(profile=PROFILE, force_limit=3000.0)
    c = _ctx(tune, p)
    monkeypatch.setattr(type(c.target), "is_simulator", False)  # a real bench, as it says
    monkeypatch.setattr(type(c.target), "records_real_hardware", True)
    with pytest.raises(DAQError, match="interlock"):
        bench.run(p, c)


def test_defaults_scale_with_the_bench(tune):
    big = Bench.model_validate(
        {"sensor": {"range": "40 kN", "gain": "0.25 mV/N"}, "relief": {"pressure": "10 MPa"}}
    )
    p = bench.Params(controllers=["soft"])
    r = bench.run(p, _ctx(tune, p, big)).results
    f_ref = reference_force(big)
    assert f_ref == pytest.approx(min(40e3, from_bench(big).A_p * from_bench(big).p_relief))
    assert r["profile_forces"] == pytest.approx([0.0, 0.5 * f_ref, 0.2 * f_ref, 0.8 * f_ref,
                                                 0.5 * f_ref])  # fmt: skip
    assert r["force_limit"] == pytest.approx(1.05 * 40e3)
    paper = bench.run(bench.Params(controllers=["soft"]), _ctx(tune, bench.Params())).results
    assert paper["profile_forces"] == pytest.approx([0.0, 5000.0, 2000.0, 8000.0, 5000.0])
    assert paper["force_limit"] == pytest.approx(10.5e3)


def test_a_segment_gives_its_force_or_its_fraction():
    with pytest.raises(ValueError, match="one of them"):
        bench.Step(force=1.0, fraction=0.5, duration=0.1)
    with pytest.raises(ValueError, match="one of them"):
        bench.Step(duration=0.1)
    cmd, _ = bench.command_profile((bench.Step(fraction=0.5, duration=0.01),), 1e-3, 8000.0)
    assert np.all(cmd == 4000.0)


def test_the_prediction_is_of_the_controller_the_bench_starts_with(tmp_path):
    """A learning BP-PID's bench run changes its weights in place: tune's prediction is made
    with the network tune exported (before the run), not with the one the run left behind."""
    from hydrocli.control.bppid import BPPID, model_jacobian
    from hydrocli.control.closed_loop import simulate_loop
    from hydrocli.control.store import load_controllers
    from hydrocli.daq.loop import run_loop
    from hydrocli.stages.bench import consistency

    model = from_physical(from_bench(Bench()), valve_lag=True)
    J = model_jacobian(model.tf(), TS)
    net = BPPID(TS, 6, (0.0, 18.0), (0.0, 1.8), (0.0, 0.4), 5.0, sensitivity=J,
                rng=np.random.default_rng(3))  # fmt: skip
    num, den = model.num_den()
    path = tmp_path / "tune.h5"
    results = {"model": {"source": "nominal", "num": list(num), "den": list(den)}}
    artefacts.write(path, "tune", StageOutput(to_datasets("bppid", net), results), {"seed": 0})
    tune = artefacts.read(path, "tune")
    p = bench.Params(profile=PROFILE)
    ctx = _ctx(tune, p)
    r = bench.run(p, ctx).results
    cmd, starts = bench.command_profile(p.profile, TS)
    K = ctx.bench.sensor.gain

    def first_step_overshoot(ctrl):
        sim = simulate_loop(model.tf(), ctrl, cmd * K, TS)
        return consistency._first_step(sim["y"] / K, sim["u"], cmd, starts, TS)["overshoot"]

    exported = load_controllers(tune)["bppid"]
    assert r["predicted"]["bppid"]["model"]["overshoot"] == first_step_overshoot(exported)
    # the same network after a bench run (what the check compared with before) predicts another
    after = load_controllers(tune)["bppid"]
    ctx2 = _ctx(tune, p)
    ctx2.target.open()
    ctx2.target.configure(bench._configure(p, ctx2, TS))
    ctx2.target.start()
    run_loop(ctx2.target, after, cmd, K_fF=K, interlocks=bench._interlocks(p, ctx2, TS))
    ctx2.target.close()
    assert not np.allclose(after.weights["W2"], exported.weights["W2"])
    assert first_step_overshoot(after) != r["predicted"]["bppid"]["model"]["overshoot"]
