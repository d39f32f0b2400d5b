"""Stage pressure_sweep: validation, error measures, fits, unreachable forces, CLI end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import PAPER_GAINS
from pydantic import ValidationError

from hydrocli import artefacts
from hydrocli.doe.optimum import MinimumVerdict
from hydrocli.errors import InputError
from hydrocli.executors import get_executor
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant import nonlinear as nl
from hydrocli.stages.base import StageContext
from hydrocli.stages.physics import from_bench, plant_params
from hydrocli.stages.pressure_sweep import checks as ps_checks
from hydrocli.stages.pressure_sweep import choice as ps_choice
from hydrocli.stages.pressure_sweep import stage as ps
from hydrocli.stages.pressure_sweep import sweep as ps_sweep

TINY = {
    "pressures": ["4.3 MPa", "5.2 MPa", "6.2 MPa"],
    "forces": ["3 kN", "9.5 kN"],
    "duration": "0.4 s",
    "late_window": "0.1 s",
    "fit_degrees": [2],
    "degree": 2,
}


def ctx(controller: ControllerConfig | None = None) -> StageContext:
    return StageContext(
        "pressure_sweep", Bench(), controller or ControllerConfig(**PAPER_GAINS), seed=1
    )


@pytest.fixture(scope="module")
def tiny():
    return ps.run(ps.Params.model_validate(TINY), ctx())


# --------------------------------------------------------------------------- params
@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"pressures": []}, "pressures"),
        ({"forces": []}, "forces"),
        ({"pressures": ["0 MPa", "5 MPa", "6 MPa"]}, "pressures"),
        ({"pressures": ["-1 MPa", "5 MPa", "6 MPa"]}, "pressures"),
        ({"degree": 3}, "degree"),
        ({"fit_degrees": [2, 4]}, "fit_degrees"),
        ({"late_window": "1 s"}, "late_window"),
        ({"criterion": "rms"}, "criterion"),
        ({"pressures": ["5 MPa", "5 MPa", "6 MPa"]}, "pressures"),
    ],
)
def test_bad_settings_raise_naming_the_key(change, key):
    with pytest.raises(ValidationError) as info:
        ps.Params.model_validate({**TINY, **change})
    assert key in str(info.value)


def test_default_grid_is_relative_to_the_bench():
    p = ps.Params()
    assert p.pressures is None and p.forces is None  # the bench decides
    bench = Bench.model_validate({"relief": {"pressure": "10 MPa"}, "sensor": {"range": "20 kN"}})
    pressures, forces = ps_sweep.grid(p, bench)
    assert pressures.size == 11
    # by hand: A_p = pi/4 (63^2 - 35^2) mm^2 = 2.1551e-3 m^2; 20 kN -> p_L = 9.2803 MPa; lines
    # (2.7e12 + 9e11) Pa s^2/m^6 at the valve's 20 L/min (below the pump's 25.92): 0.4 MPa;
    # top: the bench's ceiling, its 10 MPa relief setting (below the 11.46 MPa at which the
    # pump's 25.92 L/min takes the 5.5 kW motor at eta_m 0.9): not the 2/3 rule's 13.92 MPa
    a = np.pi / 4 * (0.063**2 - 0.035**2)
    lo = 20e3 / a + 3.6e12 * (20 / 60000) ** 2
    assert pressures[0] == pytest.approx(lo, rel=1e-9) and lo == pytest.approx(9.6803e6, rel=1e-4)
    assert pressures[-1] == pytest.approx(10e6, rel=1e-12)
    np.testing.assert_allclose(forces, [2e3 * k for k in range(1, 11)])
    # the max load comes from sizing's requirement when the sweep reads it
    sizing = type("Art", (), {"results": {"requirements": {"max_load": {"value": 5e3}}}})()
    _, forces = ps_sweep.grid(p, bench, {"sizing": sizing})
    np.testing.assert_allclose(forces, [5e2 * k for k in range(1, 11)])
    given = ps.Params.model_validate(
        {"pressures": ["6 MPa", "5 MPa"], "degree": 1, "fit_degrees": [1], "forces": ["1 kN"]}
    )
    pressures, forces = ps_sweep.grid(given, bench)
    assert pressures.tolist() == [5e6, 6e6] and forces.tolist() == [1e3]  # manifest wins


# --------------------------------------------------------------------------- analysis
def test_error_measures_on_known_signals():
    ts = 0.01
    t = np.arange(100) * ts
    overshoot = np.where(t < 0.5, 1200.0, 1000.0)  # 200 N above, then exact
    short = np.full(100, 900.0)  # never reaches: 100 N short
    m = ps_sweep.error_measures(np.stack([overshoot, short]), 1000.0, ts, late_window=0.2)
    np.testing.assert_allclose(m["iae"], [200 * 0.5, 100 * 1.0])
    np.testing.assert_allclose(m["late_mean_abs"], [0.0, 100.0])
    np.testing.assert_allclose(m["peak"], [200.0, 100.0])


def test_fitted_minimum_interior_and_edge():
    p = np.linspace(4e6, 6e6, 9)
    inner = ps_choice.fitted_minimum(p, (p - 5.3e6) ** 2 * 1e-9 + 7.0, 2)
    assert inner["interior"] and inner["pressure"] == pytest.approx(5.3e6, rel=1e-6)
    assert inner["r2"] == pytest.approx(1.0)
    falling = ps_choice.fitted_minimum(p, 1e7 / p, 3)
    assert not falling["interior"] and falling["pressure"] == pytest.approx(6e6)


# --------------------------------------------------------------------------- run
def test_tiny_sweep_flags_unreachable_force(tiny):
    d, r = tiny.datasets, tiny.results
    f_max = d["max_force"].data
    # A_p p_s at 4.3 MPa is ~9.27 kN < 9.5 kN; at 5.2 and 6.2 MPa it is reachable
    assert f_max[0] < 9.5e3 < f_max[1]
    np.testing.assert_array_equal(d["unreachable"].data, [[0, 1], [0, 0], [0, 0]])
    assert r["unreachable"] == [[4.3e6, 9.5e3]]
    # the unreachable step never gets there: a large late error, bounded by the supply
    late = d["error/late_mean_abs"].data
    assert late[0, 1] > 100.0 and late[1, 1] < 0.2 * late[0, 1]
    assert d["response/force"].data[0, 1].max() <= f_max[0] + 1.0


def test_tiny_sweep_results(tiny):
    r = tiny.results
    assert not [k for k in r if "paper" in k]  # the paper is the report's business
    assert 4.3e6 <= r["optimal_pressure"] <= 6.2e6
    assert r["raw_best_pressure"] in (4.3e6, 5.2e6, 6.2e6)
    assert set(r["fits"]) == {"2"}
    s = tiny.datasets["summed_error"].data
    assert np.allclose(s, tiny.datasets["error/iae"].data.sum(axis=1))
    chk = r["load_pressure_check"]
    assert chk["p_L_max"] == pytest.approx(9.5e3 / from_bench(Bench()).A_p)
    assert chk["passed"] == (chk["p_L_max"] <= 2 / 3 * r["operating_pressure"])


def test_supply_pressure_is_the_settled_gauge_pressure(tiny):
    d = tiny.datasets
    np.testing.assert_allclose(d["supply_pressures"].data, d["pressures"].data, rtol=1e-12)
    np.testing.assert_allclose(
        nl.settled_supply_pressure(from_bench(Bench()), d["cracking_pressures"].data),
        d["pressures"].data,
        rtol=1e-12,
    )


def test_controller_gain_changes_the_result(tiny):
    other = ps.run(
        ps.Params.model_validate(TINY), ctx(ControllerConfig(**{**PAPER_GAINS, "kp": 4.0}))
    )
    a, b = tiny.datasets["summed_error"].data, other.datasets["summed_error"].data
    assert np.all(np.abs(a - b) > 1e-3 * np.abs(a))


def test_batching_and_noise_do_not_change_the_result():
    noisy = Bench.model_validate({"sensor": {"noise": "10 N"}})
    params = ps.Params.model_validate({**TINY, "pressures": ["5 MPa", "6 MPa", "6.3 MPa"]})
    a = ps.run(
        params, StageContext("pressure_sweep", noisy, ControllerConfig(**PAPER_GAINS), seed=4)
    )
    b = ps.run(
        params,
        StageContext(
            "pressure_sweep",
            noisy,
            ControllerConfig(**PAPER_GAINS),
            seed=4,
            executor=get_executor({"executor": {"kind": "serial", "batch_size": 1}}),
        ),
    )
    c = ps.run(
        params, StageContext("pressure_sweep", noisy, ControllerConfig(**PAPER_GAINS), seed=5)
    )
    np.testing.assert_array_equal(
        a.datasets["response/force"].data, b.datasets["response/force"].data
    )
    assert not np.array_equal(a.datasets["response/force"].data, c.datasets["response/force"].data)
    assert a.results["monotonic"] in ("falling", "rising", "no")


def test_cylinder_left_to_sizing_comes_from_the_sizing_artefact():
    from hydrocli.errors import InputError

    open_bench = Bench.model_validate({"cylinder": {"bore": None, "rod": None}})
    params = ps.Params.model_validate({**TINY, "forces": ["9.5 kN"]})
    with pytest.raises(InputError, match="sizing"):
        ps.run(
            params,
            StageContext("pressure_sweep", open_bench, ControllerConfig(**PAPER_GAINS), seed=1),
        )
    sized = {"quantities/bore": 0.08, "quantities/rod": 0.045}  # an ISO pair, A_p = 3.43e-3
    out = ps.run(
        params,
        StageContext(
            "pressure_sweep",
            open_bench,
            ControllerConfig(**PAPER_GAINS),
            seed=1,
            inputs={"sizing": sized},
        ),
    )
    area = np.pi / 4 * (0.08**2 - 0.045**2)
    expected = area * np.array([4.3e6, 5.2e6, 6.2e6])
    np.testing.assert_allclose(out.datasets["max_force"].data, expected)
    assert out.results["unreachable"] == []


# --------------------------------------------------------------------------- CLI
def manifest(stage: dict, controller: dict | None = None) -> dict:
    return {
        "experiment": "tiny",
        "output": "out",
        "controller": controller or {},
        "artefacts": {"pressure_sweep": "pressure_sweep.h5"},
        "stages": {"pressure_sweep": stage},
    }


def test_cli_end_to_end_tiny_grid(cli, write_manifest):
    path = write_manifest(manifest(TINY))
    res = cli("pressure-sweep", str(path), "-q", "--json")
    assert res.exit_code == 0, res.output
    out = path.parent / "out"
    art = artefacts.read(out / "pressure_sweep.h5", "pressure_sweep")
    assert art["error/iae"].shape == (3, 2)
    assert json.loads(res.stdout)["stages"][0]["results"]["optimal_pressure"] == pytest.approx(
        art.results["optimal_pressure"]
    )
    for name in ("error_surface", "error_fit", "step_responses", "pressure_tradeoff"):
        assert (out / "figures" / "pressure_sweep" / f"{name}.png").stat().st_size > 5_000
    # reproducible: a forced rerun writes the same bytes
    first = (out / "pressure_sweep.h5").read_bytes()
    assert cli("pressure-sweep", str(path), "-q", "--force").exit_code == 0
    assert (out / "pressure_sweep.h5").read_bytes() == first


def test_cli_controller_gain_in_manifest_changes_sweep(cli, write_manifest):
    results = []
    for kp in (9.0, 5.0):
        path = write_manifest(manifest(TINY, {**PAPER_GAINS, "kp": kp}), name=f"m{kp}.yaml")
        res = cli("pressure-sweep", str(path), "-q", "--json", "-o", str(path.parent / f"o{kp}"))
        assert res.exit_code == 0, res.output
        results.append(json.loads(res.stdout)["stages"][0]["results"]["summed_error"]["iae"])
    assert not np.allclose(results[0], results[1], rtol=1e-3)


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"pressures": []}, "pressures"),
        ({"pressures": ["-2 MPa", "5 MPa", "6 MPa"]}, "pressures"),
        ({"degree": 3}, "degree"),
    ],
)
def test_cli_bad_settings_exit_2(cli, write_manifest, change, key):
    path = write_manifest(manifest({**TINY, **change}))
    res = cli("pressure-sweep", str(path))
    assert res.exit_code == 2
    assert key in res.stderr and "Traceback" not in res.output


def test_monotone_summed_error_flags_the_fitted_minimum_and_fails_the_checks():
    """The sweep labels every fitted minimum and lists the optimum's checks (issue 19)."""
    y = 866.0 * np.exp(-(np.linspace(4.25e6, 6.375e6, 11) - 4.25e6) / 2.0e5)
    p = np.linspace(4.25e6, 6.375e6, 11)
    fit = ps_choice.fitted_minimum(p, y, 2)
    assert fit["interior"]  # the polynomial has a vertex inside: the trap
    v = ps_choice.judge(p, y, fit["pressure"], 0.01)
    assert v.verdict == "spurious"
    names = {c["name"]: c for c in ps_checks.optimum_checks(v, 2, "late_mean_abs")}
    assert not names["optimum_bracketed_by_data"]["passed"]
    assert not names["fitted_minimum_near_data_minimum"]["passed"]
    assert "spurious" in names["fitted_minimum_near_data_minimum"]["message"]


def test_sweep_results_carry_verdicts_and_checks(tiny):
    r = tiny.results
    assert r["optimum_verdict"]["verdict"] in ("supported", "displaced", "at edge", "spurious")
    assert {f["minimum"] for f in r["fits"].values()} <= {
        "supported",
        "displaced",
        "at edge",
        "spurious",
    }
    assert all("minimum" in m and "trend" in m for m in r["by_measure"].values())
    names = [c["name"] for c in r["checks"]]
    # the fitted-minimum criterion is reported beside the recommendation; its checks count only
    # when it is the rule that passes a pressure on
    assert names == [
        "load_pressure_within_2/3_supply",
        "operating_pressure_inside_swept_range",
        "sweep_loops_stable",
        "within_bench_ratings",
    ]
    paper = ps.run(ps.Params.model_validate({**TINY, "recommend": "fitted_minimum"}), ctx()).results
    assert [c["name"] for c in paper["checks"]] == [
        "load_pressure_within_2/3_supply",
        "optimum_bracketed_by_data",
        "fitted_minimum_near_data_minimum",
        "operating_pressure_inside_swept_range",
        "sweep_loops_stable",
        "within_bench_ratings",
    ]
    assert paper["operating_pressure"] == paper["recommendations"]["fitted_minimum"]["pressure"]
    assert r["checks_failed"] == [c["name"] for c in r["checks"] if not c["passed"]]


def test_swept_pressures_above_the_bench_ratings_are_flagged(tiny):
    """Issue 26.3: a sweep to 7 MPa supply (relief 6.61 MPa) on a bench set for 6 MPa."""
    assert next(c for c in tiny.results["checks"] if c["name"] == "within_bench_ratings")["passed"]
    params = ps.Params.model_validate({**TINY, "pressures": ["4.3 MPa", "5.2 MPa", "7 MPa"]})
    checks = ps.run(params, ctx()).results["checks"]
    c = next(c for c in checks if c["name"] == "within_bench_ratings")
    assert not c["passed"] and "as the manifest asks" in c["message"]
    assert "relief setting" in c["message"] and c["value"] > 6e6


def test_sweep_checks_every_loop_and_leaves_unstable_pressures_out(tiny):
    """Issue 25: a limit-cycling run is never passed on as a result."""
    stable = next(c for c in tiny.results["checks"] if c["name"] == "sweep_loops_stable")
    assert stable["passed"] and tiny.results["unstable_pressures"] == []
    assert np.all(
        tiny.datasets["loop_radius"].data[np.isfinite(tiny.datasets["loop_radius"].data)] < 1
    )
    # the paper's kp 9 at 8x the gain is unstable everywhere: refused before any simulation
    hot = ControllerConfig(**{**PAPER_GAINS, "kp": 72.0})
    with pytest.raises(InputError, match="unstable on the bench's linearisation"):
        ps.run(ps.Params.model_validate(TINY), ctx(hot))


def test_sweep_leaves_out_the_pressures_where_the_loop_is_unstable():
    # kp 26: stable up to 10 MPa, unstable at 14 and 18 MPa (K_q grows with sqrt(p_s))
    pressures = ["3 MPa", "4 MPa", "5 MPa", "6 MPa", "10 MPa", "14 MPa", "18 MPa"]
    params = ps.Params.model_validate({**TINY, "pressures": pressures, "degree": 2})
    c = ctx(ControllerConfig(**{**PAPER_GAINS, "kp": 26.0}))
    rho = ps_sweep.loop_radii(
        plant_params(Bench()), ps_sweep.make_grid(params, c, plant_params(Bench())), c.controller
    )
    unstable = np.any(rho >= 1, axis=1)
    assert unstable[:4].tolist() == [False] * 4 and unstable[-1]  # the top end only
    out = ps.run(params, c)
    r = out.results
    check = next(c for c in r["checks"] if c["name"] == "sweep_loops_stable")
    assert not check["passed"] and "left out of the fit" in check["message"]
    assert r["unstable_pressures"] and r["operating_pressure"] not in r["unstable_pressures"]
    assert r["operating_pressure"] <= min(r["unstable_pressures"])
    assert all(c["message"] for c in r["checks"])


def test_no_settable_pressure_reaches_the_load_is_one_line_exit_2(cli, write_manifest):
    # 60 kN on the 2.1551e-3 m^2 annulus needs 27.8 MPa; the bench's ceiling is its 6 MPa relief
    data = manifest({"duration": "0.2 s", "late_window": "0.1 s", "max_load": "60 kN"})
    res = cli("pressure-sweep", str(write_manifest(data)), "-q")
    assert res.exit_code == 2
    assert "max load 60 kN" in res.stderr and "the bench's ceiling is 6 MPa" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def _verdict(name: str) -> MinimumVerdict:
    return MinimumVerdict(name, "no", 5.2e6, True, 5.3e6, 10.0, 1e5, 2e5, 1.0, "because")


def test_operating_pressure_rule():
    """Only a supported fitted minimum is passed on; otherwise the raw best swept point."""
    assert ps_choice.operating_choice(_verdict("supported"), 5.2e6, 5.3e6)[0] == 5.2e6
    for name in ("spurious", "displaced", "at edge"):
        p, rule = ps_choice.operating_choice(_verdict(name), 5.2e6, 5.3e6)
        assert p == 5.3e6 and name in rule and "raw best" in rule


def test_sweep_passes_on_a_pressure_and_its_relief_setting(tiny):
    r = tiny.results
    assert r["recommend"] == "within_best"
    assert r["operating_pressure"] == r["recommendations"]["within_best"]["pressure"]
    assert r["operating_pressure"] == r["recommended_pressure"]
    plant = from_bench(Bench())
    # supply pressures: the relief setting is the cracking pressure that settles there
    assert r["relief_setting"] == pytest.approx(
        float(nl.cracking_for_supply(plant, r["operating_pressure"]))
    )
    inside = next(c for c in r["checks"] if c["name"] == "operating_pressure_inside_swept_range")
    assert inside["passed"] == (r["recommendations"]["within_best"]["edge"] == "")


def test_recommendation_on_the_paper_benchs_sums_is_interior():
    """The paper bench's summed IAE (hydrocli run-all paper, this round) keeps falling to the
    top: the paper's argmin sits at the edge, the trade-off rules inside."""
    p = np.array([4.246, 4.468, 4.684, 4.904, 5.122, 5.34, 5.558, 5.776, 5.994, 6.225, 6.375])
    y = np.array([3102.3, 2565.1, 2151.9, 2037.5, 1942.8, 1861.6, 1790.6, 1724.7, 1665.2,
                  1610.6, 1576.9])  # fmt: skip
    params = ps.Params.model_validate({"pressures": [f"{x} MPa" for x in p]})
    power = 2.5e3 * p / p[-1]
    recs = ps_choice.recommendations(params, p * 1e6, y, power)
    assert 5.6e6 < recs["within_best"].pressure < 5.9e6 and recs["within_best"].edge == ""
    assert 5.2e6 < recs["error_power"].pressure < 6.2e6 and recs["error_power"].edge == ""
    check = ps_checks.inside_check(p * 1e6, recs["within_best"].pressure)
    assert check["passed"]


def test_inside_check_fails_at_the_edge_for_the_reason_it_names():
    p = np.linspace(4e6, 6e6, 5)
    steep = 1e3 * np.array([10.0, 9.0, 8.0, 7.0, 1.0])  # still falling steeply at the top
    params = ps.Params.model_validate({"pressures": [f"{x / 1e6} MPa" for x in p], "degree": 2})
    rec = ps_choice.recommendations(params, p, steep, p)["within_best"]
    assert rec.edge == "high" and "extend the range upward" in rec.reason
    c = ps_checks.inside_check(p, rec.pressure)
    assert not c["passed"] and "at the edge" in c["message"]
    # a pick at the bottom that the 2/3 rule raises is the rule's, not a trend beyond the range
    assert not ps_checks.inside_check(p, 4.0e6)["passed"]
    assert ps_checks.inside_check(p, 4.0e6, raised=True)["passed"]
    assert not ps_checks.inside_check(p, 6.0e6, raised=True)["passed"]
