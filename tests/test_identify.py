"""identify: the stage on nonlinear-plant data, parameter sources, convergence reporting."""

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import PAPER_GAINS

from hydrocli import artefacts, sources
from hydrocli.errors import InputError, StageError
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.stages.base import StageContext
from hydrocli.stages.datagen import stage as datagen
from hydrocli.stages.identify import stage as identify

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    """A 4 s closed-loop record of the nonlinear plant (paper excitation density), as read back."""
    p = datagen.Params.model_validate(
        {
            "configuration": "closed_loop",
            "duration": "4 s",
            "sample_time": "10 ms",
            "noise_std": "10 N",
            "excitation": {"kind": "random_steps", "n_steps": 400, "high": "10 kN"},
        }
    )
    out = datagen.run(p, StageContext("datagen", Bench(), ControllerConfig(**PAPER_GAINS), 7))
    path = tmp_path_factory.mktemp("dg") / "datagen.h5"
    artefacts.write(path, "datagen", out, {})
    return artefacts.read(path, "datagen")


class FakeOrthogonal:
    path = Path("orthogonal.h5")

    def __init__(self, selected):
        self.results = {"selected": selected}


def ctx(record, **inputs):
    return StageContext(
        "identify",
        Bench(),
        ControllerConfig(**PAPER_GAINS),
        1,
        inputs={"datagen": record, **inputs},
    )


def params(**kw):
    kw.setdefault("estimation", {"start": "0 s", "stop": "2 s"})
    kw.setdefault("validation", {"start": "2 s", "stop": "4 s"})
    return identify.Params.model_validate(kw)


@pytest.fixture(scope="module")
def result(record):
    return identify.STAGE.execute(params(parameters=["K_q", "omega_r"]), ctx(record))


def test_nonlinear_plant_validation_fit(result):
    r = result.results
    assert r["model_source"] == "oe_nls" and r["estimators"]["oe_nls"]["converged"]
    fit = r["fit_percent"]["oe_nls"]
    for window in ("estimation", "validation", "raw_full"):
        assert set(fit[window]) == {"zero", "carried", "estimated"}
    # The linear model cannot capture the valve's sqrt(p_s - p_L) asymmetry and the output
    # saturation, so the fit is far from 100 %; it must still clearly beat the mean (0 %) and
    # the nominal linearisation, which does not describe this operating range at all.
    assert fit["validation"]["carried"] > 30.0
    assert fit["validation"]["estimated"] >= fit["validation"]["carried"] - 1.0
    assert fit["validation"]["zero"] < fit["validation"]["carried"]  # the IC matters
    assert r["fit_percent"]["nominal"]["validation"]["carried"] < fit["validation"]["carried"]
    assert not [k for k in r if "paper" in k]  # the paper is the report's business
    assert r["initial"] == "estimated"  # the convention of fit_percent_final's headline


def test_model_for_the_tune_stage(result):
    d = result.datasets
    num, den = d["model/num"].data, d["model/den"].data
    m = result.results["model"]
    assert result.results["parameters"] == {"K_q": m["K_q"], "omega_r": m["omega_r"]}
    from hydrocli.plant.linear import LinearModel

    ref_num, ref_den = LinearModel(**m).num_den()
    tau = result.results["valve_time_constant"]
    assert tau == Bench().valve.time_constant > 0  # the bench's known spool lag, by default
    np.testing.assert_allclose(num, ref_num)
    np.testing.assert_allclose(den, np.polymul(ref_den, [tau, 1.0]))
    assert float(d["model/dc_gain"].data) == pytest.approx(num[-1] / den[-1])
    poles = d["model/poles"].data
    assert poles.shape == (4, 2) and np.all(poles[:, 0] < 0)  # identified model is stable
    e = result.results["estimators"]["oe_nls"]
    for n in ("K_q", "omega_r"):
        lo, hi = e["ci95"][n]
        assert lo < e["parameters"][n] < hi and e["std_error"][n] > 0


def test_closed_loop_fit_reported_beside(result):
    c = result.results["closed_loop"]
    assert set(c["parameters"]) == {"K_q", "omega_r"}
    assert set(c["fit_percent"]["validation"]) == {"zero", "carried", "estimated"}
    assert c["estimator"]["converged"] in (True, False)


def test_reproducible(record, result):
    again = identify.STAGE.execute(params(parameters=["K_q", "omega_r"]), ctx(record))
    assert again.results == result.results
    for k, d in result.datasets.items():
        np.testing.assert_array_equal(d.data, again.datasets[k].data)


def test_residual_analysis_reported(result):
    res = result.results["residuals"]["validation"]
    assert res["confidence"] == 0.99 and res["autocorr_bound"] > 0
    assert result.datasets["residuals/validation/xcorr"].data.shape == (51,)


def test_pure_gain_valve_is_eq13(record):
    """valve_time_constant 0 with the default plain TF (2/4) used to crash in zip()."""
    out = identify.STAGE.execute(
        params(parameters=["K_q", "omega_r"], valve_time_constant="0 s", closed_loop_fit=False),
        ctx(record),
    )
    assert (
        out.datasets["model/den"].data.size == 4
        and out.results["structure"].startswith("cylinder TF")
        and "valve lag" not in out.results["structure"]
    )
    assert out.datasets["model_plain/den"].data.size == 5
    plain = out.results["estimators"]["plain_tf_oe"]
    assert len(plain["parameters"]) == 7


def test_manifest_parameters_win_over_orthogonal(record):
    out = identify.STAGE.execute(
        params(parameters=["K_q"], plain_tf=None),
        ctx(record, orthogonal=FakeOrthogonal(["omega_h", "xi_h"])),
    )
    assert out.results["free"] == ["K_q"] and out.results["parameters_source"] == "manifest"


def test_orthogonal_selection_confounded_gain_dropped(record):
    out = identify.STAGE.execute(
        params(plain_tf=None), ctx(record, orthogonal=FakeOrthogonal(["omega_r", "K_q", "K_ce"]))
    )
    assert out.results["free"] == ["omega_r", "K_q"]
    assert out.results["parameters_source"] == "orthogonal"
    assert any("K_ce is confounded" in w for w in out.results["warnings"])


def test_orthogonal_selection_without_a_gain_parameter_gets_one(record):
    """omega_h, xi_h leave the static gain at nominal: K_q (gain_parameter) is freed too."""
    out = identify.STAGE.execute(
        params(plain_tf=None), ctx(record, orthogonal=FakeOrthogonal(["omega_r", "xi_h"]))
    )
    assert out.results["free"] == ["omega_r", "xi_h", "K_q"]
    assert any("K_q is freed" in w for w in out.results["warnings"])
    # a selection without the slow pole gets it as well (it sets the gain with K_q)
    out = identify.STAGE.execute(
        params(plain_tf=None, confounded="warn"),
        ctx(record, orthogonal=FakeOrthogonal(["xi_h"])),
    )
    assert out.results["free"] == ["xi_h", "K_q", "omega_r"]
    assert any("freed too" in w for w in out.results["warnings"])
    assert "dc_gain_factor" in [c["name"] for c in out.results["checks"]]
    with pytest.raises(ValueError, match="does not move the static gain"):
        params(gain_parameter="omega_r")


def test_static_gain_check_not_evaluable_without_a_gain_parameter(record):
    """No free parameter moves the gain: the check is not listed (it would pass trivially at
    the nominal gain) and the results, summary say why."""
    out = identify.STAGE.execute(
        params(plain_tf=None, gain_parameter=None, confounded="warn"),
        ctx(record, orthogonal=FakeOrthogonal(["omega_r", "xi_h"])),
    )
    r = out.results
    assert r["free"] == ["omega_r", "xi_h"]
    assert "dc_gain_factor" not in [c["name"] for c in r["checks"]]
    (ne,) = r["checks_not_evaluated"]
    assert ne["name"] == "dc_gain_factor" and "no free parameter" in ne["reason"]
    assert r["audit"]["dc_gain"]["model"] == pytest.approx(
        r["audit"]["dc_gain"]["linearisation"] * r["audit"]["dc_gain"]["ratio"]
    )
    path_md = identify.summary_markdown(type("A", (), {"results": r})())
    assert "not evaluable: no free parameter" in path_md


def test_no_parameters_is_an_error(record):
    with pytest.raises(InputError, match="no parameters to identify"):
        identify.STAGE.execute(params(), ctx(record))
    with pytest.raises(ValueError, match="at most one"):
        params(parameters=["K_q", "K_sv"])
    with pytest.raises(ValueError, match="unknown parameter"):
        params(parameters=["K_q"], fixed={"Kce": 1.0})


def test_non_convergence_reported_not_success(record):
    out = identify.STAGE.execute(
        params(parameters=["K_q", "omega_r"], max_nfev=1, plain_tf=None), ctx(record)
    )
    r = out.results
    assert r["estimators"]["oe_nls"]["converged"] is False
    assert r["model_source"] == "svf_ls"
    assert any("did not converge" in w for w in r["warnings"])
    with pytest.raises(StageError, match="did not converge"):
        identify.STAGE.execute(
            params(
                parameters=["K_q", "omega_r"], max_nfev=1, plain_tf=None, require_convergence=True
            ),
            ctx(record),
        )


IMPORT = {
    "import": {"file": "recording.csv", "time": "time_s", "input": "valve_V", "force": "force_N"}
}


def _files(folder):
    return sources.imported_files(datagen.Params.model_validate(IMPORT), folder)


def test_imported_linear_record_recovers_its_parameters():
    """End to end: import the linear-model fixture (omega_r = 2 rad/s), identify it."""
    dg = datagen.run(
        datagen.Params.model_validate(IMPORT),
        StageContext("datagen", Bench(), ControllerConfig(**PAPER_GAINS), 1, files=_files(DATA)),
    )

    class Art:
        data = {k: v.data for k, v in dg.datasets.items()}

        def __getitem__(self, k):
            return self.data[k]

    true = json.loads((DATA / "recording.json").read_text())  # the generating model
    fixed = {k: v for k, v in true.items() if k not in ("K_q", "omega_r")}
    out = identify.STAGE.execute(
        params(parameters=["K_q", "omega_r"], plain_tf=None, fixed=fixed, valve_time_constant=0.0),
        ctx(Art()),
    )  # generated without lag
    p = out.results["parameters"]
    # CSV rounding (1e-3 N) is the only noise: the structure is exact, so tight tolerances
    assert p["omega_r"] == pytest.approx(true["omega_r"], rel=1e-3)
    assert p["K_q"] == pytest.approx(true["K_q"], rel=1e-3)
    assert out.results["fit_percent"]["oe_nls"]["validation"]["carried"] > 99.9
    a = out.results["audit"]  # no truth for a recording: data only, no static-gain check
    assert a["truth"].startswith("none") and "linearisation" not in a["dc_gain"]
    assert "dc_gain_factor" not in [c["name"] for c in out.results["checks"]]
    (ne,) = out.results["checks_not_evaluated"]
    assert ne["name"] == "dc_gain_factor" and "no truth" in ne["reason"]
    assert "audit/data/magnitude" in out.datasets
    assert "audit/linearisation/magnitude" not in out.datasets
    assert out.results["checks"][0]["name"] == "validation_fit"
    assert out.results["checks"][0]["passed"]


def _short_open_loop_record():
    """2 s of open-loop small-signal data: far shorter than the slow pole's 14 s."""
    p = datagen.Params.model_validate(
        {
            "configuration": "open_loop",
            "duration": "2 s",
            "sample_time": "1 ms",
            "excitation": {
                "kind": "prbs",
                "hold": "5 ms",
                "low": "-0.05 V",
                "high": "0.05 V",
                "nbits": 9,
            },
        }
    )
    dg = datagen.run(p, StageContext("datagen", Bench(), ControllerConfig(**PAPER_GAINS), 1))

    class Art:
        data = {k: v.data for k, v in dg.datasets.items()}

        def __getitem__(self, k):
            return self.data[k]

    return Art()


def _identify_short(**keys):
    return identify.STAGE.execute(
        params(
            parameters=["K_q", "omega_r"],
            plain_tf=None,
            estimation={"stop": "1 s"},
            validation={"start": "1 s"},
            **keys,
        ),
        ctx(_short_open_loop_record()),
    ).results


def test_small_signal_open_loop_agrees_with_the_linearisation():
    """Eq. 13 x valve lag reproduces open-loop small-signal data of the nonlinear plant and the
    identified K_q omega_r (the integrator gain, which these data fix) matches the
    linearisation; K_q and omega_r separately are nearly collinear (``confounded: warn``: both
    kept free, and that is reported)."""
    r = _identify_short(confounded="warn")
    assert r["fit_percent"]["oe_nls"]["validation"]["carried"] > 99.0
    got = r["parameters"]["K_q"] * r["parameters"]["omega_r"]
    nominal = r["nominal_parameters"]["K_q"] * r["nominal_parameters"]["omega_r"]
    assert got == pytest.approx(nominal, rel=0.02)
    assert any("nearly collinear" in w for w in r["warnings"])
    assert r["confounded"] == [] and r["free"] == ["K_q", "omega_r"]


def test_confounded_parameters_one_fixed_at_nominal_and_refitted():
    """The default (``confounded: fix``): of the collinear pair the later-listed omega_r is
    fixed at its nominal value, the fit repeated with K_q alone, and the result says so; the
    integrator gain the data fix is still matched."""
    r = _identify_short()
    (c,) = r["confounded"]
    assert c["pair"] == ["K_q", "omega_r"] and c["fixed"] == "omega_r"
    assert abs(c["correlation"]) > 0.99
    assert r["free"] == ["K_q"] and list(r["parameters"]) == ["K_q"]
    assert r["model"]["omega_r"] == c["value"]
    got = r["model"]["K_q"] * r["model"]["omega_r"]
    nominal = r["nominal_parameters"]["K_q"] * c["value"]
    assert got == pytest.approx(nominal, rel=0.05)
    assert any("confounded" in w and "omega_r is fixed" in w for w in r["warnings"])
    assert not any("nearly collinear" in w for w in r["warnings"])


def test_figures_and_summary(result, tmp_path):
    path = tmp_path / "identify.h5"
    artefacts.write(path, "identify", result, {})
    art = artefacts.read(path, "identify")
    figs = identify.figures(art)
    assert set(figs) == {"fit_raw", "windows", "fit_windows", "residuals", "bode_audit"}
    md = identify.summary_markdown(art)
    assert "## Audit" in md and "dc_gain_factor" in md and "**FAIL**" in md


def test_audit_against_the_linearisation(result):
    """A simulated 4 s record at 10 ms: the truth is known, and the audit says what it sees."""
    r = result.results
    a = r["audit"]
    assert a["truth"].startswith("linearisation of the nonlinear simulator")
    # random steps held 10 ms: their -3 dB edge 2.78 / 10 ms, below the 314 rad/s Nyquist
    assert a["band"]["high"] == pytest.approx(2.78 / 0.01)
    assert a["band"]["high_reason"] == "excitation band edge"
    assert a["band"]["low"] == pytest.approx(2 * np.pi / 2.0)  # the 2 s estimation window
    dc = a["dc_gain"]
    assert dc["model"] == pytest.approx(r["dc_gain"])
    assert dc["ratio"] == pytest.approx(dc["model"] / dc["linearisation"])
    lo, hi = dc["linearisation_range"]
    assert lo < dc["linearisation"] < hi  # the plant's gain falls with the load
    assert len(a["poles"]["linearisation"]) == 6 and len(a["poles"]["model"]) == 4
    assert a["record"]["record_needed"] > 10 * a["record"]["estimation_window"]
    assert a["errors"]["max_magnitude_error_db"] >= a["errors"]["rms_magnitude_error_db"] > 0
    names = [c["name"] for c in r["checks"]]
    assert names == [
        "validation_fit",
        "relative_std_error",
        "dc_gain_factor",
        "crossover_in_band",
        "residual_whiteness",
        "input_residual_independence",
        "closed_loop_gain_bias",
    ]
    by = {c["name"]: c for c in r["checks"]}
    # the 4 s record cannot see the ~15 s pole: the static gain is far off, and said so
    assert not by["dc_gain_factor"]["passed"] and by["dc_gain_factor"]["value"] > 1.5
    assert "would see it" not in by["dc_gain_factor"]["message"]
    assert "needs about" in by["dc_gain_factor"]["message"]
    # the manifest's loop crosses over above the 314 rad/s Nyquist frequency of 10 ms data
    assert by["crossover_in_band"]["value"] > np.pi / 0.01 and not by["crossover_in_band"]["passed"]
    assert set(r["checks_failed"]) >= {"dc_gain_factor", "crossover_in_band"}
    # a closed-loop record identified directly: the static gain's bias is a failed check
    assert (
        not by["closed_loop_gain_bias"]["passed"]
        and "open-loop record" in (by["closed_loop_gain_bias"]["message"])
    )
    assert r["checks_failed"] == [c["name"] for c in r["checks"] if not c["passed"]]
    d = result.datasets
    assert d["audit/model/magnitude_low"].data.shape == d["audit/omega"].data.shape
    assert np.all(d["audit/model/magnitude_low"].data <= d["audit/model/magnitude_high"].data)
    assert "audit/linearisation/magnitude" in d and "audit/data/coherence" in d
    assert r["experiment"]["configuration"] == "closed_loop"


def test_plain_tf_uncertainty_and_nominal_fit_are_commented(result):
    w = " ".join(result.results["warnings"])
    rel = result.results["estimators"]["plain_tf_oe"]["relative_std_error"]
    if max(v for v in rel.values() if v is not None) > 0.1:
        assert "do not determine its coefficients" in w
    if result.results["fit_percent"]["nominal"]["raw_full"]["estimated"] < 0:
        assert "worse than the record's mean" in w


def test_run_all_writes_the_model(cli, write_manifest):
    m = {
        "experiment": "ident",
        "output": "out",
        "seed": 3,
        "artefacts": {"datagen": "datagen.h5", "identify": "identify.h5"},
        "stages": {
            "datagen": {"duration": "2 s", "excitation": {"n_steps": 200}},
            "identify": {
                "reads": ["datagen"],
                "parameters": ["K_q", "omega_r"],
                "estimation": {"stop": "1 s"},
                "validation": {"start": "1 s"},
            },
        },
    }
    path = write_manifest(m)
    r = cli("run-all", str(path))
    assert r.exit_code == 0, r.output
    art = artefacts.read(path.parent / "out" / "identify.h5", "identify")
    assert art["model/num"].size == 3 and art["model/den"].size == 5  # Eq. 13 x valve lag
    assert (path.parent / "out" / "figures" / "identify").is_dir()


def test_an_estimation_window_too_short_is_a_design_failure_not_a_crash(tmp_path):
    """Issue 25, item 4: 35 samples at 0.198 s ended in 'window too short for SVF'."""
    p = datagen.Params.model_validate({"duration": "6.93 s", "sample_time": "198 ms"})
    out = datagen.run(p, StageContext("datagen", Bench(), ControllerConfig(**PAPER_GAINS), 7))
    assert "record_has_enough_samples" in out.results["checks_failed"]
    artefacts.write(tmp_path / "datagen.h5", "datagen", out, {})
    short = artefacts.read(tmp_path / "datagen.h5", "datagen")
    with pytest.raises(
        InputError, match=r"estimation window holds \d+ samples at 0.198 s, fewer than the 100"
    ):
        identify.run(identify.Params(parameters=["K_q"]), ctx(short))
