"""The ``tune`` stage's ``results`` keys: one spelling each, with its SI unit and meaning."""

from __future__ import annotations

from hydrocli.outputs import declare_checks
from hydrocli.stages.base import ResultKey as _K

__all__ = ["RESULT_KEYS"]

RESULT_KEYS: dict[str, _K] = {
    "operating_pressure": _K("Pa", "supply pressure this stage ran at (settled, valve closed)"),
    "operating_pressure_source": _K(
        "", "where it came from: pressure_sweep, operating_pressure, bench.relief.pressure, ..."
    ),
    "operating_pressure_detail": _K("", "how the source chose it, in words"),
    "relief_setting": _K("Pa", "relief cracking setting simulated for it"),
    "model": _K("", "plant model used: source, num, den (V -> V, highest power first)"),
    "sample_time": _K("s", "controller sample time"),
    "computation_delay": _K("", "samples between a measurement and its output (0 or 1)"),
    "duration": _K("s", "simulated time per scenario"),
    "controller_order": _K("", "controllers, in the order run"),
    "scenario_order": _K("", "scenarios, in the order run"),
    "controllers": _K("", "per controller: gains, margins, step cost, exported weights"),
    "metrics": _K(
        "",
        "scenario -> controller -> segment -> step metrics (s, %, V s); settling_time [s] on "
        "settling_band (fraction of the step: 2 %, wider where sensor noise would cross it)",
    ),
    "table": _K("", "the same metrics as rows: scenario, controller, segment, ..."),
    "loop": _K(
        "",
        "tune's loop checks: limits (settling_time_max [s], gain_margin_min [dB], "
        "phase_margin_min [deg], noise_gain_max [V/V], effort_max [V], their basis), "
        "linearisations (scenario, force [N], num, den), validated_band [rad/s], per "
        "controller gain_sets and per plant (model, linearised) settling [s] and margins",
    ),
    "checks": _K(
        "",
        "the stage's checks (CHECKS_CONVENTION): the BP-PID's learning, each loop's "
        "settling, margins, noise gain and effort",
    ),
    "checks_failed": _K("", "names of the failed checks"),
    "bppid_learning": _K("", "per scenario: IAE learning vs frozen [V s], change [%]"),
    "bppid_credit": _K(
        "",
        "learning vs a fixed PID at the network's initial gains and vs the frozen network, "
        "over bppid.credit_seeds networks: per variant statistics (s, %, V s), paired "
        "learning effects, seed 0's values (if bppid is run)",
    ),
    "headline": _K("", "one sentence: the BP-PID's credit, initial gains vs learning"),
    "robustness": _K(
        "",
        "Monte Carlo over plant spreads (if on): draws, parameters, sources (per parameter, "
        "where its spread came from), relative_spread, summary, margins (p5/median/p95, dB "
        "and deg), linearisation_margins (the simulator's, dB and deg), checks, verdict",
    ),
    "controller": _K(
        "",
        "the study's PID: source (manifest or designed from the bench), gains, output limit "
        "[V] and its rule, margins on the bench's linearisation, how it was designed",
    ),
}

#: The checks this stage registers, each with the cause it stands for (the report's overview
#: groups failures by it; tests/test_checks_fail.py makes every one fail).
CHECKS: tuple[str, ...] = declare_checks(
    {
        "linearisation_gain_margin_inside_family": "model limits",
        "linearisation_phase_margin_inside_family": "model limits",
        "bppid_learning_{scenario}": "hydrocli choice",
        "controller_output_within_valve_limit": "bench design",
        "within_bench_ratings": "manifest assumption",
    }
)
