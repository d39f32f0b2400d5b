"""The report's overview: green only when every check passed; failed checks as warnings; the
operating pressure's chain through the study."""

from __future__ import annotations

import pytest

from hydrocli.outputs import check, checks_failed
from hydrocli.report import overview
from hydrocli.report.collect import StageSection


def section(name: str, checks: list[dict] | None, **results) -> StageSection:
    r = None
    if checks is not None:
        r = {"checks": checks, "checks_failed": checks_failed(checks), **results}
    return StageSection(
        name, name, "", "", "up-to-date" if r is not None else "missing", "", results=r
    )


OK = check("fit", 80.0, 60.0, "%", ">=", "fit 80 % above 60 %")
BAD = check("valve_flow_covers_demand", 8.815 / 6e4, 10.34 / 6e4, "m^3/s", ">=", "valve small")


def test_green_only_when_every_check_of_every_stage_passed():
    assert overview.verdict([section("sizing", [OK]), section("tune", [OK])]).green
    v = overview.verdict([section("sizing", [OK, BAD]), section("tune", [OK])])
    assert not v.green and v.state == overview.FAILED
    assert v.text.startswith("1 of 3 checks failed (in sizing; by cause: 1 manifest assumption)")


def test_failed_checks_are_grouped_by_cause_in_a_fixed_order():
    design = check("pipe", 2.0, 1.0, "m/s", "<=", "fast", cause="bench design")
    model = check("fit", 50.0, 70.0, "%", ">=", "poor", cause="model limits")
    odd = check("mystery_check_nobody_declared", 2.0, 1.0, "", "<=")
    assert odd["cause"] == "undeclared" and BAD["cause"] == "manifest assumption"
    found = overview.warnings([section("sizing", [model, BAD, odd, design])])
    groups = overview.by_cause(found)
    assert [g[0] for g in groups] == [
        "bench design",
        "manifest assumption",
        "model limits",
        "undeclared",
    ]
    assert [w.check for w in groups[2][2]] == ["fit"]
    with pytest.raises(ValueError, match="cause"):
        check("x", 1.0, 2.0, "", "<=", cause="bad luck")


def test_overview_settings_show_shrink_spreads_and_noise_gains():
    orth = section("orthogonal", [], spread={"used": 0.4, "requested": 1.0, "reason": "unstable"})
    tune = section(
        "tune",
        [],
        robustness={"drawn_from": "manifest spreads", "relative_spread": {"K_q": 0.1}},
        controllers={"pid": {"noise_gain": 11.1}, "bppid": {"noise_gain": None}},
    )
    rows = overview.settings([orth, tune])
    assert rows[0][2].startswith("0.4 of 1: unstable")
    assert rows[1][2] == "manifest spreads (K_q 10 %)"
    assert rows[2][2] == "pid 11.1, bppid n/a"


def test_a_stage_not_run_is_not_green():
    v = overview.verdict([section("sizing", [OK]), section("tune", None)])
    assert v.state == overview.INCOMPLETE and "not run: tune" in v.text


def test_each_failed_check_is_a_warning_with_number_and_threshold():
    (w,) = overview.warnings([section("sizing", [OK, BAD]), section("tune", [OK])])
    assert w.row() == [
        "sizing",
        "valve_flow_covers_demand",
        "8.815 L/min",
        ">= 10.34 L/min",
        "valve small",
    ]
    # a name in checks_failed without its check is still a warning
    odd = section("tune", [OK])
    odd.results["checks_failed"] = ["ghost"]
    assert [w.check for w in overview.warnings([odd])] == ["ghost"]
    # a non-finite value failed, and says so
    nan = check("gain", float("nan"), 1.5, "", "<=")
    assert overview.warnings([section("identify", [nan])])[0].value == "not finite"


def test_chain_shows_the_sweep_choice_and_each_stage_source():
    sweep = section(
        "pressure_sweep",
        [],
        operating_pressure=6.4e6,
        relief_setting=6.0e6,
        optimal_pressure=6.14e6,
        optimum_verdict={"verdict": "spurious"},
        operating_pressure_rule="the raw best swept point 6.4 MPa",
    )
    dg = section(
        "datagen",
        [],
        operating_pressure=6.4e6,
        relief_setting=6.0e6,
        operating_pressure_source="pressure_sweep",
        operating_pressure_detail="the raw best swept point 6.4 MPa",
    )
    rows = overview.chain([sweep, dg, section("sizing", [OK])])
    assert rows[0][:4] == ["pressure-sweep", "6.4 MPa", "6 MPa", "chosen here"]
    assert "spurious" in rows[0][4]
    assert rows[1] == [
        "datagen",
        "6.4 MPa",
        "6 MPa",
        "pressure_sweep",
        "the raw best swept point 6.4 MPa",
    ]


def test_quick_report_shows_verdict_warnings_and_chain(quick_run):
    md = (quick_run.out / "report.md").read_text()
    html = (quick_run.out / "report.html").read_text()
    assert "**Verdict: checks failed**" in md and 'data-verdict="checks failed"' in html
    assert "| sizing | valve_flow_covers_demand | 8.815 L/min | >= 10.34 L/min |" in md
    assert "**Operating pressure through the study**" in md
    for stage in ("datagen", "identify", "tune", "bench"):
        assert f"| {stage} | " in md.split("**Operating pressure through the study**")[1]


def test_why_is_filled_for_every_stage_and_names_the_failed_checks():
    ok, bad, missing = section("sizing", [OK]), section("tune", [OK, BAD]), section("bench", None)
    missing.reason = "no artefact yet"
    assert overview.why(ok) == (
        "artefact matches the manifest, its inputs and the code; all 1 checks passed"
    )
    assert overview.why(bad).endswith("1 of 2 checks failed: valve_flow_covers_demand")
    assert overview.why(missing) == "no artefact yet"
    assert overview.why(section("datagen", [])).endswith("the stage has no checks")


def test_a_threshold_without_a_unit_says_so():
    bare = check("optimum_bracketed_by_data", 0.0, 31.02, "", ">=", "not bracketed")
    (w,) = overview.warnings([section("pressure_sweep", [bare])])
    assert w.threshold == ">= 31.02 [no unit stated]" and w.value == "0 [no unit stated]"
