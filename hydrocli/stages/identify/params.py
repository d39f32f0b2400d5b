"""The ``identify`` stage's manifest keys (pydantic only: the CLI and ``validate`` load this)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from hydrocli.manifest import StageConfig, Strict, defaults
from hydrocli.plant.params import GAIN_PARAMETERS, PARAMETERS
from hydrocli.units import AngularSpeed, Duration, Quantity

__all__ = ["REQUIRES", "TimeWindow", "Svf", "Plain", "Checks", "Params"]

REQUIRES = ("datagen",)


class TimeWindow(Strict):
    """A time window of the record (times in s from the record start)."""

    start: Quantity("s", nonneg=True) = Field(0.0, description="window start")  # type: ignore[valid-type]
    stop: Duration | None = Field(None, description="window end (default: end of record)")

    @model_validator(mode="after")
    def _order(self) -> TimeWindow:
        if self.stop is not None and self.stop <= self.start:
            raise ValueError(f"stop ({self.stop} s) must be after start ({self.start} s)")
        return self


class Svf(Strict):
    """The state-variable filter of the SVF equation-error estimator."""

    kind: Literal["poisson", "butterworth"] = Field("poisson", description="SVF filter family")
    cutoff: AngularSpeed = Field(30.0, description="filter corner lambda")
    order: int | None = Field(None, ge=1, le=8, description="filter order (default: model order)")


class Plain(Strict):
    """Orders of the plain transfer function fitted for comparison."""

    nb: int = Field(2, ge=0, description="numerator order")
    na: int = Field(4, ge=1, description="denominator order")


class Checks(Strict):
    """Thresholds of identify's checks (``results["checks"]``)."""

    min_validation_fit: float = Field(
        70.0,
        description="lowest validation fit [%] to trust the model: below 70 % the simulated "
        "output leaves over 30 % of the measured variation unexplained on data it was not "
        "fitted to, a visible misfit in any step or tracking plot",
    )
    max_relative_std_error: float = Field(
        0.1,
        gt=0.0,
        description="largest relative standard error of an identified parameter: 10 % is a "
        "95 % interval of about +-20 %, the spread of the plant's own tolerances (flow gain, "
        "leakage); beyond it the data do not pin the parameter down",
    )
    max_parameter_correlation: float = Field(
        0.99,
        gt=0.0,
        lt=1.0,
        description="largest |correlation| of two identified parameters (from the output-error "
        "fit's Fisher information): above it the data determine only their combination (two "
        "parameters acting alike on the record, e.g. a pole far below the record's band and "
        "the gain), and one of them is fixed at its nominal value (``confounded``)",
    )
    max_dc_gain_factor: float = Field(
        1.5,
        gt=1.0,
        description="simulated runs: the identified static gain may differ from the simulator's "
        "linearisation at the record's operating point by at most this factor either way "
        "(1.5: about the gain change of the plant itself across a +-20 % load band)",
    )
    min_coherence: float = Field(
        0.8,
        gt=0.0,
        lt=1.0,
        description="least input-output coherence (scipy.signal.coherence, Welch) of the "
        "validated band: 0.8 is a noise-to-signal ratio of 0.25 in power, the band where the "
        "data, not the model structure, speak",
    )
    max_crossover_error_db: float = Field(
        6.0,
        gt=0.0,
        description="largest |model - data| of |G| at the loop crossover [dB], where it lies in "
        "the validated band: 6 dB is a factor 2 in loop gain, the whole of a typical gain margin",
    )
    max_lags_outside: float = Field(
        0.05,
        ge=0.0,
        lt=1.0,
        description="largest fraction of lags (at least one) at which the validation "
        "residuals' autocorrelation, or their cross-correlation with the input, leaves its "
        "99 % bound (by chance: 1 %)",
    )


class Params(StageConfig):
    """Manifest keys of the ``identify`` stage."""

    parameters: list[str] | None = Field(
        None, description="LinearModel parameters to identify (default: the orthogonal selection)"
    )
    valve_time_constant: Quantity("s", nonneg=True) | None = Field(  # type: ignore[valid-type]
        None,
        description="known spool lag added to Eq. 13 (default: bench.valve.time_constant; "
        "0 = Eq. 13 exactly, a pure-gain valve)",
    )
    gain_parameter: str | None = Field(
        "K_q",
        description="freed beside the orthogonal selection when that selection has no "
        "parameter that moves the static gain (K_a, K_sv, K_q, K_ce, A_p, K_fF): the leakage "
        "pole alone cannot set it, and the audit's static-gain check needs it free; null: "
        "take the selection as it is (the check is then reported as not evaluable)",
    )
    slow_pole: bool = Field(
        True,
        description="free omega_r beside an orthogonal selection that lacks it: with the gain "
        "parameter it sets the static gain, and a record of >= 10 slowest time constants (the "
        "datagen default) sees it; on a shorter record the two are confounded and omega_r is "
        "fixed again (``confounded``)",
    )
    confounded: Literal["fix", "warn"] = Field(
        "fix",
        description="two identified parameters correlated above checks.max_parameter_"
        "correlation: fix the later-listed one at its nominal value and fit again (fix), or "
        "only warn (warn)",
    )
    fixed: dict[str, float] = Field(
        default_factory=dict,
        description="override nominal values of model parameters (SI), e.g. from a datasheet",
    )
    estimation: TimeWindow | None = Field(
        None, description="estimation window of the record (default: its first half)"
    )
    validation: TimeWindow | None = Field(
        None, description="validation window of the record (default: its second half)"
    )
    offset: Literal["none", "initial", "mean"] = Field(
        "none",
        description="offset removal: none, first-sample values, or estimation means (with "
        "none the model must also explain the mean force by the mean input: its static gain "
        "is then the secant F/u, which the valve's flow asymmetry under a dither makes smaller "
        "than the small-signal gain; mean assumes a record stationary around its means)",
    )
    lowpass: AngularSpeed | None = Field(None, description="zero-phase low-pass corner")
    lowpass_order: int = Field(4, ge=1, le=10, description="Butterworth order of the low-pass")
    decimate: int = Field(1, ge=1, le=100, description="keep one sample in this many")
    svf: Svf = Field(defaults(Svf), description="state-variable filter of the equation-error fit")
    initial: Literal["estimated", "zero", "carried"] = Field(
        "estimated", description="initial-condition convention during the output-error fit"
    )
    start: Literal["svf", "nominal"] = Field("svf", description="output-error start values")
    max_nfev: int = Field(200, ge=1, description="residual evaluations allowed")
    plain_tf: Plain | None = Field(defaults(Plain), description="plain TF fitted for comparison")
    residual_lags: int = Field(25, ge=1, description="lags of the residual correlation tests")
    require_convergence: bool = Field(False, description="fail unless the OE fit converged")
    closed_loop_fit: bool = Field(
        True, description="also fit Eq. 13 from force command to force (closed-loop data)"
    )
    checks: Checks = Field(defaults(Checks), description="thresholds of the stage's checks")

    @field_validator("fixed")
    @classmethod
    def _fixed_known(cls, v: dict[str, float]) -> dict[str, float]:
        fields = list(PARAMETERS)
        bad = [n for n in v if n not in fields]
        if bad:
            raise ValueError(f"unknown parameter(s) {bad}; known: {fields}")
        return v

    @field_validator("gain_parameter")
    @classmethod
    def _gain_known(cls, v: str | None) -> str | None:

        if v is not None and v not in GAIN_PARAMETERS:
            raise ValueError(f"{v!r} does not move the static gain; use one of {GAIN_PARAMETERS}")
        return v

    @field_validator("parameters")
    @classmethod
    def _known(cls, v: list[str] | None) -> list[str] | None:

        if v is None:
            return v
        if not v:
            raise ValueError("name at least one parameter")
        fields = list(PARAMETERS)
        bad = [n for n in v if n not in fields]
        if bad:
            raise ValueError(f"unknown parameter(s) {bad}; known: {fields}")
        if len(set(v)) != len(v):
            raise ValueError("a parameter is listed twice")
        gains = [n for n in v if n in GAIN_PARAMETERS]
        if len(gains) > 1:
            raise ValueError(f"{gains} enter G(s) only through one gain: identify at most one")
        return v
