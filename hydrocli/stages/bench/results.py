"""The ``bench`` stage's ``results`` keys: one spelling each, with its SI unit and meaning."""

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
    "target": _K("", "simulator or serial"),
    "identity": _K("", "what the target says it is"),
    "rate": _K("Hz", "loop rate"),
    "samples_per_run": _K("", "samples per controller run"),
    "controllers": _K(
        "",
        "per controller: first step and every level's metrics (with noise_sigma [N] at "
        "rest, settling_band, settling_time [s] on it, saturated fraction), timing",
    ),
    "table": _K("", "per controller: first-step settling_time_2 [s], overshoot [%]"),
    "profile_forces": _K("N", "force command of each profile segment"),
    "force_limit": _K("N", "the force interlock used (default 1.05 x sensor range)"),
    "predicted": _K(
        "",
        "per controller: first-step metrics on tune's model and on the bench's "
        "linearisation (if a tune artefact was read), with saturated (fraction of the step "
        "at the command limit), dc_gain [V/V], settling_time [s] on the bench's band",
    ),
    "versus": _K(
        "",
        "tune's prediction beside the bench, per controller and metric (settling [s], "
        "overshoot [%], iae [N s]): predicted (tune's model), linearised, bench, difference "
        "(bench - predicted), band (settling band, fraction of the step)",
    ),
    "checks": _K(
        "",
        "the stage's checks (CHECKS_CONVENTION): interlock, settling / overshoot / IAE vs "
        "tune (each failure names its cause), device clock rate",
    ),
    "checks_failed": _K("", "names of the failed checks"),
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
        "{controller}_interlock": "model limits",
        "{controller}_overshoot_vs_tune": "model limits",
        "{controller}_device_rate": "bench design",
        "{controller}_host_rate": "bench design",
        "controller_output_within_valve_limit": "bench design",
        "within_bench_ratings": "manifest assumption",
    }
)
