"""The ``pressure_sweep`` stage's manifest keys (pydantic only: the CLI and validate load it)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from hydrocli.manifest import StageConfig
from hydrocli.units import Duration, Force, Pressure, Quantity

__all__ = [
    "DEFAULT_PRESSURE_POINTS",
    "DEFAULT_FORCE_POINTS",
    "MEASURES",
    "UNITS",
    "LOAD_PRESSURE_RATIO",
    "NonnegDuration",
    "NonnegForce",
    "Params",
    "REQUIRES",
]

#: Default grid, relative to the bench: pressures over :func:`.sweep.default_band`, forces as
#: fractions of the max load.
DEFAULT_PRESSURE_POINTS = 11


DEFAULT_FORCE_POINTS = 10  # 10 %, 20 %, ... 100 % of the max load


MEASURES = ("iae", "late_mean_abs", "peak")


UNITS = {"iae": "N*s", "late_mean_abs": "N", "peak": "N"}


LOAD_PRESSURE_RATIO = 2.0 / 3.0


NonnegDuration = Quantity("s", nonneg=True)


NonnegForce = Quantity("N", nonneg=True)


class Params(StageConfig):
    """Manifest keys of ``stages.pressure_sweep``."""

    pressures: list[Pressure] | None = Field(
        None,
        description="relief-valve operating pressures swept (default: `points` pressures from the "
        "lowest supply that reaches max_load plus the lines' loss at the valve's rated flow, up "
        "to max(bench.relief.pressure, p_L / (2/3)), capped by bench.relief.max_pressure)",
    )
    pressure_is: Literal["supply", "cracking"] = Field(
        "supply", description="pressures are the settled supply (gauge) or the cracking setting"
    )
    forces: list[Force] | None = Field(
        None,
        description="step force commands (default: force_points steps up to max_load: 10 %, "
        "20 %, ... 100 % for the default 10)",
    )
    points: int = Field(
        DEFAULT_PRESSURE_POINTS, ge=2, le=101, description="pressures of the default band"
    )
    force_points: int = Field(
        DEFAULT_FORCE_POINTS,
        ge=1,
        le=100,
        description="forces of the default grid: max_load k / n, k = 1 .. n",
    )
    max_load: Force | None = Field(
        None,
        description="largest force the bench must apply (default: the sizing stage's "
        "requirement when the sweep reads the sizing artefact, else bench.sensor.range)",
    )
    preload: NonnegForce = Field(0.0, description="force held before the step")  # type: ignore[valid-type]
    preload_time: NonnegDuration = Field(  # type: ignore[valid-type]
        0.0, description="how long the preload is held before the step"
    )
    duration: Duration = Field(1.0, description="simulated time after the step")
    criterion: Literal["iae", "late_mean_abs", "peak"] = Field(
        "iae", description="error measure summed over forces and fitted"
    )
    late_window: Duration = Field(0.2, description="window at the end for late_mean_abs")
    fit_degrees: list[int] = Field([2, 3, 4], description="polynomial degrees fitted and reported")
    degree: int = Field(3, ge=1, description="degree whose minimum is the optimal pressure")
    fit_points: int = Field(2001, ge=11, description="evaluation points for the fitted minimum")
    recommend: Literal["within_best", "error_power", "fitted_minimum"] = Field(
        "within_best",
        description="rule that picks the pressure passed on: within_best (the lowest pressure "
        "whose summed error is within `within` of the best over the range), error_power (the "
        "least error x hydraulic-power^power_weight, power = p_s x the pump's delivery), or "
        "fitted_minimum (the classic criterion: the fitted minimum of the summed error if the "
        "data support it, else the best swept point). Whichever is chosen, all three are "
        "reported",
    )
    within: float = Field(
        0.10,
        gt=0.0,
        lt=1.0,
        description="within_best's allowed excess over the best summed error (hydrocli's "
        "choice, not derived from the bench: 10 %)",
    )
    power_weight: float = Field(
        1.0,
        gt=0.0,
        description="error_power's exponent of the hydraulic power (hydrocli's choice: 1 -- a "
        "1 % rise in power must buy 1 % less error)",
    )
    load_rule: bool = Field(
        True,
        description="raise the recommended pressure to p_L(max load) / (2/3) when the rule's "
        "pick lies below it and the range reaches it (the design rule p_L <= 2/3 p_s, which "
        "keeps a third of the supply across the valve's lands at the largest force)",
    )
    tie_tolerance: float = Field(
        0.01,
        ge=0.0,
        lt=1.0,
        description="differences of the summed error below this fraction of its largest value "
        "are ties, not steps, when judging whether a fitted minimum is the data's (default "
        "1 %: well above a noise-free simulation's solver noise, below any step that would "
        "move the optimum)",
    )

    @field_validator("pressures", "forces")
    @classmethod
    def _non_empty(cls, v: list[float] | None) -> list[float] | None:
        if v is None:
            return v
        if not v:
            raise ValueError("the sweep grid is empty: give at least one value")
        if len(set(v)) != len(v):
            raise ValueError("contains duplicate values")
        return v

    @field_validator("fit_degrees")
    @classmethod
    def _degrees(cls, v: list[int]) -> list[int]:
        if not v or any(d < 1 for d in v):
            raise ValueError("give one or more polynomial degrees >= 1")
        return v

    @model_validator(mode="after")
    def _consistent(self) -> Params:
        n = self.points if self.pressures is None else len(self.pressures)
        for key, degrees in (("degree", [self.degree]), ("fit_degrees", self.fit_degrees)):
            if max(degrees) >= n:
                raise ValueError(
                    f"{key}: a degree-{max(degrees)} fit needs at least {max(degrees) + 1} "
                    f"pressures, the grid has {n} (degree < number of points)"
                )
        if self.late_window > self.duration:
            raise ValueError(
                f"late_window ({self.late_window} s) exceeds duration ({self.duration} s)"
            )
        return self

    def array_sizes(self, sample_time: float) -> dict[str, tuple[float, str]]:
        """The step responses of every cell at ``sample_time`` [s], held together: pressures x
        forces x samples."""
        n_p = self.points if self.pressures is None else len(self.pressures)
        n_f = self.force_points if self.forces is None else len(self.forces)
        samples = (self.preload_time + self.duration) / sample_time + 1
        key = "forces" if self.forces is not None else "pressures"
        return {key: (n_p * n_f * samples, "pressures x forces x samples of each step response")}


REQUIRES: tuple[str, ...] = ()
