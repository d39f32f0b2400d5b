"""The orthogonal stage: simulated runs, the paper's Table 3/4 check, bad definitions, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hydrocli import artefacts
from hydrocli.control.closed_loop import step_response
from hydrocli.control.metrics import step_metrics
from hydrocli.control.pid import PID
from hydrocli.doe import arrays, responses
from hydrocli.errors import HydroWarning, InputError
from hydrocli.executors import get_executor
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant.linear import from_physical
from hydrocli.stages.base import StageContext
from hydrocli.stages.orthogonal import stage as orthogonal
from hydrocli.stages.orthogonal import steps
from hydrocli.stages.physics import from_bench
from tests.conftest import PAPER_GAINS, load_builtin

TABLE3 = Path(__file__).parent / "data" / "paper_table3.csv"
FACTORS = ["K_sv", "K_q", "K_ce", "omega_r", "omega_h"]  # the paper's A..E

# The paper's Table 4 as printed (range analysis of Table 3's overshoot), columns A..E.
TABLE4 = {
    "K": [
        [2.482, 2.446, 3, 2.356, 2.772],
        [2.696, 2.733, 2.867, 2.698, 2.723],
        [2.955, 2.858, 2.683, 2.913, 2.795],
        [2.934, 3.03, 2.494, 3.1, 2.777],
    ],
    "k": [
        [0.6205, 0.6115, 0.75, 0.589, 0.693],
        [0.674, 0.68325, 0.71675, 0.6745, 0.68075],
        [0.73875, 0.7145, 0.67075, 0.72825, 0.69875],
        [0.7335, 0.7575, 0.6235, 0.775, 0.69425],
    ],
    "R": [0.11825, 0.146, 0.1265, 0.186, 0.018],
}
# Cells of the print that Table 3's own data do not give: (row, level index or None, column).
MISPRINTS = {("K", 0, "K_ce"), ("k", 0, "K_ce"), ("R", None, "K_ce")}


def ctx() -> StageContext:
    return StageContext("orthogonal", Bench(), ControllerConfig(**PAPER_GAINS), 0)


# --------------------------------------------------------------------------- paper table
def test_paper_table3_range_analysis_cell_by_cell_against_table4():
    df = pd.read_csv(TABLE3)
    res = orthogonal.analyse_table(df).results
    ov = res["responses"]["overshoot"]
    y = df["overshoot"].to_numpy()
    for j, f in enumerate(FACTORS):
        col = df[f].to_numpy()
        levels = np.unique(col)
        for i, lv in enumerate(levels):
            K = y[col == lv].sum()  # from the data, independently of the stage
            assert ov["K"][f][i] == pytest.approx(K, abs=1e-12)
            assert ov["k"][f][i] == pytest.approx(K / 4, abs=1e-12)
            for row, ours in (("K", K), ("k", K / 4)):
                printed = TABLE4[row][i][j]
                if (row, i, f) in MISPRINTS:
                    assert abs(printed - ours) > 5e-3  # the print disagrees with Table 3
                else:
                    assert printed == pytest.approx(ours, abs=5e-4)
        R = max(y[col == lv].mean() for lv in levels) - min(y[col == lv].mean() for lv in levels)
        assert ov["R"][f] == pytest.approx(R, abs=1e-12)
        if ("R", None, f) in MISPRINTS:
            assert abs(TABLE4["R"][j] - R) > 5e-3
        else:
            assert TABLE4["R"][j] == pytest.approx(R, abs=5e-5)
    # the documented misprint: Table 3 gives K_C1 = 3.023, k_C1 = 0.75575, R_C = 0.13225
    assert ov["K"]["K_ce"][0] == pytest.approx(3.023)
    assert ov["R"]["K_ce"] == pytest.approx(0.13225)
    # ranking by R is the same with either value of R_C; the top two are what the paper
    # identifies (flow gain K_q and omega_r), not omega_h as its text after Table 4 says
    assert res["ranking"] == ["omega_r", "K_q", "K_ce", "K_sv", "omega_h"]
    assert res["selected"] == ["omega_r", "K_q"]
    assert res["orthogonal"] is True and res["warnings"] == []
    assert res["conclusion"] == "ranked" and res["selection_source"] == "range"
    assert res["checks_failed"] == [] and [c["name"] for c in res["checks"]] == ["ranking_effect"]
    assert "skipped" in res["robustness"]
    an = ov["anova"]
    assert an["pooled"] == ["omega_h"] and an["dof_error"] == 3
    assert sum(an["contribution"].values()) == pytest.approx(100.0)


def test_table_with_level_numbers_gives_the_same_analysis():
    df = pd.read_csv(TABLE3)
    coded = df.copy()
    for f in FACTORS:
        coded[f] = np.unique(df[f], return_inverse=True)[1] + 1
    a = orthogonal.analyse_table(df).results["responses"]["overshoot"]
    b = orthogonal.analyse_table(coded).results["responses"]["overshoot"]
    assert a["R"] == pytest.approx(b["R"]) and a["K"] == b["K"]
    unbalanced = orthogonal.analyse_table(df.drop(index=[15]))
    assert (
        not unbalanced.results["orthogonal"]
        and "not orthogonal" in unbalanced.results["warnings"][0]
    )


def test_table_errors_are_input_errors():
    df = pd.read_csv(TABLE3)
    with pytest.raises(InputError, match="no factor columns"):
        orthogonal.analyse_table(df.rename(columns={f: f"x{f}" for f in FACTORS}))
    with pytest.raises(InputError, match="no response columns"):
        orthogonal.analyse_table(df[["run", *FACTORS]])
    bad = df.astype({"overshoot": str})
    bad.loc[0, "overshoot"] = "n/a"
    with pytest.raises(InputError, match="'overshoot' must be numeric"):
        orthogonal.analyse_table(bad, responses=["overshoot"])


# --------------------------------------------------------------------------- simulated runs
def small_params(**kw) -> orthogonal.Params:
    base = {
        "factors": {
            "K_q": {"scale": [0.8, 1.2]},
            "omega_h": {"levels": ["220 rad/s", "270 rad/s"]},
            "xi_h": {"scale": [0.8, 1.2]},
        },
        "duration": "0.4 s",
    }
    base.update(kw)
    return orthogonal.Params.model_validate(base)


def test_simulated_design_values_and_responses():
    params = small_params()
    out = orthogonal.run(params, ctx())
    ds, res = out.datasets, out.results
    assert res["array"] == "L4(2^3)" and res["runs"] == 4 and res["unassigned_columns"] == 0
    L4 = arrays.get("L4(2^3)").table
    np.testing.assert_array_equal(ds["design/levels"].data, L4 + 1)
    nominal = from_physical(from_bench(Bench()), valve_lag=True)  # the spool lag is in
    assert nominal.tau_v == Bench().valve.time_constant > 0
    np.testing.assert_allclose(
        ds["design/values/K_q"].data, nominal.K_q * np.array([0.8, 1.2])[L4[:, 0]]
    )
    np.testing.assert_allclose(ds["design/values/omega_h"].data, [220, 270, 220, 270])
    # run 3 is the model with those values, simulated and measured on its own
    m = nominal.with_(K_q=nominal.K_q * 1.2, omega_h=220.0, xi_h=nominal.xi_h * 1.2)
    sim = step_response(
        m, PID.from_settings(ControllerConfig(**PAPER_GAINS)), amplitude=1.0, duration=0.4
    )
    met = step_metrics(sim["t"], sim["y"], r=1.0, y0=0.0, u=sim["u"])
    assert ds["runs/overshoot"].data[2] == pytest.approx(met.overshoot)
    assert ds["runs/settling_time"].data[2] == pytest.approx(met.settling_time_2)
    np.testing.assert_allclose(ds["step/y"].data[2], sim["y"])
    assert (ds["runs/flags"].data & 1).sum() == 0 and np.isfinite(ds["runs/overshoot"].data).all()
    ov = res["responses"]["overshoot"]
    assert res["ranking"] == sorted(ov["R"], key=lambda f: -ov["R"][f])
    assert res["selected"] == res["ranking"][:2]
    assert ov["anova"]["pooled"]  # L4 with three factors has no error column
    assert orthogonal.run(params, ctx()).results == res  # deterministic


def unstable_params(**kw) -> orthogonal.Params:
    return small_params(
        factors={
            "K_q": {"scale": [1.0, 20.0]},
            "omega_h": {"scale": [1, 1.1]},
            "xi_h": {"scale": [1, 1.1]},
        },
        **kw,
    )


def test_the_stage_s_non_fatal_problems_are_hydro_warnings():
    """Emitted as HydroWarnings (the runner collects them), not returned in a list by hand."""
    with pytest.warns(HydroWarning, match="shrunk to 0.3 of the requested"):
        res = orthogonal.run(unstable_params(), ctx()).results
    assert "warnings" not in res


def test_unstable_runs_shrink_the_spread_until_every_run_is_stable():
    out = orthogonal.STAGE.execute(unstable_params(), ctx())  # its HydroWarnings collected
    res, ds = out.results, out.datasets
    spread = res["spread"]
    assert spread["unstable_as_requested"] == [3, 4]  # K_q x 20 in runs 3 and 4
    assert 0 < spread["used"] < 1 and "shrunk" in spread["reason"]
    assert any("shrunk" in w for w in res["warnings"])
    # the levels used are the requested multipliers to the power of the spread used
    nominal = from_physical(from_bench(Bench()), valve_lag=True)
    assert res["factors"]["K_q"]["levels"][1] == pytest.approx(nominal.K_q * 20.0 ** spread["used"])
    # every run was simulated, stable, with a value: nothing dropped
    assert (ds["runs/pole_radius"].data < 1).all() and not (ds["runs/flags"].data & 1).any()
    assert np.isfinite(ds["runs/overshoot"].data).all()
    assert res["responses"]["overshoot"]["n_valid"] == 4
    # the design as requested was unstable: runs_stable fails and says the spread was shrunk
    (stable,) = [c for c in res["checks"] if c["name"] == "runs_stable"]
    assert not stable["passed"] and "shrunk to" in stable["message"]
    # one step larger would have made a run unstable (the spread is the largest of the grid)
    bigger = min(s for s in orthogonal.steps.SPREADS if s > spread["used"])
    values = orthogonal.level_values(unstable_params(), nominal, bigger)
    levels = ds["design/levels"].data - 1
    _, models = orthogonal.steps.models_for(levels, ["K_q", "omega_h", "xi_h"], values, nominal)
    assert (responses.radii(models, ControllerConfig(**PAPER_GAINS)) >= 1).any()
    json.dumps(res, allow_nan=False)  # NaN never leaks into results


def test_a_spread_left_at_its_first_unstable_run_gives_the_same_stage_output(monkeypatch):
    """A spread with a run still unstable is left without the other runs' radii: the output
    is the one of computing every radius at every spread, bit for bit."""
    calls: list[int] = []
    radii = responses.radii
    monkeypatch.setattr(responses, "radii", lambda m, c: calls.append(len(m)) or radii(m, c))
    quick = orthogonal.STAGE.execute(unstable_params(), ctx())
    monkeypatch.setattr(responses, "first_unstable", lambda models, controller: None)
    full_calls = len(calls)
    full = orthogonal.STAGE.execute(unstable_params(), ctx())
    assert len(calls) - full_calls > full_calls  # more spreads were computed in full
    assert quick.results == full.results
    assert quick.datasets.keys() == full.datasets.keys()
    for name, ds in full.datasets.items():
        a, b = np.asarray(quick.datasets[name].data), np.asarray(ds.data)
        assert np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"), name


def test_first_unstable_finds_the_first_unstable_loop():
    nominal = from_physical(from_bench(Bench()), valve_lag=True)
    models = [nominal, nominal.with_(K_q=20 * nominal.K_q), nominal]
    rho = responses.radii(models, ControllerConfig(**PAPER_GAINS))
    assert rho[1] >= 1 > rho[0]  # the premise
    assert responses.first_unstable(models, ControllerConfig(**PAPER_GAINS)) == 1
    assert responses.first_unstable([nominal], ControllerConfig(**PAPER_GAINS)) is None


def test_unstable_runs_are_refused_naming_run_and_levels():
    with pytest.raises(InputError, match=r"run 3 \(and 1 more\) has an unstable closed loop.*K_q="):
        orthogonal.run(unstable_params(on_unstable="refuse"), ctx())


def test_unstable_absolute_levels_cannot_be_shrunk():
    nominal = from_physical(from_bench(Bench()), valve_lag=True)
    params = small_params(
        factors={"K_q": {"levels": [nominal.K_q, 20 * nominal.K_q]}, "xi_h": {"levels": [0.2, 0.3]}}
    )
    with pytest.raises(InputError, match="narrow the absolute levels"):
        orthogonal.run(params, ctx())


def test_nominal_model_matches_the_nonlinear_plant_with_the_spool_lag():
    res = orthogonal.run(small_params(), ctx()).results
    info = res["nominal_check"]
    assert info["force"] == pytest.approx(0.005 * Bench().sensor.range)  # 50 N
    assert info["valve_time_constant"] == Bench().valve.time_constant
    assert info["max_difference"] < 1.0  # % of the step
    assert info["max_difference_without_lag"] > 5.0  # Eq. 12 as printed misses the lag
    ov = info["overshoot"]
    assert abs(ov["linear"] - ov["nonlinear"]) < 1.0 < ov["nonlinear"] - ov["linear_without_lag"]
    (c,) = [c for c in res["checks"] if c["name"] == "nominal_matches_plant"]
    assert c["passed"] and c["limit"] == 5.0 and c["value"] == info["max_difference"]


def test_robustness_and_sensitivity_are_reported_beside_r():
    res = orthogonal.run(small_params(), ctx()).results
    rob = res["robustness"]
    assert rob["array"] == "L4(2^3)" and rob["assignments"] == 6  # 3! assignments of L4
    assert set(rob["in_selection"]) == {"K_q", "omega_h", "xi_h"}
    sens = res["sensitivity"]
    assert sens["step"] == 0.05 and set(sens["ranking"]) == {"K_q", "omega_h", "xi_h"}
    # the derivative is a central difference of the overshoot at nominal x exp(+-h)
    nominal = from_physical(from_bench(Bench()), valve_lag=True)
    pid = PID.from_settings(ControllerConfig(**PAPER_GAINS))

    def overshoot(m):
        out = step_response(m, pid, amplitude=1.0, duration=0.4)
        return step_metrics(out["t"], out["y"], r=1.0, y0=0.0).overshoot

    h = 0.05
    up, down = (nominal.with_(xi_h=nominal.xi_h * np.exp(s * h)) for s in (1, -1))
    d = (overshoot(up) - overshoot(down)) / (2 * h)
    assert sens["per_response"]["overshoot"]["xi_h"] == pytest.approx(d, rel=1e-9)
    names = {c["name"] for c in res["checks"]}
    assert {"ranking_effect", "ranking_robust", "sensitivity_agrees", "runs_stable"} <= names
    assert res["checks_failed"] == [c["name"] for c in res["checks"] if not c["passed"]]


def test_no_conclusion_falls_back_to_the_largest_sensitivities():
    res = orthogonal.run(small_params(min_effect=0.99), ctx()).results
    assert res["conclusion"] == "no conclusion" and "ranking_effect" in res["checks_failed"]
    assert "% of its spread" in res["conclusion_reason"]
    assert res["selection_source"] == "fallback" and "sensitivit" in res["fallback_rule"]
    s = res["sensitivity"]["per_response"]["overshoot"]
    by_s = sorted(s, key=lambda f: -abs(s[f]))[:2]
    assert res["selected"] == by_s and res["selected_by_range"] == res["ranking"][:2]
    fixed = orthogonal.run(small_params(min_effect=0.99, fallback=["omega_r"]), ctx()).results
    assert fixed["selected"] == ["omega_r"] and "fallback" in fixed["fallback_rule"]


def test_a_flat_response_gives_no_conclusion():
    # xi_m sits in the numerator only at 2 xi_m s / omega_m: +-1e-6 changes nothing visible
    params = small_params(
        factors={"xi_m": {"scale": [1.0, 1.000001]}, "omega_m": {"scale": [1.0, 1.000001]}}
    )
    res = orthogonal.run(params, ctx()).results
    assert res["conclusion"] == "no conclusion" and res["selection_source"] == "fallback"


def test_mixed_level_factors_use_l18():
    params = small_params(
        factors={
            "xi_h": {"scale": [0.8, 1.2]},
            "K_q": {"scale": [0.8, 1.0, 1.2]},
            "omega_h": {"levels": [220, 244, 270]},
        },
        duration="0.2 s",
    )
    res = orthogonal.run(params, ctx()).results
    assert res["array"] == "L18(2^1 3^7)" and res["runs"] == 18
    assert [res["factors"][f]["column"] for f in ("xi_h", "K_q", "omega_h")] == [1, 2, 3]
    K = res["responses"]["iae"]["K"]
    assert [len(K[f]) for f in ("xi_h", "K_q", "omega_h")] == [2, 3, 3]
    assert res["responses"]["iae"]["anova"]["dof_error"] == 17 - 1 - 2 - 2


def test_gain_only_parameters_are_not_selected_twice():
    assert orthogonal.select_factors(["K_ce", "K_q", "omega_r"], 2) == (
        ["K_ce", "omega_r"],
        ["K_q"],
    )
    assert orthogonal.select_factors(["K_ce", "K_q", "omega_r"], 2, distinct=False)[0] == [
        "K_ce",
        "K_q",
    ]


def test_default_factors_are_relative_to_the_nominal_model():
    p = orthogonal.Params()
    assert list(p.factors) == FACTORS
    assert all(f.scale == [0.7, 0.9, 1.1, 1.3] and f.levels is None for f in p.factors.values())
    dsg = steps.make_design(p, ctx())
    assert dsg.array.name == "L16(4^5)" and dsg.columns == [0, 1, 2, 3, 4]


# --------------------------------------------------------------------------- CLI
def _manifest(write_manifest, **stage):
    data = load_builtin("quick")
    data["stages"]["orthogonal"].update(stage)
    return write_manifest(data)


BAD = {
    "unknown parameter": ({"factors": {"K_x": {"scale": [1, 2, 3]}}}, "factors", "K_x"),
    "wrong level count": (
        {"array": "L9(3^4)", "factors": {"K_q": {"scale": [1, 2, 3, 4]}}},
        "array",
        "L9(3^4)",
    ),
    "non-positive level": (
        {"factors": {"omega_h": {"levels": ["-214 rad/s", "244 rad/s"]}}},
        "factors",
        "omega_h",
    ),
    "zero scale": ({"factors": {"K_q": {"scale": [0, 1]}}}, "factors", "positive"),
    "wrong unit": (
        {"factors": {"omega_h": {"levels": ["214 Pa", "244 Pa"]}}},
        "factors",
        "omega_h",
    ),
    "no array fits": (
        {
            "factors": {
                "K_q": {"scale": [1, 2, 3, 4, 5, 6, 7]},
                "xi_h": {"scale": [1, 2, 3, 4, 5, 6, 7]},
            }
        },
        "array",
        "no standard orthogonal array",
    ),
    "unknown array": ({"array": "L7"}, "array", "unknown orthogonal array"),
    "both kinds": (
        {"factors": {"K_q": {"scale": [1, 2], "levels": [1e-4, 2e-4]}}},
        "factors",
        "exactly one",
    ),
    "select too many": ({"select": 9}, "select", "exceeds"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_factor_definitions_exit_2_naming_the_key(cli, write_manifest, case):
    stage, key, needle = BAD[case]
    result = cli("orthogonal", str(_manifest(write_manifest, **stage)))
    assert result.exit_code == 2, result.output
    err = result.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in result.output
    assert f"stages.orthogonal.{key}" in err and needle in err


def test_cli_runs_the_stage_and_writes_artefact_and_figures(cli, write_manifest):
    p = _manifest(write_manifest)
    result = cli("orthogonal", str(p), "--json")
    assert result.exit_code == 0, result.output
    art = artefacts.read(p.parent / "out" / "orthogonal.h5", "orthogonal")
    assert art.results["array"] == "L9(3^4)"
    assert len(art.results["selected"]) == 2
    assert set(art.results["selected"]) <= set(art.results["ranking"])
    for name in ("main_effects", "step_responses"):
        assert (p.parent / "out" / "figures" / "orthogonal" / f"{name}.png").stat().st_size > 0
    figs = orthogonal.figures(art)
    assert set(figs) == {
        "main_effects",
        "step_responses",
        "sensitivity",
        "robustness",
        "nominal_check",
    }
    for name in figs:
        assert (p.parent / "out" / "figures" / "orthogonal" / f"{name}.png").stat().st_size > 0
    md = (p.parent / "out" / "orthogonal.md").read_text()
    assert "| R |" in md and art.results["selected"][0] in md


def test_cli_from_table_prints_the_range_table(cli, tmp_path):
    result = cli("orthogonal", "--from-table", str(TABLE3))
    assert result.exit_code == 0, result.output
    assert "ranking: omega_r > K_q > K_ce > K_sv > omega_h" in result.output
    assert "0.13225" in result.output and "pooled" in result.output
    res = json.loads(cli("orthogonal", "--from-table", str(TABLE3), "--json").output)
    assert res["selected"] == ["omega_r", "K_q"]
    missing = cli("orthogonal", "--from-table", str(tmp_path / "nope.csv"))
    assert missing.exit_code == 2 and "nope.csv" in missing.stderr


def test_batched_runs_give_the_same_result_as_one_batch():
    # (process and Dask executors return batches in the same order: tests/test_executors.py)
    params = small_params()
    serial = orthogonal.run(params, ctx())
    c = StageContext(
        "orthogonal",
        Bench(),
        ControllerConfig(**PAPER_GAINS),
        0,
        executor=get_executor({"executor": {"kind": "serial", "batch_size": 1}}),
    )
    par = orthogonal.run(params, c)
    assert par.results == serial.results
    for k, ds in serial.datasets.items():
        np.testing.assert_array_equal(np.asarray(par.datasets[k].data), np.asarray(ds.data))
