"""The ``datagen`` stage's ``results`` keys: one spelling each, with its SI unit and meaning."""

from __future__ import annotations

from hydrocli.stages.base import ResultKey as _K

__all__ = ["RESULT_KEYS"]

RESULT_KEYS: dict[str, _K] = {
    "operating_pressure": _K("Pa", "supply pressure this stage ran at (settled, valve closed)"),
    "operating_pressure_source": _K(
        "", "where it came from: pressure_sweep, operating_pressure, bench.relief.pressure, ..."
    ),
    "operating_pressure_detail": _K("", "how the source chose it, in words"),
    "relief_setting": _K("Pa", "relief cracking setting simulated for it"),
    "source": _K("", "simulated or imported"),
    "configuration": _K(
        "", "closed_loop or open_loop (simulated; imported: declared, or null if unknown)"
    ),
    "configuration_source": _K(
        "", "imported: declared, the command column, or not declared (identify tests for it)"
    ),
    "loop": _K("", "the loop the record was made in: closed_loop or open_loop (simulated)"),
    "record_rules": _K(
        "", "each derived value (duration, sample_time, hold, levels): used, source, rule"
    ),
    "excitation_band": _K("rad/s", "low and high edge of the excitation's band (simulated)"),
    "checks": _K("", "record against the plant (CHECKS_CONVENTION)"),
    "checks_failed": _K("", "names of the failed checks"),
    "excitation": _K("", "kind, levels and settings of the excitation (simulated)"),
    "noise_std": _K("N", "force-sensor noise standard deviation used (simulated)"),
    "adc": _K("", "ADC bits and range [V], or null (simulated)"),
    "supply_pressure": _K("Pa", "relief setting of the simulation (simulated)"),
    "simulation_sample_time": _K("s", "controller sample time of the simulation"),
    "controller_samples_per_record_sample": _K("", "recording sample time / controller's"),
    "integrator_step": _K("s", "fixed RK4 step inside a controller sample (simulated)"),
    "reachable": _K("", "whether every commanded force was reachable (simulated)"),
    "u_recording": _K("", "how u is recorded when the record is coarser than the controller"),
    "file": _K("", "the imported recording, relative to the manifest (imported)"),
    "sha256": _K("", "digest of the imported file (imported)"),
    "columns": _K("", "column names used (imported)"),
    "units": _K("", "units of the imported columns (imported)"),
    "resampled": _K("", "whether the recording was resampled (imported)"),
    "jitter": _K("", "relative sampling-interval jitter of the recording (imported)"),
    "samples": _K("", "samples in the record"),
    "sample_time": _K("s", "record sample time"),
    "duration": _K("s", "record length"),
    "force": _K("N", "min, max and mean of the recorded force"),
    "u": _K("V", "min, max and rms of the plant input"),
    "noise_rms": _K("N", "rms of recorded minus noise-free force (simulated)"),
    "tracking_rms": _K("N", "rms of command minus force (if there is a command)"),
    "controller": _K(
        "",
        "the study's PID: source (manifest or designed from the bench), gains, output limit "
        "[V] and its rule, margins on the bench's linearisation, how it was designed",
    ),
}
