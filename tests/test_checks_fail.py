"""Every check a stage declares can fail, for the reason it names (issue 23).

Each stage declares its checks and their causes in ``results.CHECKS``
(:func:`hydrocli.outputs.declare_checks`).  :data:`SCENARIOS` maps every declared check to a
small scenario -- the stage's own check code on inputs that should fail it -- and the
meta-test asserts the table covers every declared name and that each scenario really yields
``passed=False`` for that name, with the declared cause.  A check that cannot fail is a
defect of the check: it needs a scenario here, or it goes.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable
from functools import cache
from types import SimpleNamespace

import numpy as np
import pytest

from hydrocli import manifest
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.outputs import CAUSES, declared_checks
from hydrocli.stages import physics
from hydrocli.stages.base import StageContext
from hydrocli.stages.bench import consistency
from hydrocli.stages.datagen import design as datagen_design
from hydrocli.stages.datagen.design import record_checks
from hydrocli.stages.datagen.params import Checks as DatagenChecks
from hydrocli.stages.identify import data_checks as identify_data
from hydrocli.stages.identify import model_checks as identify
from hydrocli.stages.identify.params import Checks as IdentifyChecks
from hydrocli.stages.orthogonal import stage as orthogonal
from hydrocli.stages.pressure_sweep import checks as ps_checks
from hydrocli.stages.pressure_sweep import choice as ps_choice
from hydrocli.stages.pressure_sweep import stage as ps
from hydrocli.stages.registry import STAGES
from hydrocli.stages.sizing import stage as sizing
from hydrocli.stages.tune.learning import learning_checks
from hydrocli.stages.tune.robustness import family_checks
from tests.conftest import PAPER_PID

Checks = list[dict]


# --------------------------------------------------------------------------- sizing
def _sized(req: dict, bench: dict | None = None) -> Checks:
    return sizing.size(sizing.Requirements(**req), Bench.model_validate(bench or {}))["checks"]


def _paper_sizing() -> Checks:
    m = manifest.load("paper")  # the paper's bench at an assumed 0.08 m/s: 8.8 < 10.3 L/min
    return sizing.size(m.stages["sizing"].requirements, m.bench)["checks"]


# --------------------------------------------------------------------------- pressure sweep
@cache
def _tiny_sweep() -> Checks:
    """9.5 kN on the default bench needs 6.6 MPa for the 2/3 rule; the grid stops at 6.2."""
    params = ps.Params.model_validate(
        {
            "pressures": ["4.3 MPa", "5.2 MPa", "6.2 MPa"],
            "forces": ["3 kN", "9.5 kN"],
            "duration": "0.4 s",
            "late_window": "0.1 s",
            "fit_degrees": [2],
            "degree": 2,
        }
    )
    ctx = StageContext("pressure_sweep", Bench(), PAPER_PID, seed=1)
    return ps.run(params, ctx).results["checks"]


def _sweep_at_edge() -> Checks:
    """An error still falling steeply at the top: the recommendation sits at the edge."""
    p = np.linspace(4e6, 6e6, 5)
    y = np.array([10.0, 9.0, 8.0, 7.0, 1.0])
    params = ps.Params.model_validate({"pressures": [f"{x} Pa" for x in p], "degree": 2})
    rec = ps_choice.recommendations(params, p, y, p)["within_best"]
    return [ps_checks.inside_check(p, rec.pressure)]


def _sweep_spurious_fit() -> Checks:
    """A monotone error fitted by a parabola: the vertex is the fit's, not the data's."""
    p = np.linspace(4.25e6, 6.375e6, 11)
    y = 866.0 * np.exp(-(p - 4.25e6) / 2.0e5)
    fit = ps_choice.fitted_minimum(p, y, 2)
    return ps_checks.optimum_checks(
        ps_choice.judge(p, y, fit["pressure"], 0.01), 2, "late_mean_abs"
    )


# --------------------------------------------------------------------------- orthogonal
def _orthogonal(**kw) -> Checks:
    base = {
        "factors": {
            "K_q": {"scale": [0.8, 1.2]},
            "omega_h": {"levels": ["220 rad/s", "270 rad/s"]},
            "xi_h": {"scale": [0.8, 1.2]},
        },
        "duration": "0.4 s",
    }
    ctx = StageContext("orthogonal", Bench(), PAPER_PID, 0)
    params = orthogonal.Params.model_validate({**base, **kw})
    return orthogonal.STAGE.execute(params, ctx).results["checks"]  # its warnings collected


def _orthogonal_unstable_as_requested() -> Checks:
    """K_q x20 makes runs unstable: the stage shrinks the spread, and the check says so."""
    return _orthogonal(factors={"K_q": {"scale": [1.0, 20.0]}, "xi_h": {"scale": [0.8, 1.2]}})


def _orthogonal_not_robust() -> Checks:
    """On L8(2^7) the interactions alias differently under each column assignment: the top
    factor changes (22.5 % of the assignments agree, measured)."""
    wide = {
        "K_q": {"scale": [0.7, 1.4]},
        "omega_h": {"scale": [0.7, 1.4]},
        "xi_h": {"scale": [0.5, 2.0]},
    }
    return _orthogonal(array="L8(2^7)", select=1, distinct=False, robust_fraction=1.0, factors=wide)


# --------------------------------------------------------------------------- datagen
def _record(duration: float, sample_time: float) -> Checks:
    params = SimpleNamespace(duration=duration, sample_time=sample_time, checks=DatagenChecks())
    info = {"record_rules": {"slowest_time_constant": 13.0, "crossover": 430.0}}
    return record_checks(params, info)["checks"]


# --------------------------------------------------------------------------- identify
def _identify(fit: float = 90.0, rse: float = 0.01, ratio: float = 1.0, wc: float = 100.0):
    """identify's checks on a fake fit: ``fit`` [%], relative standard error, static-gain
    ratio to the linearisation, crossover [rad/s] against a validated band to 279 rad/s."""
    params = SimpleNamespace(checks=IdentifyChecks(), initial="estimated")
    table = {"oe_nls": {"validation": {"estimated": fit}}}
    est = SimpleNamespace(
        std_error=np.array([rse, 0.001]), values=np.array([1.0, 1.0]), names=["K_ce", "omega_r"]
    )
    fits = SimpleNamespace(model_source="oe_nls", final=True, pre={"oe": est})
    audit = {
        "dc_gain": {"ratio": ratio, "model": 1.9, "linearisation": 1.9 / ratio},
        "operating_point": {"force": 4600.0},
        "record": {"duration": 10.0, "slowest_time_constant": 13.0, "record_needed": 130.0},
        "crossover": {"model": wc},
        "band": {"low": 1.0, "high": 279.0, "high_reason": "excitation band edge"},
    }
    structure = SimpleNamespace(free=["K_ce", "omega_r"])
    return identify.fit_checks(params, table, fits, audit, structure)[0]


# --------------------------------------------------------------------------- tune
def _family(gm: float, pm: float) -> Checks:
    margins = {"pid": {"gain_margin_db": [10.0, 12.0, 14.0], "phase_margin_deg": [30.0, 35, 40]}}
    truth = [{"controller": "pid", "force": 0.0, "gain_margin_db": gm, "phase_margin_deg": pm}]
    return family_checks(margins, truth)


# --------------------------------------------------------------------------- bench
def _bench(per: dict, predicted: dict | None = None) -> Checks:
    params = SimpleNamespace(
        overshoot_tolerance=5.0,
        clock_rate_tolerance=2.0,
        settling_tolerance=50.0,
        iae_tolerance=20.0,
    )
    return consistency.checks(per, predicted, params)


_PREDICTED = {"pid": {"model": {"overshoot": 10.0, "source": "identified"},
                      "linearised": {"overshoot": 11.0}}}  # fmt: skip
_SLOW_HOST = {"timing": {"rate": 1000.0, "host_rate": 900.0, "samples": 1000, "period_p99": 1.0e-3}}
_SLOW_CLOCK = {
    "timing": {"rate": 1000.0, "device_period_mean": 1.1e-3, "device_period_p50": 1.1e-3,
               "device_jitter_p99": 1e-5,
               "device_jitter_max": 2e-5}
}  # fmt: skip


# --------------------------------------------------------------------------- shared
def _valve_limit() -> Checks:
    """An output limit of 24 V on a valve whose amplifier saturates at 10 V."""
    c = ControllerConfig.model_validate({"output_limit": "24 V"})
    return [physics._limit_check(c, 10.0, "40 mA / 4 mA/V = 10 V")]


def _ratings() -> Checks:
    """A relief setting asked above the bench's ceiling (the relief valve's 6 MPa setting)."""
    return [physics.rating_check(Bench(), 9e6, "the operating pressure")]


def _resonance() -> Checks:
    params = SimpleNamespace(duration=10.0, sample_time=0.01)
    return [
        datagen_design._resonance_check(params, 244.0, 2.0),
        datagen_design._samples_check(params, 5000),
    ]


def _residuals(outside: int = 20, ahead: float = 0.9, configuration: str = "closed_loop") -> Checks:
    params = SimpleNamespace(residual_lags=25, checks=SimpleNamespace(max_lags_outside=0.05))
    lags = np.arange(-25, 26)
    ds = {
        "residuals/validation/xlags": SimpleNamespace(data=lags),
        "residuals/validation/xcorr": SimpleNamespace(data=np.full(lags.size, ahead)),
    }
    resid = {"validation": {"autocorr_outside": outside, "xcorr_bound": 0.1}}
    experiment = {"configuration": configuration, "configuration_source": "declared"}
    rng = np.random.default_rng(0)
    u = rng.normal(size=400)
    return identify_data.data_checks(params, experiment, resid, ds, u, np.cumsum(u))


def _crossover_mismatch() -> Checks:
    """The model's |G| at crossover 10 dB off the data's own estimate, inside the band."""
    w = np.linspace(1.0, 100.0, 50)
    audit = {"crossover": {"model": 20.0}, "band": {"low": 1.0, "high": 100.0}}
    ds = {
        "audit/omega": SimpleNamespace(data=w),
        "audit/model/magnitude": SimpleNamespace(data=np.zeros_like(w)),
        "audit/data/omega": SimpleNamespace(data=w),
        "audit/data/magnitude": SimpleNamespace(data=np.full_like(w, 10.0)),
    }
    c = identify_data.crossover_agreement(audit, ds, 6.0)
    return [c] if c is not None else []


#: (stage, check) -> a scenario whose checks include that one, failed.
SCENARIOS: dict[tuple[str, str], Callable[[], Checks]] = {
    ("sizing", "load_pressure_within_2/3_supply"): lambda: _sized(
        {"max_load": 20e3}, {"sensor": {"range": 20e3}}
    ),
    ("sizing", "force_reachable_at_rated_pressure"): lambda: _sized(
        {"max_load": 20e3}, {"sensor": {"range": 20e3}}
    ),
    ("sizing", "sensor_range_covers_max_load"): lambda: _sized({"max_load": 20e3}),
    ("sizing", "cylinder_stroke_covers_requirement"): lambda: _sized({"stroke": 1.0}),
    ("sizing", "pump_flow_covers_demand"): lambda: _sized({"max_piston_speed": 1.0}),
    ("sizing", "motor_power_sufficient"): lambda: _sized({}, {"pump": {"motor_power": 100.0}}),
    ("sizing", "valve_flow_covers_demand"): _paper_sizing,
    ("sizing", "relief_rated_flow_covers_pump"): lambda: _sized(
        {}, {"relief": {"rated_flow": "1 L/min"}}
    ),
    ("sizing", "relief_range_covers_working_pressure"): lambda: _sized(
        {"max_load": 14e3}, {"sensor": {"range": 20e3}, "relief": {"max_pressure": "7 MPa"}}
    ),
    ("sizing", "pipe_diameter_keeps_velocity"): lambda: _sized(
        {"pipe_inner_diameter": 0.002, "pipe_wall": 0.002}
    ),
    ("sizing", "pipe_wall_holds_pressure"): lambda: _sized(
        {"pipe_inner_diameter": 0.016, "pipe_wall": 1e-5}
    ),
    ("pressure_sweep", "load_pressure_within_2/3_supply"): _tiny_sweep,
    ("pressure_sweep", "operating_pressure_inside_swept_range"): _sweep_at_edge,
    ("pressure_sweep", "optimum_bracketed_by_data"): _sweep_spurious_fit,
    ("pressure_sweep", "fitted_minimum_near_data_minimum"): _sweep_spurious_fit,
    ("orthogonal", "nominal_matches_plant"): lambda: _orthogonal(nominal_tolerance=1e-4),
    ("orthogonal", "runs_stable"): _orthogonal_unstable_as_requested,
    ("orthogonal", "ranking_effect"): lambda: _orthogonal(min_effect=0.99),
    ("orthogonal", "ranking_robust"): _orthogonal_not_robust,
    ("orthogonal", "sensitivity_agrees"): _orthogonal,  # range: K_q + xi_h, |S|: differs
    ("datagen", "record_covers_slowest_time_constant"): lambda: _record(10.0, 1e-3),
    ("datagen", "nyquist_above_crossover"): lambda: _record(200.0, 0.01),
    ("identify", "validation_fit"): lambda: _identify(fit=62.0),
    ("identify", "relative_std_error"): lambda: _identify(rse=0.5),
    ("identify", "dc_gain_factor"): lambda: _identify(ratio=0.031),
    ("identify", "crossover_in_band"): lambda: _identify(wc=430.0),
    ("identify", "free_parameters_estimable"): lambda: [
        identify.identifiability_check(
            {"free": ["K_q", "omega_r"], "free_estimable": ["K_q"], "reasons": {"omega_r": "x"}}
        )
    ],
    ("tune", "linearisation_gain_margin_inside_family"): lambda: _family(8.0, 35.0),
    ("tune", "linearisation_phase_margin_inside_family"): lambda: _family(12.0, 26.3),
    ("bench", "{controller}_interlock"): lambda: _bench({"pid": {"tripped": "interlock: force"}}),
    ("bench", "{controller}_overshoot_vs_tune"): lambda: _bench(
        {"pid": {"step": {"overshoot": 30.0}}}, _PREDICTED
    ),
    ("bench", "{controller}_device_rate"): lambda: _bench({"pid": _SLOW_CLOCK}),
    ("bench", "{controller}_host_rate"): lambda: _bench({"pid": _SLOW_HOST}),
    ("sizing", "valve_drop_positive_at_max_load"): lambda: _sized(
        {"max_load": 20e3}, {"sensor": {"range": 20e3}}
    ),
    ("sizing", "valve_bandwidth_covers_force_bandwidth"): lambda: _sized(
        {"force_bandwidth": "20 Hz"}, {"valve": {"time_constant": "50 ms"}}
    ),
    ("pressure_sweep", "sweep_loops_stable"): lambda: [
        ps_checks.stable_check(np.array([[0.5, 1.2]]), SimpleNamespace(pressures=np.array([5e6])))
    ],
    ("datagen", "record_has_enough_samples"): _resonance,
    ("datagen", "nyquist_above_resonance"): _resonance,
    ("identify", "residual_whiteness"): _residuals,
    ("identify", "input_residual_independence"): _residuals,
    ("identify", "closed_loop_gain_bias"): _residuals,
    ("identify", "model_matches_data_at_crossover"): _crossover_mismatch,
    ("tune", "bppid_learning_{scenario}"): lambda: learning_checks(
        {"pid": {"improvement_percent": -30.0, "iae_learning": 1.3, "iae_frozen": 1.0}}, 5.0
    ),
    **{
        (stage, "controller_output_within_valve_limit"): _valve_limit
        for stage in ("pressure_sweep", "orthogonal", "datagen", "identify", "tune", "bench")
    },
    **{
        (stage, "within_bench_ratings"): _ratings
        for stage in ("pressure_sweep", "orthogonal", "datagen", "identify", "tune", "bench")
    },
}


def _declared() -> dict[tuple[str, str], str]:
    causes = declared_checks()
    out = {}
    for name in STAGES:
        results = importlib.import_module(f"hydrocli.stages.{name}.results")
        for check in results.CHECKS:
            out[(name, check)] = causes[check]
    return out


def test_every_declared_check_has_a_failing_scenario_and_a_cause():
    declared = _declared()
    assert set(declared) == set(SCENARIOS), (
        f"declared but no scenario: {sorted(set(declared) - set(SCENARIOS))}; "
        f"scenario but not declared: {sorted(set(SCENARIOS) - set(declared))}"
    )
    assert all(cause in CAUSES for cause in declared.values())


@pytest.mark.parametrize("key", sorted(SCENARIOS), ids=lambda k: f"{k[0]}:{k[1]}")
def test_the_scenario_fails_the_check(key):
    stage, name = key
    concrete = re.sub(r"\{[a-z]+\}", "pid", name)  # {controller}, {scenario}
    checks = SCENARIOS[key]()
    found = [c for c in checks if c["name"] == concrete]
    assert found, f"{concrete} not among {[c['name'] for c in checks]}"
    assert not found[0]["passed"], found[0]["message"]
    assert found[0]["message"]
    assert found[0]["cause"] == _declared()[key]
    # every check the scenario made is declared (none goes to the overview unclassified)
    assert all(c["cause"] in CAUSES for c in checks), [c["name"] for c in checks]
