"""The orthogonal stage: simulated runs, the paper's Table 3/4 check, bad definitions, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hydrocli import artefacts
from hydrocli.control.metrics import step_metrics
from hydrocli.control.pid import PID, step_response
from hydrocli.doe import arrays
from hydrocli.errors import InputError
from hydrocli.executors import get_executor
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant.linear import from_physical
from hydrocli.stages import orthogonal
from hydrocli.stages.base import StageContext
from hydrocli.stages.physics import from_bench
from tests.conftest import load_builtin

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
    return StageContext("orthogonal", Bench(), ControllerConfig(), 0)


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
    nominal = from_physical(from_bench(Bench()))
    np.testing.assert_allclose(
        ds["design/values/K_q"].data, nominal.K_q * np.array([0.8, 1.2])[L4[:, 0]]
    )
    np.testing.assert_allclose(ds["design/values/omega_h"].data, [220, 270, 220, 270])
    # run 3 is the model with those values, simulated and measured on its own
    m = nominal.with_(K_q=nominal.K_q * 1.2, omega_h=220.0, xi_h=nominal.xi_h * 1.2)
    sim = step_response(m, PID.from_settings(ControllerConfig()), amplitude=1.0, duration=0.4)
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


def test_unstable_run_is_flagged_and_the_stage_completes():
    params = small_params(
        factors={
            "K_q": {"scale": [1.0, 20.0]},
            "omega_h": {"scale": [1, 1.1]},
            "xi_h": {"scale": [1, 1.1]},
        }
    )
    out = orthogonal.run(params, ctx())
    flags = out.datasets["runs/flags"].data
    unstable = (flags & 1).astype(bool)
    assert unstable.tolist() == [False, False, True, True]  # K_q x 20 in runs 3 and 4
    assert np.isnan(out.datasets["runs/overshoot"].data[unstable]).all()
    assert (out.datasets["runs/pole_radius"].data[unstable] >= 1).all()
    res = out.results
    assert res["flags"]["unstable"] == [3, 4]
    assert res["responses"]["overshoot"]["n_valid"] == 2
    assert "skipped" in res["responses"]["overshoot"]["anova"]
    lead = "overshoot, rise_time, settling_time, peak, iae: 2 of 4 runs"
    assert any(w.startswith(lead) for w in res["warnings"])
    json.dumps(res, allow_nan=False)  # NaN never leaks into results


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
    arr, cols, _ = orthogonal.design(p)
    assert arr.name == "L16(4^5)" and cols == [0, 1, 2, 3, 4]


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
    assert set(figs) == {"main_effects", "step_responses"}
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
        ControllerConfig(),
        0,
        executor=get_executor({"executor": {"kind": "serial", "batch_size": 1}}),
    )
    par = orthogonal.run(params, c)
    assert par.results == serial.results
    for k, ds in serial.datasets.items():
        np.testing.assert_array_equal(np.asarray(par.datasets[k].data), np.asarray(ds.data))
