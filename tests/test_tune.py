"""The tune stage: controllers compared on a model, artefact round trip, settings errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from matplotlib.figure import Figure

from hydrocli import artefacts
from hydrocli.control.bppid import BPPID
from hydrocli.control.pid import PID
from hydrocli.errors import InputError
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant.linear import from_physical
from hydrocli.stages.base import StageContext
from hydrocli.stages.physics import from_bench
from hydrocli.stages.tune import stage as tune
from tests.conftest import PAPER_GAINS, load_builtin

SMALL = {
    "duration": 0.3,
    "optimiser": {"maxiter": 4, "popsize": 4},
    "scenarios": [
        {"name": "unit_step"},
        {"name": "force_5kN", "force": "5 kN"},
        {"name": "plant_change", "change_at": 0.15, "change_gain": 0.5, "after": 2.0},
        {"name": "noise", "noise": "10 N"},
    ],
}


def _ctx(inputs=None):
    return StageContext("tune", Bench(), ControllerConfig(**PAPER_GAINS), 7, inputs=inputs or {})


@pytest.fixture(scope="module")
def nominal():
    params = tune.Params.model_validate({"model": "nominal", **SMALL})
    return params, tune.run(params, _ctx())


def test_runs_all_controllers_and_scenarios(nominal):
    params, out = nominal
    r = out.results
    assert r["model"]["source"] == "nominal"
    assert r["controller_order"] == ["pid", "optimised", "bppid"]
    assert set(r["metrics"]) == {"unit_step", "force_5kN", "plant_change", "noise"}
    assert set(r["metrics"]["plant_change"]["pid"]) == {"step", "after_change"}
    assert r["controllers"]["pid"]["initial_gains"] == [9.0, 0.9, 0.2]  # manifest default
    assert r["controllers"]["pid"]["continuous_gains"] == pytest.approx([9.0, 900.0, 2e-4])
    assert r["controllers"]["pid"]["margins"]["stable"]
    # the optimiser beats the paper gains on its own cost
    assert r["controllers"]["optimised"]["step_cost"] < r["controllers"]["pid"]["step_cost"]
    n = int(round(0.3 / 1e-3)) + 1
    assert out.datasets["unit_step/t"].data.shape == (n,)
    assert out.datasets["unit_step/bppid/gains"].data.shape == (n, 3)
    assert out.datasets["force_5kN/pid/r"].data[-1] == pytest.approx(5.0)  # 5 kN * 1 mV/N
    assert "comparison" not in r and "paper" not in r  # the report compares with the paper


def test_learning_effect_is_measured_against_the_frozen_network(nominal):
    _, out = nominal
    eff = out.results["bppid_learning"]
    assert set(eff) == {"unit_step", "force_5kN", "plant_change", "noise"}
    assert all(np.isfinite(v["improvement_percent"]) for v in eff.values())
    frozen = tune.Params.model_validate(
        {
            **SMALL,
            "model": "nominal",
            "controllers": ["bppid"],
            "bppid": {"learning": False},
            "scenarios": [{"name": "unit_step"}],
        }
    )
    v = tune.run(frozen, _ctx()).results["bppid_learning"]["unit_step"]
    assert v["improvement_percent"] == 0.0 and v["iae_learning"] == v["iae_frozen"]


def test_noise_only_reaches_the_controller(nominal):
    _, out = nominal
    d = out.datasets
    seen = d["noise/pid/r"].data - d["noise/pid/e"].data  # what the controller read
    assert np.std(seen - d["noise/pid/y"].data) == pytest.approx(0.01, rel=0.2)


def test_reproducible(nominal):
    params, out = nominal
    again = tune.run(params, _ctx())
    assert artefacts.canonical_json(again.results) == artefacts.canonical_json(out.results)
    np.testing.assert_array_equal(
        again.datasets["noise/bppid/y"].data, out.datasets["noise/bppid/y"].data
    )


def test_artefact_round_trip_rebuilds_controllers(nominal, tmp_path):
    params, out = nominal
    path = tmp_path / "tune.h5"
    artefacts.write(path, "tune", out, {"params": params.model_dump(), "seed": 7})
    art = artefacts.read(path, "tune")
    ctrls = tune.load_controllers(art)
    assert list(ctrls) == ["pid", "optimised", "bppid"]
    assert isinstance(ctrls["pid"], PID) and ctrls["pid"].gains == (9.0, 0.9, 0.2)
    bp = ctrls["bppid"]
    assert isinstance(bp, BPPID) and bp.learning
    # exported = trained on the first scenario: its weights are not the initial ones
    final = art.results["controllers"]["bppid"]["final_gains"]
    assert final != art.results["controllers"]["bppid"]["initial_gains"]
    np.testing.assert_array_equal(bp.weights["W1"], art["controllers/bppid/W1"])
    figs = tune.figures(art)
    assert {"step_responses", "bppid_gains", "control_effort"} <= set(figs)
    assert all(isinstance(f, Figure) for f in figs.values())
    md = tune.summary_markdown(art)
    assert "| unit_step | pid | step |" in md and "paper" not in md.lower()
    assert "BP-PID online learning vs the same network frozen" in md


def test_identified_model_is_used():
    m = from_physical(from_bench(Bench())).with_(K_q=2e-4)
    num, den = m.num_den()
    art = _FakeArtefact({"model/num": num, "model/den": den})
    params = tune.Params.model_validate(
        {**SMALL, "controllers": ["pid"], "scenarios": [{"name": "unit_step"}]}
    )
    out = tune.run(params, _ctx({"identify": art}))
    assert out.results["model"]["source"] == "identified"
    assert out.results["model"]["num"] == pytest.approx(list(num))
    ref = tune.run(
        tune.Params.model_validate(
            {
                **SMALL,
                "model": "nominal",
                "controllers": ["pid"],
                "scenarios": [{"name": "unit_step"}],
            }
        ),
        _ctx(),
    )
    assert not np.allclose(
        out.datasets["unit_step/pid/y"].data, ref.datasets["unit_step/pid/y"].data
    )


class _FakeArtefact:
    def __init__(self, data):
        self.data = data

    def __getitem__(self, k):
        return self.data[k]


def test_identified_model_missing_is_an_input_error():
    with pytest.raises(InputError, match="identify"):
        tune.run(tune.Params.model_validate(SMALL), _ctx())


def test_non_settling_controller_is_reported_as_such():
    params = tune.Params.model_validate(
        {
            "model": "nominal",
            "duration": 0.3,
            "controllers": ["pid"],
            "pid": {"kp": 0.05, "ki": 0.0001, "kd": 0.0},
            "scenarios": [{"name": "unit_step"}],
        }
    )
    m = tune.run(params, _ctx()).results["metrics"]["unit_step"]["pid"]["step"]
    assert m["settled"] is False and math.isnan(m["settling_time_2"])


@pytest.mark.parametrize(
    "bad, key",
    [
        ({"pid": {"kp": -1, "ki": 0.9, "kd": 0.2}}, "pid.kp"),
        ({"sample_time": "0 s"}, "sample_time"),
        ({"bppid": {"hidden": 0}}, "bppid.hidden"),
        ({"bppid": {"kp_range": [5, 1]}}, "bppid.kp_range"),
        ({"scenarios": [{"name": "a", "change_at": "2 s"}]}, "scenarios"),
    ],
)
def test_bad_settings_exit_2_naming_the_key(cli, write_manifest, bad, key):
    data = _with_tune(load_builtin())  # the whole quick manifest, with its tune stage
    data["stages"]["tune"].update(bad)
    res = cli("validate", str(write_manifest(data)))
    assert res.exit_code == 2
    assert f"stages.tune.{key}" in res.output
    assert "Traceback" not in res.output


def _with_tune(data: dict) -> dict:
    data["artefacts"].setdefault("tune", "tune.h5")
    data["stages"].setdefault("tune", {"reads": ["identify"], "writes": "tune"})
    return data


def test_cli_run_all_tunes_on_the_identified_model(quick_run):
    out = quick_run.out  # the quick manifest: datagen -> identify -> tune (identified model)
    art = artefacts.read(out / "tune.h5", "tune")
    assert art.results["model"]["source"] == "identified"
    ident = artefacts.read(out / "identify.h5", "identify")
    assert art.results["model"]["den"] == pytest.approx(list(ident["model/den"]))
    assert set(tune.load_controllers(art)) == {"pid", "optimised", "bppid"}
    figs = {p.name for p in (out / "figures" / "tune").iterdir()}
    assert {"step_responses.png", "bppid_gains.png", "control_effort.png"} <= figs
    assert (out / "tune.md").exists()


def test_a_tune_of_32_scenarios_stores_its_results(tmp_path, cli):
    """Results over HDF5's 64 KiB attribute cap (24 scenarios took 57 KB) are stored, read
    back whole, shown, exported and summarised: a small plant, 50 ms scenarios."""
    scenarios = [{"name": f"step_{i}", "force": f"{250 * (i + 1)} N"} for i in range(32)]
    params = tune.Params.model_validate(
        {
            "model": "nominal",
            "duration": 0.05,
            "optimiser": {"maxiter": 1, "popsize": 2},
            "bppid": {"credit_seeds": 2},
            "scenarios": scenarios,
        }
    )
    out = tune.run(params, _ctx())
    assert len(artefacts.canonical_json(out.results)) > 64 * 1024
    path = tmp_path / "tune.h5"
    artefacts.write(path, "tune", out, {"params": params.model_dump(mode="json"), "seed": 7})
    art = artefacts.read(path, "tune")
    assert art.results == json.loads(artefacts.canonical_json(out.results))
    assert set(art.results["metrics"]) == {s["name"] for s in scenarios}
    assert "step_31" in tune.summary_markdown(art)
    res = cli("show", str(path), "--json")
    assert res.exit_code == 0 and json.loads(res.stdout)["results"]["metrics"]["step_31"]
    assert cli("export", str(path), "--format", "csv", "-q").exit_code == 0


def test_the_default_learning_rate_is_normalised_and_recorded(nominal):
    _, out = nominal
    b = out.results["controllers"]["bppid"]
    span, scale = 18.0, 10.0  # 0 to twice the manifest PID's kp; the sensor's full scale [V]
    assert b["learning_rate"] == pytest.approx(1.0 / (abs(b["sensitivity"]) * span * scale**2))
    assert b["learning_rate_basis"].startswith("adaptation 1 / (|J|")
    given = tune.Params.model_validate({"model": "nominal", **SMALL, "bppid": {"learning_rate": 5}})
    assert tune.run(given, _ctx()).results["controllers"]["bppid"]["learning_rate_basis"] == "given"


@pytest.mark.parametrize("normalised", [True, False])
def test_a_bench_with_every_volt_doubled_adapts_alike_with_the_normalised_rate(normalised):
    """Sensor gain x2 (so the manifest PID's gains / 2): the same bench in other volts.  The
    normalised rate gives the same adaptation (output x2, gains / 2, to rounding); an absolute
    eta adapts four times as fast there (e^2 x4, J x2, Kp span / 2)."""
    from hydrocli.control.bppid import model_jacobian
    from hydrocli.control.closed_loop import simulate_loop

    model, ts, s = (
        from_physical(from_bench(Bench()), valve_lag=True).tf(),
        1e-3,
        tune.BPPIDSettings(),
    )

    def run(k):
        plant, J = k * model, model_jacobian(k * model, ts)
        ranges = [(0.0, 18.0 / k), (0.0, 1.8 / k), (0.0, 0.4 / k)]
        eta = s.rate(J, ranges[0][1], 10.0 * k) if normalised else 0.5
        c = BPPID(ts, 12, *ranges, eta, sensitivity=J, signal_scale=10.0 * k,
                  rng=np.random.default_rng(1))  # fmt: skip
        return simulate_loop(plant, c, np.full(300, 5.0 * k), ts)

    a, b = run(1.0), run(2.0)
    same = np.allclose(b["y"], 2.0 * a["y"], rtol=1e-8, atol=1e-9) and np.allclose(
        b["gains"], a["gains"] / 2.0, rtol=1e-8
    )
    assert same == normalised
    assert not np.allclose(a["gains"][-1], a["gains"][0], rtol=1e-3)  # it did learn
