"""The ``datagen`` stage's manifest keys (pydantic only: the CLI and ``validate`` load this)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Discriminator, Field, Tag, model_validator

from hydrocli.ident import MIN_RECORD_SAMPLES, NYQUIST_FACTOR, RECORD_FACTOR, RESONANCE_FACTOR
from hydrocli.manifest import StageConfig, Strict, defaults
from hydrocli.units import Duration, Frequency, Pressure, Quantity, to_si

__all__ = [
    "Level",
    "REQUIRES",
    "SAMPLE_PERIOD_MIN",
    "SAMPLE_PERIOD_MAX",
    "SAMPLE_PERIOD_RAW_MIN",
    "RandomSteps",
    "Prbs",
    "Gbn",
    "Chirp",
    "Multisine",
    "Excitation",
    "Adc",
    "ImportUnits",
    "ImportSpec",
    "Checks",
    "Params",
]

Level = float | str  # unit depends on the configuration: N (closed loop) or V (open loop)

#: Stages whose artefacts this stage must read (others it reads are optional).
REQUIRES: tuple[str, ...] = ()


#: Plausible sample periods of an imported record [s].  Above 0.1 s (10 Hz) the record's
#: Nyquist frequency (31 rad/s) lies below any hydraulic force loop's crossover: nothing of
#: the dynamics a controller is tuned on is in it (and a period of 10 s is almost always a
#: time column in ms read as s).  Below 100 us (10 kHz, beyond any servo valve's bandwidth)
#: the record is oversampled for a model of a few poles and the output-error fit slows down
#: for nothing (and 10 us is usually a column in us read as s): set ``import.resample``.
SAMPLE_PERIOD_MIN, SAMPLE_PERIOD_MAX = 1e-4, 0.1


#: Lowest raw period accepted when ``import.resample`` brings it into the range above [s].
SAMPLE_PERIOD_RAW_MIN = 1e-6


# --------------------------------------------------------------------------- excitation
class _Excitation(Strict):
    low: Level | None = Field(
        None,
        description="lowest level: N in closed loop, V in open loop (default: from the bench, "
        "docs/identification.md)",
    )
    high: Level | None = Field(
        None,
        description="highest level: N in closed loop, V in open loop (default: from the bench)",
    )

    @model_validator(mode="before")
    @classmethod
    def _low_from_zero(cls, data: Any) -> Any:
        # high alone: from zero (no force in closed loop, the valve's null in open loop)
        if isinstance(data, dict) and data.get("high") is not None and data.get("low") is None:
            return {**data, "low": 0.0}
        return data


class RandomSteps(_Excitation):
    """Piecewise-constant uniform random levels."""

    kind: Literal["random_steps"] = Field("random_steps", description="excitation type")
    n_steps: int | None = Field(
        None,
        ge=1,
        description="number of levels over the duration (default: duration / the hold the "
        "bench's loop crossover implies)",
    )


class Prbs(_Excitation):
    """Maximum-length binary sequence between low and high."""

    kind: Literal["prbs"] = Field("prbs", description="excitation type")
    hold: Duration | None = Field(None, description="bit (clock) period (default: from the bench)")
    nbits: int = Field(10, ge=2, le=30, description="shift-register length (period 2^n - 1)")


class Gbn(_Excitation):
    """Generalised binary noise: switches with probability p_switch every hold."""

    kind: Literal["gbn"] = Field("gbn", description="excitation type")
    hold: Duration | None = Field(None, description="clock period (default: from the bench)")
    p_switch: float = Field(0.1, gt=0.0, le=1.0, description="switching probability per tick")


class Chirp(_Excitation):
    """Swept sine over the duration."""

    kind: Literal["chirp"] = Field("chirp", description="excitation type")
    f0: Frequency | None = Field(None, description="start frequency (default: the band's low edge)")
    f1: Frequency | None = Field(None, description="end frequency (default: the band's high edge)")
    method: Literal["linear", "logarithmic"] = Field(
        "logarithmic", description="frequency sweep law"
    )


class Multisine(_Excitation):
    """Harmonics of 1/duration in [f_min, f_max]."""

    kind: Literal["multisine"] = Field("multisine", description="excitation type")
    f_min: Frequency | None = Field(None, description="lowest frequency (default: from the bench)")
    f_max: Frequency | None = Field(None, description="highest frequency (default: from the bench)")
    n_lines: int | None = Field(None, ge=1, description="number of lines (default: all)")
    phases: Literal["schroeder", "random"] = Field(
        "schroeder", description="phases of the lines (Schroeder: low crest factor)"
    )


def _kind(v: Any) -> str | None:
    return v.get("kind", "random_steps") if isinstance(v, dict) else getattr(v, "kind", None)


#: One of the excitations, chosen by ``kind`` (default ``random_steps``).
Excitation = Annotated[
    Annotated[RandomSteps, Tag("random_steps")]
    | Annotated[Prbs, Tag("prbs")]
    | Annotated[Gbn, Tag("gbn")]
    | Annotated[Chirp, Tag("chirp")]
    | Annotated[Multisine, Tag("multisine")],
    Discriminator(
        _kind,
        custom_error_type="excitation_kind",
        custom_error_message="kind must be one of random_steps, prbs, gbn, chirp, multisine",
    ),
]


class Adc(Strict):
    """Quantisation of the force-sensor voltage."""

    bits: int = Field(12, ge=1, le=32, description="ADC resolution")
    low: Quantity("V", positive=False) = Field(0.0, description="lowest ADC voltage")  # type: ignore[valid-type]
    high: Quantity("V", positive=False) = Field(10.0, description="highest ADC voltage")  # type: ignore[valid-type]

    @model_validator(mode="after")
    def _range(self) -> Adc:
        if not self.high > self.low:
            raise ValueError(f"high ({self.high} V) must exceed low ({self.low} V)")
        return self


# --------------------------------------------------------------------------- import
class ImportUnits(Strict):
    """Units of the imported recording's columns (converted to s, V and N on import)."""

    time: str = Field("s", description="unit of the time column")
    input: str = Field("V", description="unit of the plant-input (valve command) column")
    force: str = Field("N", description="unit of the force column (a force, or V of the sensor)")
    command: str = Field("N", description="unit of the force-command column")

    @model_validator(mode="after")
    def _dimensions(self) -> ImportUnits:
        for key, allowed in (
            ("time", ("s",)),
            ("input", ("V",)),
            ("force", ("N", "V")),
            ("command", ("N", "V")),
        ):
            unit = getattr(self, key)
            if not any(_converts(unit, a) for a in allowed):
                raise ValueError(f"units.{key} = {unit!r} is not a unit of {' or '.join(allowed)}")
        return self


def _converts(unit: str, target: str) -> bool:
    try:
        to_si(f"1 {unit}", target)
    except ValueError:
        return False
    return True


class ImportSpec(Strict):
    """A recording of the real bench to use instead of simulated data."""

    file: str = Field(description="CSV or HDF5 file, relative to the manifest's folder")
    time: str = Field("time", description="time column")
    input: str = Field("u", description="plant-input column (controller output / valve command)")
    force: str = Field("force", description="measured-force column")
    command: str | None = Field(None, description="force-command column (optional)")
    configuration: Literal["closed_loop", "open_loop"] | None = Field(
        None,
        description="how the recording was taken: closed_loop (the controller drove the "
        "valve), open_loop (the valve command was the excitation), or null (a command column "
        "means closed loop; else identify tests the data for feedback)",
    )
    units: ImportUnits = Field(defaults(ImportUnits), description="units of the columns")
    resample: Duration | None = Field(
        None,
        description="resample onto this uniform sample time (input held, force linear); "
        "0.1 ms to 0.1 s",
    )
    sampling_tolerance: float = Field(
        1e-3, gt=0.0, description="relative jitter of the sample period accepted as uniform"
    )

    @model_validator(mode="after")
    def _resample_range(self) -> ImportSpec:
        r = self.resample
        if r is not None and not SAMPLE_PERIOD_MIN <= r <= SAMPLE_PERIOD_MAX:
            raise ValueError(
                f"resample ({r:g} s) must lie between {SAMPLE_PERIOD_MIN:g} and "
                f"{SAMPLE_PERIOD_MAX:g} s (a force-servo record: 10 Hz to 10 kHz)"
            )
        return self


# --------------------------------------------------------------------------- params
class Checks(Strict):
    """Thresholds of datagen's checks (``results["checks"]``)."""

    min_record_factor: float = Field(
        RECORD_FACTOR,
        gt=0.0,
        description="record length over the slowest time constant of the bench's "
        "linearisation: in 10 tau a step settles to < 1e-4, and the estimation half still "
        "spans 5 tau, enough to pin the static gain",
    )
    min_nyquist_factor: float = Field(
        NYQUIST_FACTOR,
        gt=0.0,
        description="the record's Nyquist frequency over the loop crossover: 5x keeps the "
        "phase that sets the margins (the hold's half-sample delay is < 18 deg there) inside "
        "the data",
    )
    min_resonance_factor: float = Field(
        RESONANCE_FACTOR,
        gt=0.0,
        description="the record's Nyquist frequency over the hydraulic resonance of the "
        "bench's linearisation: a force loop's gain margin sits near it, so it must lie inside "
        "the data",
    )
    min_samples: int = Field(
        MIN_RECORD_SAMPLES,
        ge=10,
        description="fewest samples in the record (its estimation half feeds the estimators)",
    )


class Params(StageConfig):
    """Manifest keys of the ``datagen`` stage."""

    configuration: Literal["closed_loop", "open_loop"] = Field(
        "open_loop",
        description="open loop (valve command excited around the null; the default: it "
        "identifies the bench's static gain best, docs/identification.md) or closed loop with "
        "the manifest's controller (the usual force-loop record)",
    )
    duration: Duration | None = Field(
        None,
        description="length of the experiment (default: 10 x the slowest time constant of the "
        "bench's linearisation)",
    )
    sample_time: Duration | None = Field(
        None,
        description="recording sample time, an integer multiple of the controller's (default: "
        "Nyquist >= 5 x the loop crossover on the bench's linearisation)",
    )
    excitation: Excitation = Field(
        default_factory=RandomSteps, description="the excitation signal;"
    )
    noise_std: Quantity("N", nonneg=True) | None = Field(  # type: ignore[valid-type]
        None, description="force-sensor noise std (default: bench.sensor.noise)"
    )
    adc: Adc | None = Field(None, description="quantise the sensor voltage (default: none)")
    supply_pressure: Pressure | None = Field(None, description="relief setting (default: bench)")
    integrator_step: Duration | None = Field(
        None, description="largest RK4 step inside a controller sample (default: the plant's)"
    )
    import_: ImportSpec | None = Field(
        None, alias="import", description="use a recording instead of simulating"
    )
    checks: Checks = Field(defaults(Checks), description="thresholds of the stage's checks")

    model_config = {**StageConfig.model_config, "populate_by_name": True}

    def external_files(self) -> list[str]:
        """The imported recording's path, or none when the record is simulated."""
        return [self.import_.file] if self.import_ is not None else []

    @model_validator(mode="after")
    def _consistent(self) -> Params:
        if self.import_ is not None:
            clash = self.model_fields_set & {
                "configuration",
                "excitation",
                "noise_std",
                "adc",
                "supply_pressure",
                "integrator_step",
                "duration",
                "sample_time",
            }
            if clash:
                raise ValueError(
                    f"import: a recording is used, so {', '.join(sorted(clash))} cannot be set"
                )
            return self
        unit = "N" if self.configuration == "closed_loop" else "V"
        ex = self.excitation
        if ex.low is not None and ex.high is None:
            raise ValueError("excitation: low is given without high (give high, or neither)")
        if ex.low is not None and ex.high is not None:
            low = _level(ex.low, unit, "excitation.low")
            high = _level(ex.high, unit, "excitation.high")
            if not high > low:
                raise ValueError(
                    f"excitation.high ({high} {unit}) must exceed excitation.low ({low} {unit})"
                )
        if (
            self.sample_time is not None
            and self.duration is not None
            and self.sample_time > self.duration / 10
        ):
            raise ValueError(f"sample_time ({self.sample_time} s) leaves < 10 samples in duration")
        return self


def _level(value: Level, unit: str, key: str) -> float:
    try:
        return to_si(value, unit)
    except ValueError as exc:
        raise ValueError(f"{key}: {exc} (levels are in {unit} in this configuration)") from None
